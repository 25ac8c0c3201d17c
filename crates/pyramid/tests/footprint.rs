//! Footprints: grids with no-data cells built with the outline of their valid cells.

mod common;

use cdp_cdt::Point;
use cdp_pyramid::footprint::grid_outline;
use cdp_pyramid::geom::in_closed_triangle;
use cdp_pyramid::{build, check, BuildOptions, GridLayout, LevelSpec, Pyramid};

use common::assert_checks;

const COLS: usize = 64;
const ROWS: usize = 48;

/// A north-up 10 m grid: valid cells in an L (the north-east quarter is no data), with a
/// round no-data lake in the south-west, a one-cell hole, a diagonal coast cutting the
/// south-west corner, and a lone valid cell in the no-data quarter; heights a smooth hill.
fn holed_grid() -> (GridLayout, Vec<bool>, Vec<[f64; 3]>) {
    let layout = common::layout_10m(COLS, ROWS);
    let mut valid = vec![false; COLS * ROWS];
    let mut points = Vec::new();
    for r in 0..ROWS {
        for c in 0..COLS {
            let (x, y) = (c as f64, r as f64);
            let quarter = c >= COLS / 2 && r < ROWS / 2;
            let lake = (x - 18.0).powi(2) + (y - 32.0).powi(2) < 36.0;
            let hole = (c, r) == (50, 36);
            let coast = c + (ROWS - 1 - r) < 8;
            let lone = (c, r) == (50, 10);
            let v = lone || !(quarter || lake || hole || coast);
            valid[r * COLS + c] = v;
            if v {
                let [px, py] = layout.cell_point(c, r);
                let z = 100.0 + 30.0 * (x / 9.0).sin() * (y / 7.0).cos() + 0.4 * x;
                points.push([px, py, z]);
            }
        }
    }
    (layout, valid, points)
}

fn options(footprint: Vec<Vec<[f64; 3]>>) -> BuildOptions {
    BuildOptions {
        levels: "10,4,1,0.25".parse::<LevelSpec>().unwrap(),
        footprint,
        ..Default::default()
    }
}

fn corners(p: &Pyramid, t: u32) -> [Point; 3] {
    p.triangles[t as usize]
        .v
        .map(|v| Point::new(p.points[v as usize].x, p.points[v as usize].y))
}

fn area(t: [Point; 3]) -> f64 {
    ((t[1].x - t[0].x) * (t[2].y - t[0].y) - (t[2].x - t[0].x) * (t[1].y - t[0].y)) / 2.0
}

fn holed_pyramid() -> (Pyramid, Vec<[f64; 2]>, f64) {
    let (layout, valid, points) = holed_grid();
    let outline = grid_outline(&layout, &valid, &points).unwrap();
    assert_eq!(outline.dropped, 1, "the lone cell");
    // The rings' signed areas add up to the footprint's area.
    let ring_area: f64 = outline.rings.iter().map(|r| common::ring_area(r)).sum();
    let p = build(&outline.points, &options(outline.rings), &mut |_| {}).unwrap();
    let nodata: Vec<[f64; 2]> = (0..ROWS)
        .flat_map(|r| (0..COLS).map(move |c| (c, r)))
        .filter(|&(c, r)| !valid[r * COLS + c])
        .map(|(c, r)| layout.cell_point(c, r))
        .collect();
    (p, nodata, ring_area)
}

#[test]
fn an_l_shaped_grid_with_a_lake_and_holes_keeps_its_outline_at_every_level() {
    let (p, nodata, ring_area) = holed_pyramid();
    assert_checks(&p, "holed grid");
    assert!(p.footprint.len() >= 3, "outer ring, lake, one-cell hole");
    for k in 0..p.levels.len() as u32 {
        let ids: Vec<u32> = p.level_triangles(k).collect();
        assert_eq!(ids.len() as u64, p.levels[k as usize].triangles);
        // No triangle of the finest level holds a no-data cell centre (coarse levels keep
        // a generalized outline that contains the footprint, issue 13).
        if k + 1 < p.levels.len() as u32 {
            continue;
        }
        for &t in &ids {
            let tri = corners(&p, t);
            for q in &nodata {
                assert!(
                    !in_closed_triangle(tri, Point::new(q[0], q[1])),
                    "level {k}: triangle {t} holds the no-data cell centre {q:?}"
                );
            }
        }
        // The level covers the footprint's area.
        let covered: f64 = ids.iter().map(|&t| area(corners(&p, t))).sum();
        assert!(
            (covered - ring_area).abs() <= 1e-9 * ring_area,
            "level {k}: {covered} of {ring_area}"
        );
    }
    // Coarse levels have fewer vertices than the finest.
    let v: Vec<u64> = p.levels.iter().map(|l| l.vertices).collect();
    assert!(v[0] < v[v.len() - 1], "{v:?}");
    // The coarsest level's outline is generalized: fewer vertices in all than the
    // footprint's rings have.
    let ring_vertices: usize = p.footprint.iter().map(|r| r.points.len()).sum();
    assert!(
        (v[0] as usize) < ring_vertices,
        "{v:?} against {ring_vertices}"
    );
}

#[test]
fn the_check_finds_a_level_that_does_not_cover_its_footprint() {
    let (mut p, _, _) = holed_pyramid();
    let last = p.levels.len() as u32 - 1;
    // A triangle of the finest level dropped leaves a gap.
    let t = p.level_triangles(last).last().unwrap() as usize;
    p.triangles[t].last_level = p.triangles[t].first_level.max(1) - 1;
    p.triangles[t].first_level = p.triangles[t].last_level;
    let v = check(&p);
    assert!(
        v.iter()
            .any(|v| v.message.contains("does not cover the footprint exactly")),
        "{v:#?}"
    );
    // A ring edge that is no constraint is found.
    let (mut p, _, _) = holed_pyramid();
    let r = &p.footprint[0];
    let (a, b) = (r.points[0], r.points[1]);
    p.edges
        .retain(|e| (e.a.min(e.b), e.a.max(e.b)) != (a.min(b), a.max(b)));
    let v = check(&p);
    assert!(
        v.iter().any(|v| v
            .message
            .contains("is not a real constraint edge of the level")),
        "{v:#?}"
    );
}

#[test]
fn without_a_footprint_the_same_points_cover_their_hull() {
    let (layout, valid, points) = holed_grid();
    let outline = grid_outline(&layout, &valid, &points).unwrap();
    let p = build(&outline.points, &options(Vec::new()), &mut |_| {}).unwrap();
    assert_checks(&p, "hull");
    assert!(p.footprint.is_empty());
}

#[test]
fn a_tiled_build_with_a_footprint_is_refused() {
    let (layout, valid, points) = holed_grid();
    let outline = grid_outline(&layout, &valid, &points).unwrap();
    let e = cdp_pyramid::build_tiled(
        outline.points,
        &options(outline.rings),
        cdp_pyramid::Tiling::new(16, 1),
        &mut |_| {},
    )
    .unwrap_err();
    assert!(e.to_string().contains("tiled build"), "{e}");
}

#[test]
fn a_breakline_over_the_lake_is_refused_naming_its_line_and_point() {
    let (layout, valid, points) = holed_grid();
    let outline = grid_outline(&layout, &valid, &points).unwrap();
    let [ax, ay] = layout.cell_point(16, 32);
    let [bx, by] = layout.cell_point(20, 33);
    let opts = BuildOptions {
        breaklines: vec![cdp_pyramid::breaklines::Line {
            id: 1,
            vertices: vec![[ax, ay, 90.0], [bx, by, 90.0]],
            closed: false,
            place: None,
        }],
        ..options(outline.rings)
    };
    let e = build(&outline.points, &opts, &mut |_| {}).unwrap_err();
    let e = e.to_string();
    assert!(
        e.contains("breakline line 0 (feature id 1), vertex 0")
            && e.contains(&format!("({ax}, {ay}) lies outside the surface")),
        "{e}"
    );
}

#[test]
fn the_area_outside_the_footprint_is_measured_per_level() {
    use cdp_pyramid::footprint::area::level_areas;
    let (p, _, ring_area) = holed_pyramid();
    let areas = level_areas(&p).unwrap();
    assert_eq!(areas.len(), p.levels.len());
    // No level leaves data uncovered; the coarse levels' outlines cover some no-data area,
    // less at each finer level, none at the finest.
    assert!(areas.iter().all(|a| a.uncovered <= 0.0), "{areas:?}");
    assert!(areas[0].outside > 0.0, "{areas:?}");
    assert!(
        areas.windows(2).all(|w| w[1].outside <= w[0].outside),
        "{areas:?}"
    );
    assert_eq!(areas.last().unwrap().outside, 0.0, "{areas:?}");
    // A finest-level triangle dropped leaves its area uncovered.
    let mut q = p.clone();
    let last = q.levels.len() as u32 - 1;
    let t = q.level_triangles(last).last().unwrap() as usize;
    let dropped = area(corners(&q, t as u32));
    q.triangles[t].last_level = q.triangles[t].first_level.max(1) - 1;
    q.triangles[t].first_level = q.triangles[t].last_level;
    let a = level_areas(&q).unwrap()[last as usize];
    assert_eq!(a.outside, 0.0);
    assert!(
        (a.uncovered - dropped).abs() <= 1e-6 * dropped,
        "{a:?} vs {dropped}"
    );
    // The same points built over their hull cover the lake and the missing quarter: measured
    // against the outline's rings, the outside area is the hull's less the footprint's.
    let (layout, valid, points) = holed_grid();
    let outline = grid_outline(&layout, &valid, &points).unwrap();
    let mut hull = build(&outline.points, &options(Vec::new()), &mut |_| {}).unwrap();
    hull.footprint = p.footprint.clone();
    assert_eq!(hull.points, p.points[..hull.points.len()].to_vec());
    let covered = common::level_area(&hull, 0);
    let a = level_areas(&hull).unwrap()[0];
    assert!(
        (a.outside - (covered - ring_area)).abs() <= 1e-6 * covered,
        "{a:?}, {covered} - {ring_area}"
    );
    assert!(
        a.outside > 0.1 * ring_area && a.uncovered.abs() <= 1e-6 * ring_area,
        "{a:?}"
    );
}
