//! The `cdp` binary on the sample data.
mod common;

use serde_json::Value;
use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use common::*;

/// The z range of jacksboro: 236 .. 1076 m.
const Z_RANGE: f64 = 1076.0 - 236.0;

struct Shared {
    _dir: tempfile::TempDir,
    file: PathBuf,
    build_stdout: String,
}

/// One pyramid of jacksboro.tif with the default levels, built once for all tests.
fn shared() -> &'static Shared {
    static S: OnceLock<Shared> = OnceLock::new();
    S.get_or_init(|| {
        let dir = tempfile::tempdir_in(env!("CARGO_TARGET_TMPDIR")).unwrap();
        let file = dir.path().join("jacksboro.cdp");
        let o = cdp(&["build", s(&data("jacksboro.tif")), "-o", s(&file)]);
        let build_stdout = ok(&o);
        Shared {
            _dir: dir,
            file,
            build_stdout,
        }
    })
}

fn shared_file() -> &'static str {
    s(&shared().file)
}

fn default_percentages() -> Vec<f64> {
    (0..6)
        .map(|i| 5.0 * (0.1f64 / 5.0).powf(i as f64 / 5.0))
        .collect()
}

#[test]
fn build_then_info_json() {
    let j = json(&cdp(&["info", shared_file(), "--json"]));
    let levels = j["levels"].as_array().unwrap();
    assert_eq!(levels.len(), 6);
    let mut prev_vertices = 0;
    for (k, (l, pct)) in levels.iter().zip(default_percentages()).enumerate() {
        assert_eq!(l["level"], k);
        let eps = l["epsilon"].as_f64().unwrap();
        let want = pct / 100.0 * Z_RANGE;
        assert!(
            (eps - want).abs() <= 1e-9 * want,
            "level {k}: ε {eps}, want {want}"
        );
        assert!(l["max_error"].as_f64().unwrap() <= eps);
        assert!(l["rmse"].as_f64().unwrap() <= l["max_error"].as_f64().unwrap());
        let v = l["vertices"].as_u64().unwrap();
        assert!(v > prev_vertices, "level {k}: vertices do not grow");
        prev_vertices = v;
        assert!(l["triangles"].as_u64().unwrap() > 0);
        assert_eq!(
            l["constraints"].as_u64().unwrap(),
            l["real_constraints"].as_u64().unwrap()
                + l["generalized_constraints"].as_u64().unwrap()
        );
    }
    assert_eq!(j["bounds"]["min_z"], 236.0);
    assert_eq!(j["bounds"]["max_z"], 1076.0);
    assert_eq!(j["crs"], "EPSG:4326");
    assert_eq!(j["totals"]["points"], 403 * 344);
    assert_eq!(j["totals"]["levels"], 6);
    assert_eq!(j["totals"]["vertices"], prev_vertices);
    assert_eq!(
        j["file_size"].as_u64().unwrap(),
        std::fs::metadata(shared_file()).unwrap().len()
    );
    assert_eq!(j["sources"][0], s(&data("jacksboro.tif")));
    assert_eq!(j["build_params"]["duplicates"], "error");

    // The text form.
    let text = ok(&cdp(&["info", shared_file()]));
    assert!(text.contains("EPSG:4326"), "{text}");
    assert!(text.contains("236 .. 1076"), "{text}");
    for k in 0..6 {
        assert!(
            text.lines().any(|l| l.starts_with(&format!("{k} "))),
            "{text}"
        );
    }
}

#[test]
fn build_prints_a_summary_table() {
    let out = &shared().build_stdout;
    assert!(out.starts_with("wrote "), "{out}");
    assert!(out.contains("max error") && out.contains("RMSE"), "{out}");
    for k in 0..6 {
        assert!(
            out.lines().any(|l| l.starts_with(&format!("{k} "))),
            "{out}"
        );
    }
    assert!(out.lines().any(|l| l.starts_with("stored")), "{out}");
    assert!(out.lines().any(|l| l.starts_with("time: ")), "{out}");
    assert!(out.contains("5.000%") && out.contains("0.1000%"), "{out}");
}

#[test]
fn build_json_is_info_json_and_levels_are_honoured() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("jb.cdp");
    let j = json(&cdp(&[
        "build",
        s(&data("jacksboro.asc")),
        "-o",
        s(&out),
        "--levels",
        "10%,5%,40",
        "--json",
    ]));
    assert_eq!(j, json(&cdp(&["info", s(&out), "--json"])));
    let eps: Vec<f64> = j["levels"]
        .as_array()
        .unwrap()
        .iter()
        .map(|l| l["epsilon"].as_f64().unwrap())
        .collect();
    assert_eq!(eps.len(), 3);
    assert!((eps[0] - 84.0).abs() < 1e-9 && (eps[1] - 42.0).abs() < 1e-9);
    assert_eq!(eps[2], 40.0);
    assert!(j["crs"].as_str().unwrap().contains("WGS"), "{}", j["crs"]);
}

#[test]
fn build_names_the_output_after_the_input() {
    let dir = tempfile::tempdir().unwrap();
    let o = run(
        Some(dir.path()),
        &["build", s(&data("jacksboro.xyz")), "--levels", "10%", "-q"],
        None,
    );
    ok(&o);
    assert!(dir.path().join("jacksboro.cdp").is_file());
    let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
    assert_eq!(names.len(), 1, "only the output: {names:?}");
}

/// `extract` of level `k` with the `extra` arguments, checked to succeed: its stdout.
fn extract(k: u32, extra: &[&str]) -> String {
    let ks = k.to_string();
    let mut args = vec!["extract", shared_file(), "--level", &ks];
    args.extend_from_slice(extra);
    ok(&cdp(&args))
}

/// `extract --format json` of level `k`.
fn extract_json(k: u32, extra: &[&str]) -> Value {
    serde_json::from_str(&extract(k, extra)).expect("valid JSON")
}

type Vertices = HashMap<u64, [f64; 3]>;

/// The records of `j[key]`, each checked to be an array of `len` values.
fn records<'a>(j: &'a Value, key: &str, len: usize) -> impl Iterator<Item = &'a Vec<Value>> {
    j[key].as_array().unwrap().iter().map(move |r| {
        let r = r.as_array().unwrap();
        assert_eq!(r.len(), len);
        r
    })
}

fn vertices(j: &Value) -> Vertices {
    records(j, "vertices", 4)
        .map(|v| {
            (
                v[0].as_u64().unwrap(),
                [
                    v[1].as_f64().unwrap(),
                    v[2].as_f64().unwrap(),
                    v[3].as_f64().unwrap(),
                ],
            )
        })
        .collect()
}

fn triangles(j: &Value) -> Vec<[u64; 3]> {
    records(j, "triangles", 3)
        .map(|t| [0, 1, 2].map(|i| t[i].as_u64().unwrap()))
        .collect()
}

fn orient(a: [f64; 3], b: [f64; 3], c: [f64; 3]) -> f64 {
    let p = |v: [f64; 3]| robust::Coord { x: v[0], y: v[1] };
    robust::orient2d(p(a), p(b), p(c))
}

#[test]
fn extract_json_is_a_counter_clockwise_mesh() {
    let info = json(&cdp(&["info", shared_file(), "--json"]));
    for k in [0u32, 2] {
        let j = extract_json(k, &[]);
        assert_eq!(j["level"], k);
        assert_eq!(j["epsilon"], info["levels"][k as usize]["epsilon"]);
        assert_eq!(j["max_error"], info["levels"][k as usize]["max_error"]);
        let v = vertices(&j);
        let t = triangles(&j);
        assert_eq!(
            t.len() as u64,
            info["levels"][k as usize]["triangles"].as_u64().unwrap()
        );
        assert_eq!(
            v.len() as u64,
            info["levels"][k as usize]["vertices"].as_u64().unwrap()
        );
        for tri in &t {
            let p = tri.map(|id| *v.get(&id).unwrap_or_else(|| panic!("vertex {id} missing")));
            assert!(
                orient(p[0], p[1], p[2]) > 0.0,
                "level {k}: {tri:?} is not counter-clockwise"
            );
        }
        assert_eq!(j["constraints"], serde_json::json!([]));
        // Every vertex is used.
        let used: HashSet<u64> = t.iter().flatten().copied().collect();
        assert_eq!(used.len(), v.len());
    }
}

#[test]
fn extract_bbox_is_a_subset() {
    let full = extract_json(1, &[]);
    let (fv, ft) = (vertices(&full), triangles(&full));
    let bbox = [-84.3, 36.5, -84.2, 36.6];
    let arg = format!("--bbox={},{},{},{}", bbox[0], bbox[1], bbox[2], bbox[3]);
    let part = extract_json(1, &[&arg]);
    let (pv, pt) = (vertices(&part), triangles(&part));
    assert!(
        !pt.is_empty() && pt.len() < ft.len() / 2,
        "{} of {}",
        pt.len(),
        ft.len()
    );
    let all: HashSet<[u64; 3]> = ft.iter().copied().collect();
    for t in &pt {
        assert!(all.contains(t), "{t:?} not in the full level");
        // Each triangle's box meets the window.
        let p = t.map(|id| pv[&id]);
        let (minx, maxx) = (
            p.iter().map(|q| q[0]).fold(f64::INFINITY, f64::min),
            p.iter().map(|q| q[0]).fold(f64::NEG_INFINITY, f64::max),
        );
        let (miny, maxy) = (
            p.iter().map(|q| q[1]).fold(f64::INFINITY, f64::min),
            p.iter().map(|q| q[1]).fold(f64::NEG_INFINITY, f64::max),
        );
        assert!(maxx >= bbox[0] && minx <= bbox[2] && maxy >= bbox[1] && miny <= bbox[3]);
    }
    for (id, q) in &pv {
        assert_eq!(fv.get(id), Some(q));
    }
    // A triangle with a vertex strictly inside the window is in the result.
    let inside =
        |q: &[f64; 3]| q[0] > bbox[0] && q[0] < bbox[2] && q[1] > bbox[1] && q[1] < bbox[3];
    let part_set: HashSet<[u64; 3]> = pt.iter().copied().collect();
    for t in &ft {
        if t.iter().any(|id| inside(&fv[id])) {
            assert!(part_set.contains(t), "{t:?} missing");
        }
    }
    // The separate negative-number form works too.
    let o = cdp(&[
        "extract",
        shared_file(),
        "--level",
        "1",
        "--bbox",
        "-84.3,36.5,-84.2,36.6",
    ]);
    assert_eq!(serde_json::from_str::<Value>(&ok(&o)).unwrap(), part);
}

#[test]
fn extract_formats_parse() {
    let dir = tempfile::tempdir().unwrap();
    let j = extract_json(1, &[]);
    let (nv, nt) = (vertices(&j).len(), triangles(&j).len());

    let obj = ok(&cdp(&[
        "extract",
        shared_file(),
        "--level",
        "1",
        "--format",
        "obj",
    ]));
    let count = |text: &str, prefix: &str| text.lines().filter(|l| l.starts_with(prefix)).count();
    assert_eq!(count(&obj, "v "), nv);
    assert_eq!(count(&obj, "f "), nt);
    assert_eq!(count(&obj, "l "), 0);
    for l in obj.lines().filter(|l| l.starts_with("f ")) {
        let idx: Vec<usize> = l[2..].split(' ').map(|i| i.parse().unwrap()).collect();
        assert_eq!(idx.len(), 3);
        assert!(idx.iter().all(|&i| (1..=nv).contains(&i)), "{l}");
    }
    for l in obj.lines().filter(|l| l.starts_with("v ")) {
        let c: Vec<f64> = l[2..].split(' ').map(|x| x.parse().unwrap()).collect();
        assert_eq!(c.len(), 3);
    }

    // PLY, chosen by the extension of -o.
    let ply_path = dir.path().join("level1.ply");
    extract(1, &["-o", s(&ply_path)]);
    let ply = std::fs::read_to_string(&ply_path).unwrap();
    let (header, body) = ply.split_once("end_header\n").unwrap();
    assert!(header.starts_with("ply\nformat ascii 1.0\n"));
    assert!(header.contains(&format!("element vertex {nv}\n")));
    assert!(header.contains(&format!("element face {nt}\n")));
    assert!(header.contains("element edge 0\n"));
    let lines: Vec<&str> = body.lines().collect();
    assert_eq!(lines.len(), nv + nt);
    assert!(lines[..nv].iter().all(|l| l.split(' ').count() == 4));
    for l in &lines[nv..] {
        let f: Vec<usize> = l.split(' ').map(|i| i.parse().unwrap()).collect();
        assert_eq!(f[0], 3);
        assert!(f[1..].iter().all(|&i| i < nv));
    }

    // GeoJSON.
    let g: Value = serde_json::from_str(&extract(1, &["--format", "geojson"])).unwrap();
    assert_eq!(g["type"], "FeatureCollection");
    let feats = g["features"].as_array().unwrap();
    assert_eq!(feats.len(), nt);
    for f in feats.iter().step_by(97) {
        assert_eq!(f["type"], "Feature");
        assert_eq!(f["geometry"]["type"], "Polygon");
        let ring = f["geometry"]["coordinates"][0].as_array().unwrap();
        assert_eq!(ring.len(), 4);
        assert_eq!(ring[0], ring[3]);
        assert_eq!(f["properties"]["level"], 1);
        assert!(f["properties"]["id"].is_u64());
    }

    // JSON to a file equals JSON on stdout.
    let json_path = dir.path().join("l1.json");
    extract(1, &["-o", s(&json_path)]);
    let back: Value = serde_json::from_str(&std::fs::read_to_string(&json_path).unwrap()).unwrap();
    assert_eq!(back, j);
}

#[test]
fn extract_refuses_bad_levels_and_windows() {
    let e = fails(&cdp(&["extract", shared_file(), "--level", "6"]), 1);
    assert!(
        e.starts_with("error: ") && e.contains("level 6") && e.contains("0 to 5"),
        "{e}"
    );
    let e = fails(
        &cdp(&["height", shared_file(), "--level", "9", "1", "2"]),
        1,
    );
    assert!(e.contains("0 to 5"), "{e}");
    for (bbox, want) in [
        ("1,2,3", "expected 4"),
        ("1,2,3,4,5", "expected 4"),
        ("3,0,1,1", "MINX 3 is greater than MAXX 1"),
        ("0,3,1,1", "MINY 3 is greater than MAXY 1"),
        ("0,NaN,1,1", "not a finite number"),
        ("0,x,1,1", "not a number"),
    ] {
        let o = cdp(&[
            "extract",
            shared_file(),
            "--level",
            "0",
            &format!("--bbox={bbox}"),
        ]);
        let e = fails(&o, 2);
        assert!(e.contains(want), "{bbox}: {e}");
        assert!(o.stdout.is_empty());
    }
}

/// `extract -o` replaces a file whole, through a temporary file beside it: nothing else is
/// left in the directory, and a file that cannot be written is named in the error.
#[test]
fn extract_to_a_file_replaces_it_whole() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("level2.obj");
    std::fs::write(&out, "old").unwrap();
    ok(&cdp(&[
        "extract",
        shared_file(),
        "--level",
        "2",
        "-o",
        s(&out),
    ]));
    assert_eq!(
        std::fs::read_to_string(&out).unwrap(),
        extract(2, &["--format", "obj"])
    );
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names, ["level2.obj"], "only the output is left");
    let missing = dir.path().join("no-such-dir").join("level2.obj");
    let e = fails(
        &cdp(&["extract", shared_file(), "--level", "2", "-o", s(&missing)]),
        1,
    );
    assert!(
        e.contains("cannot write") && e.contains("no-such-dir"),
        "{e}"
    );
}

#[test]
fn height_agrees_with_extract() {
    let j = extract_json(3, &[]);
    let v = vertices(&j);
    let t = triangles(&j);
    // At vertices: exactly their z.
    for (id, q) in v.iter().step_by(v.len() / 15) {
        let out = ok(&cdp(&[
            "height",
            shared_file(),
            "--level",
            "3",
            &q[0].to_string(),
            &q[1].to_string(),
        ]));
        assert_eq!(out.trim().parse::<f64>().unwrap(), q[2], "vertex {id}");
    }
    // At centroids: the mean of the three heights.
    for tri in t.iter().step_by(t.len() / 15) {
        let p = tri.map(|id| v[&id]);
        let (x, y) = (
            (p[0][0] + p[1][0] + p[2][0]) / 3.0,
            (p[0][1] + p[1][1] + p[2][1]) / 3.0,
        );
        let want = (p[0][2] + p[1][2] + p[2][2]) / 3.0;
        let out = ok(&cdp(&[
            "height",
            shared_file(),
            "-l",
            "3",
            &x.to_string(),
            &y.to_string(),
        ]));
        let z: f64 = out.trim().parse().unwrap();
        assert!((z - want).abs() < 1e-6, "{tri:?}: {z} vs {want}");
    }
    // Outside the hull: an error for a single point.
    let e = fails(&cdp(&["height", shared_file(), "-l", "3", "0", "0"]), 1);
    assert!(e.contains("outside"), "{e}");
}

#[test]
fn height_batch_from_stdin() {
    let j = extract_json(2, &[]);
    let v = vertices(&j);
    let pts: Vec<[f64; 3]> = v.values().step_by(v.len() / 40).copied().collect();
    let mut input = String::from("# x y\n\n");
    for (i, q) in pts.iter().enumerate() {
        if i % 2 == 0 {
            input.push_str(&format!("{} {}\n", q[0], q[1]));
        } else {
            input.push_str(&format!("{},{}\n", q[0], q[1]));
        }
    }
    input.push_str("10 20\n");
    input.push_str("  -84.3 \t 36.5  \n");
    let o = run(
        None,
        &["height", shared_file(), "--level", "2", "-"],
        Some(&input),
    );
    let out = ok(&o);
    let lines: Vec<&str> = out.lines().collect();
    assert_eq!(lines.len(), pts.len() + 2);
    for (l, q) in lines.iter().zip(&pts) {
        let f: Vec<f64> = l.split(' ').map(|x| x.parse().unwrap()).collect();
        assert_eq!(f, vec![q[0], q[1], q[2]], "{l}");
    }
    assert_eq!(lines[pts.len()], "10 20 nan");
    let last: Vec<&str> = lines[pts.len() + 1].split(' ').collect();
    assert_eq!(&last[..2], &["-84.3", "36.5"]);
    assert!(last[2].parse::<f64>().unwrap().is_finite());
    let e = stderr(&o);
    assert!(e.contains(&format!("1 of {}", pts.len() + 2)), "{e}");

    // A bad line: the line number in the error.
    let o = run(
        None,
        &["height", shared_file(), "-l", "2", "-"],
        Some("1 2\n3 x\n"),
    );
    let e = fails(&o, 1);
    assert!(e.contains("line 2") && e.contains("\"x\""), "{e}");
    let o = run(
        None,
        &["height", shared_file(), "-l", "2", "-"],
        Some("1 2 3\n"),
    );
    let e = fails(&o, 1);
    assert!(
        e.contains("line 1") && e.contains("expected 2 numbers"),
        "{e}"
    );
}

#[test]
fn validate_accepts_a_good_file() {
    let out = ok(&cdp(&["validate", shared_file()]));
    assert!(out.contains("valid"), "{out}");
    assert_eq!(out.lines().count(), 1, "{out}");
    let j = json(&cdp(&["validate", shared_file(), "--json"]));
    assert_eq!(j["valid"], true);
    assert_eq!(j["violations"], serde_json::json!([]));
}

fn corrupted(dir: &Path, name: &str, sql: &str) -> PathBuf {
    let path = dir.join(name);
    std::fs::copy(shared_file(), &path).unwrap();
    let c = rusqlite::Connection::open(&path).unwrap();
    c.execute_batch("PRAGMA foreign_keys = OFF;").unwrap();
    c.execute_batch(sql).unwrap();
    drop(c);
    path
}

#[test]
fn validate_reports_a_corrupt_file() {
    let dir = tempfile::tempdir().unwrap();
    // Two blocks of one lifetime and size, far apart in id (so in space), swap their
    // meshes: other triangles in each place, R*Tree boxes that no longer hold them.
    let c: rusqlite::Connection = rusqlite::Connection::open(shared_file()).unwrap();
    let (a, b): (i64, i64) = c
        .query_row(
            "SELECT x.first_id, y.first_id FROM triangle_blocks AS x JOIN triangle_blocks AS y
               ON x.count = y.count AND x.first_level = y.first_level
              AND x.last_level = y.last_level AND x.first_id < y.first_id
             ORDER BY y.first_id - x.first_id DESC LIMIT 1",
            [],
            |r| Ok((r.get(0)?, r.get(1)?)),
        )
        .unwrap();
    let (second, finest_end): (i64, i64) = c
        .query_row(
            "SELECT (SELECT first_id FROM triangle_blocks ORDER BY first_id LIMIT 1 OFFSET 1),
                    (SELECT first_id FROM triangle_blocks WHERE last_level < 5 ORDER BY first_id LIMIT 1)",
            [],
            |r| Ok((r.get(0)?, r.get(1)?)),
        )
        .unwrap();
    drop(c);
    let bad = corrupted(
        dir.path(),
        "swapped.cdp",
        &format!(
            "UPDATE triangle_blocks SET mesh = CASE first_id
                WHEN {a} THEN (SELECT mesh FROM triangle_blocks WHERE first_id = {b})
                ELSE (SELECT mesh FROM triangle_blocks WHERE first_id = {a}) END
             WHERE first_id IN ({a}, {b});"
        ),
    );
    let o = cdp(&["validate", s(&bad)]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let out = stdout(&o);
    assert!(
        out.contains(&format!(
            "index: triangle block {a}: triangle_blocks_rtree box"
        )),
        "{out}"
    );
    assert!(out.lines().any(|l| l.starts_with("level ")), "{out}");
    assert!(out.lines().last().unwrap().contains("INVALID"), "{out}");
    let j: Value = serde_json::from_str(&stdout(&cdp(&["validate", s(&bad), "--json"]))).unwrap();
    assert_eq!(j["valid"], false);
    assert!(j["pyramid_violations"].as_u64().unwrap() > 0);
    assert!(j["index_violations"].as_u64().unwrap() > 0);

    // A missing R*Tree entry: only the index check can see it.
    let bad = corrupted(
        dir.path(),
        "rtree.cdp",
        &format!("DELETE FROM triangle_blocks_rtree WHERE id = {second};"),
    );
    let o = cdp(&["validate", s(&bad)]);
    assert_eq!(o.status.code(), Some(1));
    let out = stdout(&o);
    assert_eq!(
        out.lines().next().unwrap(),
        format!("index: triangle block {second}: no entry in triangle_blocks_rtree"),
        "{out}"
    );
    // A lifetime changed in the table only.
    let bad = corrupted(
        dir.path(),
        "life.cdp",
        &format!(
            "UPDATE triangle_blocks SET last_level = last_level + 1 WHERE first_id = {finest_end};"
        ),
    );
    let o = cdp(&["validate", s(&bad)]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stdout(&o).contains(&format!(
            "index: triangle block {finest_end}: triangle_blocks_rtree level range"
        )),
        "{}",
        stdout(&o)
    );
}

#[test]
fn build_refuses_to_overwrite_without_force() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("x.cdp");
    std::fs::write(&out, "keep me").unwrap();
    // Fails before reading: the (missing) input is not even looked at.
    let e = fails(&cdp(&["build", "/nonexistent/dem.tif", "-o", s(&out)]), 1);
    assert!(e.contains("already exists") && e.contains("--force"), "{e}");
    let e = fails(
        &cdp(&["build", s(&data("jacksboro.tif")), "-o", s(&out)]),
        1,
    );
    assert!(e.starts_with("error: ") && e.contains(s(&out)), "{e}");
    assert_eq!(std::fs::read_to_string(&out).unwrap(), "keep me");
    ok(&cdp(&[
        "build",
        s(&data("jacksboro.tif")),
        "-o",
        s(&out),
        "--levels",
        "10%",
        "--force",
        "--quiet",
    ]));
    let j = json(&cdp(&["info", s(&out), "--json"]));
    assert_eq!(j["levels"].as_array().unwrap().len(), 1);
}

/// The directory holds only `keep` afterwards: no output, no temporary file.
#[track_caller]
fn only(dir: &Path, keep: &[&str]) {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    names.sort();
    assert_eq!(names, keep);
}

#[test]
fn build_of_bad_input_fails_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let out = d.join("out.cdp");

    let nan = d.join("nan.xyz");
    std::fs::write(&nan, "0 0 1\n1 0 2\n0 1 3\n1 1 nan\n2 2 4\n").unwrap();
    let e = fails(&cdp(&["build", s(&nan), "-o", s(&out)]), 1);
    assert!(
        e.starts_with("error: ") && e.contains(s(&nan)) && e.contains("line 4"),
        "{e}"
    );
    assert_eq!(e.lines().count(), 1, "{e}");
    only(d, &["nan.xyz"]);

    let junk = d.join("junk.xyz");
    std::fs::write(&junk, "0 0 1\n1 0 2\n0 1 three\n").unwrap();
    let e = fails(&cdp(&["build", s(&junk), "-o", s(&out)]), 1);
    assert!(
        e.contains(s(&junk)) && e.contains("line 3") && e.contains("three"),
        "{e}"
    );

    let missing = d.join("missing.tif");
    let e = fails(&cdp(&["build", s(&missing), "-o", s(&out)]), 1);
    assert!(e.contains(s(&missing)) && e.contains("cannot read"), "{e}");

    let unknown = d.join("dem.foo");
    std::fs::write(&unknown, "0 0 1\n").unwrap();
    let e = fails(&cdp(&["build", s(&unknown), "-o", s(&out)]), 1);
    assert!(
        e.contains(s(&unknown)) && e.contains("unsupported file extension"),
        "{e}"
    );

    let dup = d.join("dup.xyz");
    std::fs::write(&dup, "0 0 1\n1 0 2\n0 1 3\n1 0 5\n").unwrap();
    let e = fails(&cdp(&["build", s(&dup), "-o", s(&out)]), 1);
    assert!(
        e.contains("duplicate") && e.contains("line 2") && e.contains("line 4"),
        "{e}"
    );

    let e = fails(
        &cdp(&["build", s(&dup), "-o", s(&out), "--levels", "1,2"]),
        1,
    );
    assert!(e.contains("--levels") && e.contains("decreasing"), "{e}");
    for bad in ["0", "1.5", "-0.2", "nan"] {
        let flag = format!("--line-tolerance={bad}");
        let e = fails(&cdp(&["build", s(&dup), "-o", s(&out), &flag]), 1);
        assert!(
            e.contains("--line-tolerance must be in (0, 1]"),
            "{bad}: {e}"
        );
        let flag = format!("--river-tolerance={bad}");
        let e = fails(&cdp(&["build", s(&dup), "-o", s(&out), &flag]), 1);
        assert!(
            e.contains("--river-tolerance must be in (0, 1]"),
            "{bad}: {e}"
        );
    }
    only(d, &["dem.foo", "dup.xyz", "junk.xyz", "nan.xyz"]);

    // The duplicates policy merges them.
    let o = cdp(&[
        "build",
        s(&dup),
        "-o",
        s(&out),
        "--duplicates",
        "max",
        "--levels",
        "0.5",
        "--json",
    ]);
    let j = json(&o);
    assert!(
        stderr(&o).contains("warning: merged 1 points"),
        "{}",
        stderr(&o)
    );
    assert_eq!(j["totals"]["points"], 3);
    assert_eq!(j["bounds"]["max_z"], 5.0);
    assert_eq!(j["build_params"]["duplicates"], "max");
}

#[test]
fn version_and_help() {
    let v = ok(&cdp(&["--version"]));
    assert_eq!(v.trim(), format!("cdp {}", env!("CARGO_PKG_VERSION")));
    let h = ok(&cdp(&["--help"]));
    for c in ["build", "info", "extract", "height", "validate"] {
        assert!(h.contains(c), "{h}");
    }
    for (cmd, flags) in [
        (
            "build",
            &[
                "--levels",
                "--output",
                "--force",
                "--duplicates",
                "--classes",
                "--quiet",
                "--json",
            ][..],
        ),
        ("info", &["--json"][..]),
        (
            "extract",
            &["--level", "--bbox", "--format", "--output"][..],
        ),
        ("height", &["--level"][..]),
        ("validate", &["--json"][..]),
    ] {
        let h = ok(&cdp(&[cmd, "--help"]));
        for f in flags {
            assert!(h.contains(f), "{cmd}: {f}\n{h}");
        }
    }
    // No arguments: the help, as a usage error.
    let o = cdp(&[]);
    assert_eq!(o.status.code(), Some(2));
}
