//! Issue 13 end to end: a GeoTIFF whose valid cells form an L with a round no-data lake,
//! built, validated, extracted and queried with `cdp`.

mod common;

use std::collections::HashMap;

use common::*;
use robust::{orient2d, Coord};

/// Whether q lies in the closed triangle t (counter-clockwise), exactly.
fn in_closed(t: [[f64; 2]; 3], q: [f64; 2]) -> bool {
    let c = |p: [f64; 2]| Coord { x: p[0], y: p[1] };
    (0..3).all(|k| orient2d(c(t[k]), c(t[(k + 1) % 3]), c(q)) >= 0.0)
}

/// The triangles of level `k` as extracted (`cdp extract --format json`).
fn triangles(file: &str, k: u32) -> Vec<[[f64; 2]; 3]> {
    let j = json(&cdp(&["extract", file, "--level", &k.to_string()]));
    let at: HashMap<u64, [f64; 2]> = j["vertices"]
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

fn area(t: [[f64; 2]; 3]) -> f64 {
    ((t[1][0] - t[0][0]) * (t[2][1] - t[0][1]) - (t[2][0] - t[0][0]) * (t[1][1] - t[0][1])) / 2.0
}

#[test]
fn an_l_shaped_grid_with_a_lake_is_built_validated_extracted_and_queried_without_its_no_data() {
    let d = tempfile::tempdir().unwrap();
    let tif = d.path().join("l-lake.tif");
    let grid = write_l_lake(&tif);
    let out = d.path().join("l-lake.cdp");
    let built = cdp(&["build", s(&tif), "-o", s(&out), "--levels", "8,3,1,0.3"]);
    ok(&built);
    let msg = stdout(&built);
    assert!(msg.contains("footprint: 2 ring(s)"), "{msg}");
    let file = s(&out);
    let v = ok(&cdp(&["validate", file]));
    assert!(v.contains("valid ("), "{v}");
    let info = json(&cdp(&["info", file, "--json"]));
    assert_eq!(info["totals"]["footprint_rings"], 2);
    let nodata: Vec<[f64; 2]> = (0..grid.rows)
        .flat_map(|r| (0..grid.cols).map(move |c| (c, r)))
        .filter(|&(c, r)| !grid.valid[r * grid.cols + c])
        .map(|(c, r)| grid.centre(c, r))
        .collect();
    // The polygon through the valid cells' centres: the L's outline less the lake's.
    let mut covered = Vec::new();
    for k in 0..4u32 {
        let tris = triangles(file, k);
        assert_eq!(
            tris.len() as u64,
            info["levels"][k as usize]["triangles"].as_u64().unwrap(),
            "level {k}"
        );
        for t in &tris {
            for q in &nodata {
                assert!(!in_closed(*t, *q), "level {k}: {t:?} holds no-data {q:?}");
            }
        }
        covered.push(tris.iter().map(|&t| area(t)).sum::<f64>());
    }
    // Every level covers the same area (the footprint), less than the L's bounding box.
    for a in &covered {
        assert!((a - covered[3]).abs() <= 1e-6 * covered[3], "{covered:?}");
    }
    let hull_area = (79.0 * 5.0) * (59.0 * 5.0) - (39.0 * 5.0) * (29.0 * 5.0);
    assert!(covered[3] < hull_area, "{covered:?} vs the L's {hull_area}");

    // Heights: inside a number, in the lake and in the missing quarter outside the surface.
    let inside = grid.centre(60, 45);
    let z = ok(&cdp(&[
        "height",
        file,
        "--level",
        "3",
        &inside[0].to_string(),
        &inside[1].to_string(),
    ]));
    assert!(z.trim().parse::<f64>().unwrap().is_finite(), "{z}");
    for (c, r) in [(20, 40), (60, 10)] {
        let q = grid.centre(c, r);
        let e = fails(
            &cdp(&[
                "height",
                file,
                "--level",
                "0",
                &q[0].to_string(),
                &q[1].to_string(),
            ]),
            1,
        );
        assert!(e.contains("outside the surface of level 0"), "{e}");
    }
    let lake = grid.centre(20, 40);
    let batch = ok(&run(
        None,
        &["height", file, "--level", "2", "-"],
        Some(&format!(
            "{} {}\n{} {}\n",
            inside[0], inside[1], lake[0], lake[1]
        )),
    ));
    let lines: Vec<&str> = batch.lines().collect();
    assert!(lines[1].ends_with(" nan"), "{batch}");
    assert!(!lines[0].ends_with(" nan"), "{batch}");

    // With --footprint hull the lake is triangulated across, as before.
    let hull = d.path().join("hull.cdp");
    ok(&cdp(&[
        "build",
        s(&tif),
        "-o",
        s(&hull),
        "--levels",
        "8,3,1,0.3",
        "--footprint",
        "hull",
    ]));
    ok(&cdp(&["validate", s(&hull)]));
    ok(&cdp(&[
        "height",
        s(&hull),
        "--level",
        "0",
        &lake[0].to_string(),
        &lake[1].to_string(),
    ]));
}

#[test]
fn a_tiled_build_of_a_grid_with_no_data_is_refused_and_writes_nothing() {
    let d = tempfile::tempdir().unwrap();
    let tif = d.path().join("l-lake.tif");
    write_l_lake(&tif);
    let out = d.path().join("tiled.cdp");
    let e = fails(
        &cdp(&["build", s(&tif), "-o", s(&out), "--tile-size", "20"]),
        1,
    );
    assert!(e.contains("tiled build") && e.contains("footprint"), "{e}");
    assert!(!out.exists());
}
