//! Breaklines: preparation errors, splitting, real and generalized constraints, and the
//! pyramid check on all of them.
mod common;

use cdp_pyramid::breaklines::{prepare, BreaklineError, BreaklineOptions, Line};
use cdp_pyramid::{build, check, BuildOptions, EdgeKind, LevelSpec};
use common::assert_checks;

/// A 41 x 41 grid of unit cells with a gentle surface plus bumps.
fn grid() -> Vec<[f64; 3]> {
    let mut pts = Vec::new();
    for j in 0..41 {
        for i in 0..41 {
            let (x, y) = (i as f64, j as f64);
            pts.push([
                x,
                y,
                10.0 + 0.1 * x + 2.0 * (x / 5.0).sin() * (y / 7.0).cos(),
            ]);
        }
    }
    pts
}

fn line(id: i64, v: &[(f64, f64)], closed: bool) -> Line {
    Line {
        id,
        vertices: v.iter().map(|&(x, y)| [x, y, f64::NAN]).collect(),
        closed,
        place: None,
    }
}

fn opts() -> BreaklineOptions {
    BreaklineOptions::default()
}

fn build_with(lines: Vec<Line>, levels: &str) -> cdp_pyramid::Pyramid {
    let o = BuildOptions {
        levels: levels.parse::<LevelSpec>().unwrap(),
        breaklines: lines,
        ..Default::default()
    };
    let p = build(&grid(), &o, &mut |_| {}).unwrap();
    assert_checks(&p, levels);
    p
}

#[test]
fn crossing_lines_are_refused_with_the_crossing_point() {
    let a = line(7, &[(2.5, 2.5), (30.5, 30.5)], false);
    let b = line(9, &[(2.5, 30.5), (30.5, 2.5)], false);
    let err = prepare(&grid(), &[a.clone(), b.clone()], &opts()).unwrap_err();
    match &err {
        BreaklineError::Crossing { a, b, x, y, .. } => {
            assert_eq!((a.id, b.id), (7, 9));
            assert!((x - 16.5).abs() < 1e-9 && (y - 16.5).abs() < 1e-9);
        }
        e => panic!("expected a crossing, got {e}"),
    }
    assert!(
        err.to_string().contains("feature id 7") && err.to_string().contains("16.5"),
        "{err}"
    );
    // With --split-crossings: one new vertex on both lines, z from the first.
    let split = BreaklineOptions {
        split_crossings: true,
        ..opts()
    };
    let p = prepare(&grid(), &[a.clone(), b.clone()], &split).unwrap();
    assert_eq!(p.report.crossings.len(), 1);
    // Both diagonals also run through grid nodes (y = x, x + y = 33), which split them.
    assert_eq!(p.segments.len(), 2 * 28 + 2 * 2);
    let x = p.points.len() as u32 - 1;
    assert_eq!(
        p.segments.iter().filter(|s| s.a == x || s.b == x).count(),
        4
    );
    let o = BuildOptions {
        levels: "2,1,0.5".parse().unwrap(),
        breaklines: vec![a, b],
        breakline_options: split,
        ..Default::default()
    };
    let pyr = build(&grid(), &o, &mut |_| {}).unwrap();
    assert!(check(&pyr).is_empty());
}

#[test]
fn self_crossing_zero_length_outside_and_nan_are_refused() {
    let zigzag = line(
        1,
        &[(2.5, 2.5), (20.5, 20.5), (20.5, 2.5), (2.5, 20.5)],
        false,
    );
    assert!(matches!(
        prepare(&grid(), &[zigzag], &opts()),
        Err(BreaklineError::Crossing { .. })
    ));
    let zero = line(2, &[(2.5, 2.5), (2.5, 2.5), (5.5, 5.5)], false);
    match prepare(&grid(), &[zero], &opts()) {
        Err(BreaklineError::ZeroLength(at)) => assert_eq!((at.id, at.vertex), (2, 0)),
        r => panic!("{r:?}"),
    }
    let outside = line(3, &[(2.5, 2.5), (45.0, 5.0)], false);
    match prepare(&grid(), &[outside], &opts()) {
        Err(e @ BreaklineError::Outside { .. }) => {
            assert!(e.to_string().contains("vertex 1"), "{e}")
        }
        r => panic!("{r:?}"),
    }
    let nan = Line {
        id: 4,
        vertices: vec![[1.0, 1.0, 0.0], [f64::NAN, 2.0, 0.0]],
        closed: false,
        place: None,
    };
    assert!(matches!(
        prepare(&grid(), &[nan], &opts()),
        Err(BreaklineError::NonFinite(_))
    ));
    let overlap = vec![
        line(5, &[(2.5, 2.5), (10.5, 2.5)], false),
        line(6, &[(5.5, 2.5), (15.5, 2.5)], false),
    ];
    assert!(matches!(
        prepare(&grid(), &overlap, &opts()),
        Err(BreaklineError::Overlap { .. })
    ));
}

#[test]
fn touching_closed_and_collinear_lines_build_and_check() {
    // Two lines meeting at a shared end (a confluence), a T-junction (an end on the other's
    // interior splits it), a closed ring, and a line through grid nodes (collinear points).
    let lines = vec![
        line(1, &[(3.5, 3.5), (10.5, 12.5), (20.5, 15.5)], false),
        line(2, &[(30.5, 4.5), (20.5, 15.5)], false),
        line(3, &[(15.5, 30.5), (15.5, 18.0)], false),
        line(4, &[(8.0, 18.0), (22.0, 18.0)], false),
        line(
            5,
            &[(30.0, 30.0), (35.0, 30.0), (35.0, 35.0), (30.0, 35.0)],
            true,
        ),
        line(6, &[(2.0, 36.0), (12.0, 36.0)], false),
    ];
    let prep = prepare(&grid(), &lines, &opts()).unwrap();
    // The T: line 4 is split at (15.5, 18.0); line 6 runs through grid nodes 3..11 on y = 36.
    assert!(prep.report.split_at_points >= 10, "{:?}", prep.report);
    let p = build_with(lines, "2,1,0.5,0.2");
    let finest = p.levels.len() as u32 - 1;
    let real: Vec<_> = p
        .edges
        .iter()
        .filter(|e| e.kind == EdgeKind::Real && e.last_level == finest)
        .collect();
    assert!(!real.is_empty());
}

#[test]
fn breaklines_through_data_points_split_there() {
    // A segment from (1, 5) to (9, 5) passes through the grid nodes (2, 5) ... (8, 5).
    let p = prepare(
        &grid(),
        &[line(1, &[(1.0, 5.0), (9.0, 5.0)], false)],
        &opts(),
    )
    .unwrap();
    assert_eq!(p.segments.len(), 8);
    assert_eq!(p.report.added_points, 0);
    assert_eq!(p.report.shared_points, 2);
    build_with(vec![line(1, &[(1.0, 5.0), (9.0, 5.0)], false)], "1,0.5");
}

#[test]
fn generalized_and_crossing_real_lines_pass_the_check() {
    // A wiggly line gets generalized at the coarse level; a second line crossing the chord
    // between two of its vertices (but not the line itself) enters at a finer level and must
    // remove the generalized edge in its way. The check passes at every level either way.
    let wiggle: Vec<(f64, f64)> = (0..=60)
        .map(|k| {
            let x = 2.0 + k as f64 * 0.6;
            (x + 0.013, 20.0 + 1.5 * (x / 2.0).sin() + 0.017)
        })
        .collect();
    let across = line(2, &[(20.3, 10.2), (20.31, 30.3)], false);
    let lines = vec![line(1, &wiggle, false), across];
    let o = BuildOptions {
        levels: "3,2,1,0.5,0.2,0.05".parse().unwrap(),
        breaklines: lines.clone(),
        breakline_options: BreaklineOptions {
            split_crossings: true,
            ..opts()
        },
        ..Default::default()
    };
    let p = build(&grid(), &o, &mut |_| {}).unwrap();
    assert_checks(&p, "a wiggle and a line across");
    let gen: Vec<_> = p
        .edges
        .iter()
        .filter(|e| e.kind == EdgeKind::Generalized)
        .collect();
    assert!(!gen.is_empty(), "the wiggle is generalized somewhere");
}

#[test]
fn two_d_breakline_vertices_between_data_points_take_the_surface_height_not_zero() {
    // Regression: the interpolating surface was built without the points' heights.
    let a = line(3, &[(2.5, 2.5), (30.5, 12.5)], false);
    let p = prepare(&grid(), &[a], &opts()).unwrap();
    let data = grid().len();
    assert_eq!(p.report.interpolated_z, 2);
    for q in &p.points[data..] {
        // Between the four grid nodes around it, bilinear-ish: within the nodes' range.
        let (i, j) = (q[0].floor() as usize, q[1].floor() as usize);
        let z: Vec<f64> = [(i, j), (i + 1, j), (i, j + 1), (i + 1, j + 1)]
            .iter()
            .map(|&(c, r)| grid()[r * 41 + c][2])
            .collect();
        let (lo, hi) = (
            z.iter().cloned().fold(f64::INFINITY, f64::min),
            z.iter().cloned().fold(f64::NEG_INFINITY, f64::max),
        );
        assert!(lo <= q[2] && q[2] <= hi, "{q:?} not within {lo}..{hi}");
    }
}
