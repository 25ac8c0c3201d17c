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
    let ops = vec![
        Op::Point(0, 0),
        Op::Point(9, 1),
        Op::Point(0, 1),
        Op::Point(0, 2),
        Op::Point(0, 4),
        Op::Point(5, 2),
        Op::Point(0, 5),
        Op::Point(0, 10),
        Op::Point(11, 13),
        Op::Point(9, 3),
        Op::Point(0, 8),
        Op::Split(10753073053024173726usize, 16167044285404253251usize),
        Op::Constraint(0usize, 0usize),
        Op::Point(1, 0),
        Op::Point(0, 6),
        Op::Point(13, 19),
        Op::Point(0, 7),
        Op::Point(1, 1),
        Op::Point(1, 2),
        Op::Point(18, 17),
        Op::Point(19, 15),
        Op::Point(0, 12),
        Op::Point(0, 13),
        Op::Point(1, 3),
        Op::Constraint(15424972638348941929usize, 3559482997561479524usize),
        Op::Point(2, 1),
        Op::Point(9, 12),
        Op::Point(0, 14),
        Op::Point(1, 4),
        Op::Point(1, 5),
        Op::Point(18, 9),
        Op::Point(0, 15),
        Op::Point(1, 6),
        Op::Point(2, 0),
        Op::Point(12, 0),
        Op::Point(1, 7),
        Op::Constraint(8121175028791556026usize, 4582601843020176142usize),
        Op::Point(1, 8),
        Op::Point(2, 2),
        Op::Point(1, 9),
        Op::Point(1, 10),
        Op::Point(0, 16),
        Op::Split(265711822801806355usize, 15704952949470570737usize),
        Op::Split(4883067378686074836usize, 10966650123242158325usize),
        Op::Point(14, 5),
        Op::Point(15, 12),
        Op::Point(14, 7),
        Op::Point(19, 10),
        Op::Point(5, 19),
        Op::Point(13, 5),
        Op::Point(3, 23),
        Op::Point(22, 8),
        Op::Point(0, 11),
        Op::Point(9, 0),
        Op::Point(0, 3),
        Op::Point(19, 22),
        Op::Point(23, 16),
        Op::Point(11, 11),
        Op::Point(8, 13),
        Op::Point(12, 23),
        Op::Split(18077971468654205594usize, 5945939527583586348usize),
    ];
    run(&ops, 1.0, 0.0);
}

#[test]
fn regression_vertex_left_inside_a_constraint_cavity() {
    let ops = vec![
        Op::Point(17, 1),
        Op::Point(5, 5),
        Op::Point(4, 12),
        Op::Point(15, 2),
        Op::Point(0, 0),
        Op::Point(1, 14),
        Op::Point(0, 1),
        Op::Point(11, 1),
        Op::Constraint(10619220743877644435usize, 15876383084567279810usize),
        Op::Point(0, 2),
        Op::Point(6, 12),
        Op::Constraint(29937322507575090usize, 556656877191807576usize),
        Op::Constraint(14356173894851117822usize, 1136265355832206680usize),
        Op::Point(5, 11),
        Op::Point(2, 13),
        Op::Point(0, 3),
        Op::Constraint(110871570427332002usize, 491284782221293296usize),
        Op::Constraint(603285301903067152usize, 64082523975842417usize),
        Op::Point(0, 7),
        Op::Point(6, 11),
        Op::Point(1, 0),
        Op::Point(0, 8),
        Op::Constraint(1157623458423931909usize, 583138396160389643usize),
        Op::Point(2, 0),
        Op::Point(0, 4),
        Op::Point(3, 0),
        Op::Point(8, 2),
        Op::Point(9, 9),
        Op::Point(1, 1),
        Op::Point(3, 1),
        Op::Remove(12325139902107729776usize),
        Op::Point(6, 8),
        Op::Point(7, 6),
        Op::Point(11, 2),
        Op::Split(3294136091790954753usize, 1795956874677202446usize),
        Op::Point(2, 1),
        Op::Point(0, 15),
        Op::Point(2, 2),
        Op::Remove(233302355452914215usize),
        Op::Point(0, 9),
        Op::Point(10, 10),
        Op::Constraint(1256029320914689006usize, 499830720633178804usize),
        Op::Split(11935041056632539731usize, 5900621396810469516usize),
        Op::Point(3, 2),
        Op::Point(1, 2),
        Op::Remove(1190236656474474991usize),
        Op::Point(0, 10),
        Op::Point(0, 5),
        Op::Point(0, 11),
        Op::Constraint(0usize, 0usize),
        Op::Point(2, 3),
        Op::Point(7, 7),
        Op::Split(9616484881991591254usize, 14141739220601939485usize),
    ];
    run(&ops, 1.0, 0.0);
}

#[test]
fn regression_pocket_of_uncrossed_triangles_in_a_constraint_cavity() {
    let ops = vec![
        Op::Point(13, 15),
        Op::Point(7, 12),
        Op::Point(15, 12),
        Op::Point(9, 17),
        Op::Constraint(375065888124077531usize, 561846630001445229usize),
        Op::Point(2, 0),
        Op::Constraint(3181390304920662501usize, 12081233209331828145usize),
        Op::Constraint(7641489331969275800usize, 884350123986946519usize),
        Op::Point(0, 0),
        Op::Point(1, 11),
        Op::Point(0, 1),
        Op::Point(2, 1),
        Op::Point(4, 3),
        Op::Point(0, 2),
        Op::Point(0, 3),
        Op::Point(1, 5),
        Op::Point(0, 12),
        Op::Point(1, 7),
        Op::Point(9, 0),
        Op::Point(0, 9),
        Op::Constraint(4951276404784407362usize, 11228836918158441319usize),
        Op::Point(0, 13),
        Op::Point(1, 8),
        Op::Point(9, 14),
        Op::Point(0, 14),
        Op::Split(349501804314727476usize, 12305529138924540162usize),
        Op::Point(2, 2),
        Op::Point(0, 10),
        Op::Point(2, 3),
        Op::Split(10740425739090659197usize, 17683623957903606644usize),
        Op::Point(0, 11),
        Op::Point(0, 15),
        Op::Point(3, 0),
        Op::Point(2, 4),
        Op::Point(0, 4),
        Op::Point(0, 16),
        Op::Point(3, 1),
        Op::Point(1, 10),
        Op::Point(4, 0),
        Op::Point(2, 7),
        Op::Point(1, 12),
        Op::Constraint(10736905504835005240usize, 11722738614007684198usize),
    ];
    run(&ops, 1.0, 0.0);
}

#[test]
fn regression_split_point_off_the_edge_by_rounding() {
    let ops = vec![
        Op::Point(0, 0),
        Op::Point(19, 21),
        Op::Point(11, 0),
        Op::Point(4, 16),
        Op::Point(1, 0),
        Op::Point(5, 20),
        Op::Point(0, 1),
        Op::Constraint(16552713720492677usize, 502440usize),
        Op::Point(0, 2),
        Op::Split(10752862708989990477usize, 3490082994278129457usize),
        Op::Point(2, 0),
        Op::Point(6, 0),
        Op::Constraint(6619911701141960280usize, 7552150827084192usize),
        Op::Point(21, 23),
        Op::Point(0, 3),
        Op::Point(0, 4),
        Op::Point(3, 4),
        Op::Point(5, 8),
        Op::Point(1, 1),
        Op::Point(2, 1),
        Op::Point(0, 5),
        Op::Point(2, 3),
        Op::Split(11595134951530209958usize, 700092790135367946usize),
        Op::Constraint(5389400916729823477usize, 11091237566442230358usize),
        Op::Point(3, 0),
        Op::Point(0, 6),
        Op::Constraint(2753833279598902324usize, 2198670713707339249usize),
        Op::Split(14317868883365616700usize, 1024375554649797243usize),
        Op::Remove(8421500178785897316usize),
        Op::Point(0, 7),
        Op::Point(0, 8),
        Op::Constraint(15802273904814763210usize, 528394147864021828usize),
        Op::Point(0, 9),
        Op::Point(3, 1),
        Op::Point(1, 2),
        Op::Point(6, 4),
        Op::Point(1, 3),
        Op::Point(0, 10),
        Op::Point(1, 4),
        Op::Constraint(1351499492619091987usize, 16739584695914479094usize),
        Op::Constraint(0usize, 0usize),
        Op::Split(7206392167361045522usize, 5958966572297879525usize),
        Op::Point(0, 0),
        Op::Point(0, 0),
    ];
    run(&ops, 0.5, 6.0e5);
}
