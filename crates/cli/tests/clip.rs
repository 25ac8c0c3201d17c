//! `cdp build --clip` and `--erase` end to end: issue 13's L-shaped grid with its lake, cut
//! by polygons from GeoJSON files, built, validated, extracted and queried; bad polygon files
//! refused with their place, writing nothing.

mod common;

use std::path::Path;

use common::*;
use robust::{orient2d, Coord};

/// A GeoJSON FeatureCollection of one polygon per entry (rings as [x, y] lists), with an
/// optional `crs` member.
fn write_polygons(path: &Path, polygons: &[Vec<Vec<[f64; 2]>>], crs: Option<&str>) {
    let features: Vec<serde_json::Value> = polygons
        .iter()
        .enumerate()
        .map(|(i, rings)| {
            let rings: Vec<Vec<[f64; 2]>> = rings
                .iter()
                .map(|r| {
                    let mut r = r.clone();
                    r.push(r[0]);
                    r
                })
                .collect();
            serde_json::json!({"type": "Feature", "id": i + 10, "properties": {},
                "geometry": {"type": "Polygon", "coordinates": rings}})
        })
        .collect();
    let mut fc = serde_json::json!({"type": "FeatureCollection", "features": features});
    if let Some(c) = crs {
        fc["crs"] = serde_json::json!({"type": "name", "properties": {"name": c}});
    }
    std::fs::write(path, serde_json::to_string(&fc).unwrap()).unwrap();
}

/// Whether q is strictly inside the convex counter-clockwise polygon `p`.
fn in_convex(p: &[[f64; 2]], q: [f64; 2]) -> bool {
    let c = |v: [f64; 2]| Coord { x: v[0], y: v[1] };
    (0..p.len()).all(|k| orient2d(c(p[k]), c(p[(k + 1) % p.len()]), c(q)) > 0.0)
}

/// In the L-lake grid's cell units (col, row) to x, y.
fn at(g: &LLake, c: f64, r: f64) -> [f64; 2] {
    let o = g.centre(0, 0);
    [o[0] + c * g.geotransform[1], o[1] + r * g.geotransform[5]]
}

#[test]
fn clip_and_erase_polygons_cut_the_grid_outline_and_every_level_keeps_the_cut() {
    let d = tempfile::tempdir().unwrap();
    let tif = d.path().join("l-lake.tif");
    let g = write_l_lake(&tif);
    // A convex clip polygon across the lake and the missing quarter, with a hole; an erase
    // polygon across the clip's southern side. Counter-clockwise in x, y (rows grow south).
    let clip_ring: Vec<[f64; 2]> = [(4.3, 57.2), (70.6, 55.1), (66.2, 6.7), (10.1, 3.3)]
        .iter()
        .map(|&(c, r)| at(&g, c, r))
        .collect();
    let hole: Vec<[f64; 2]> = [(50.2, 40.3), (50.9, 48.6), (58.7, 47.9), (58.1, 39.4)]
        .iter()
        .map(|&(c, r)| at(&g, c, r))
        .collect();
    let erase_ring: Vec<[f64; 2]> = [(30.4, 62.0), (44.7, 61.5), (44.1, 50.2), (29.8, 50.9)]
        .iter()
        .map(|&(c, r)| at(&g, c, r))
        .collect();
    let clip = d.path().join("clip.geojson");
    let erase = d.path().join("erase.geojson");
    write_polygons(
        &clip,
        &[vec![clip_ring.clone(), hole.clone()]],
        Some("EPSG:32617"),
    );
    write_polygons(&erase, &[vec![erase_ring.clone()]], None);
    let out = d.path().join("cut.cdp");
    let built = ok(&cdp(&[
        "build",
        s(&tif),
        "-o",
        s(&out),
        "--levels",
        "8,3,1,0.3",
        "--clip",
        s(&clip),
        "--erase",
        s(&erase),
    ]));
    assert!(built.contains("footprint"), "{built}");
    let file = s(&out);
    let v = ok(&cdp(&["validate", file]));
    assert!(v.contains("valid ("), "{v}");
    let nodata = g.nodata_centres();
    let mut covered = Vec::new();
    // The finest level is the footprint exactly; a coarser one's generalized outline
    // contains it.
    for k in 0..4 {
        let tris = level_triangles(file, k);
        if k == 3 {
            for t in &tris {
                let m = [0, 1].map(|i| (t[0][i] + t[1][i] + t[2][i]) / 3.0);
                assert!(
                    in_convex(&clip_ring, m) && !in_convex(&hole, m) && !in_convex(&erase_ring, m),
                    "level {k}: the triangle {t:?} is outside the clip or inside the hole or the erase polygon"
                );
            }
            assert_holds_none(k, &tris, &nodata);
        }
        covered.push(level_area(&tris));
    }
    assert_levels_contain_finest(&covered);
    // A point in the erase polygon, in the clip's hole and outside the clip is outside the
    // surface; one inside has a height.
    for (c, r) in [(37.0, 56.0), (54.0, 44.0), (2.0, 58.0)] {
        let q = at(&g, c, r);
        let e = fails(&height_at(file, 3, q), 1);
        assert!(e.contains("outside the surface"), "{e}");
    }
    let q = at(&g, 20.0, 20.0);
    let z = ok(&height_at(file, 3, q));
    assert!(z.trim().parse::<f64>().unwrap().is_finite(), "{z}");
    let info = json(&cdp(&["info", file, "--json"]));
    let sources = info["sources"].to_string();
    assert!(
        sources.contains("clip.geojson") && sources.contains("erase.geojson"),
        "{sources}"
    );
    // The area outside the footprint, measured per level: shrinking to none at the finest
    // level, and none uncovered.
    assert_outside_shrinks_to_none(
        info["levels"].as_array().unwrap(),
        "outside_area",
        "uncovered_area",
    );
    let text = ok(&cdp(&["info", file]));
    assert!(text.contains("area outside the footprint"), "{text}");
    let line = d.path().join("line.geojson");
    let (a, b) = (at(&g, 15.0, 20.0), at(&g, 25.0, 30.0));
    std::fs::write(
        &line,
        serde_json::json!({"type": "Feature", "properties": {},
            "geometry": {"type": "LineString", "coordinates": [a, b]}})
        .to_string(),
    )
    .unwrap();
    let f = json(&cdp(&[
        "fidelity",
        file,
        "--breaklines",
        s(&line),
        "--json",
    ]));
    let fp = f["footprint"].as_array().unwrap();
    assert_eq!(fp.len(), 4);
    assert_outside_shrinks_to_none(fp, "outside", "uncovered");
}

#[test]
fn bad_polygon_files_are_refused_with_their_place_and_nothing_is_written() {
    let d = tempfile::tempdir().unwrap();
    let tif = d.path().join("l-lake.tif");
    let g = write_l_lake(&tif);
    let out = d.path().join("bad.cdp");
    let refuse = |flag: &str, file: &Path| {
        let e = fails(
            &cdp(&[
                "build",
                s(&tif),
                "-o",
                s(&out),
                "--levels",
                "8,3",
                flag,
                s(file),
            ]),
            1,
        );
        assert!(!out.exists(), "{e}");
        e
    };
    let quad = |pts: [(f64, f64); 4]| -> Vec<[f64; 2]> {
        pts.iter().map(|&(c, r)| at(&g, c, r)).collect()
    };
    // A self-intersecting ring (a bow tie).
    let bow = d.path().join("bow.geojson");
    write_polygons(
        &bow,
        &[vec![quad([
            (5.0, 5.0),
            (30.0, 30.0),
            (30.0, 5.0),
            (5.0, 30.0),
        ])]],
        None,
    );
    let e = refuse("--clip", &bow);
    assert!(
        e.contains("bow.geojson, feature 0 (id 10)") && e.contains("self-intersection"),
        "{e}"
    );
    let e = refuse("--erase", &bow);
    assert!(e.contains("self-intersection"), "{e}");
    // A clip polygon that misses the data.
    let far = d.path().join("far.geojson");
    write_polygons(
        &far,
        &[vec![quad([
            (500.0, 500.0),
            (500.0, 510.0),
            (510.0, 510.0),
            (510.0, 500.0),
        ])]],
        None,
    );
    let e = refuse("--clip", &far);
    assert!(
        e.contains("far.geojson, feature 0 (id 10)") && e.contains("misses the data"),
        "{e}"
    );
    // Another CRS.
    let wgs = d.path().join("wgs84.geojson");
    write_polygons(
        &wgs,
        &[vec![quad([
            (5.0, 5.0),
            (5.0, 30.0),
            (30.0, 30.0),
            (30.0, 5.0),
        ])]],
        Some("EPSG:4326"),
    );
    let e = refuse("--clip", &wgs);
    assert!(
        e.contains("wgs84.geojson") && e.contains("EPSG:4326") && e.contains("EPSG:32617"),
        "{e}"
    );
    // Lines and empty files.
    let lines = d.path().join("lines.geojson");
    std::fs::write(
        &lines,
        r#"{"type":"FeatureCollection","features":[{"type":"Feature","properties":{},"geometry":{"type":"LineString","coordinates":[[600010,4499990],[600100,4499900]]}}]}"#,
    )
    .unwrap();
    let e = refuse("--clip", &lines);
    assert!(
        e.contains("lines.geojson") && e.contains("feature 0") && e.contains("not a polygon"),
        "{e}"
    );
    let empty = d.path().join("empty.geojson");
    std::fs::write(&empty, r#"{"type":"FeatureCollection","features":[]}"#).unwrap();
    let e = refuse("--erase", &empty);
    assert!(
        e.contains("empty.geojson") && e.contains("no polygon"),
        "{e}"
    );
}
