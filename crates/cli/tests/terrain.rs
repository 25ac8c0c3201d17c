//! Cesium terrain (`cdp serve`'s /tiles routes, `cdp tiles`): tiles of jacksboro (EPSG:4326)
//! and of the valley (EPSG:32633), each with its breaklines, fetched from a running
//! `cdp serve` and decoded by an independent decoder (PyPI `quantized-mesh-tile`, in .venv:
//! scripts/setup-python.sh), their points projected back by PROJ's `cs2cs` (Debian
//! proj-bin), their heights compared with `cdp height`.
mod common;

use common::*;
use serde_json::Value;
use std::collections::{BTreeMap, BTreeSet};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// Starts `cdp serve FILES` on a free port; the server and its address.
fn serve(files: &[&Path]) -> (Server, String) {
    let (server, addr, _) =
        start_serve(Path::new(env!("CARGO_BIN_EXE_cdp")), files, Path::new("."));
    (server, addr)
}

fn get(addr: &str, path: &str, headers: &[(&str, &str)]) -> (u16, String, Vec<u8>) {
    http_get(addr, path, headers)
}

/// A tile as fetched: where it is saved, its rectangle and how it was encoded.
struct Fetched {
    z: u32,
    x: u32,
    y: u32,
    path: PathBuf,
    rect: [f64; 4],
    gzipped: bool,
    normals: bool,
}

/// A tile as `quantized-mesh-tile` decoded it.
struct Decoded {
    header: Value,
    u: Vec<u32>,
    v: Vec<u32>,
    vertices: Vec<[f64; 3]>,
    indices: Vec<usize>,
    /// west, south, east, north
    edges: [Vec<usize>; 4],
    normals: usize,
    ecef: Vec<[f64; 3]>,
    sphere_distance: Vec<f64>,
    trailing_bytes: u64,
}

fn decode(tiles: &[Fetched]) -> Vec<Decoded> {
    let list: Vec<Value> = tiles
        .iter()
        .map(|t| {
            serde_json::json!({
                "path": s(&t.path), "west": t.rect[0], "south": t.rect[1], "east": t.rect[2],
                "north": t.rect[3], "gzipped": t.gzipped, "normals": t.normals,
            })
        })
        .collect();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/terrain/decode.py");
    let mut child = Command::new(venv_python())
        .arg(&script)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    child
        .stdin
        .take()
        .unwrap()
        .write_all(&serde_json::to_vec(&list).unwrap())
        .unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "decode.py: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let j: Value = serde_json::from_slice(&out.stdout).unwrap();
    let nums = |v: &Value| -> Vec<u32> {
        v.as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_u64().unwrap() as u32)
            .collect()
    };
    let idx = |v: &Value| -> Vec<usize> { nums(v).into_iter().map(|x| x as usize).collect() };
    let points = |v: &Value| -> Vec<[f64; 3]> {
        v.as_array()
            .unwrap()
            .iter()
            .map(|p| [0, 1, 2].map(|k| p[k].as_f64().unwrap()))
            .collect()
    };
    j.as_array()
        .unwrap()
        .iter()
        .map(|d| Decoded {
            header: d["header"].clone(),
            u: nums(&d["u"]),
            v: nums(&d["v"]),
            vertices: points(&d["vertices"]),
            indices: idx(&d["indices"]),
            edges: [
                idx(&d["west"]),
                idx(&d["south"]),
                idx(&d["east"]),
                idx(&d["north"]),
            ],
            normals: d["normals"].as_u64().unwrap() as usize,
            ecef: points(&d["ecef"]),
            sphere_distance: d["sphere_distance"]
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect(),
            trailing_bytes: d["trailing_bytes"].as_u64().unwrap(),
        })
        .collect()
}

/// `(lon, lat)` in degrees to the CRS `crs` with PROJ's `cs2cs` (the identity for EPSG:4326).
fn project(crs: &str, points: &[[f64; 2]]) -> Vec<[f64; 2]> {
    if crs == "EPSG:4326" {
        return points.to_vec();
    }
    let input: String = points
        .iter()
        .map(|p| format!("{:.12} {:.12}\n", p[0], p[1]))
        .collect();
    let mut child = Command::new("cs2cs")
        .args(["-f", "%.6f", "+proj=longlat", "+datum=WGS84", "+to", crs])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .expect("cs2cs runs (Debian proj-bin)");
    child
        .stdin
        .take()
        .unwrap()
        .write_all(input.as_bytes())
        .unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    let got: Vec<[f64; 2]> = text
        .lines()
        .map(|l| {
            let f: Vec<f64> = l.split_whitespace().map(|x| x.parse().unwrap()).collect();
            [f[0], f[1]]
        })
        .collect();
    assert_eq!(got.len(), points.len());
    got
}

/// `cdp height FILE --level K -` at `points`: the heights (NaN outside the surface).
fn heights(file: &Path, level: u32, points: &[[f64; 2]]) -> Vec<f64> {
    let input: String = points
        .iter()
        .map(|p| format!("{} {}\n", p[0], p[1]))
        .collect();
    let o = run(
        None,
        &["height", s(file), "--level", &level.to_string(), "-"],
        Some(&input),
    );
    let text = ok(&o);
    let h: Vec<f64> = text
        .lines()
        .map(|l| l.split_whitespace().nth(2).unwrap().parse().unwrap())
        .collect();
    assert_eq!(h.len(), points.len());
    h
}

/// The steepest slope of level `k` (height per CRS unit) and its longest edge (CRS units),
/// from `cdp extract --format json`.
fn slope_and_longest_edge(file: &Path, k: u32) -> (f64, f64) {
    let j = json(&cdp(&["extract", s(file), "--level", &k.to_string()]));
    let at: std::collections::HashMap<u64, [f64; 3]> = json_vertices(&j).into_iter().collect();
    let (mut slope, mut longest) = (0.0f64, 0.0f64);
    for t in j["triangles"].as_array().unwrap() {
        let [a, b, c] = [0, 1, 2].map(|i| at[&t[i].as_u64().unwrap()]);
        let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
        let v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
        let n = [
            u[1] * v[2] - u[2] * v[1],
            u[2] * v[0] - u[0] * v[2],
            u[0] * v[1] - u[1] * v[0],
        ];
        slope = slope.max((n[0] * n[0] + n[1] * n[1]).sqrt() / n[2].abs());
        for (p, q) in [(a, b), (b, c), (c, a)] {
            longest = longest.max((p[0] - q[0]).hypot(p[1] - q[1]));
        }
    }
    (slope, longest)
}

/// Cesium's `EllipsoidalOccluder` magnitude: how far along `direction` (unit, in the
/// ellipsoid-scaled space) the horizon occlusion point must be for the scaled point `q` to
/// be hidden when it is.
fn occlusion_magnitude(q: [f64; 3], direction: [f64; 3]) -> Option<f64> {
    let m2 = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2]).max(1.0);
    let m = m2.sqrt();
    let qd = {
        let l = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2]).sqrt();
        [q[0] / l, q[1] / l, q[2] / l]
    };
    let cos_a = qd[0] * direction[0] + qd[1] * direction[1] + qd[2] * direction[2];
    let c = [
        qd[1] * direction[2] - qd[2] * direction[1],
        qd[2] * direction[0] - qd[0] * direction[2],
        qd[0] * direction[1] - qd[1] * direction[0],
    ];
    let sin_a = (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt();
    let cos_b = 1.0 / m;
    let sin_b = (m2 - 1.0).sqrt() * cos_b;
    let d = cos_a * cos_b - sin_a * sin_b;
    // A point a quarter of the globe away (a hemisphere's edge) cannot be hidden by a finite
    // occluder: none is required for it.
    (d > 1e-9).then(|| 1.0 / d)
}

fn h(d: &Decoded, key: &str) -> f64 {
    d.header[key].as_f64().unwrap()
}

/// The largest quantized coordinate (u, v on a tile's east and north edges).
const QMAX: i64 = 32767;

/// A tile of no data: the flat rectangle at the fill height `fill`.
fn is_flat(d: &Decoded, fill: f64) -> bool {
    d.vertices.len() == 4 && h(d, "minimumHeight") == fill && h(d, "maximumHeight") == fill
}

/// Whether vertex `k` is a corner of its tile.
fn is_corner(d: &Decoded, k: usize) -> bool {
    [0, 32767].contains(&d.u[k]) && [0, 32767].contains(&d.v[k])
}

/// Twice the signed area of triangle `t` in u/v units (exact).
fn twice_area(d: &Decoded, t: [usize; 3]) -> i64 {
    let [a, b, c] = t.map(|i| (d.u[i] as i64, d.v[i] as i64));
    (b.0 - a.0) * (c.1 - a.1) - (c.0 - a.0) * (b.1 - a.1)
}

fn triangles(d: &Decoded) -> impl Iterator<Item = [usize; 3]> + '_ {
    d.indices.chunks_exact(3).map(|t| [t[0], t[1], t[2]])
}

/// Why the triangles of `d` do not cover its rectangle once, if they do not, in exact
/// integer arithmetic on u/v: every directed edge in one triangle only, an edge of one
/// triangle only on a side of the rectangle (no hole, no fold, no overlap along an edge),
/// and the signed areas summing to the rectangle's (no layer more or less).
fn not_covering_once(d: &Decoded) -> Option<String> {
    let mut directed = BTreeSet::new();
    for t in triangles(d) {
        for k in 0..3 {
            if !directed.insert((t[k], t[(k + 1) % 3])) {
                return Some(format!(
                    "the edge {}-{} is in two triangles the same way",
                    t[k],
                    t[(k + 1) % 3]
                ));
            }
        }
    }
    for &(a, b) in &directed {
        let side = |q: &[u32]| q[a] == q[b] && (q[a] == 0 || q[a] == 32767);
        if !directed.contains(&(b, a)) && !side(&d.u) && !side(&d.v) {
            return Some(format!(
                "the edge {a}-{b} ({}, {})-({}, {}) has a triangle on one side only, inside the tile",
                d.u[a], d.v[a], d.u[b], d.v[b]
            ));
        }
    }
    let area: i64 = triangles(d).map(|t| twice_area(d, t)).sum();
    (area != 2 * QMAX * QMAX).then(|| {
        format!(
            "the triangles' area is {} of the rectangle's",
            area as f64 / (2 * QMAX * QMAX) as f64
        )
    })
}

/// The triangle of `d` that holds the point `(u, v)` (u/v units), and the height there on
/// it: the first counter-clockwise triangle holding it, exactly.
fn locate(d: &Decoded, u: i64, v: i64) -> Option<(usize, f64)> {
    triangles(d).enumerate().find_map(|(i, t)| {
        let whole = twice_area(d, t);
        if whole <= 0 {
            return None;
        }
        let uv = |k: usize| (d.u[t[k]] as i64, d.v[t[k]] as i64);
        let w: Vec<i64> = (0..3)
            .map(|k| {
                let (a, b) = (uv((k + 1) % 3), uv((k + 2) % 3));
                (b.0 - a.0) * (v - a.1) - (u - a.0) * (b.1 - a.1)
            })
            .collect();
        if w.iter().any(|&x| x < 0) {
            return None;
        }
        let z: f64 = (0..3)
            .map(|k| w[k] as f64 / whole as f64 * d.vertices[t[k]][2])
            .sum();
        Some((i, z))
    })
}

/// A point of a tile checked against `cdp height`: a vertex, or a sample point (u, v).
#[derive(Clone, Copy)]
enum At {
    Vertex(usize),
    Sample(i64, i64),
}

/// How many sample points per side of a tile are checked against `cdp height`.
const SAMPLES: i64 = 8;

/// Checks the served terrain of `file` (pyramid `name`, CRS `crs`) and returns every
/// violation. Tiles: at every zoom, a block of up to 3 × 3 tiles around the middle of the
/// available ones, and blocks of up to 2 × 2 at the south-west and north-east corners of
/// the available ones (tiles partly over the data, or beside it).
///
/// Every tile covers its rectangle once ([`not_covering_once`]). Its vertices outside the
/// level's surface (`cdp height` none) are the fill's: tile corners at the fill height,
/// the pyramid's lowest (`cdp info`'s `min_z`); every other vertex has the level's height
/// (within ε and quantization). At `SAMPLES`² points of each tile, inside the level's
/// surface, the tile's surface is the level's (within the same tolerance) on a triangle
/// with no fill vertex: no fill triangle lies over the data.
fn check_terrain(addr: &str, file: &Path, name: &str, crs: &str, dir: &Path) -> Vec<String> {
    let info = json(&cdp(&["info", s(file), "--json"]));
    let eps: Vec<f64> = info["levels"]
        .as_array()
        .unwrap()
        .iter()
        .map(|l| l["epsilon"].as_f64().unwrap())
        .collect();
    let bounds = &info["bounds"];
    let b = |k: &str| bounds[k].as_f64().unwrap();
    // The fill height as a tile's header holds it (a float).
    let fill = b("min_z") as f32 as f64;
    let (status, head, body) = get(addr, &format!("/tiles/{name}/layer.json"), &[]);
    assert_eq!(status, 200, "{}", String::from_utf8_lossy(&body));
    assert!(head.contains("content-type: application/json"), "{head}");
    let layer: Value = serde_json::from_slice(&body).unwrap();
    assert_eq!(layer["format"], "quantized-mesh-1.0");
    assert_eq!(layer["scheme"], "tms");
    assert_eq!(layer["projection"], "EPSG:4326");
    let max_zoom = layer["maxzoom"].as_u64().unwrap() as u32;
    let levels: Vec<u32> = layer["cdpLevels"]
        .as_array()
        .unwrap()
        .iter()
        .map(|l| l.as_u64().unwrap() as u32)
        .collect();
    assert_eq!(levels.len() as u32, max_zoom + 1);
    assert_eq!(
        *levels.last().unwrap() as usize,
        eps.len() - 1,
        "the deepest zoom is cut from the finest level"
    );

    let mut fetched = Vec::new();
    for z in 0..=max_zoom {
        let r = &layer["available"][z as usize][0];
        let g = |k: &str| r[k].as_u64().unwrap() as u32;
        let (x0, x1, y0, y1) = (g("startX"), g("endX"), g("startY"), g("endY"));
        let (cx, cy) = ((x0 + x1) / 2, (y0 + y1) / 2);
        let mut picks = BTreeSet::new();
        for y in cy.saturating_sub(1).max(y0)..=(cy + 1).min(y1) {
            for x in cx.saturating_sub(1).max(x0)..=(cx + 1).min(x1) {
                picks.insert((x, y));
            }
        }
        for (xa, ya) in [
            (x0, y0),
            (x1.saturating_sub(1).max(x0), y1.saturating_sub(1).max(y0)),
        ] {
            for y in ya..=(ya + 1).min(y1) {
                for x in xa..=(xa + 1).min(x1) {
                    picks.insert((x, y));
                }
            }
        }
        {
            for (x, y) in picks {
                // Half the tiles gzipped with normals, half plain.
                let fancy = (x + y).is_multiple_of(2);
                let mut headers = vec![];
                if fancy {
                    headers.push(("Accept-Encoding", "gzip"));
                    headers.push((
                        "Accept",
                        "application/vnd.quantized-mesh;extensions=octvertexnormals-watermask,application/octet-stream;q=0.9",
                    ));
                }
                let url = format!("/tiles/{name}/{z}/{x}/{y}.terrain");
                let (status, head, body) = get(addr, &url, &headers);
                assert_eq!(status, 200, "{url}: {}", String::from_utf8_lossy(&body));
                assert!(
                    head.contains("content-type: application/vnd.quantized-mesh"),
                    "{url}: {head}"
                );
                assert_eq!(
                    head.contains("content-encoding: gzip"),
                    fancy,
                    "{url}: {head}"
                );
                assert_eq!(
                    head.contains("extensions=octvertexnormals"),
                    fancy,
                    "{url}: {head}"
                );
                let path = dir.join(format!("{name}-{z}-{x}-{y}.terrain"));
                std::fs::write(&path, &body).unwrap();
                let d = 180.0 / 2f64.powi(z as i32);
                fetched.push(Fetched {
                    z,
                    x,
                    y,
                    path,
                    rect: [
                        -180.0 + x as f64 * d,
                        -90.0 + y as f64 * d,
                        -180.0 + (x + 1) as f64 * d,
                        -90.0 + (y + 1) as f64 * d,
                    ],
                    gzipped: fancy,
                    normals: fancy,
                });
            }
        }
    }
    let decoded = decode(&fetched);
    let mut bad = Vec::new();
    let mut with_data = 0;
    // (level, tile index, vertex index, projected point) of every vertex of a tile with data.
    let mut queries: BTreeMap<u32, Vec<(usize, At, [f64; 2])>> = BTreeMap::new();
    for (i, (t, d)) in fetched.iter().zip(&decoded).enumerate() {
        let at = format!("{name} {}/{}/{}", t.z, t.x, t.y);
        let n = d.vertices.len();
        if d.trailing_bytes != 0 {
            bad.push(format!(
                "{at}: {} bytes after the last extension",
                d.trailing_bytes
            ));
        }
        if t.normals && d.normals != n {
            bad.push(format!("{at}: {} normals for {n} vertices", d.normals));
        }
        // Header: the heights are the vertices' extremes, the bounding sphere holds every
        // vertex, the horizon occlusion point hides every vertex when it is hidden.
        let (lo, hi) = (h(d, "minimumHeight"), h(d, "maximumHeight"));
        let hmin = d
            .vertices
            .iter()
            .map(|p| p[2])
            .fold(f64::INFINITY, f64::min);
        let hmax = d
            .vertices
            .iter()
            .map(|p| p[2])
            .fold(f64::NEG_INFINITY, f64::max);
        if hmin != lo || (hmax - hi).abs() > 1e-9 * hi.abs().max(1.0) {
            bad.push(format!(
                "{at}: header heights [{lo}, {hi}], the vertices' [{hmin}, {hmax}]"
            ));
        }
        let radius = h(d, "boundingSphereRadius");
        for (k, dist) in d.sphere_distance.iter().enumerate() {
            if *dist > radius * (1.0 + 1e-9) + 1e-6 {
                bad.push(format!(
                    "{at}: vertex {k} is {dist} m from the bounding sphere's centre, radius {radius}"
                ));
            }
        }
        let hop = ["X", "Y", "Z"].map(|c| h(d, &format!("horizonOcclusionPoint{c}")));
        let hop_len = (hop[0] * hop[0] + hop[1] * hop[1] + hop[2] * hop[2]).sqrt();
        let dir = hop.map(|c| c / hop_len);
        let (a, c) = (6_378_137.0, 6_356_752.314_245_179);
        for (k, p) in d.ecef.iter().enumerate() {
            let q = [p[0] / a, p[1] / a, p[2] / c];
            if let Some(m) = occlusion_magnitude(q, dir) {
                if m > hop_len * (1.0 + 1e-6) {
                    bad.push(format!(
                        "{at}: vertex {k} needs the occlusion point at {m}, it is at {hop_len}"
                    ));
                }
            }
        }
        // Indices and triangles (counter-clockwise seen from above, in u/v).
        if d.indices.is_empty() || d.indices.len() % 3 != 0 {
            bad.push(format!("{at}: {} indices", d.indices.len()));
        }
        if let Some(i) = d.indices.iter().find(|&&i| i >= n) {
            bad.push(format!("{at}: index {i} of {n} vertices"));
        }
        // A triangle may turn clockwise only where quantization moved its corners across
        // each other: a corner moves by at most one unit in u and v (rounding, and keeping
        // vertices off the edges), so only a triangle less than 3 units high over its
        // longest side can turn.
        let clockwise = d
            .indices
            .chunks_exact(3)
            .filter(|t| {
                let [a, b, c] = [t[0], t[1], t[2]].map(|i| (d.u[i] as f64, d.v[i] as f64));
                let twice = (b.0 - a.0) * (c.1 - a.1) - (c.0 - a.0) * (b.1 - a.1);
                let longest = [(a, b), (b, c), (c, a)]
                    .iter()
                    .map(|(p, q)| (p.0 - q.0).hypot(p.1 - q.1))
                    .fold(0.0, f64::max);
                twice < 0.0 && -twice > 3.0 * longest
            })
            .count();
        if clockwise > 0 {
            bad.push(format!(
                "{at}: {clockwise} clockwise triangles not made by quantization"
            ));
        }
        // Edge lists: exactly the vertices on each edge, each once.
        for (e, (list, side)) in d
            .edges
            .iter()
            .zip(["west", "south", "east", "north"])
            .enumerate()
        {
            let on: BTreeSet<usize> = (0..n)
                .filter(|&k| match e {
                    0 => d.u[k] == 0,
                    1 => d.v[k] == 0,
                    2 => d.u[k] == 32767,
                    _ => d.v[k] == 32767,
                })
                .collect();
            let listed: BTreeSet<usize> = list.iter().copied().collect();
            if listed.len() != list.len() {
                bad.push(format!("{at}: the {side} list repeats a vertex"));
            }
            if listed != on {
                bad.push(format!(
                    "{at}: the {side} list has {} vertices, {} are on the {side} edge",
                    listed.len(),
                    on.len()
                ));
            }
        }
        if let Some(why) = not_covering_once(d) {
            bad.push(format!("{at}: does not cover its rectangle once: {why}"));
        }
        if !is_flat(d, fill) {
            with_data += 1;
        }
        if lo < b("min_z") - 1e-3 || hi > b("max_z") + 1e-3 {
            bad.push(format!(
                "{at}: heights [{lo}, {hi}] outside the pyramid's [{}, {}]",
                b("min_z"),
                b("max_z")
            ));
        }
        // The vertices, then the sample points (u/v at the middles of a SAMPLES² grid).
        let level = levels[t.z as usize];
        let mut at_points: Vec<(At, [f64; 2])> = d
            .vertices
            .iter()
            .enumerate()
            .map(|(k, p)| (At::Vertex(k), [p[0], p[1]]))
            .collect();
        let lerp = |a: f64, b: f64, q: i64| a + (b - a) * (q as f64 / QMAX as f64);
        for j in 0..SAMPLES {
            for k in 0..SAMPLES {
                let (u, v) = (
                    (2 * j + 1) * QMAX / (2 * SAMPLES),
                    (2 * k + 1) * QMAX / (2 * SAMPLES),
                );
                let p = [lerp(t.rect[0], t.rect[2], u), lerp(t.rect[1], t.rect[3], v)];
                at_points.push((At::Sample(u, v), p));
            }
        }
        let pts: Vec<[f64; 2]> = at_points.iter().map(|e| e.1).collect();
        let projected = project(crs, &pts);
        let q = queries.entry(level).or_default();
        q.extend(
            at_points
                .into_iter()
                .zip(projected)
                .map(|((what, _), p)| (i, what, p)),
        );
    }
    assert!(
        with_data >= 9 * 3,
        "{name}: only {with_data} tiles with data"
    );

    // Every vertex within its level's ε of `cdp height` at that level, up to the tile's
    // quantization and reprojection: a dequantized vertex is up to half a quantum (tile
    // size / 32767) from where it was cut, each way, and the chord (below) from the
    // level's triangle, which changes the level's height there by at most its steepest slope
    // times that distance; its height is within half a height quantum. A vertex outside
    // the level's surface is the fill's (a tile corner at the fill height), or one that
    // the above moved across the pyramid's bounds.
    // A straight edge of a projected CRS is a curve in longitude/latitude, and the tile
    // takes its chord: for a conformal projection up to about L² tan φ / 8R from it (an edge
    // of length L at latitude φ); L² / 2R bounds that below 75°.
    // A sample point inside the level's surface: on a triangle of the tile whose corners,
    // as cut, have barycentric weights w at the point as decoded, the tile's height there
    // is the level's plane at the point Σ w · (corner as cut), within a quantum of it; the
    // same tolerance holds, and the triangle has no fill vertex.
    // Metres per degree, at most (for the CRS units of a projected CRS).
    let projected = crs != "EPSG:4326";
    let per_deg = if projected { 111_400.0 } else { 1.0 };
    let mut worst = 0.0f64;
    let (mut checked, mut beyond_eps, mut sampled) = (0usize, 0usize, 0usize);
    // The fill vertices of each tile, and the sample points inside the surface.
    let mut fill_vertices: Vec<BTreeSet<usize>> = vec![BTreeSet::new(); fetched.len()];
    let mut inside: Vec<(usize, i64, i64, f64, f64, String)> = Vec::new();
    let mut over_data = BTreeSet::new();
    for (level, q) in &queries {
        let pts: Vec<[f64; 2]> = q.iter().map(|e| e.2).collect();
        let hs = heights(file, *level, &pts);
        let e = eps[*level as usize];
        let (slope, longest) = slope_and_longest_edge(file, *level);
        let chord = if projected {
            longest * longest / (2.0 * 6_371_000.0)
        } else {
            0.0
        };
        for ((i, what, p), z) in q.iter().zip(hs) {
            let t = &fetched[*i];
            let d = &decoded[*i];
            let shift =
                std::f64::consts::SQRT_2 * 0.5 * (t.rect[2] - t.rect[0]) / 32767.0 * per_deg;
            let slack = 2.0 * shift + chord;
            let near = (p[0] - b("min_x")).abs() <= slack
                || (p[0] - b("max_x")).abs() <= slack
                || (p[1] - b("min_y")).abs() <= slack
                || (p[1] - b("max_y")).abs() <= slack;
            let hq = (h(d, "maximumHeight") - h(d, "minimumHeight")) / 32767.0;
            let tol = e + 0.5 * hq + slope * (shift + chord) + 1e-6;
            let k = match *what {
                At::Vertex(k) => k,
                At::Sample(u, v) => {
                    if !z.is_nan() && !near {
                        let at = format!("{name} {}/{}/{} at u/v ({u}, {v})", t.z, t.x, t.y);
                        inside.push((*i, u, v, z, tol, at));
                    }
                    continue;
                }
            };
            let vz = d.vertices[k][2];
            let at = format!("{name} {}/{}/{} vertex {k}", t.z, t.x, t.y);
            // A corner at the fill height outside the surface (or at its edge, where the
            // reprojection's chord may put the level's edge on either side) is the fill's.
            if is_corner(d, k) && vz == fill && (z.is_nan() || near) {
                fill_vertices[*i].insert(k);
                continue;
            }
            if z.is_nan() {
                if !near {
                    bad.push(format!(
                        "{at}: ({}, {}) is outside level {level} and not a fill corner (height {vz}, fill {fill})",
                        p[0], p[1]
                    ));
                }
                continue;
            }
            over_data.insert(*i);
            checked += 1;
            let off = (vz - z).abs();
            worst = worst.max(off / tol);
            beyond_eps += usize::from(off > e);
            if off > tol {
                bad.push(format!(
                    "{at}: height {vz}, `cdp height --level {level}` {z}: off by {off}, more than ε {e} + quantization {}",
                    tol - e
                ));
            }
        }
    }
    for (i, u, v, z, tol, at) in inside {
        let d = &decoded[i];
        sampled += 1;
        let Some((tri, tz)) = locate(d, u, v) else {
            bad.push(format!("{at}: on no triangle of the tile"));
            continue;
        };
        let corners = &d.indices[3 * tri..3 * tri + 3];
        if let Some(k) = corners.iter().find(|k| fill_vertices[i].contains(k)) {
            bad.push(format!(
                "{at}: inside the level's surface, on triangle {tri} of the fill (its vertex {k})"
            ));
        }
        let off = (tz - z).abs();
        worst = worst.max(off / tol);
        if off > tol {
            bad.push(format!(
                "{at}: the tile's height {tz}, `cdp height` {z}: off by {off}, more than {tol}"
            ));
        }
    }
    // Tiles partly over the data: with a fill vertex and a vertex inside the surface.
    let partial = over_data
        .iter()
        .filter(|&&i| !fill_vertices[i].is_empty())
        .count();
    let fills: usize = fill_vertices.iter().map(|f| f.len()).sum();
    eprintln!(
        "{name}: {checked} vertices checked, the worst |h - cdp height| is {worst:.4} of its tolerance; {beyond_eps} beyond ε alone (quantization); {sampled} sample points inside the data; {fills} fill vertices, {partial} tiles partly over the data"
    );
    assert!(
        partial >= 4,
        "{name}: only {partial} tiles partly over the data (with fill vertices)"
    );

    // Shared edges: the same vertices on both sides, at equal latitude (longitude) in the
    // same quanta, heights within both tiles' height quanta; the fill's corners too.
    let by_tile: BTreeMap<(u32, u32, u32), usize> = fetched
        .iter()
        .enumerate()
        .map(|(i, t)| ((t.z, t.x, t.y), i))
        .collect();
    let (mut pairs, mut fill_pairs) = (0, 0);
    for (&(z, x, y), &i) in &by_tile {
        for (other, mine_side, their_side) in [((z, x + 1, y), 2, 0), ((z, x, y + 1), 3, 1)] {
            let Some(&j) = by_tile.get(&other) else {
                continue;
            };
            let (a, c) = (&decoded[i], &decoded[j]);
            pairs += 1;
            if has_fill_on(&fill_vertices[i], &a.edges[mine_side])
                || has_fill_on(&fill_vertices[j], &c.edges[their_side])
            {
                fill_pairs += 1;
            }
            let along = |d: &Decoded, k: usize| if mine_side == 2 { d.v[k] } else { d.u[k] };
            let side = |d: &Decoded, e: usize| {
                let mut v: Vec<(u32, f64)> = d.edges[e]
                    .iter()
                    .map(|&k| (along(d, k), d.vertices[k][2]))
                    .collect();
                v.sort_by(|p, q| p.partial_cmp(q).unwrap());
                v
            };
            let quantum = |d: &Decoded| (h(d, "maximumHeight") - h(d, "minimumHeight")) / 32767.0;
            let tol = quantum(a) + quantum(c) + 1e-6;
            let (sa, sc) = (side(a, mine_side), side(c, their_side));
            let at = format!("{name} {z}/{x}/{y} and {z}/{}/{}", other.1, other.2);
            let ka: Vec<u32> = sa.iter().map(|p| p.0).collect();
            let kc: Vec<u32> = sc.iter().map(|p| p.0).collect();
            if ka != kc {
                bad.push(format!(
                    "{at}: {} and {} vertices on the shared edge, not at the same places",
                    ka.len(),
                    kc.len()
                ));
                continue;
            }
            for (p, q) in sa.iter().zip(&sc) {
                if (p.1 - q.1).abs() > tol {
                    bad.push(format!(
                        "{at}: heights {} and {} at {} on the shared edge (tolerance {tol})",
                        p.1, q.1, p.0
                    ));
                }
            }
        }
    }
    eprintln!("{name}: {pairs} shared edges, {fill_pairs} with a fill vertex");
    assert!(
        pairs >= 12 && fill_pairs >= 4,
        "{name}: only {pairs} pairs of neighbouring tiles, {fill_pairs} with a fill vertex on their edge"
    );
    bad
}

/// Whether a vertex of `edge` (an edge list) is in `fill`.
fn has_fill_on(fill: &BTreeSet<usize>, edge: &[usize]) -> bool {
    edge.iter().any(|k| fill.contains(k))
}

#[test]
fn served_tiles_decode_and_fit_the_levels_and_their_neighbours() {
    let tmp = tempfile::tempdir_in(env!("CARGO_TARGET_TMPDIR")).unwrap();
    let valley = build_valley(tmp.path());
    let jb = tmp.path().join("jacksboro.cdp");
    ok(&cdp(&[
        "build",
        s(&data("jacksboro.tif")),
        "--breaklines",
        s(&data("jacksboro-streams.geojson")),
        "-o",
        s(&jb),
    ]));
    let (_server, addr) = serve(&[&valley, &jb]);
    let mut bad = check_terrain(&addr, &valley, "valley", "EPSG:32633", tmp.path());
    bad.extend(check_terrain(
        &addr,
        &jb,
        "jacksboro",
        "EPSG:4326",
        tmp.path(),
    ));
    assert!(
        bad.is_empty(),
        "{} violations:\n{}",
        bad.len(),
        bad.join("\n")
    );

    // `cdp tiles` writes the same tile set: layer.json as served, every available tile,
    // byte for byte the served tile with normals.
    let out = tmp.path().join("valley-terrain");
    ok(&cdp(&["tiles", s(&valley), "-o", s(&out), "--quiet"]));
    let layer: Value =
        serde_json::from_slice(&std::fs::read(out.join("layer.json")).unwrap()).unwrap();
    let served: Value =
        serde_json::from_slice(&get(&addr, "/tiles/valley/layer.json", &[]).2).unwrap();
    assert_eq!(layer, served);
    let mut expected = 0;
    for (z, r) in layer["available"].as_array().unwrap().iter().enumerate() {
        let r = &r[0];
        let g = |k: &str| r[k].as_u64().unwrap() as u32;
        for y in g("startY")..=g("endY") {
            for x in g("startX")..=g("endX") {
                expected += 1;
                let f = out.join(format!("{z}/{x}/{y}.terrain"));
                let written =
                    std::fs::read(&f).unwrap_or_else(|e| panic!("{} is missing: {e}", f.display()));
                if (x + y + z as u32).is_multiple_of(7) {
                    let (_, _, body) = get(
                        &addr,
                        &format!("/tiles/valley/{z}/{x}/{y}.terrain"),
                        &[(
                            "Accept",
                            "application/vnd.quantized-mesh;extensions=octvertexnormals",
                        )],
                    );
                    assert!(
                        body == written,
                        "{} differs from the served tile",
                        f.display()
                    );
                }
            }
        }
    }
    let mut all = 0;
    for e in walk(&out) {
        if e.extension().is_some_and(|x| x == "terrain") {
            all += 1;
        }
    }
    assert_eq!(all, expected, "no tile beyond the available ones");
}

fn walk(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            out.extend(walk(&p));
        } else {
            out.push(p);
        }
    }
    out
}

#[test]
fn a_pyramid_without_a_crs_is_refused_with_a_reason() {
    let tmp = tempfile::tempdir_in(env!("CARGO_TARGET_TMPDIR")).unwrap();
    let file = tmp.path().join("nocrs.cdp");
    ok(&cdp(&[
        "build",
        s(&data("jacksboro.xyz")),
        "--levels",
        "50,20",
        "-o",
        s(&file),
    ]));
    assert!(json(&cdp(&["info", s(&file), "--json"]))["crs"].is_null());
    let msg = fails(
        &cdp(&["tiles", s(&file), "-o", s(&tmp.path().join("out"))]),
        1,
    );
    assert!(msg.contains("\"nocrs\" has no CRS"), "{msg}");
    let (_server, addr) = serve(&[&file]);
    for url in ["/tiles/nocrs/layer.json", "/tiles/nocrs/0/0/0.terrain"] {
        let (status, _, body) = get(&addr, url, &[]);
        assert_eq!(status, 422, "{url}");
        let j: Value = serde_json::from_slice(&body).unwrap();
        assert!(
            j["error"].as_str().unwrap().contains("has no CRS"),
            "{url}: {j}"
        );
    }
    assert_eq!(get(&addr, "/tiles/other/layer.json", &[]).0, 404);
}
