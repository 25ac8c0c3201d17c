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
        let t = Instant::now();
        let out = f();
        eprintln!("{} {:?} ({})", what(), t.elapsed(), memory());
        out
    }

    /// When on, prints `what()`.
    pub(crate) fn note(&self, what: impl FnOnce() -> String) {
        if self.on {
            eprintln!("{}", what());
        }
    }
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
