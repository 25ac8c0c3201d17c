//! Issue 13 end to end: a GeoTIFF whose valid cells form an L with a round no-data lake,
//! built, validated, extracted and queried with `cdp`.

mod common;

use common::*;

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
    let nodata = grid.nodata_centres();
    // The polygon through the valid cells' centres: the L's outline less the lake's.
    let mut covered = Vec::new();
    for k in 0..4u32 {
        let tris = level_triangles(file, k);
        assert_eq!(
            tris.len() as u64,
            info["levels"][k as usize]["triangles"].as_u64().unwrap(),
            "level {k}"
        );
        covered.push(level_area(&tris));
        if k == 3 {
            assert_holds_none(k, &tris, &nodata);
        }
    }
    // The finest level covers the footprint exactly, a coarser one at least that (its
    // generalized outline contains it), the finest less than the L's bounding box.
    assert_levels_contain_finest(&covered);
    let hull_area = (79.0 * 5.0) * (59.0 * 5.0) - (39.0 * 5.0) * (29.0 * 5.0);
    assert!(covered[3] < hull_area, "{covered:?} vs the L's {hull_area}");

    // Heights: inside a number, in the lake and in the missing quarter outside the surface.
    let inside = grid.centre(60, 45);
    let z = ok(&height_at(file, 3, inside));
    assert!(z.trim().parse::<f64>().unwrap().is_finite(), "{z}");
    for (c, r) in [(20, 40), (60, 10)] {
        let q = grid.centre(c, r);
        let e = fails(&height_at(file, 3, q), 1);
        assert!(e.contains("outside the surface of level 3"), "{e}");
    }
    let lake = grid.centre(20, 40);
    let batch = ok(&run(
        None,
        &["height", file, "--level", "3", "-"],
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
    ok(&height_at(s(&hull), 0, lake));
    // Without a footprint no area outside it is reported.
    let hull_info = json(&cdp(&["info", s(&hull), "--json"]));
    assert!(
        hull_info["levels"][0].get("outside_area").is_none(),
        "{hull_info}"
    );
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

/// `cdp build ... --max-edge` on the LAZ sample's ground points (feet).
fn build_autzen(out: &std::path::Path, extra: &[&str]) -> String {
    let laz = data("autzen_trim.laz");
    let mut args = vec![
        "build",
        s(&laz),
        "-o",
        s(out),
        "--classes",
        "2",
        "--duplicates",
        "mean",
        "--levels",
        "5%,2%,1%,0.5%",
    ];
    args.extend(extra);
    ok(&cdp(&args))
}

#[test]
fn the_laz_sample_with_max_edge_is_bounded_by_its_concave_outline_and_covers_every_point() {
    let d = tempfile::tempdir().unwrap();
    let cut = d.path().join("max-edge.cdp");
    let built = build_autzen(&cut, &["--max-edge", "30"]);
    assert!(built.contains("footprint: 1 ring(s)"), "{built}");
    // The check: the outline's ring kept at every level, the level's boundary exactly the
    // ring, every data point covered (none is dropped), E ≤ ε over all of them.
    let v = ok(&cdp(&["validate", s(&cut)]));
    assert!(v.contains("valid ("), "{v}");
    let hull = d.path().join("hull.cdp");
    build_autzen(&hull, &[]);
    let (a, b) = (
        json(&cdp(&["info", s(&cut), "--json"])),
        json(&cdp(&["info", s(&hull), "--json"])),
    );
    assert_eq!(a["totals"]["footprint_rings"], 1, "{a}");
    assert_eq!(
        a["totals"]["points"], b["totals"]["points"],
        "no point dropped"
    );
    // The finest level is bounded by the outline itself, a coarser one by a generalized
    // outline through some of its vertices (data points: inside the hull).
    for k in 0..4u32 {
        let area = |f: &std::path::Path| level_area(&level_triangles(s(f), k));
        let (inner, outer) = (area(&cut), area(&hull));
        let bound = if k == 3 { 0.99 * outer } else { outer };
        assert!(
            inner < bound,
            "level {k}: the outline covers {inner}, the hull {outer}"
        );
    }
    assert_outside_shrinks_to_none(
        a["levels"].as_array().unwrap(),
        "outside_area",
        "uncovered_area",
    );
    // A grid has its own outline.
    let tif = data("jacksboro.tif");
    let e = fails(
        &cdp(&[
            "build",
            s(&tif),
            "-o",
            s(&d.path().join("g.cdp")),
            "--max-edge",
            "30",
        ]),
        1,
    );
    assert!(e.contains("--max-edge is for scattered points"), "{e}");
}
