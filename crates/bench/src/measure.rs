//! Timing, peak memory, child processes, medians.

use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{bail, Context, Result};
use serde_json::Value;

/// The peak resident set size of this process so far, in MiB (Linux `VmHWM`).
pub fn peak_rss_mib() -> f64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<f64>().ok())
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

/// Runs `cdp-bench one ARGS...` in a child process and parses its JSON line.
pub fn child(args: &[String]) -> Result<Value> {
    child_with("one", args)
}

/// Runs `cdp-bench SUBCOMMAND ARGS...` in a child process and parses its JSON line.
pub fn child_with(sub: &str, args: &[String]) -> Result<Value> {
    let exe = std::env::current_exe()?;
    let out = Command::new(exe)
        .arg(sub)
        .args(args)
        .output()
        .context("starting a child run")?;
    if !out.status.success() {
        bail!(
            "child run {:?} failed: {}",
            args,
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let line = String::from_utf8(out.stdout)?;
    Ok(serde_json::from_str(line.trim())?)
}

/// The `cdp` binary: `given`, or `cdp` beside this binary; it must exist.
pub fn cdp_binary(given: Option<&Path>) -> Result<PathBuf> {
    let cdp = match given {
        Some(c) => c.to_path_buf(),
        None => std::env::current_exe()?.with_file_name("cdp"),
    };
    if !cdp.exists() {
        bail!(
            "{} is missing: build it (cargo build --release -p cdp-cli) or give --cdp",
            cdp.display()
        );
    }
    Ok(cdp)
}

pub fn median(mut xs: Vec<f64>) -> f64 {
    xs.sort_by(f64::total_cmp);
    let n = xs.len();
    if n == 0 {
        f64::NAN
    } else if n % 2 == 1 {
        xs[n / 2]
    } else {
        (xs[n / 2 - 1] + xs[n / 2]) / 2.0
    }
}

/// Rounds for printing.
pub fn round(x: f64, digits: i32) -> f64 {
    let f = 10f64.powi(digits);
    (x * f).round() / f
}
