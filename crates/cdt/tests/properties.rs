//! Property tests: after any sequence of point insertions, constraint insertions and
//! removals, the check passes and every change report is exact.
mod common;

use std::collections::HashMap;

use cdp_cdt::{Cdt, CdtError, ConstraintId, Point, TriangleId, VertexId};
use common::*;
use proptest::prelude::*;

#[derive(Clone, Debug)]
enum Op {
    Point(i32, i32),
    Constraint(usize, usize),
    Split(usize, usize),
    Remove(usize),
}

fn op() -> impl Strategy<Value = Op> {
    // Coordinates on a small lattice: collinear and cocircular cases are frequent.
    prop_oneof![
        5 => (0..24i32, 0..24i32).prop_map(|(x, y)| Op::Point(x, y)),
        2 => (any::<usize>(), any::<usize>()).prop_map(|(a, b)| Op::Constraint(a, b)),
        1 => (any::<usize>(), any::<usize>()).prop_map(|(a, b)| Op::Split(a, b)),
        1 => any::<usize>().prop_map(Op::Remove),
    ]
}

/// The ops of a case as proptest prints it (`[Point(0, 0), Split(1, 2), Remove(3)]`), so that a
/// shrunk failure can be pasted into `tests/regressions/` as a regression test. Refuses text it
/// does not read back exactly.
fn ops(printed: &str) -> Vec<Op> {
    let printed = printed.split_whitespace().collect::<Vec<_>>().join(" ");
    let inner = printed.trim_start_matches('[').trim_end_matches(']');
    let out: Vec<Op> = inner
        .split_terminator(')')
        .map(|item| {
            let item = item.trim_start_matches(',').trim();
            let (name, args) = item.split_once('(').expect("an op is Name(args)");
            let n: Vec<usize> = args
                .split(',')
                .map(|a| a.trim().parse().expect("an op's arguments are numbers"))
                .collect();
            match (name, n.as_slice()) {
                ("Point", &[x, y]) => Op::Point(x as i32, y as i32),
                ("Constraint", &[a, b]) => Op::Constraint(a, b),
                ("Split", &[a, b]) => Op::Split(a, b),
                ("Remove", &[k]) => Op::Remove(k),
                _ => panic!("not an op: {item}"),
            }
        })
        .collect();
    assert_eq!(format!("{out:?}"), printed, "ops read back differently");
    out
}

/// Runs the case `tests/regressions/{name}.txt` (see [`ops`]).
fn replay(name: &str, scale: f64, shift: f64) {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/regressions")
        .join(format!("{name}.txt"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    run(&ops(&text), scale, shift);
}

fn snapshot(cdt: &Cdt) -> HashMap<TriangleId, [VertexId; 3]> {
    cdt.triangles().collect()
}

/// The report names exactly the difference between the two snapshots.
fn assert_report_exact(before: &HashMap<TriangleId, [VertexId; 3]>, cdt: &Cdt, what: &str) {
    let after = snapshot(cdt);
    let r = cdt.last_change();
    for t in &r.destroyed {
        assert!(
            before.contains_key(t),
            "{what}: destroyed {t} did not exist"
        );
        assert!(!after.contains_key(t), "{what}: destroyed {t} still lives");
    }
    for t in &r.created {
        assert!(
            !before.contains_key(t),
            "{what}: created {t} existed before (id reused)"
        );
        assert!(after.contains_key(t), "{what}: created {t} does not exist");
    }
    for (t, v) in before {
        if !r.destroyed.contains(t) {
            assert_eq!(after.get(t), Some(v), "{what}: untouched {t} changed");
        }
    }
    for t in after.keys() {
        assert!(
            before.contains_key(t) || r.created.contains(t),
            "{what}: {t} appeared unreported"
        );
    }
    let mut d = r.destroyed.clone();
    d.sort();
    d.dedup();
    assert_eq!(
        d.len(),
        r.destroyed.len(),
        "{what}: duplicate ids in destroyed"
    );
}

fn run(ops: &[Op], scale: f64, shift: f64) {
    let mut cdt = Cdt::new();
    let mut verts: Vec<VertexId> = Vec::new();
    let mut cons: Vec<ConstraintId> = Vec::new();
    for (i, op) in ops.iter().enumerate() {
        let before = snapshot(&cdt);
        let what = format!("op {i} {op:?}");
        match *op {
            Op::Point(x, y) => {
                let p = Point::new(x as f64 * scale + shift, y as f64 * scale + shift);
                let ins = cdt.insert(p, 0.0, None).unwrap();
                if ins.existed {
                    assert!(ins.change.created.is_empty() && ins.change.destroyed.is_empty());
                }
                let v = ins.vertex;
                if !verts.contains(&v) {
                    verts.push(v);
                }
            }
            Op::Constraint(a, b) | Op::Split(a, b) => {
                let in_mesh: Vec<VertexId> = verts
                    .iter()
                    .copied()
                    .filter(|&v| cdt.is_in_mesh(v))
                    .collect();
                if in_mesh.len() < 2 {
                    continue;
                }
                let (a, b) = (in_mesh[a % in_mesh.len()], in_mesh[b % in_mesh.len()]);
                let splitting = matches!(op, Op::Split(..));
                let asked = cdt.can_insert_constraint(a, b);
                if splitting {
                    match cdt.insert_constraint_splitting(a, b) {
                        Ok((c, _, made)) => {
                            cons.push(c);
                            verts.extend(made);
                        }
                        Err(e) => assert!(
                            matches!(
                                e,
                                CdtError::ZeroLengthConstraint(_)
                                    | CdtError::ConstraintOverlap { .. }
                            ),
                            "{what}: {e}"
                        ),
                    }
                    assert_valid(&cdt, &what);
                    continue; // the combined report spans several operations
                }
                match cdt.insert_constraint(a, b) {
                    Ok((c, _)) => {
                        assert!(
                            asked.is_ok(),
                            "{what}: can_insert said {asked:?} but insert succeeded"
                        );
                        cons.push(c);
                    }
                    Err(e) => {
                        assert_eq!(asked, Err(e.clone()), "{what}: can_insert disagrees");
                        assert_eq!(
                            snapshot(&cdt),
                            before,
                            "{what}: refused insert changed the mesh"
                        );
                        assert_valid(&cdt, &what);
                        continue;
                    }
                }
            }
            Op::Remove(k) => {
                let alive: Vec<ConstraintId> = cdt.constraints().map(|(c, _, _)| c).collect();
                if alive.is_empty() {
                    continue;
                }
                cdt.remove_constraint(alive[k % alive.len()]).unwrap();
            }
        }
        assert_valid(&cdt, &what);
        assert_report_exact(&before, &cdt, &what);
    }
    let _ = cons;
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]
    #[test]
    fn any_sequence_keeps_a_valid_cdt_with_exact_reports(ops in prop::collection::vec(op(), 1..120)) {
        run(&ops, 1.0, 0.0);
    }

    #[test]
    fn any_sequence_far_from_the_origin(ops in prop::collection::vec(op(), 1..80)) {
        run(&ops, 0.5, 6.0e5);
    }
}

#[test]
fn non_finite_points_are_errors_not_panics() {
    let mut cdt = Cdt::bulk(uniform(10, 1)).unwrap();
    for p in [
        Point::new(f64::NAN, 0.0),
        Point::new(0.0, f64::INFINITY),
        Point::new(f64::NEG_INFINITY, 1.0),
    ] {
        assert!(matches!(
            cdt.insert(p, 0.0, None),
            Err(CdtError::NonFinite { .. })
        ));
    }
    assert!(matches!(
        Cdt::bulk(vec![Point::new(0.0, 0.0), Point::new(f64::NAN, 1.0)]),
        Err(CdtError::NonFinite { index: 1, .. })
    ));
    assert_valid(&cdt, "after refusals");
}

#[test]
fn constraint_through_vertices_becomes_several_edges() {
    let mut cdt = Cdt::bulk(grid(10, 10)).unwrap();
    let (c, _) = cdt.insert_constraint(vid(0), vid(9)).unwrap();
    let edges: Vec<_> = cdt.constraint_edges().filter(|e| e.2 == c).collect();
    assert_eq!(edges.len(), 9);
    assert_valid(&cdt, "row constraint");
    // Crossing is refused and names both.
    let err = cdt.insert_constraint(vid(5), vid(5)).unwrap_err();
    assert!(matches!(err, CdtError::ZeroLengthConstraint(_)));
    let mut cdt = Cdt::bulk(uniform(200, 9)).unwrap();
    let (c0, _) = cdt.insert_constraint(vid(0), vid(1)).unwrap();
    let (a, b) = (cdt.point(vid(0)), cdt.point(vid(1)));
    // Find two vertices on opposite sides of the constraint's mid-region.
    let mid = Point::new((a.x + b.x) / 2.0, (a.y + b.y) / 2.0);
    let (nx, ny) = (-(b.y - a.y), b.x - a.x);
    let p = cdt
        .insert(Point::new(mid.x + 0.3 * nx, mid.y + 0.3 * ny), 0.0, None)
        .unwrap()
        .vertex;
    let q = cdt
        .insert(Point::new(mid.x - 0.3 * nx, mid.y - 0.3 * ny), 0.0, None)
        .unwrap()
        .vertex;
    let before = snapshot(&cdt);
    let err = cdt.insert_constraint(p, q).unwrap_err();
    match err {
        CdtError::ConstraintCrossing { existing, .. } => assert_eq!(existing, c0),
        e => panic!("expected a crossing, got {e}"),
    }
    assert!(err.to_string().contains("crosses constraint 0"), "{err}");
    assert_eq!(snapshot(&cdt), before);
    // Splitting variant: a new vertex at the crossing, both constraints through it.
    let (c1, _, made) = cdt.insert_constraint_splitting(p, q).unwrap();
    assert_eq!(made.len(), 1);
    let x = made[0];
    assert_valid(&cdt, "split crossing");
    let at_x: Vec<_> = cdt
        .constraint_edges()
        .filter(|e| e.0 == x || e.1 == x)
        .collect();
    assert_eq!(at_x.iter().filter(|e| e.2 == c0).count(), 2);
    assert_eq!(at_x.iter().filter(|e| e.2 == c1).count(), 2);
}

#[test]
fn point_on_a_constraint_splits_it_and_keeps_its_id() {
    let pts = vec![
        Point::new(0.0, 0.0),
        Point::new(4.0, 0.0),
        Point::new(2.0, 3.0),
        Point::new(2.0, -3.0),
    ];
    let mut cdt = Cdt::bulk(pts).unwrap();
    // 0-1 is not an edge of the DT here? Make it a constraint either way.
    let (c, _) = cdt.insert_constraint(vid(0), vid(1)).unwrap();
    let before = snapshot(&cdt);
    let v = cdt.insert(Point::new(1.0, 0.0), 5.0, None).unwrap().vertex;
    assert_report_exact(&before, &cdt, "split constraint");
    let parts: Vec<_> = cdt.constraint_edges().filter(|e| e.2 == c).collect();
    assert_eq!(parts.len(), 2);
    assert!(parts.iter().all(|e| e.0 == v || e.1 == v));
    assert_valid(&cdt, "split constraint");
    // Same point again: nothing changes.
    let again = cdt.insert(Point::new(1.0, 0.0), 7.0, None).unwrap();
    assert!(again.existed && again.vertex == v && again.change.created.is_empty());
}

#[test]
fn convex_polygon_start() {
    let pts = vec![
        Point::new(0.0, 0.0),
        Point::new(10.0, 0.0),
        Point::new(20.0, 0.0),
        Point::new(20.0, 10.0),
        Point::new(0.0, 10.0),
        Point::new(5.0, 5.0),
    ];
    let cdt = Cdt::from_convex_polygon(
        pts.clone(),
        vec![],
        &[vid(0), vid(1), vid(2), vid(3), vid(4)],
    )
    .unwrap();
    assert_valid(&cdt, "polygon");
    assert_eq!(cdt.num_triangles(), 3);
    assert!(!cdt.is_in_mesh(vid(5)));
    assert!(matches!(
        Cdt::from_convex_polygon(pts, vec![], &[vid(0), vid(3), vid(1), vid(4)]),
        Err(CdtError::NotConvex(_))
    ));
}

#[test]
fn regression_split_insertion_that_failed_half_way() {
    replay("split_insertion_that_failed_half_way", 1.0, 0.0);
}

#[test]
fn regression_vertex_left_inside_a_constraint_cavity() {
    replay("vertex_left_inside_a_constraint_cavity", 1.0, 0.0);
}

#[test]
fn regression_pocket_of_uncrossed_triangles_in_a_constraint_cavity() {
    replay(
        "pocket_of_uncrossed_triangles_in_a_constraint_cavity",
        1.0,
        0.0,
    );
}

#[test]
fn regression_split_point_off_the_edge_by_rounding() {
    replay("split_point_off_the_edge_by_rounding", 0.5, 6.0e5);
}
