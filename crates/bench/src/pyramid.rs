//! `cdp-bench pyramid`: the whole pyramid (read, build, write the SQLite file) against
//! pydelatin's finest level alone, on a 2049² fractal DEM and on jacksboro; throughput on
//! 1,000,000 scattered points and on the LAZ sample; window queries through the file.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use cdp_pyramid::{BuildOptions, LevelSpec};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::{json, Value};

use crate::fractal;
use crate::measure::{median, peak_rss_mib, round};
use crate::peers;

/// The fractal's levels: six, ending at 0.2% of the z range (the level the issue's
/// pydelatin reference time is for).
pub const FRACTAL_LEVELS: &str = "10%,5%,2%,1%,0.5%,0.2%";
pub const JACKSBORO_LEVELS: &str = "5%,2%,1%,0.5%,0.2%,0.1%";

pub struct Args {
    pub runs: usize,
    pub case: Option<String>,
    pub hurst: f64,
    pub out: PathBuf,
}

pub(crate) fn child(args: &[String]) -> Result<Value> {
    crate::measure::child_with("one-pyramid", args)
}

/// One timed run of ours, in a fresh process.
fn ours(input: &str, levels: &str, out: &Path, grid: bool) -> Result<Value> {
    let mut args = vec![
        input.to_string(),
        "--levels".into(),
        levels.to_string(),
        "--out".into(),
        out.display().to_string(),
    ];
    if !grid {
        args.push("--no-grid".into());
    }
    child(&args)
}

pub(crate) fn summarize(runs: &[Value], key: &str) -> f64 {
    median(runs.iter().filter_map(|v| v[key].as_f64()).collect())
}

/// Writes the 2049² fractal of Hurst exponent `hurst` as `OUT/fractal.tif` and returns its path.
pub(crate) fn fractal_tif(out: &Path, hurst: f64) -> Result<PathBuf> {
    fractal_tif_sized(out, 11, hurst)
}

/// Writes the (2^`size_exp` + 1)² fractal of Hurst exponent `hurst` as `OUT/fractal.tif`
/// (2049²) or `OUT/fractal_SIDE.tif`, in strips, and returns its path.
pub(crate) fn fractal_tif_sized(out: &Path, size_exp: u32, hurst: f64) -> Result<PathBuf> {
    fractal_tif_in(out, size_exp, hurst, fractal::Layout::Strips)
}

/// [`fractal_tif_sized`] in `layout`; in tiles as `OUT/fractal_tiled_SIDE.tif`.
pub(crate) fn fractal_tif_in(
    out: &Path,
    size_exp: u32,
    hurst: f64,
    layout: fractal::Layout,
) -> Result<PathBuf> {
    let n = fractal::fractal_side(size_exp);
    let z = fractal::fractal_dem_hurst(size_exp, 1, hurst);
    let tif = match (layout, size_exp) {
        (fractal::Layout::Tiles, _) => out.join(format!("fractal_tiled_{n}.tif")),
        (_, 11) => out.join("fractal.tif"),
        _ => out.join(format!("fractal_{n}.tif")),
    };
    let gt = fractal::default_geotransform(n, 10.0);
    fractal::write_geotiff(&tif, n, n, &z, gt, Some(32633), layout)?;
    Ok(tif)
}

pub fn run(a: &Args) -> Result<()> {
    std::fs::create_dir_all(&a.out)?;
    let want = |c: &str| a.case.as_deref().is_none_or(|w| c.contains(w));

    for (case, levels) in [
        ("fractal_2049", FRACTAL_LEVELS),
        ("jacksboro", JACKSBORO_LEVELS),
    ] {
        if !want(case) {
            continue;
        }
        let (tif, raw) = if case == "jacksboro" {
            let raw = peers::jacksboro_raw(&a.out.join("jacksboro.f32"))?;
            (peers::jacksboro_tif(), raw)
        } else {
            let tif = fractal_tif(&a.out, a.hurst)?;
            let raw = peers::grid_raw(&tif, &a.out.join("fractal.f32"))?;
            (tif, raw)
        };
        let spec: LevelSpec = levels.parse()?;
        let eps = spec.resolve(raw.z_max - raw.z_min)?;
        let finest = *eps.last().unwrap();
        let cdp = a.out.join(format!("{case}.cdp"));
        let mut mine = Vec::new();
        for _ in 0..a.runs {
            mine.push(ours(&tif.display().to_string(), levels, &cdp, true)?);
        }
        let mut theirs = Vec::new();
        for _ in 0..a.runs {
            theirs.push(peers::pydelatin(&raw.path, raw.width, raw.height, &[finest])?.remove(0));
        }
        let ours_s = summarize(&mine, "total_s");
        let peer_s = median(theirs.iter().map(|r| r.seconds).collect());
        let peer_rss = theirs.iter().map(|r| r.peak_rss_mib).fold(0.0, f64::max);
        let last = &mine[0];
        println!(
            "{}",
            json!({
                "case": case,
                "points": last["points"],
                "levels": levels,
                "ours_s": round(ours_s, 3),
                "ours_read_s": round(summarize(&mine, "read_s"), 3),
                "ours_build_s": round(summarize(&mine, "build_s"), 3),
                "ours_write_s": round(summarize(&mine, "write_s"), 3),
                "peer": "pydelatin (finest level alone)",
                "peer_s": round(peer_s, 3),
                "ratio": round(ours_s / peer_s, 3),
                "ours_peak_rss_mib": round(summarize(&mine, "peak_rss_mib"), 1),
                "peer_peak_rss_mib": round(peer_rss, 1),
                "ours_vertices_finest": last["vertices"].as_array().and_then(|v| v.last()).cloned(),
                "peer_vertices_finest": theirs[0].vertices,
                "hurst": if case == "jacksboro" { Value::Null } else { json!(a.hurst) },
                "runs": a.runs,
            })
        );
        if case == "jacksboro" {
            // Vertex counts per level against pydelatin run fresh at each ε.
            let peer = peers::pydelatin(&raw.path, raw.width, raw.height, &eps)?;
            let verts = last["vertices"].as_array().context("vertex counts")?;
            for (k, (pr, ov)) in peer.iter().zip(verts).enumerate() {
                let o = ov.as_f64().unwrap_or(f64::NAN);
                println!(
                    "{}",
                    json!({
                        "case": "jacksboro_vertex_counts",
                        "level": k,
                        "epsilon": round(eps[k], 4),
                        "ours_vertices": o,
                        "peer_vertices": pr.vertices,
                        "difference_percent": round(100.0 * (o - pr.vertices as f64) / pr.vertices as f64, 2),
                        "peer_max_error": round(pr.max_error, 4),
                    })
                );
            }
        }
    }

    for (case, input) in [
        ("scattered_1m", "scattered:1000000".to_string()),
        (
            "laz_autzen",
            peers::repo_root()
                .join("data/autzen_trim.laz")
                .display()
                .to_string(),
        ),
    ] {
        if !want(case) {
            continue;
        }
        let levels = "5%,2%,1%,0.5%,0.2%,0.1%";
        let cdp = a.out.join(format!("{case}.cdp"));
        let mut mine = Vec::new();
        for _ in 0..a.runs {
            mine.push(ours(&input, levels, &cdp, false)?);
        }
        let total = summarize(&mine, "total_s");
        let n = mine[0]["points"].as_f64().unwrap_or(f64::NAN);
        println!(
            "{}",
            json!({
                "case": case,
                "points": n,
                "levels": levels,
                "ours_s": round(total, 3),
                "ours_build_s": round(summarize(&mine, "build_s"), 3),
                "ours_write_s": round(summarize(&mine, "write_s"), 3),
                "points_per_s": round(n / total, 0),
                "ours_peak_rss_mib": round(summarize(&mine, "peak_rss_mib"), 1),
                "ours_vertices_finest": mine[0]["vertices"].as_array().and_then(|v| v.last()).cloned(),
                "peer": Value::Null,
                "runs": a.runs,
            })
        );
    }

    if want("window_query") {
        window_queries(a)?;
    }
    Ok(())
}

/// Median and p99 latency of window queries through the stored file
/// (`Store::level_window`): 200 random square windows of the finest level sized for about
/// 10,000 triangles (the figure the issues track), then at every level windows sized for
/// about 1,000, 10,000 and 100,000 triangles (where the level has that many; 50 windows
/// each, 20 for 100,000).
fn window_queries(a: &Args) -> Result<()> {
    let cdp = a.out.join("fractal_2049.cdp");
    if !cdp.exists() {
        bail!(
            "{} is missing: run the fractal_2049 case first",
            cdp.display()
        );
    }
    let store = cdp_store::Store::open(&cdp)?;
    let info = store.info().clone();
    let finest = (info.levels.len() - 1) as u32;
    let mut r = ChaCha8Rng::seed_from_u64(3);
    window_case(&store, &cdp, "window_query", finest, 10_000.0, 200, &mut r)?;
    for level in 0..info.levels.len() as u32 {
        for (want, queries) in [(1_000.0, 50), (10_000.0, 50), (100_000.0, 20)] {
            if (info.levels[level as usize].triangles as f64) < 2.0 * want {
                continue;
            }
            window_case(
                &store,
                &cdp,
                "window_query_by_level",
                level,
                want,
                queries,
                &mut r,
            )?;
        }
    }
    Ok(())
}

/// `queries` random square windows of `level` sized for about `want` triangles; prints the
/// latency's median and p99 (the largest of fewer than 100 queries).
fn window_case(
    store: &cdp_store::Store,
    cdp: &Path,
    case: &str,
    level: u32,
    want: f64,
    queries: usize,
    r: &mut ChaCha8Rng,
) -> Result<()> {
    let info = store.info();
    let b = info.bounds;
    let total = info.levels[level as usize].triangles as f64;
    let area = (b.max_x - b.min_x) * (b.max_y - b.min_y);
    let side = (area * want / total).sqrt();
    let mut lat = Vec::new();
    let mut counts = Vec::new();
    for _ in 0..queries {
        let x = b.min_x + r.gen::<f64>() * (b.max_x - b.min_x - side);
        let y = b.min_y + r.gen::<f64>() * (b.max_y - b.min_y - side);
        let t = Instant::now();
        let mesh = store.level_window(level, Some([x, y, x + side, y + side]))?;
        lat.push(t.elapsed().as_secs_f64() * 1e3);
        counts.push(mesh.triangles.len() as f64);
    }
    let mut sorted = lat.clone();
    sorted.sort_by(f64::total_cmp);
    let n = sorted.len();
    let p99 = sorted[if n >= 100 { n * 99 / 100 - 1 } else { n - 1 }];
    println!(
        "{}",
        json!({
            "case": case,
            "file": cdp.display().to_string(),
            "file_bytes": info.file_size,
            "level": level,
            "target_triangles": want,
            "window_side": round(side, 1),
            "queries": lat.len(),
            "median_triangles": median(counts),
            "median_ms": round(median(lat), 2),
            "p99_ms": round(p99, 2),
        })
    );
    Ok(())
}

/// The child side: read (or generate), build, write; prints timings.
/// How `one-pyramid` builds.
pub struct OneBuild {
    /// Scan grids as grids (the builder's raster path).
    pub grid: bool,
    /// Divide & conquer.
    pub tiling: Option<cdp_pyramid::Tiling>,
    /// A breakline file.
    pub breaklines: Option<std::path::PathBuf>,
}

pub fn one(input: &str, levels: &str, out: &Path, build: &OneBuild) -> Result<Value> {
    let t0 = Instant::now();
    let (points, layout, source) = if let Some(n) = input.strip_prefix("scattered:") {
        let n: usize = n.parse()?;
        (scattered(n), None, input.to_string())
    } else {
        let opts = cdp_io::ReadOptions {
            duplicates: cdp_io::Duplicates::Mean,
            ..Default::default()
        };
        let pc = cdp_io::read_points(Path::new(input), &opts)?;
        let layout = pc.grid.filter(|_| build.grid);
        (pc.points, layout, input.to_string())
    };
    let breaklines = match &build.breaklines {
        Some(f) => cdp_io::read_breaklines(f)?
            .lines
            .into_iter()
            .map(cdp_pyramid::breaklines::Line::from)
            .collect(),
        None => Vec::new(),
    };
    let read_s = t0.elapsed().as_secs_f64();
    let t1 = Instant::now();
    let opts = BuildOptions {
        levels: levels.parse()?,
        grid: layout,
        breaklines,
        meta: cdp_pyramid::Meta {
            sources: vec![source],
            ..Default::default()
        },
        ..Default::default()
    };
    let p = match build.tiling {
        None => cdp_pyramid::build_owned(points, &opts, &mut |_| {})?,
        Some(t) => cdp_pyramid::build_tiled(points, &opts, t, &mut |_| {})?,
    };
    let build_s = t1.elapsed().as_secs_f64();
    let t2 = Instant::now();
    cdp_store::write_pyramid(
        out,
        &p,
        &cdp_store::WriteOptions {
            force: true,
            ..Default::default()
        },
        &mut |stage, done, _| {
            if done == 0 && std::env::var_os("CDP_PROFILE").is_some() {
                eprintln!("  write {stage:?} from {:?}", t2.elapsed());
            }
        },
    )?;
    let write_s = t2.elapsed().as_secs_f64();
    Ok(json!({
        "points": p.points.len(),
        "read_s": read_s,
        "build_s": build_s,
        "write_s": write_s,
        "total_s": t0.elapsed().as_secs_f64(),
        "peak_rss_mib": peak_rss_mib(),
        "vertices": p.levels.iter().map(|l| l.vertices).collect::<Vec<_>>(),
        "triangles_stored": p.triangles.len(),
        "links": p.links.len(),
    }))
}

/// `n` scattered points with fractal heights (bilinear on a 1025² fractal), 10 km square.
fn scattered(n: usize) -> Vec<[f64; 3]> {
    let side = fractal::fractal_side(10);
    let z = fractal::fractal_dem(10, 2);
    let mut r = ChaCha8Rng::seed_from_u64(11);
    let cell = 10_000.0 / (side - 1) as f64;
    (0..n)
        .map(|_| {
            let (u, v) = (
                r.gen::<f64>() * (side - 1) as f64,
                r.gen::<f64>() * (side - 1) as f64,
            );
            let (i, j) = ((u as usize).min(side - 2), (v as usize).min(side - 2));
            let (fu, fv) = (u - i as f64, v - j as f64);
            let at = |a: usize, b: usize| f64::from(z[b * side + a]);
            let h = at(i, j) * (1.0 - fu) * (1.0 - fv)
                + at(i + 1, j) * fu * (1.0 - fv)
                + at(i, j + 1) * (1.0 - fu) * fv
                + at(i + 1, j + 1) * fu * fv;
            [500_000.0 + u * cell, 5_000_000.0 + v * cell, h]
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Issue 3: per level, our vertex count on jacksboro is within ±3% of pydelatin's at the
    /// same ε (Garland–Heckbert greedy insertion on the same grid, run fresh at each ε).
    /// Needs the Python peer: `scripts/setup-python.sh` (the test command runs it).
    #[test]
    fn jacksboro_vertex_counts_match_pydelatin() {
        let dir = tempfile::tempdir().unwrap();
        let raw = peers::jacksboro_raw(&dir.path().join("j.f32")).unwrap();
        let eps: Vec<f64> = JACKSBORO_LEVELS
            .parse::<LevelSpec>()
            .unwrap()
            .resolve(raw.z_max - raw.z_min)
            .unwrap();
        let m = one(
            &peers::jacksboro_tif().display().to_string(),
            JACKSBORO_LEVELS,
            &dir.path().join("j.cdp"),
            &OneBuild {
                grid: true,
                tiling: None,
                breaklines: None,
            },
        )
        .unwrap();
        let ours: Vec<f64> = m["vertices"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        let theirs = peers::pydelatin(&raw.path, raw.width, raw.height, &eps).unwrap();
        for (k, (o, t)) in ours.iter().zip(&theirs).enumerate() {
            let d = (o - t.vertices as f64) / t.vertices as f64;
            eprintln!(
                "level {k}: ε {:.3} ours {o} pydelatin {} ({:+.2}%)",
                eps[k],
                t.vertices,
                100.0 * d
            );
            assert!(d.abs() <= 0.03, "level {k}: {o} vs {} vertices", t.vertices);
        }
        // And the stored file passes the full check.
        let store = cdp_store::Store::open(&dir.path().join("j.cdp")).unwrap();
        let v = cdp_pyramid::check(&store.read_pyramid().unwrap());
        assert!(v.is_empty(), "{v:?}");
    }
}
