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

/// The grid of [`write_l_lake`]: its size, geotransform and which cells hold data.
pub struct LLake {
    pub cols: usize,
    pub rows: usize,
    pub geotransform: [f64; 6],
    /// Per cell (`row * cols + col`): whether it holds data.
    pub valid: Vec<bool>,
}

impl LLake {
    /// The centre of cell (col, row) (pixel-is-area).
    pub fn centre(&self, col: usize, row: usize) -> [f64; 2] {
        let g = &self.geotransform;
        [
            g[0] + (col as f64 + 0.5) * g[1],
            g[3] + (row as f64 + 0.5) * g[5],
        ]
    }
}

/// Writes issue 13's case as a float32 GeoTIFF (no-data -9999): an 80 × 60 grid of 5 m
/// cells whose valid cells form an L (the north-east quarter is no data) with a round
/// no-data lake (radius 8 cells) in its south-west part; heights a smooth hill.
pub fn write_l_lake(path: &Path) -> LLake {
    let (cols, rows) = (80usize, 60usize);
    let geotransform = [600_000.0, 5.0, 0.0, 4_500_000.0, 0.0, -5.0];
    let mut valid = vec![true; cols * rows];
    let mut z = vec![0f32; cols * rows];
    for r in 0..rows {
        for c in 0..cols {
            let (x, y) = (c as f64, r as f64);
            let quarter = c >= cols / 2 && r < rows / 2;
            let lake = (x - 20.0).powi(2) + (y - 40.0).powi(2) < 64.0;
            let i = r * cols + c;
            valid[i] = !(quarter || lake);
            z[i] = if valid[i] {
                (200.0 + 25.0 * (x / 11.0).sin() * (y / 8.0).cos() + 0.3 * y) as f32
            } else {
                -9999.0
            };
        }
    }
    cdp_io::write_geotiff(
        path,
        cols,
        rows,
        &z,
        geotransform,
        Some(32617),
        Some(-9999.0),
    )
    .unwrap();
    LLake {
        cols,
        rows,
        geotransform,
        valid,
    }
}
