//! `cdp-bench dask`: the divide & conquer build of the 4097² fractal through Dask
//! (`python -m cdp_dask` on a `LocalCluster` of 1 and of 2 worker processes) against the local
//! `cdp build` with the same tiling on 1 and 2 threads, in the same run, each a fresh process
//! of the `cdp` binary. Reported: the wall times, 1 worker over 2 workers, Dask over the local
//! build, and the engine's overhead per task two ways: the 1-worker build's task time not
//! spent in the cdp processes (Dask's scheduling, the Python task, the process start) per
//! task, and the round trip of a no-op task on a one-worker cluster. Also the cluster's start
//! and stop (the driver's wall time outside its tasks) and the steps' own cost of handing
//! their work on through files (the 1-worker build's cdp processes over the local build),
//! and the cdp seconds of each kind of step (the coarse step, the tile steps together, the
//! merge) on 1 and on 2 workers: where the second worker's time goes.

use std::path::PathBuf;
use std::process::Command;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use serde_json::json;

use crate::measure::{cdp_binary, median, round};
use crate::peers;
use crate::pyramid::{fractal_tif_sized, FRACTAL_LEVELS};

#[derive(clap::Args)]
pub struct Args {
    /// Runs per configuration; the median is reported.
    #[arg(long, default_value_t = 3)]
    pub runs: usize,
    /// Tiles of at most N² points (the 4097² fractal in (⌈4097/N⌉)² tiles).
    #[arg(long, default_value_t = 1024)]
    pub tile_size: usize,
    /// The fractal is 2^SIZE_EXP + 1 points square.
    #[arg(long, default_value_t = 12)]
    pub size_exp: u32,
    /// Hurst exponent of the fractal (as `cdp-bench pyramid`).
    #[arg(long, default_value_t = 0.75)]
    pub hurst: f64,
    /// The cdp binary. [default: `cdp` beside this binary]
    #[arg(long)]
    pub cdp: Option<PathBuf>,
    /// Where the inputs and outputs go.
    #[arg(long, default_value = "bench-out")]
    pub out: PathBuf,
}

/// Runs `cmd`, which must succeed; its wall time in seconds and its stderr.
fn timed(cmd: &mut Command) -> Result<(f64, String)> {
    let start = Instant::now();
    let out = cmd
        .output()
        .with_context(|| format!("cannot run {cmd:?}"))?;
    let secs = start.elapsed().as_secs_f64();
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    if !out.status.success() {
        bail!("{cmd:?} failed: {err}");
    }
    Ok((secs, err))
}

/// The driver's last summary line: `N tasks done in T s, their cdp processes C s in all`.
fn tasks_summary(stderr: &str) -> Result<(f64, f64, f64)> {
    let line = stderr
        .lines()
        .rev()
        .find(|l| l.contains(" tasks done in "))
        .with_context(|| format!("no summary line from the driver:\n{stderr}"))?;
    let nums: Vec<f64> = line
        .split(|c: char| !(c.is_ascii_digit() || c == '.'))
        .filter_map(|w| w.parse().ok())
        .collect();
    match nums[..] {
        [tasks, wall, cdp, ..] => Ok((tasks, wall, cdp)),
        _ => bail!("cannot read the driver's summary {line:?}"),
    }
}

/// The driver's per-task lines (`[k/N] STEP done (cdp S s)`): the cdp seconds of the
/// coarse step, of the tile steps together, and of the merge.
fn steps_summary(stderr: &str) -> Result<[f64; 3]> {
    let mut secs = [0.0; 3];
    for line in stderr.lines().filter(|l| l.contains(" done (cdp ")) {
        let (head, tail) = line.split_once(" done (cdp ").unwrap();
        let step = head.rsplit(' ').next().unwrap_or("");
        let s: f64 = tail
            .trim_end_matches(" s)")
            .parse()
            .with_context(|| format!("cannot read the driver's task line {line:?}"))?;
        let i = match step {
            "coarse" => 0,
            "merge" => 2,
            t if t.starts_with("tile-") => 1,
            _ => bail!("unknown step in the driver's task line {line:?}"),
        };
        secs[i] += s;
    }
    Ok(secs)
}

/// A one-worker `LocalCluster` and the mean round trip of 50 no-op tasks, one after another,
/// in milliseconds.
const NOOP: &str = r#"
import time
from dask.distributed import Client, LocalCluster
with LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                  dashboard_address=None) as cluster, Client(cluster) as client:
    client.submit(int, 0, pure=False).result()
    t = time.perf_counter()
    for i in range(50):
        client.submit(int, i, pure=False).result()
    print((time.perf_counter() - t) / 50 * 1000)
"#;

pub fn run(a: &Args) -> Result<()> {
    std::fs::create_dir_all(&a.out)?;
    let out = a.out.canonicalize()?;
    let cdp = cdp_binary(a.cdp.as_deref())?;
    let python = peers::venv_python()?;
    let tif = fractal_tif_sized(&out, a.size_exp, a.hurst)?;
    let side = (1usize << a.size_exp) + 1;
    let file = out.join("dask-bench.cdp");
    let parts = out.join("dask-parts");
    let build_args = |extra: &[&str]| {
        let mut c = Command::new(&cdp);
        c.arg("build")
            .arg(&tif)
            .args(["--levels", FRACTAL_LEVELS, "--quiet", "--force"])
            .args(["--tile-size", &a.tile_size.to_string()])
            .arg("-o")
            .arg(&file)
            .args(extra);
        c
    };
    timed(&mut build_args(&[
        "--parts",
        &parts.display().to_string(),
        "--step",
        "plan",
    ]))?;
    let plan = parts.join("plan.json");
    let tiles = serde_json::from_str::<serde_json::Value>(&std::fs::read_to_string(&plan)?)?
        ["tiles"]
        .as_array()
        .map_or(0, Vec::len);

    let mut local = [Vec::new(), Vec::new()];
    let mut dask = [Vec::new(), Vec::new()];
    let mut tasks = 0.0;
    let mut in_tasks = [Vec::new(), Vec::new()];
    let mut in_cdp = [Vec::new(), Vec::new()];
    let mut steps = [Vec::new(), Vec::new()];
    for _ in 0..a.runs {
        for (i, n) in ["1", "2"].into_iter().enumerate() {
            local[i].push(timed(&mut build_args(&["--threads", n]))?.0);
            let (wall, err) = timed(
                Command::new(&python)
                    .args(["-m", "cdp_dask"])
                    .arg(&plan)
                    .args(["--workers", n, "--force", "--cdp"])
                    .arg(&cdp)
                    .env("PYTHONPATH", peers::repo_root().join("python")),
            )?;
            dask[i].push(wall);
            let (t, task_wall, cdp_secs) = tasks_summary(&err)?;
            tasks = t;
            in_tasks[i].push(task_wall);
            in_cdp[i].push(cdp_secs);
            steps[i].push(steps_summary(&err)?);
        }
    }
    let noop = {
        let o = Command::new(&python).args(["-c", NOOP]).output()?;
        if !o.status.success() {
            bail!(
                "the no-op round trip failed: {}",
                String::from_utf8_lossy(&o.stderr)
            );
        }
        String::from_utf8_lossy(&o.stdout).trim().parse::<f64>()?
    };
    let m = |v: &Vec<f64>| median(v.clone());
    // Each step kind's cdp seconds, the median of the runs.
    let step_secs = |i: usize| {
        let s = |k: usize| {
            round(
                median(steps[i].iter().map(|r: &[f64; 3]| r[k]).collect()),
                3,
            )
        };
        json!({"coarse": s(0), "tiles": s(1), "merge": s(2)})
    };
    let per_task = (m(&in_tasks[0]) - m(&in_cdp[0])) / tasks * 1000.0;
    println!(
        "{}",
        json!({
            "case": format!("fractal_{side}"),
            "points": side * side,
            "tile_size": a.tile_size,
            "tiles": tiles,
            "tasks": tasks,
            "local_1_thread_s": round(m(&local[0]), 3),
            "local_2_threads_s": round(m(&local[1]), 3),
            "dask_1_worker_s": round(m(&dask[0]), 3),
            "dask_2_workers_s": round(m(&dask[1]), 3),
            "dask_tasks_s": [round(m(&in_tasks[0]), 3), round(m(&in_tasks[1]), 3)],
            "dask_cdp_processes_s": [round(m(&in_cdp[0]), 3), round(m(&in_cdp[1]), 3)],
            "dask_startup_s": [
                round(m(&dask[0]) - m(&in_tasks[0]), 3),
                round(m(&dask[1]) - m(&in_tasks[1]), 3)
            ],
            "dask_steps_cdp_s": [step_secs(0), step_secs(1)],
            "dask_1_over_2_workers": round(m(&dask[0]) / m(&dask[1]), 3),
            "dask_tasks_1_over_2_workers": round(m(&in_tasks[0]) / m(&in_tasks[1]), 3),
            "cdp_processes_over_local_1_thread": round(m(&in_cdp[0]) / m(&local[0]), 3),
            "local_1_over_2_threads": round(m(&local[0]) / m(&local[1]), 3),
            "dask_2_workers_over_local_2_threads": round(m(&dask[1]) / m(&local[1]), 3),
            "engine_overhead_per_task_ms": round(per_task, 1),
            "noop_task_round_trip_ms": round(noop, 2),
        })
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_driver_summary_reads() {
        let err =
            "cdp_dask: x\ncdp_dask: 27 tasks done in 12.50 s, their cdp processes 11.25 s in all\n";
        assert_eq!(super::tasks_summary(err).unwrap(), (27.0, 12.5, 11.25));
    }

    #[test]
    fn the_driver_task_lines_add_up_by_step() {
        let err = "cdp_dask: running coarse (worker pid 8)\n\
                   cdp_dask: [1/4] coarse done (cdp 6.32 s)\n\
                   cdp_dask: [2/4] tile-1 done (cdp 5.03 s)\n\
                   cdp_dask: [3/4] tile-0 done (cdp 1.50 s)\n\
                   cdp_dask: [4/4] merge done (cdp 20.59 s)\n\
                   cdp_dask: 4 tasks done in 33.5 s, their cdp processes 33.19 s in all\n";
        let s = super::steps_summary(err).unwrap();
        assert_eq!(s[0], 6.32);
        assert!((s[1] - 6.53).abs() < 1e-9);
        assert_eq!(s[2], 20.59);
        assert!(super::steps_summary("cdp_dask: [1/1] odd done (cdp 1 s)").is_err());
    }
}
