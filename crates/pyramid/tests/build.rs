//! The pyramid built from synthetic and real inputs passes its check.
mod common;

use cdp_pyramid::{build, check, BuildOptions, LevelSpec};
use common::{assert_checks, breaklines_of, data};
use rand::{Rng, SeedableRng};

fn opts(levels: &str) -> BuildOptions {
    BuildOptions {
        levels: levels.parse::<LevelSpec>().unwrap(),
        ..Default::default()
    }
}

#[test]
fn jacksboro_levels_pass_the_check() {
    let cloud = cdp_io::read_points(&data("jacksboro.tif"), &Default::default()).unwrap();
    let t = std::time::Instant::now();
    let p = build(&cloud.points, &opts("5%,2%,1%,0.5%,0.2%,0.1%"), &mut |_| {}).unwrap();
    eprintln!("build {:?}", t.elapsed());
    for (i, l) in p.levels.iter().enumerate() {
        eprintln!(
            "level {i}: eps {:.3} vertices {} triangles {} max {:.3} rmse {:.3}",
            l.epsilon, l.vertices, l.triangles, l.max_error, l.rmse
        );
    }
    eprintln!("records {} links {}", p.triangles.len(), p.links.len());
    let t = std::time::Instant::now();
    assert_checks(&p, "jacksboro");
    eprintln!("check {:?}", t.elapsed());
}

#[test]
fn grid_raster_path_passes_the_check_and_matches_buckets() {
    let cloud = cdp_io::read_points(&data("jacksboro.tif"), &Default::default()).unwrap();
    let mut o = opts("5%,2%,1%,0.5%,0.2%,0.1%");
    o.grid = cloud.grid;
    assert!(o.grid.is_some());
    let t = std::time::Instant::now();
    let p = build(&cloud.points, &o, &mut |_| {}).unwrap();
    eprintln!("raster build {:?}", t.elapsed());
    assert_checks(&p, "jacksboro raster");
    let b = build(&cloud.points, &opts("5%,2%,1%,0.5%,0.2%,0.1%"), &mut |_| {}).unwrap();
    for (r, l) in p.levels.iter().zip(&b.levels) {
        eprintln!("raster {} buckets {}", r.vertices, l.vertices);
        let d = (r.vertices as f64 - l.vertices as f64).abs() / l.vertices as f64;
        assert!(d < 0.01, "raster and bucket paths differ by {d}");
        assert!((r.rmse - l.rmse).abs() < 0.05 * l.rmse.max(1e-9));
    }
}

/// The raster path with breaklines: their vertices are points that are not grid nodes, in
/// buckets next to the rasterized nodes (a build of this once indexed empty buckets).
#[test]
fn grid_with_breaklines_passes_the_check() {
    let cloud = cdp_io::read_points(&data("valley.tif"), &Default::default()).unwrap();
    let mut o = opts("5%,2%,1%,0.5%,0.2%,0.1%");
    o.grid = cloud.grid;
    assert!(o.grid.is_some());
    o.breaklines = breaklines_of("valley-breaklines.geojson");
    let p = build(&cloud.points, &o, &mut |_| {}).unwrap();
    assert!(
        p.points.len() > cloud.points.len(),
        "breakline vertices were added"
    );
    assert!(p
        .edges
        .iter()
        .any(|e| e.kind == cdp_pyramid::EdgeKind::Real));
    assert_checks(&p, "valley raster with breaklines");
}

/// jacksboro with its streams on the raster path, levels 5%..0.1%: a triangle whose
/// candidate (a grid node on its constraint edge in pixel space) was inserted into the
/// neighbour by exact location once lived on without a heap entry, and level 2 was sealed
/// with a node of error 10.3 above ε 8.4.
#[test]
fn jacksboro_grid_with_streams_passes_the_check() {
    let cloud = cdp_io::read_points(&data("jacksboro.tif"), &Default::default()).unwrap();
    let mut o = opts("5%,2%,1%,0.5%,0.2%,0.1%");
    o.grid = cloud.grid;
    o.breaklines = breaklines_of("jacksboro-streams.geojson");
    let p = build(&cloud.points, &o, &mut |_| {}).unwrap();
    // The check recomputes E and the RMSE of every level and compares them with these.
    assert_checks(&p, "jacksboro raster with streams");
}

#[test]
fn scattered_points_pass_the_check() {
    let pts = common::scattered(20_000, 5);
    let p = build(&pts, &opts("20,10,5,2,1"), &mut |_| {}).unwrap();
    assert_checks(&p, "scattered");
    assert!(p.levels.windows(2).all(|w| w[0].vertices < w[1].vertices));
}

/// A synthetic valley: a V-shaped channel along a meandering line that the grid cannot
/// resolve, given as a 3D breakline, and a closed ring.
fn valley() -> (Vec<[f64; 3]>, Vec<cdp_pyramid::breaklines::Line>) {
    let (pts, river) = common::channel();
    let ring: Vec<[f64; 3]> = (0..40)
        .map(|k| {
            let a = k as f64 * std::f64::consts::TAU / 40.0;
            [20.0 + 6.3 * a.cos(), 85.0 + 6.3 * a.sin(), f64::NAN]
        })
        .collect();
    let lines = vec![
        cdp_pyramid::breaklines::Line {
            id: 1,
            vertices: river,
            closed: false,
            place: None,
        },
        cdp_pyramid::breaklines::Line {
            id: 2,
            vertices: ring,
            closed: true,
            place: None,
        },
    ];
    (pts, lines)
}

#[test]
fn breaklines_enter_every_level_and_pass_the_check() {
    let (pts, lines) = valley();
    let mut o = opts("5%,2%,1%,0.5%");
    o.breaklines = lines;
    let p = build(&pts, &o, &mut |_| {}).unwrap();
    assert_checks(&p, "valley with breaklines");
    assert_eq!(p.segments.len(), 200 + 40);
    assert!(p.levels.last().unwrap().real_constraints > 0);
    // The river is higher than its surroundings in nothing: its vertices are points of S.
    assert_eq!(p.points.len(), pts.len() + 201 + 40);
}

#[test]
fn generalized_constraints_at_coarse_levels_pass_the_check() {
    let (pts, lines) = valley();
    let mut o = opts("10%,5%,2%,1%,0.5%");
    o.breaklines = lines;
    let with = build(&pts, &o, &mut |_| {}).unwrap();
    assert_checks(&with, "generalization on");
    let g: Vec<u64> = with
        .levels
        .iter()
        .map(|l| l.generalized_constraints)
        .collect();
    eprintln!(
        "generalized per level {g:?}; real {:?}",
        with.levels
            .iter()
            .map(|l| l.real_constraints)
            .collect::<Vec<_>>()
    );
    assert!(g[0] > 0, "coarse levels get generalized edges: {g:?}");
    o.generalize.enabled = false;
    let without = build(&pts, &o, &mut |_| {}).unwrap();
    assert_checks(&without, "generalization off");
    assert!(without
        .levels
        .iter()
        .all(|l| l.generalized_constraints == 0));
}

#[test]
fn height_by_descent_agrees_with_direct_location() {
    let cloud = cdp_io::read_points(&data("valley.tif"), &Default::default()).unwrap();
    let p = build(&cloud.points, &opts("5%,2%,1%,0.5%"), &mut |_| {}).unwrap();
    let index = cdp_pyramid::Index::new(&p);
    let b = p.bounds;
    let mut r = rand_chacha::ChaCha8Rng::seed_from_u64(9);
    for _ in 0..2000 {
        let (x, y) = (
            b.min_x + r.gen::<f64>() * (b.max_x - b.min_x),
            b.min_y + r.gen::<f64>() * (b.max_y - b.min_y),
        );
        for k in 0..p.levels.len() as u32 {
            let d = index.height(k, x, y, true).expect("inside");
            let l = index.height(k, x, y, false).expect("inside");
            assert!(
                (d - l).abs() <= 1e-9 * d.abs().max(1.0),
                "level {k} at ({x}, {y}): descent {d}, direct {l}"
            );
            // A triangle containing the point either way (on shared edges they may differ).
            let (td, tl) = (
                index.descend(k, x, y).unwrap(),
                index.locate(k, x, y).unwrap(),
            );
            let t = &p.triangles[td as usize];
            assert!(
                t.first_level <= k
                    && k <= t.last_level
                    && p.triangles[tl as usize].first_level <= k
            );
        }
    }
    // Window: brute force over the level's triangles.
    for k in 0..p.levels.len() as u32 {
        let bb = [
            b.min_x + 300.0,
            b.min_y + 500.0,
            b.min_x + 900.0,
            b.min_y + 800.0,
        ];
        let got = index.window(k, bb);
        assert!(!got.is_empty());
        for t in p.level_triangles(k) {
            let c = p.triangles[t as usize]
                .v
                .map(|v| cdp_cdt::Point::new(p.points[v as usize].x, p.points[v as usize].y));
            assert_eq!(
                got.binary_search(&t).is_ok(),
                cdp_pyramid::geom::triangle_meets_box(c, bb)
            );
        }
    }
}

/// Golden figures on the sample DEM (levels 5%..0.1% of the z range, grid path): exact
/// counts, RMSE within 1e-6. A change here is a change of the algorithm: say why in the
/// commit.
#[test]
fn golden_jacksboro() {
    let cloud = cdp_io::read_points(&data("jacksboro.tif"), &Default::default()).unwrap();
    let mut o = opts("5%,2%,1%,0.5%,0.2%,0.1%");
    o.grid = cloud.grid;
    let p = build(&cloud.points, &o, &mut |_| {}).unwrap();
    let vertices: Vec<u64> = p.levels.iter().map(|l| l.vertices).collect();
    let triangles: Vec<u64> = p.levels.iter().map(|l| l.triangles).collect();
    assert_eq!(vertices, [4303, 15390, 35596, 67606, 105261, 124344]);
    assert_eq!(triangles, [8470, 30482, 70685, 134442, 209435, 247400]);
    assert_eq!((p.triangles.len(), p.links.len()), (419955, 686023));
    let rmse = [
        13.663327782827782,
        6.101617103430031,
        3.224277453421317,
        1.51879539797541,
        0.4693035159412888,
        0.1296123757727541,
    ];
    for (l, r) in p.levels.iter().zip(rmse) {
        assert!((l.rmse - r).abs() < 1e-6, "rmse {} vs {r}", l.rmse);
        assert!(l.max_error <= l.epsilon);
    }
}

/// `tighten` applied to every level of a copy of `p` makes the check fail, and only with
/// violations saying `needle`.
fn assert_tightened_fails(
    p: &cdp_pyramid::Pyramid,
    tighten: impl Fn(&mut cdp_pyramid::LevelInfo),
    needle: &str,
    what: &str,
) {
    let mut strict = p.clone();
    strict.levels.iter_mut().for_each(tighten);
    let v = check(&strict);
    assert!(
        !v.is_empty() && v.iter().all(|v| v.message.contains(needle)),
        "{what}: {v:#?}"
    );
}

/// The largest error of `positions` (x, y, z) at each level of `p`, as a fraction of the
/// level's ε.
fn worst_errors(p: &cdp_pyramid::Pyramid, positions: &[[f64; 3]]) -> Vec<f64> {
    let index = cdp_pyramid::query::Index::new(p);
    p.levels
        .iter()
        .enumerate()
        .map(|(k, l)| {
            positions
                .iter()
                .map(|q| {
                    let h = index.height(k as u32, q[0], q[1], false).expect("inside");
                    (h - q[2]).abs() / l.epsilon
                })
                .fold(0.0, f64::max)
        })
        .collect()
}

/// The largest error of a breakline vertex at each level, as a fraction of the level's ε.
fn line_vertex_errors(p: &cdp_pyramid::Pyramid) -> Vec<f64> {
    let mut on_line: Vec<u32> = p.segments.iter().flat_map(|s| [s.a, s.b]).collect();
    on_line.sort_unstable();
    on_line.dedup();
    let positions: Vec<[f64; 3]> = on_line
        .iter()
        .map(|&v| {
            let q = p.points[v as usize];
            [q.x, q.y, q.z]
        })
        .collect();
    worst_errors(p, &positions)
}

/// The two valleys with their breaklines: the sample on the raster path (its lines' vertices
/// are grid nodes or points in buckets) and the synthetic one on the bucket path. In both,
/// line 0 is a river (drawn downstream, falling at every step).
#[allow(clippy::type_complexity)]
fn valleys() -> Vec<(
    &'static str,
    Vec<[f64; 3]>,
    Option<cdp_pyramid::GridLayout>,
    Vec<cdp_pyramid::breaklines::Line>,
)> {
    let cloud = cdp_io::read_points(&data("valley.tif"), &Default::default()).unwrap();
    let (pts, lines) = valley();
    vec![
        (
            "valley.tif",
            cloud.points.clone(),
            cloud.grid,
            breaklines_of("valley-breaklines.geojson"),
        ),
        ("synthetic valley", pts, None, lines),
    ]
}

/// With a line tolerance f, every level keeps every breakline vertex within f ε of its
/// surface — on the raster path (the valley sample: its lines' vertices are grid nodes or
/// points in buckets) and on the bucket path (the synthetic valley) — and the pyramid
/// check passes. With f = 1 they are held to ε only, and some are further than f ε.
#[test]
fn line_tolerance_keeps_breakline_vertices_close_at_every_level() {
    for (what, points, grid, lines) in valleys() {
        let mut o = opts("5%,2%,1%,0.5%");
        o.grid = grid;
        o.breaklines = lines;
        o.line_tolerance = 0.4;
        // The line tolerance alone (the river rule has its own test).
        o.river_tolerance = 1.0;
        let p = build(&points, &o, &mut |_| {}).unwrap();
        assert_checks(&p, what);
        let worst = line_vertex_errors(&p);
        eprintln!("{what}: line vertex errors / ε at 0.4: {worst:?}");
        assert!(worst.iter().all(|&e| e <= 0.4 + 1e-9), "{what}: {worst:?}");
        assert!(p.levels.iter().all(|l| l.line_tolerance == 0.4));
        // The check holds each level to its stored line tolerance.
        assert_tightened_fails(
            &p,
            |l| l.line_tolerance = 0.1,
            "breakline vertices are further than 0.1 × ε",
            what,
        );
        o.line_tolerance = 1.0;
        let plain = build(&points, &o, &mut |_| {}).unwrap();
        let worst = line_vertex_errors(&plain);
        eprintln!("{what}: line vertex errors / ε at 1: {worst:?}");
        assert!(worst.iter().all(|&e| e <= 1.0 + 1e-9));
        assert!(worst.iter().any(|&e| e > 0.4), "{what}: {worst:?}");
    }
}

/// The river rule: the vertices of a line drawn downstream whose own heights fall at every
/// level's threshold (the valley sample's river, the synthetic valley's) stay within the
/// river tolerance of every level, the check says so, and holds a tighter stored
/// tolerance against the build.
#[test]
fn river_vertices_stay_within_the_river_tolerance() {
    for (what, points, grid, lines) in valleys() {
        let mut o = opts("5%,2%,1%,0.5%");
        o.grid = grid;
        o.breaklines = lines.clone();
        o.river_tolerance = 0.1;
        let p = build(&points, &o, &mut |_| {}).unwrap();
        assert_checks(&p, what);
        assert!(p.levels.iter().all(|l| l.river_tolerance == 0.1));
        let worst = worst_errors(&p, &lines[0].vertices);
        eprintln!("{what}: river vertex errors / ε: {worst:?}");
        assert!(worst.iter().all(|&e| e <= 0.1 + 1e-9), "{what}: {worst:?}");
        assert_tightened_fails(
            &p,
            |l| l.river_tolerance = 0.01,
            "vertices of rivers are further than 0.01 × ε",
            what,
        );
    }
}

/// The tolerances are build options of their own: without generalization the line
/// tolerance still holds every breakline vertex, and at line tolerance 1 (the paper's
/// method alone) the river rule still holds the river's vertices (it used to be stored
/// but not applied there, and the check failed).
#[test]
fn the_tolerances_act_without_generalization_and_at_line_tolerance_one() {
    for (what, points, grid, lines) in valleys() {
        let mut o = opts("5%,2%,1%,0.5%");
        o.grid = grid;
        o.breaklines = lines.clone();
        o.generalize.enabled = false;
        o.line_tolerance = 0.4;
        o.river_tolerance = 1.0;
        let p = build(&points, &o, &mut |_| {}).unwrap();
        assert_checks(&p, what);
        assert!(p.levels.iter().all(|l| l.generalized_constraints == 0));
        let worst = line_vertex_errors(&p);
        assert!(worst.iter().all(|&e| e <= 0.4 + 1e-9), "{what}: {worst:?}");
        assert!(p.levels.iter().all(|l| l.line_tolerance == 0.4));

        o.generalize.enabled = true;
        o.line_tolerance = 1.0;
        o.river_tolerance = 0.1;
        let p = build(&points, &o, &mut |_| {}).unwrap();
        assert_checks(&p, what);
        assert!(p.levels.iter().all(|l| l.river_tolerance == 0.1));
        let worst = worst_errors(&p, &lines[0].vertices);
        assert!(worst.iter().all(|&e| e <= 0.1 + 1e-9), "{what}: {worst:?}");
    }
}
