//! `cdp build --replace` (flat water) end to end on issue 13's L-shaped grid with its lake:
//! a replace polygon with an island built, validated, extracted and queried flat at its
//! height at every level; polygons without a height, with ambiguous ones, self-intersecting,
//! missing the data or reaching beyond it refused with their place, writing nothing; the
//! areas' figures in `cdp info` and the HTTP API; breaklines that cross a footprint or
//! replace ring, or lie off the surface, refused naming their file, feature and place.

mod common;

use std::path::Path;

use common::*;

/// A GeoJSON FeatureCollection of one polygon per entry: rings of [x, y] or [x, y, z]
/// positions and the feature's properties.
fn write_features(path: &Path, features: &[(Vec<Vec<Vec<f64>>>, serde_json::Value)]) {
    let features: Vec<serde_json::Value> = features
        .iter()
        .enumerate()
        .map(|(i, (rings, props))| {
            let rings: Vec<Vec<Vec<f64>>> = rings
                .iter()
                .map(|r| {
                    let mut r = r.clone();
                    r.push(r[0].clone());
                    r
                })
                .collect();
            serde_json::json!({"type": "Feature", "id": i + 10, "properties": props,
                "geometry": {"type": "Polygon", "coordinates": rings}})
        })
        .collect();
    let fc = serde_json::json!({"type": "FeatureCollection", "features": features});
    std::fs::write(path, serde_json::to_string(&fc).unwrap()).unwrap();
}

/// A ring in the L-lake grid's cell units (col, row), with `z` as a third coordinate when
/// given.
fn ring(g: &LLake, cells: &[(f64, f64)], z: Option<f64>) -> Vec<Vec<f64>> {
    let o = g.centre(0, 0);
    cells
        .iter()
        .map(|&(c, r)| {
            let mut v = vec![o[0] + c * g.geotransform[1], o[1] + r * g.geotransform[5]];
            v.extend(z);
            v
        })
        .collect()
}

/// Where q is in the polygon of `rings` (exterior first, then holes): `Some(true)` inside,
/// `Some(false)` outside, `None` on a ring.
fn inside(rings: &[Vec<Vec<f64>>], q: [f64; 2]) -> Option<bool> {
    use geo::{Contains, Intersects};
    let ls = |r: &Vec<Vec<f64>>| {
        geo::LineString::new(r.iter().map(|v| geo::Coord { x: v[0], y: v[1] }).collect())
    };
    let p = geo::Polygon::new(ls(&rings[0]), rings[1..].iter().map(ls).collect());
    let q = geo::Coord { x: q[0], y: q[1] };
    match (p.contains(&q), p.intersects(&q)) {
        (true, _) => Some(true),
        (false, true) => None,
        (false, false) => Some(false),
    }
}

/// The replace polygon of the tests: south-east of the lake, off the cell centres, with an
/// island (rows grow south, so the exterior is listed clockwise in cells).
const WATER: [(f64, f64); 5] = [
    (45.3, 35.2),
    (66.4, 36.1),
    (70.7, 50.3),
    (55.2, 56.1),
    (44.8, 49.6),
];
const ISLAND: [(f64, f64); 4] = [(53.2, 42.1), (53.6, 46.4), (58.3, 46.0), (57.9, 42.3)];

#[test]
fn a_replace_polygon_is_flat_water_at_its_height_at_every_level() {
    let d = tempfile::tempdir().unwrap();
    let tif = d.path().join("l-lake.tif");
    let g = write_l_lake(&tif);
    let rings = vec![ring(&g, &WATER, None), ring(&g, &ISLAND, None)];
    let water = d.path().join("water.geojson");
    write_features(
        &water,
        &[(
            rings.clone(),
            serde_json::json!({"name": "pond", "Elevation": 187.25}),
        )],
    );
    let out = d.path().join("flat.cdp");
    let built = ok(&cdp(&[
        "build",
        s(&tif),
        "-o",
        s(&out),
        "--levels",
        "8,3,1,0.3",
        "--replace",
        s(&water),
    ]));
    assert!(
        built.contains("replace: 1 area(s) flat at every level, at 187.25"),
        "{built}"
    );
    let file = s(&out);
    let v = ok(&cdp(&["validate", file]));
    assert!(v.contains("valid ("), "{v}");
    for k in 0..4u32 {
        let j = json(&cdp(&["extract", file, "--level", &k.to_string()]));
        let vertices = json_vertices(&j);
        let z: std::collections::HashMap<u64, [f64; 3]> = vertices.iter().copied().collect();
        let mut flat = 0;
        for (_, p) in &vertices {
            if inside(&rings, [p[0], p[1]]) != Some(false) {
                assert_eq!(p[2], 187.25, "level {k}: the vertex {p:?} is in the water");
                flat += 1;
            }
        }
        assert!(flat >= 9, "level {k}: {flat} vertices in or on the water");
        // Every triangle whose centroid is in the water has its corners at its height.
        let mut wet = 0;
        for t in j["triangles"].as_array().unwrap() {
            let c = [0, 1, 2].map(|i| z[&t[i].as_u64().unwrap()]);
            let m = [0, 1].map(|i| (c[0][i] + c[1][i] + c[2][i]) / 3.0);
            if inside(&rings, m) == Some(true) {
                wet += 1;
                assert!(c.iter().all(|p| p[2] == 187.25), "level {k}: {c:?}");
            }
        }
        assert!(wet > 0, "level {k}");
        // In the water the height is the water's; on the island it is the terrain's.
        let q = ring(&g, &[(48.0, 40.0)], None);
        let h = ok(&height_at(file, k, [q[0][0], q[0][1]]));
        assert_eq!(h.trim().parse::<f64>().unwrap(), 187.25, "level {k}");
        let q = ring(&g, &[(55.5, 44.2)], None);
        let h = ok(&height_at(file, k, [q[0][0], q[0][1]]));
        assert_ne!(h.trim().parse::<f64>().unwrap(), 187.25, "level {k}");
    }
    let info = json(&cdp(&["info", file, "--json"]));
    assert!(
        info["sources"].to_string().contains("water.geojson"),
        "{info}"
    );
    assert_flat_areas_reported(&info, &rings, 187.25, 4);
    let text = ok(&cdp(&["info", file]));
    assert!(
        text.contains("flat area per level") && text.contains("187.25"),
        "{text}"
    );
    // The HTTP API's info answer has the same replace areas.
    let (_server, addr, _) = start_serve(
        Path::new(env!("CARGO_BIN_EXE_cdp")),
        &[out.as_path()],
        d.path(),
    );
    let (status, _, body) = http_get(&addr, "/api/pyramids/flat", &[]);
    assert_eq!(status, 200);
    let api: serde_json::Value = serde_json::from_slice(&body).unwrap();
    assert_eq!(api["flat_areas"], info["flat_areas"]);
    // 3D rings whose Z all equal the attribute give the same pyramid's heights.
    let z3 = d.path().join("water3d.geojson");
    let rings3 = vec![
        ring(&g, &WATER, Some(187.25)),
        ring(&g, &ISLAND, Some(187.25)),
    ];
    write_features(&z3, &[(rings3, serde_json::json!({"height": 187.25}))]);
    let out3 = d.path().join("flat3.cdp");
    ok(&cdp(&[
        "build",
        s(&tif),
        "-o",
        s(&out3),
        "--levels",
        "8,3,1,0.3",
        "--replace",
        s(&z3),
        "--quiet",
    ]));
    assert_same_levels(&out, &out3, 4);
}

/// The area inside `rings` (exterior first, then holes; [x, y, ..] positions), by the
/// shoelace formula.
fn polygon_area(rings: &[Vec<Vec<f64>>]) -> f64 {
    let shoelace = |r: &Vec<Vec<f64>>| {
        let n = r.len();
        ((0..n)
            .map(|i| r[i][0] * r[(i + 1) % n][1] - r[(i + 1) % n][0] * r[i][1])
            .sum::<f64>()
            / 2.0)
            .abs()
    };
    shoelace(&rings[0]) - rings[1..].iter().map(shoelace).sum::<f64>()
}

/// `cdp info --json` lists one replace area: its height, its area the polygon's, its rings
/// through the polygon's vertices, and every level of `levels` flat over all of it.
fn assert_flat_areas_reported(
    info: &serde_json::Value,
    rings: &[Vec<Vec<f64>>],
    height: f64,
    levels: usize,
) {
    let areas = info["flat_areas"].as_array().expect("flat_areas");
    assert_eq!(areas.len(), 1, "{info}");
    let a = &areas[0];
    assert_eq!(a["height"].as_f64(), Some(height), "{a}");
    let want = polygon_area(rings);
    let area = a["area"].as_f64().unwrap();
    assert!(
        (area - want).abs() <= 1e-9 * want,
        "area {area}, polygon {want}"
    );
    let got = a["rings"].as_array().unwrap();
    assert_eq!(got.len(), rings.len(), "{a}");
    for (r, want) in got.iter().zip(rings) {
        let c: Vec<[f64; 2]> = r["coordinates"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| [v[0].as_f64().unwrap(), v[1].as_f64().unwrap()])
            .collect();
        for v in want {
            assert!(c.contains(&[v[0], v[1]]), "{v:?} is not a vertex of {c:?}");
        }
    }
    let per_level = a["levels"].as_array().unwrap();
    assert_eq!(per_level.len(), levels, "{a}");
    for (k, l) in per_level.iter().enumerate() {
        assert_eq!(l["level"], k);
        let flat = l["flat_area"].as_f64().unwrap();
        assert!(
            (flat - want).abs() <= 1e-9 * want,
            "level {k}: flat over {flat} of {want}"
        );
        assert!(l["triangles"].as_u64().unwrap() > 0, "{l}");
    }
}

/// `cdp build TIF -o OUT --levels 8,3 EXTRA..` fails (exit 1) and writes nothing: its
/// message.
fn refused(tif: &Path, out: &Path, extra: &[&str]) -> String {
    let mut args = vec!["build", s(tif), "-o", s(out), "--levels", "8,3"];
    args.extend(extra);
    let e = fails(&cdp(&args), 1);
    assert!(!out.exists(), "{e}");
    e
}

#[test]
fn bad_replace_polygons_are_refused_with_their_place_and_nothing_is_written() {
    let d = tempfile::tempdir().unwrap();
    let tif = d.path().join("l-lake.tif");
    let g = write_l_lake(&tif);
    let out = d.path().join("bad.cdp");
    let refuse = |name: &str, features: &[(Vec<Vec<Vec<f64>>>, serde_json::Value)]| {
        let file = d.path().join(name);
        write_features(&file, features);
        let e = refused(&tif, &out, &["--replace", s(&file)]);
        assert!(e.contains(name), "{e}");
        e
    };
    let plain = || vec![ring(&g, &WATER, None)];
    let e = refuse(
        "none.geojson",
        &[(plain(), serde_json::json!({"name": "x"}))],
    );
    assert!(
        e.contains("feature 0 (id 10)") && e.contains("has no height"),
        "{e}"
    );
    let e = refuse(
        "text.geojson",
        &[(plain(), serde_json::json!({"z": "high"}))],
    );
    assert!(
        e.contains("the attribute z is \"high\", not a number"),
        "{e}"
    );
    let e = refuse(
        "two.geojson",
        &[(
            plain(),
            serde_json::json!({"elevation": 10.0, "height": 11.0}),
        )],
    );
    assert!(
        e.contains("ambiguous") && e.contains("10") && e.contains("11"),
        "{e}"
    );
    let mut tilted = ring(&g, &WATER, Some(187.0));
    tilted[2][2] = 188.0;
    let e = refuse("tilted.geojson", &[(vec![tilted], serde_json::json!({}))]);
    assert!(e.contains("Z coordinates") && e.contains("differ"), "{e}");
    let e = refuse(
        "disagree.geojson",
        &[(
            vec![ring(&g, &WATER, Some(187.0))],
            serde_json::json!({"elevation": 190.0}),
        )],
    );
    assert!(
        e.contains("ambiguous") && e.contains("187") && e.contains("190"),
        "{e}"
    );
    let h = serde_json::json!({"elevation": 1.0});
    let bow = ring(
        &g,
        &[(45.0, 35.0), (60.0, 50.0), (60.0, 35.0), (45.0, 50.0)],
        None,
    );
    let e = refuse("bow.geojson", &[(vec![bow], h.clone())]);
    assert!(e.contains("self-intersection"), "{e}");
    let far = ring(&g, &[(500.0, 500.0), (510.0, 500.0), (510.0, 510.0)], None);
    let e = refuse("far.geojson", &[(vec![far], h.clone())]);
    assert!(e.contains("misses the data"), "{e}");
    // Into the missing north-east quarter.
    let wet = ring(
        &g,
        &[(35.2, 25.1), (45.3, 25.4), (45.1, 35.2), (35.4, 35.8)],
        None,
    );
    let e = refuse("quarter.geojson", &[(vec![wet], h.clone())]);
    assert!(e.contains("beyond the surface"), "{e}");
    let other = ring(
        &g,
        &[(60.2, 40.1), (75.3, 40.4), (75.1, 55.2), (60.4, 55.8)],
        None,
    );
    let e = refuse("overlap.geojson", &[(plain(), h.clone()), (vec![other], h)]);
    assert!(e.contains("overlap") && e.contains("feature 1"), "{e}");
}

/// The point `(x, y)` after "at (" in `e`, the place of a crossing in a message.
fn crossing_in(e: &str) -> [f64; 2] {
    let at = e.find(" at (").unwrap_or_else(|| panic!("no place in {e}")) + 5;
    let end = at + e[at..].find(')').unwrap();
    let xy: Vec<f64> = e[at..end].split(", ").map(|v| v.parse().unwrap()).collect();
    [xy[0], xy[1]]
}

#[test]
fn a_breakline_crossing_a_footprint_or_replace_ring_or_off_the_surface_is_refused_with_its_place() {
    let d = tempfile::tempdir().unwrap();
    let tif = d.path().join("l-lake.tif");
    let g = write_l_lake(&tif);
    let water = d.path().join("water.geojson");
    write_features(
        &water,
        &[(
            vec![ring(&g, &WATER, None)],
            serde_json::json!({"elevation": 187.25}),
        )],
    );
    let out = d.path().join("crossed.cdp");
    // Two lines, the second (id 7) the one that crosses.
    let lines = |name: &str, crossing: &[(f64, f64)]| {
        let file = d.path().join(name);
        let inside = ring(&g, &[(10.0, 10.3), (20.0, 12.6)], None);
        let fc = serde_json::json!({"type": "FeatureCollection", "features": [
            {"type": "Feature", "id": 3, "properties": {},
             "geometry": {"type": "LineString", "coordinates": inside}},
            {"type": "Feature", "id": 7, "properties": {},
             "geometry": {"type": "LineString", "coordinates": ring(&g, crossing, None)}},
        ]});
        std::fs::write(&file, fc.to_string()).unwrap();
        file
    };
    let refuse = |lines: &Path, extra: &[&str]| {
        let mut args = vec!["--replace", s(&water), "--breaklines", s(lines)];
        args.extend(extra);
        let e = refused(&tif, &out, &args);
        assert!(
            e.contains(&format!(
                "breakline {}, feature 1 (id 7), part 0, vertex 0",
                s(lines)
            )),
            "{e}"
        );
        e
    };
    let o = g.centre(0, 0);
    let (dx, dy) = (g.geotransform[1], g.geotransform[5]);
    // East into the missing north-east quarter: across the outline along column 39.
    let east = lines("east.geojson", &[(30.0, 20.3), (50.0, 20.3)]);
    for extra in [&[][..], &["--split-crossings"][..]] {
        let e = refuse(&east, extra);
        assert!(e.contains("crosses the footprint's ring 0"), "{e}");
        let [x, y] = crossing_in(&e);
        assert!((x - (o[0] + 39.0 * dx)).abs() < 1e-6, "{e}");
        assert!((y - (o[1] + 20.3 * dy)).abs() < 1e-6, "{e}");
    }
    // Wholly in the missing quarter: no crossing, but off the surface.
    let off = lines("off.geojson", &[(50.0, 20.3), (60.0, 20.3)]);
    let e = refuse(&off, &[]);
    assert!(e.contains("lies outside the surface"), "{e}");
    let q = ring(&g, &[(50.0, 20.3)], None);
    assert!(e.contains(&format!("({}, {})", q[0][0], q[0][1])), "{e}");
    // Into the water across its west shore, from (44.8, 49.6) to (45.3, 35.2) in cells.
    let wet = lines("wet.geojson", &[(40.0, 45.0), (50.0, 45.0)]);
    for extra in [&[][..], &["--split-crossings"][..]] {
        let e = refuse(&wet, extra);
        assert!(
            e.contains("crosses the replace polygon") && e.contains("water.geojson, feature 0"),
            "{e}"
        );
        let [x, y] = crossing_in(&e);
        let col = 45.3 + (45.0 - 35.2) * (44.8 - 45.3) / (49.6 - 35.2);
        assert!((x - (o[0] + col * dx)).abs() < 1e-6, "{e}");
        assert!((y - (o[1] + 45.0 * dy)).abs() < 1e-6, "{e}");
    }
}
