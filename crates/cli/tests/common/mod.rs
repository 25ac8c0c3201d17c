//! Shared by the CLI's test files: the sample data and the `cdp` binary run and checked.
#![allow(dead_code)]

use serde_json::Value;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

pub fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../data")
        .join(name)
}

pub fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Runs `cdp` in `dir` (the current directory if `None`) with `stdin` as its input.
pub fn run(dir: Option<&Path>, args: &[&str], stdin: Option<&str>) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_cdp"));
    c.args(args)
        .stdin(if stdin.is_some() {
            Stdio::piped()
        } else {
            Stdio::null()
        })
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    if let Some(d) = dir {
        c.current_dir(d);
    }
    let mut child = c.spawn().expect("cdp runs");
    if let Some(input) = stdin {
        let mut w = child.stdin.take().unwrap();
        let input = input.to_owned();
        // Written from a thread: a large input must not block against a full stdout.
        std::thread::spawn(move || w.write_all(input.as_bytes()).unwrap());
    }
    child.wait_with_output().unwrap()
}

pub fn cdp(args: &[&str]) -> Output {
    run(None, args, None)
}

pub fn stdout(o: &Output) -> String {
    String::from_utf8(o.stdout.clone()).unwrap()
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8(o.stderr.clone()).unwrap()
}

#[track_caller]
pub fn ok(o: &Output) -> String {
    assert!(
        o.status.success(),
        "status {:?}\nstdout:\n{}\nstderr:\n{}",
        o.status,
        stdout(o),
        stderr(o)
    );
    stdout(o)
}

#[track_caller]
pub fn fails(o: &Output, code: i32) -> String {
    assert_eq!(
        o.status.code(),
        Some(code),
        "stdout:\n{}\nstderr:\n{}",
        stdout(o),
        stderr(o)
    );
    stderr(o)
}

pub fn json(o: &Output) -> Value {
    serde_json::from_str(&ok(o)).expect("valid JSON")
}

/// The arguments of `cdp build` of jacksboro with its streams in tiles of 100².
pub fn jacksboro_streams_tiled() -> Vec<String> {
    let (input, lines) = (data("jacksboro.tif"), data("jacksboro-streams.geojson"));
    [
        "build",
        s(&input),
        "--breaklines",
        s(&lines),
        "--tile-size",
        "100",
    ]
    .map(String::from)
    .to_vec()
}

/// `cdp build` with `base` and `extra` arguments, which must succeed.
pub fn build_with(base: &[String], extra: &[&str]) -> String {
    let mut args: Vec<&str> = base.iter().map(String::as_str).collect();
    args.extend_from_slice(extra);
    ok(&cdp(&args))
}

/// Every one of the first `levels` levels of the pyramid files `a` and `b` is the same
/// (`cdp extract --format json`).
#[track_caller]
pub fn assert_same_levels(a: &Path, b: &Path, levels: usize) {
    for k in 0..levels {
        let k = k.to_string();
        let level = |f: &Path| ok(&cdp(&["extract", s(f), "--level", &k, "--format", "json"]));
        assert!(
            level(a) == level(b),
            "level {k} of {} and {}",
            a.display(),
            b.display()
        );
    }
}
