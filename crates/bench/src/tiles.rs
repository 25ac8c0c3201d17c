//! `cdp-bench tiles`: divide & conquer (`--tile-size`) against the untiled build, in the
//! same run, each build a fresh process: the whole pyramid (read, build, write) untiled, then
//! tiled on one thread and on two, on jacksboro (also with its streams) and the 2049² fractal.
//! Reported as ratios: two threads over one, tiled over untiled, and per level the tiled
//! build's vertices over the untiled build's; and against pydelatin in the same run: the
//! tiled two-thread build (the whole pyramid with the file) over pydelatin's finest level
//! alone, and over pydelatin run fresh at each of the levels (what a pydelatin user does to
//! get them), both without the grid load. Also, without a peer, 1,000,000 scattered points
//! (their points per second), and when asked by name (`--case fractal_4097`) the 4097²
//! fractal at the 2049²'s tile size, for the time ratio of the two sizes.

use std::path::{Path, PathBuf};

use anyhow::Result;
use serde_json::{json, Value};

use cdp_pyramid::LevelSpec;

use crate::measure::{median, round};
use crate::peers;
use crate::pyramid::{
    child, fractal_tif, fractal_tif_sized, summarize, FRACTAL_LEVELS, JACKSBORO_LEVELS,
};

#[derive(clap::Args)]
pub struct Args {
    /// Runs per configuration; the median is reported.
    #[arg(long, default_value_t = 3)]
    pub runs: usize,
    /// Only the cases whose name contains this (jacksboro, jacksboro_streams, fractal_2049,
    /// scattered_1m; fractal_4097 runs only when named, and then fractal_2049 with it, for
    /// their time ratio).
    #[arg(long)]
    pub case: Option<String>,
    /// Hurst exponent of the fractal (as `cdp-bench pyramid`).
    #[arg(long, default_value_t = 0.75)]
    pub hurst: f64,
    /// Where the inputs and outputs go.
    #[arg(long, default_value = "bench-out")]
    pub out: PathBuf,
}

pub fn run(a: &Args) -> Result<()> {
    std::fs::create_dir_all(&a.out)?;
    let want = |c: &str| a.case.as_deref().is_none_or(|w| c.contains(w));
    // Each case's tiled two-thread and untiled totals, for the ratio of the two fractals.
    let mut totals: Vec<(&str, f64, f64)> = Vec::new();
    for (case, levels, tile_size) in [
        ("jacksboro", JACKSBORO_LEVELS, 128),
        ("jacksboro_streams", JACKSBORO_LEVELS, 128),
        ("fractal_2049", FRACTAL_LEVELS, 512),
        ("fractal_4097", FRACTAL_LEVELS, 512),
        ("scattered_1m", JACKSBORO_LEVELS, 256),
    ] {
        // The 4097² only when named, and then the 2049² with it (for their ratio).
        let named = a.case.as_deref().is_some_and(|w| w.contains("4097"));
        let asked = want(case) || (named && case == "fractal_2049");
        if !asked || (case == "fractal_4097" && !named) {
            continue;
        }
        let scattered = case.starts_with("scattered");
        let input = if case.starts_with("jacksboro") {
            peers::jacksboro_tif().display().to_string()
        } else if scattered {
            // Generated in the child (as `cdp-bench pyramid`'s scattered case).
            "scattered:1000000".to_string()
        } else if case == "fractal_4097" {
            fractal_tif_sized(&a.out, 12, a.hurst)?
                .display()
                .to_string()
        } else {
            fractal_tif(&a.out, a.hurst)?.display().to_string()
        };
        let streams = peers::repo_root().join("data/jacksboro-streams.geojson");
        let file = a.out.join(format!("{case}-tiles.cdp"));
        let configs: [(&str, Option<usize>); 3] =
            [("untiled", None), ("1", Some(1)), ("2", Some(2))];
        let mut results: Vec<Vec<Value>> = Vec::new();
        for (_, threads) in configs {
            let mut args = vec![
                input.clone(),
                "--levels".into(),
                levels.into(),
                "--out".into(),
                file.display().to_string(),
            ];
            if case == "jacksboro_streams" {
                args.extend(["--breaklines".into(), streams.display().to_string()]);
            }
            // `one-pyramid` builds whole unless given a tile size (it has no automatic rule).
            if let Some(t) = threads {
                args.extend(["--tile-size".into(), tile_size.to_string()]);
                args.extend(["--threads".into(), t.to_string()]);
            }
            results.push((0..a.runs).map(|_| child(&args)).collect::<Result<_>>()?);
        }
        // pydelatin on the same grid: the finest level alone (median of the runs) and the
        // levels one after the other, each fresh (the sum).
        let (mut finest, mut each) = (Vec::new(), Vec::new());
        if !case.ends_with("streams") && !scattered {
            let raw = if case.starts_with("jacksboro") {
                peers::jacksboro_raw(&a.out.join("jacksboro.f32"))?
            } else {
                peers::grid_raw(Path::new(&input), &a.out.join(format!("{case}.f32")))?
            };
            let eps = levels
                .parse::<LevelSpec>()?
                .resolve(raw.z_max - raw.z_min)?;
            for _ in 0..a.runs {
                let runs = peers::pydelatin(&raw.path, raw.width, raw.height, &eps)?;
                finest.push(runs.last().map_or(f64::NAN, |r| r.seconds));
                each.push(runs.iter().map(|r| r.seconds).sum::<f64>());
            }
        }
        // None for the case pydelatin does not run (it takes no breaklines).
        let (finest, each) = (
            (!finest.is_empty()).then(|| median(finest)),
            (!each.is_empty()).then(|| median(each)),
        );
        let total = |i: usize| summarize(&results[i], "total_s");
        let build = |i: usize| summarize(&results[i], "build_s");
        let peak = |i: usize| {
            results[i]
                .iter()
                .filter_map(|v| v["peak_rss_mib"].as_f64())
                .fold(0.0, f64::max)
        };
        let vertices = |i: usize| -> Vec<f64> {
            results[i][0]["vertices"]
                .as_array()
                .map(|v| v.iter().filter_map(Value::as_f64).collect())
                .unwrap_or_default()
        };
        let ratios: Vec<f64> = vertices(2)
            .iter()
            .zip(vertices(0))
            .map(|(t, u)| round(t / u, 4))
            .collect();
        let points = results[0][0]["points"].as_f64().unwrap_or(f64::NAN);
        totals.push((case, total(2), total(0)));
        println!(
            "{}",
            json!({
                "case": case,
                "points": results[0][0]["points"],
                "tile_size": tile_size,
                "untiled_s": round(total(0), 3),
                "tiled_1_thread_s": round(total(1), 3),
                "tiled_2_threads_s": round(total(2), 3),
                "build_s": [round(build(0), 3), round(build(1), 3), round(build(2), 3)],
                "threads_2_over_1": round(total(1) / total(2), 3),
                "tiled_2_over_untiled": round(total(2) / total(0), 3),
                "peak_rss_mib": [round(peak(0), 1), round(peak(1), 1), round(peak(2), 1)],
                "vertices_tiled_over_untiled": ratios,
                "pydelatin_finest_s": finest.map(|f| round(f, 3)),
                "pydelatin_each_level_s": each.map(|e| round(e, 3)),
                "tiled_2_over_pydelatin_finest": finest.map(|f| round(total(2) / f, 3)),
                "tiled_2_over_pydelatin_each_level": each.map(|e| round(total(2) / e, 3)),
                "untiled_over_pydelatin_finest": finest.map(|f| round(total(0) / f, 3)),
                "points_per_s_untiled": round(points / total(0), 0),
                "points_per_s_tiled_2_threads": round(points / total(2), 0),
            })
        );
    }
    let of = |c: &str| totals.iter().find(|t| t.0 == c);
    if let (Some(small), Some(large)) = (of("fractal_2049"), of("fractal_4097")) {
        println!(
            "{}",
            json!({
                "case": "fractal_4097_over_2049",
                "points_ratio": round(4097.0f64.powi(2) / 2049.0f64.powi(2), 3),
                "tiled_2_threads_time_ratio": round(large.1 / small.1, 3),
                "untiled_time_ratio": round(large.2 / small.2, 3),
            })
        );
    }
    Ok(())
}
