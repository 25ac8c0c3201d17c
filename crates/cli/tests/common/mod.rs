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
    run_with_env(dir, args, stdin, &[])
}

/// [`run`] with these environment variables set (`None`: removed).
pub fn run_with_env(
    dir: Option<&Path>,
    args: &[&str],
    stdin: Option<&str>,
    env: &[(&str, Option<&str>)],
) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_cdp"));
    for (k, v) in env {
        match v {
            Some(v) => c.env(k, v),
            None => c.env_remove(k),
        };
    }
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

/// Builds the valley with its breaklines into `dir`/valley.cdp (six levels, EPSG:32633).
pub fn build_valley(dir: &Path) -> PathBuf {
    let file = dir.join("valley.cdp");
    ok(&cdp(&[
        "build",
        s(&data("valley.tif")),
        "--breaklines",
        s(&data("valley-breaklines.geojson")),
        "-o",
        s(&file),
    ]));
    file
}

/// Levels (and a window) of the valley that the export tests extract: a coarse level, the
/// finest, and a window of a middle one; each has real and generalized constraint edges.
pub const VALLEY_EXTRACTS: [(&str, Option<&str>); 3] = [
    ("1", None),
    ("5", None),
    ("3", Some("--bbox=500500,5200500,501500,5201500")),
];

/// The `vertices` of `cdp extract --format json`: (point id, [x, y, z]), in id order.
pub fn json_vertices(j: &Value) -> Vec<(u64, [f64; 3])> {
    j["vertices"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| {
            let f = |i: usize| v[i].as_f64().unwrap();
            (v[0].as_u64().unwrap(), [f(1), f(2), f(3)])
        })
        .collect()
}

/// The `constraints` of `cdp extract --format json` as (smaller id, larger id, kind), sorted.
pub fn json_constraints(j: &Value) -> Vec<(u64, u64, String)> {
    let mut out: Vec<(u64, u64, String)> = j["constraints"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| {
            let (a, b) = (c[0].as_u64().unwrap(), c[1].as_u64().unwrap());
            (a.min(b), a.max(b), c[2].as_str().unwrap().to_string())
        })
        .collect();
    out.sort();
    out
}

/// The arguments of `cdp build` of jacksboro with its streams in tiles of 100².
pub fn jacksboro_streams_tiled() -> Vec<String> {
    tiled_args(&data("jacksboro.tif"), &data("jacksboro-streams.geojson"))
}

/// `cdp build INPUT --breaklines LINES --tile-size 100`.
pub fn tiled_args(input: &Path, lines: &Path) -> Vec<String> {
    [
        "build",
        s(input),
        "--breaklines",
        s(lines),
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
    /// The centres of the no-data cells.
    pub fn nodata_centres(&self) -> Vec<[f64; 2]> {
        (0..self.rows)
            .flat_map(|r| (0..self.cols).map(move |c| (c, r)))
            .filter(|&(c, r)| !self.valid[r * self.cols + c])
            .map(|(c, r)| self.centre(c, r))
            .collect()
    }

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

/// `cdp height FILE --level K X Y`.
pub fn height_at(file: &str, level: u32, q: [f64; 2]) -> Output {
    cdp(&[
        "height",
        file,
        "--level",
        &level.to_string(),
        &q[0].to_string(),
        &q[1].to_string(),
    ])
}

/// The triangles of level `k` as extracted (`cdp extract --format json`), by their
/// corners' x, y.
pub fn level_triangles(file: &str, k: u32) -> Vec<[[f64; 2]; 3]> {
    let j = json(&cdp(&["extract", file, "--level", &k.to_string()]));
    let at: std::collections::HashMap<u64, [f64; 2]> = j["vertices"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| {
            (
                v[0].as_u64().unwrap(),
                [v[1].as_f64().unwrap(), v[2].as_f64().unwrap()],
            )
        })
        .collect();
    j["triangles"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| [0, 1, 2].map(|i| at[&t[i].as_u64().unwrap()]))
        .collect()
}

/// The signed area of a triangle (positive counter-clockwise).
pub fn triangle_area(t: [[f64; 2]; 3]) -> f64 {
    ((t[1][0] - t[0][0]) * (t[2][1] - t[0][1]) - (t[2][0] - t[0][0]) * (t[1][1] - t[0][1])) / 2.0
}

/// Whether q lies in the closed counter-clockwise triangle t, exactly.
pub fn in_closed_triangle(t: [[f64; 2]; 3], q: [f64; 2]) -> bool {
    let c = |p: [f64; 2]| robust::Coord { x: p[0], y: p[1] };
    (0..3).all(|k| robust::orient2d(c(t[k]), c(t[(k + 1) % 3]), c(q)) >= 0.0)
}

/// Asserts that no triangle of level `k` holds one of `points` (closed triangles).
pub fn assert_holds_none(k: u32, tris: &[[[f64; 2]; 3]], points: &[[f64; 2]]) {
    for t in tris {
        for q in points {
            assert!(
                !in_closed_triangle(*t, *q),
                "level {k}: {t:?} holds no-data {q:?}"
            );
        }
    }
}

/// The area of a level's triangles.
pub fn level_area(tris: &[[[f64; 2]; 3]]) -> f64 {
    tris.iter().map(|&t| triangle_area(t)).sum()
}

/// Asserts that every level covers at least the finest level's area (the footprint: a
/// coarse level's generalized outline contains it) and never more than the level before.
pub fn assert_levels_contain_finest(covered: &[f64]) {
    let last = covered[covered.len() - 1];
    for (k, a) in covered.iter().enumerate() {
        assert!(*a >= last * (1.0 - 1e-9), "level {k}: {covered:?}");
        if k > 0 {
            assert!(
                *a <= covered[k - 1] * (1.0 + 1e-9),
                "level {k}: {covered:?}"
            );
        }
    }
}

/// Asserts the per-level areas of `cdp info --json` (`outside_area`, `uncovered_area`) or of
/// `cdp fidelity --json` (`outside`, `uncovered`): nothing uncovered at any level, the area
/// outside the footprint never growing and none at the finest level.
pub fn assert_outside_shrinks_to_none(
    levels: &[serde_json::Value],
    outside: &str,
    uncovered: &str,
) {
    let mut before = f64::INFINITY;
    for l in levels {
        assert_eq!(l[uncovered], 0.0, "{l}");
        let o = l[outside].as_f64().unwrap();
        assert!(o >= 0.0 && o <= before * (1.0 + 1e-9), "{levels:?}");
        before = o;
    }
    assert_eq!(levels[levels.len() - 1][outside], 0.0, "{levels:?}");
}

/// The repository's Python environment (scripts/setup-python.sh installs Dask and the
/// quantized-mesh decoder into it).
pub fn venv_python() -> PathBuf {
    let py = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../.venv/bin/python");
    assert!(
        py.exists(),
        "{} is missing: run scripts/setup-python.sh",
        py.display()
    );
    py
}

/// Kills a started `cdp serve` when the test ends, passed or not.
pub struct Server(pub std::process::Child);

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Starts `BIN serve FILES --addr 127.0.0.1:0` in `dir`: the server, its address (from the
/// line `web viewer at http://...`) and the lines it printed before that one.
pub fn start_serve(bin: &Path, files: &[&Path], dir: &Path) -> (Server, String, Vec<String>) {
    use std::io::BufRead;
    let mut args = vec!["serve"];
    args.extend(files.iter().map(|f| s(f)));
    args.extend(["--addr", "127.0.0.1:0"]);
    let child = Command::new(bin)
        .args(&args)
        .current_dir(dir)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut server = Server(child);
    let mut lines = std::io::BufReader::new(server.0.stderr.take().unwrap()).lines();
    let mut before = Vec::new();
    loop {
        let line = lines
            .next()
            .expect("cdp serve says where the viewer is")
            .unwrap();
        if let Some(rest) = line.strip_prefix("web viewer at http://") {
            return (server, rest.trim_end_matches('/').to_string(), before);
        }
        before.push(line);
    }
}

/// GET `path` from `addr` with extra `headers` (HTTP/1.1, connection closed after): status,
/// head (lower case) and body. The answer is never chunked.
pub fn http_get(addr: &str, path: &str, headers: &[(&str, &str)]) -> (u16, String, Vec<u8>) {
    use std::io::Read;
    let mut s = std::net::TcpStream::connect(addr).unwrap();
    let extra: String = headers
        .iter()
        .map(|(k, v)| format!("{k}: {v}\r\n"))
        .collect();
    write!(
        s,
        "GET {path} HTTP/1.1\r\nHost: {addr}\r\n{extra}Connection: close\r\n\r\n"
    )
    .unwrap();
    let mut answer = Vec::new();
    s.read_to_end(&mut answer).unwrap();
    let end = answer
        .windows(4)
        .position(|w| w == b"\r\n\r\n")
        .expect("an HTTP head");
    let head = String::from_utf8_lossy(&answer[..end]).to_ascii_lowercase();
    assert!(!head.contains("transfer-encoding: chunked"), "{head}");
    let status = head.split_whitespace().nth(1).unwrap().parse().unwrap();
    (status, head, answer[end + 4..].to_vec())
}
