//! Phase timings of a build, printed to stderr when `CDP_PROFILE` is set.

use std::time::Instant;

/// Times the phases of a build when `CDP_PROFILE` is set; does nothing otherwise.
pub(crate) struct Profile {
    on: bool,
}

impl Profile {
    /// On when the environment variable `CDP_PROFILE` is set.
    pub(crate) fn from_env() -> Self {
        Profile {
            on: std::env::var_os("CDP_PROFILE").is_some(),
        }
    }

    /// Runs `f` and, when on, prints `what`, its time and the memory in use.
    pub(crate) fn time<T>(&self, what: impl FnOnce() -> String, f: impl FnOnce() -> T) -> T {
        if !self.on {
            return f();
        }
        let (t, cpu) = (Instant::now(), process_cpu_seconds());
        let out = f();
        let cpu = process_cpu_seconds() - cpu;
        eprintln!(
            "{} {:?} (process CPU {cpu:.2} s; {})",
            what(),
            t.elapsed(),
            memory()
        );
        out
    }

    /// When on, prints `what()`.
    pub(crate) fn note(&self, what: impl FnOnce() -> String) {
        if self.on {
            eprintln!("{}", what());
        }
    }
}

/// The CPU time of the whole process so far, user and system, in seconds (Linux's
/// /proc/self/stat, in clock ticks of 1/100 s; 0 elsewhere). A phase's CPU over its wall
/// time says how many threads it kept busy (of all the process's threads: the notes of
/// phases that run at once on several threads count each other's time too).
fn process_cpu_seconds() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    // The fields after the command name, which is in parentheses and may hold spaces:
    // utime and stime are the 14th and 15th fields of the line, the 12th and 13th after it.
    let after = stat.rsplit_once(')').map_or("", |(_, rest)| rest);
    let ticks: u64 = after
        .split_whitespace()
        .skip(11)
        .take(2)
        .filter_map(|f| f.parse::<u64>().ok())
        .sum();
    ticks as f64 / 100.0
}

/// The current and peak resident memory (`VmRSS`, `VmHWM` of Linux's /proc/self/status;
/// empty elsewhere), as the profile prints it.
pub fn memory() -> String {
    std::fs::read_to_string("/proc/self/status")
        .unwrap_or_default()
        .lines()
        .filter(|l| l.starts_with("VmRSS") || l.starts_with("VmHWM"))
        .map(|l| l.split_whitespace().collect::<Vec<_>>().join(" "))
        .collect::<Vec<_>>()
        .join(", ")
}
