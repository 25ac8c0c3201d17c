//! Our triangulations against spade's on inputs in general position, where the (C)DT is
//! unique, so the triangle sets must be equal exactly.
mod common;

use cdp_cdt::Cdt;
use common::*;
use spade::{ConstrainedDelaunayTriangulation, DelaunayTriangulation, Triangulation};

fn compare_dt(n: usize, seed: u64) {
    let pts = uniform(n, seed);
    let ours = Cdt::bulk(pts.clone()).unwrap();
    assert_valid(&ours, "bulk");
    let spade = DelaunayTriangulation::<spade::Point2<f64>>::bulk_load(to_spade(&pts)).unwrap();
    assert_eq!(
        our_triangles(&ours),
        spade_triangles(&spade, &pts),
        "bulk n={n} seed={seed}"
    );

    let mut inc = Cdt::new();
    for p in &pts {
        inc.insert(*p, 0.0, None).unwrap();
    }
    assert_valid(&inc, "incremental");
    assert_eq!(
        our_triangles(&inc),
        spade_triangles(&spade, &pts),
        "incremental n={n} seed={seed}"
    );
}

fn compare_cdt(n: usize, constraints: usize, seed: u64) {
    let pts = uniform(n, seed);
    let segs = noncrossing_segments(&pts, constraints, seed + 1000);
    let (ours, ids) = Cdt::bulk_with_constraints(pts.clone(), &segs).unwrap();
    assert_eq!(ids.len(), segs.len());
    assert_valid(&ours, "cdt bulk");
    let edges: Vec<[usize; 2]> = segs
        .iter()
        .map(|&(a, b)| [a as usize, b as usize])
        .collect();
    let spade = ConstrainedDelaunayTriangulation::<spade::Point2<f64>>::bulk_load_cdt(
        to_spade(&pts),
        edges,
    )
    .unwrap();
    assert_eq!(
        our_triangles(&ours),
        spade_triangles(&spade, &pts),
        "cdt n={n} seed={seed}"
    );
    let mut our_edges: Vec<(u32, u32)> = ours
        .constraint_edges()
        .map(|(a, b, _)| (a.0.min(b.0), a.0.max(b.0)))
        .collect();
    our_edges.sort();
    let mut want: Vec<(u32, u32)> = segs.iter().map(|&(a, b)| (a.min(b), a.max(b))).collect();
    want.sort();
    assert_eq!(our_edges, want);

    // The same constraints inserted into an incrementally built mesh, in reverse order.
    let mut inc = Cdt::new();
    for p in &pts {
        inc.insert(*p, 0.0, None).unwrap();
    }
    for &(a, b) in segs.iter().rev() {
        inc.insert_constraint(vid(a), vid(b)).unwrap();
    }
    assert_valid(&inc, "cdt incremental");
    assert_eq!(our_triangles(&inc), our_triangles(&ours));

    // Removing every constraint gives back the unconstrained Delaunay triangulation.
    let all: Vec<_> = inc.constraints().map(|(c, _, _)| c).collect();
    for c in all {
        inc.remove_constraint(c).unwrap();
    }
    assert_valid(&inc, "after removals");
    let dt = DelaunayTriangulation::<spade::Point2<f64>>::bulk_load(to_spade(&pts)).unwrap();
    assert_eq!(our_triangles(&inc), spade_triangles(&dt, &pts));
}

#[test]
fn dt_equals_spade_small_to_large() {
    for (n, seeds) in [(100, 20), (1000, 5), (10_000, 2), (100_000, 1)] {
        for s in 0..seeds {
            compare_dt(n, s);
        }
    }
}

#[test]
fn cdt_equals_spade_small_to_large() {
    for (n, c, seeds) in [
        (100, 20, 20),
        (1000, 100, 5),
        (10_000, 1000, 2),
        (100_000, 5000, 1),
    ] {
        for s in 0..seeds {
            compare_cdt(n, c, s);
        }
    }
}

#[test]
fn degenerate_inputs_pass_the_check() {
    // Grid: all cells cocircular; the DT is not unique, the check must pass.
    let g = grid(60, 40);
    let cdt = Cdt::bulk(g.clone()).unwrap();
    assert_valid(&cdt, "grid bulk");
    assert_eq!(cdt.num_triangles(), 2 * 59 * 39);
    // Grid inserted in row order, in reverse and shuffled.
    let mut orders = vec![g.clone(), g.iter().rev().copied().collect()];
    let mut shuffled = g.clone();
    let mut r = rng(7);
    use rand::seq::SliceRandom;
    shuffled.shuffle(&mut r);
    orders.push(shuffled);
    for pts in orders {
        let mut inc = Cdt::new();
        for p in &pts {
            inc.insert(*p, 0.0, None).unwrap();
        }
        assert_valid(&inc, "grid incremental");
        assert_eq!(inc.num_triangles(), 2 * 59 * 39);
    }
    // Duplicates: kept once.
    let mut dup = uniform(500, 3);
    dup.extend_from_slice(&dup.clone()[..200]);
    let cdt = Cdt::bulk(dup).unwrap();
    assert_valid(&cdt, "duplicates");
    assert_eq!(cdt.num_vertices(), 500);
    // Collinear rows then one point off the line.
    let mut line: Vec<cdp_cdt::Point> = (0..50)
        .map(|i| cdp_cdt::Point::new(i as f64, 2.0 * i as f64))
        .collect();
    assert_eq!(
        Cdt::bulk(line.clone()).unwrap_err(),
        cdp_cdt::CdtError::Degenerate
    );
    let mut inc = Cdt::new();
    for p in &line {
        inc.insert(*p, 0.0, None).unwrap();
    }
    assert_eq!(inc.num_triangles(), 0);
    inc.insert(cdp_cdt::Point::new(10.0, 0.0), 0.0, None)
        .unwrap();
    assert_valid(&inc, "fan");
    assert_eq!(inc.num_triangles(), 49);
    line.push(cdp_cdt::Point::new(10.0, 0.0));
    assert_valid(&Cdt::bulk(line).unwrap(), "bulk fan");
    // A circle: every point cocircular.
    let circle: Vec<_> = (0..400)
        .map(|i| {
            let a = i as f64 * std::f64::consts::TAU / 400.0;
            cdp_cdt::Point::new(a.cos(), a.sin())
        })
        .collect();
    assert_valid(&Cdt::bulk(circle).unwrap(), "circle");
}

#[test]
fn grid_with_constraints_passes_the_check() {
    let g = grid(40, 40);
    let mut cdt = Cdt::bulk(g).unwrap();
    // Diagonals, a long horizontal line through many vertices, knight moves.
    let at = |i: u32, j: u32| vid(j * 40 + i);
    cdt.insert_constraint(at(0, 0), at(39, 39)).unwrap();
    cdt.insert_constraint(at(0, 20), at(39, 20)).unwrap();
    cdt.insert_constraint(at(1, 0), at(3, 1)).unwrap();
    cdt.insert_constraint(at(30, 2), at(37, 5)).unwrap();
    assert_valid(&cdt, "grid constraints");
    let err = cdt.insert_constraint(at(0, 39), at(39, 0)).unwrap_err();
    assert!(
        matches!(err, cdp_cdt::CdtError::ConstraintCrossing { .. }),
        "{err}"
    );
}
