//! `cdp-bench memory`: the peak memory of `cdp build` on large grids (issue 11: the 8193²
//! fractal built in bounded memory, and the 4097² and 8193² builds at the same budget within
//! 15% of each other). Writes the 4097² and 8193² fractals (Hurst exponent as `cdp-bench
//! fractal`'s) as tiled float32 GeoTIFFs, then runs each build as a fresh `cdp build`
//! process under GNU time (`/usr/bin/time`, whose maximum resident set size is the child's
//! peak RSS): the 4097² untiled, and the 4097² and 8193² tiled on `--threads` threads. A
//! build whose resident memory passes `--stop-above-mib` is stopped and reported so.
//! Reported: each build's peak RSS, bytes per point, wall time and points per second, and
//! the 8193² build's peak over the 4097² build's.

use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::{Child, Command};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use serde_json::json;

use crate::fractal;
use crate::measure::{cdp_binary, round};
use crate::pyramid::{fractal_tif_in, FRACTAL_LEVELS};

#[derive(clap::Args)]
pub struct Args {
    /// Tiles of at most N² points. 1025 plans the 4097² fractal in 16 tiles and the 8193² in
    /// 64 (1024 would cut the parts of 1025 × 1024 points once more: 23 and 79 tiles).
    #[arg(long, default_value_t = 1025)]
    pub tile_size: usize,
    /// `cdp build --threads`.
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
    /// `cdp build --memory SIZE` (e.g. 1GiB); not passed when not given.
    #[arg(long)]
    pub memory: Option<String>,
    /// Only the cases whose name contains this (fractal_4097_untiled, fractal_4097_tiled,
    /// fractal_8193_tiled).
    #[arg(long)]
    pub case: Option<String>,
    /// Stop a build whose resident memory passes this many MiB.
    #[arg(long, default_value_t = 20_480)]
    pub stop_above_mib: u64,
    /// The cdp binary. [default: `cdp` beside this binary]
    #[arg(long)]
    pub cdp: Option<PathBuf>,
    /// Also run `cdp validate` on each tiled build's file and report its peak (issue 11: the
    /// validation of the result stays within the build's budget).
    #[arg(long)]
    pub validate: bool,
    /// Where the inputs and outputs go. The logs are named after the case and, when --cdp
    /// names another binary than `cdp`, after that binary too.
    #[arg(long, default_value = "bench-out")]
    pub out: PathBuf,
}

/// GNU time, for the peak RSS of a child.
const TIME: &str = "/usr/bin/time";

/// One build: its peak RSS (MiB) and wall time, or the RSS it was stopped at.
struct Run {
    peak_rss_mib: f64,
    wall_s: f64,
    stopped: bool,
}

pub fn run(a: &Args) -> Result<()> {
    std::fs::create_dir_all(&a.out)?;
    let out = a.out.canonicalize()?;
    let cdp = cdp_binary(a.cdp.as_deref())?;
    // Logs of two binaries in one --out directory do not overwrite each other.
    let tag = match cdp.file_name().and_then(|n| n.to_str()) {
        Some("cdp") | None => String::new(),
        Some(name) => format!("-{name}"),
    };
    if !Path::new(TIME).exists() {
        bail!("{TIME} is missing: install GNU time (Debian package time)");
    }
    let want = |c: &str| a.case.as_deref().is_none_or(|w| c.contains(w));
    // The tiled builds first: their ratio is the criterion.
    let cases: [(&str, u32, bool); 3] = [
        ("fractal_4097_tiled", 12, true),
        ("fractal_8193_tiled", 13, true),
        ("fractal_4097_untiled", 12, false),
    ];
    let mut peaks: Vec<(&str, f64)> = Vec::new();
    let mut written: Vec<(u32, PathBuf)> = Vec::new();
    for (case, size_exp, tiled) in cases {
        if !want(case) {
            continue;
        }
        let n = fractal::fractal_side(size_exp);
        let tif = match written.iter().find(|(e, _)| *e == size_exp) {
            Some((_, tif)) => tif.clone(),
            None => {
                let tif = fractal_tif_in(&out, size_exp, fractal::HURST, fractal::Layout::Tiles)?;
                written.push((size_exp, tif.clone()));
                tif
            }
        };
        let mut args: Vec<String> = vec![
            "build".into(),
            tif.display().to_string(),
            "--levels".into(),
            FRACTAL_LEVELS.into(),
            "--threads".into(),
            a.threads.to_string(),
            "-o".into(),
            out.join(format!("memory-{case}.cdp")).display().to_string(),
            "--force".into(),
            "--quiet".into(),
        ];
        let tile_size = if tiled {
            a.tile_size.to_string()
        } else {
            "whole".into()
        };
        args.extend(["--tile-size".into(), tile_size]);
        if let Some(m) = &a.memory {
            args.extend(["--memory".into(), m.clone()]);
        }
        let file = out.join(format!("memory-{case}.cdp"));
        let r = measure(&cdp, &args, &out, &format!("{case}{tag}"), a.stop_above_mib)?;
        let points = (n * n) as f64;
        println!(
            "{}",
            json!({
                "case": case,
                "points": n * n,
                "tile_size": tiled.then_some(a.tile_size),
                "threads": a.threads,
                "memory": a.memory,
                "peak_rss_mib": round(r.peak_rss_mib, 1),
                "bytes_per_point": round(r.peak_rss_mib * 1_048_576.0 / points, 1),
                "wall_s": round(r.wall_s, 2),
                "points_per_s": (!r.stopped).then(|| (points / r.wall_s).round()),
                "stopped_above_mib": r.stopped.then_some(a.stop_above_mib),
            })
        );
        if tiled && !r.stopped {
            peaks.push((case, r.peak_rss_mib));
            if a.validate {
                validate(&cdp, &file, &out, &format!("{case}{tag}"), a, points)?;
            }
        }
        if let [(_, small), (_, large)] = peaks[..] {
            ratio_line(small, large);
            peaks.clear();
        }
    }
    Ok(())
}

/// `cdp validate FILE` under GNU time: its peak and wall time as a line of its own.
fn validate(cdp: &Path, file: &Path, out: &Path, case: &str, a: &Args, points: f64) -> Result<()> {
    let args = ["validate".to_string(), file.display().to_string()];
    let r = measure(
        cdp,
        &args,
        out,
        &format!("{case}-validate"),
        a.stop_above_mib,
    )?;
    println!(
        "{}",
        json!({
            "case": format!("{case}_validate"),
            "points": points as u64,
            "peak_rss_mib": round(r.peak_rss_mib, 1),
            "bytes_per_point": round(r.peak_rss_mib * 1_048_576.0 / points, 1),
            "wall_s": round(r.wall_s, 2),
            "stopped_above_mib": r.stopped.then_some(a.stop_above_mib),
            "memory": a.memory,
        })
    );
    Ok(())
}

/// The 8193² tiled build's peak over the 4097² one's, against issue 11's targets.
fn ratio_line(small: f64, large: f64) {
    let ratio = large / small;
    println!(
        "{}",
        json!({
            "case": "fractal_8193_over_4097_tiled",
            "peak_rss_ratio": round(ratio, 3),
            "within_15_percent": ratio <= 1.15,
            "peak_8193_within_1_1_gib": large <= 1.1 * 1024.0,
        })
    );
}

/// Runs `cdp ARGS` under GNU time, watching its resident memory: stopped (by its process id)
/// once it passes `stop_above_mib`. Its standard output and error go to `OUT/memory-CASE.log`.
fn measure(
    cdp: &Path,
    args: &[String],
    out: &Path,
    case: &str,
    stop_above_mib: u64,
) -> Result<Run> {
    let stats = out.join(format!("memory-{case}.time"));
    let log = out.join(format!("memory-{case}.log"));
    let start = Instant::now();
    let log_file = File::create(&log)?;
    let mut child = Command::new(TIME)
        .args(["-f", "%M"])
        .arg("-o")
        .arg(&stats)
        .arg(cdp)
        .args(args)
        .stdout(log_file.try_clone()?)
        .stderr(log_file)
        .spawn()
        .with_context(|| format!("cannot run {TIME} {}", cdp.display()))?;
    let mut stopped = None;
    let status = loop {
        if let Some(s) = child.try_wait()? {
            break s;
        }
        if stopped.is_none() {
            if let Some((pid, rss)) = build_rss_mib(&child) {
                if rss > stop_above_mib as f64 {
                    eprintln!("memory: {case}: {rss:.0} MiB resident, above {stop_above_mib}: stopping process {pid}");
                    Command::new("kill").arg(pid.to_string()).status()?;
                    stopped = Some(rss);
                }
            }
        }
        std::thread::sleep(Duration::from_millis(200));
    };
    let wall_s = start.elapsed().as_secs_f64();
    if let Some(rss) = stopped {
        return Ok(Run {
            peak_rss_mib: rss,
            wall_s,
            stopped: true,
        });
    }
    if !status.success() {
        let err = std::fs::read_to_string(&log).unwrap_or_default();
        bail!("cdp {args:?} failed ({status}): {err}");
    }
    let text = std::fs::read_to_string(&stats)?;
    let kib: f64 = text
        .lines()
        .rev()
        .find_map(|l| l.trim().parse().ok())
        .with_context(|| format!("no maximum RSS in {}: {text:?}", stats.display()))?;
    Ok(Run {
        peak_rss_mib: kib / 1024.0,
        wall_s,
        stopped: false,
    })
}

/// The `cdp` process under GNU time (its child) and its resident memory in MiB (Linux
/// `/proc`), while it runs.
fn build_rss_mib(time: &Child) -> Option<(u32, f64)> {
    let id = time.id();
    let children = std::fs::read_to_string(format!("/proc/{id}/task/{id}/children")).ok()?;
    let pid: u32 = children.split_whitespace().next()?.parse().ok()?;
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let kib: f64 = status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))?
        .trim()
        .trim_end_matches("kB")
        .trim()
        .parse()
        .ok()?;
    Some((pid, kib / 1024.0))
}
