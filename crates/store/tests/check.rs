//! The pyramid check of a stored pyramid, part by part (`check_parts` on a `Store`: one
//! level at a time, the points streamed chunk by chunk), finds what the check of the same
//! pyramid read whole into memory finds: nothing on a built pyramid, and the same
//! violations on copies corrupted in one place each.

mod common;

use cdp_pyramid::check::Stage;
use cdp_pyramid::{check, check_parts, Violation};
use cdp_store::{write_pyramid, Pyramid, Store, WriteOptions};
use common::pyramid_of;
use std::sync::OnceLock;

/// The valley with its river, lake and ridge, at the default levels.
fn valley() -> &'static Pyramid {
    static P: OnceLock<Pyramid> = OnceLock::new();
    P.get_or_init(|| pyramid_of("valley.tif", Some("valley-breaklines.geojson")))
}

/// The violations of `p` written to a file: read whole and checked in memory, and checked
/// part by part from the file (whose progress reports are checked too).
fn both(p: &Pyramid, name: &str) -> (Vec<Violation>, Vec<Violation>) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join(format!("{name}.cdp"));
    write_pyramid(&path, p, &WriteOptions::default(), &mut |_, _, _| {}).unwrap();
    let store = Store::open(&path).unwrap();
    let whole = check(&store.read_pyramid().unwrap());
    let mut stages: Vec<Stage> = Vec::new();
    let mut last = (0, 0);
    let parts = check_parts(&store, &mut |s, done, total| {
        if stages.last() != Some(&s) {
            stages.push(s);
        }
        assert!(done <= total, "{name}: {s:?} {done} of {total}");
        last = (done, total);
    })
    .unwrap();
    let levels = p.levels.len() as u32;
    let want: Vec<Stage> = [Stage::Triangles, Stage::Points]
        .into_iter()
        .chain((0..levels).map(Stage::Level))
        .collect();
    if parts.is_empty() {
        assert_eq!(stages, want, "{name}: the passes");
        assert_eq!(last, (p.points.len() as u64, p.points.len() as u64));
    }
    (whole, parts)
}

/// A copy of the valley changed by `corrupt`: both checks find the same violations, and
/// one that contains `want`.
fn same_violations(name: &str, want: &str, corrupt: impl FnOnce(&mut Pyramid)) {
    let mut p = valley().clone();
    corrupt(&mut p);
    let (whole, parts) = both(&p, name);
    assert_eq!(whole, parts, "{name}");
    assert!(
        parts.iter().any(|v| v.to_string().contains(want)),
        "{name}: no violation with {want:?} in {parts:#?}"
    );
}

#[test]
fn a_built_pyramid_passes_both_ways() {
    let p = valley();
    assert!(!p.edges.is_empty() && !p.segments.is_empty());
    let (whole, parts) = both(p, "valley");
    assert_eq!(whole, vec![]);
    assert_eq!(parts, vec![]);
}

/// A corner of a triangle of the finest level moved to another vertex of it.
#[test]
fn a_moved_triangle_is_found_both_ways() {
    same_violations("moved", "Euler {", |p| {
        let last = p.levels.len() as u32 - 1;
        let t = p.level_triangles(last).nth(100).unwrap() as usize;
        let other = p.level_triangles(last).nth(2000).unwrap() as usize;
        p.triangles[t].v[0] = p.triangles[other].v[1];
    });
}

/// A data point that is never a vertex lifted far above every level's tolerance.
#[test]
fn a_point_above_epsilon_is_found_both_ways() {
    same_violations("lifted", "exceeds ε", |p| {
        let on_line: Vec<u32> = p.segments.iter().flat_map(|s| [s.a, s.b]).collect();
        let v = (0..p.points.len())
            .find(|&v| p.point_first_level[v].is_none() && !on_line.contains(&(v as u32)))
            .unwrap();
        p.points[v].z += 10.0 * p.levels[0].epsilon;
    });
}

#[test]
fn a_removed_link_is_found_both_ways() {
    same_violations("unlinked", "is linked to", |p| {
        p.links.remove(p.links.len() / 2);
    });
}

/// A real constraint edge of the finest level dropped.
#[test]
fn a_removed_constraint_is_found_both_ways() {
    same_violations("unconstrained", "is not a real constraint edge", |p| {
        let i = p
            .edges
            .iter()
            .position(|e| e.kind == cdp_store::EdgeKind::Real)
            .unwrap();
        p.edges.remove(i);
    });
}

/// A vertex of level 0 said to enter only at level 1, and a level's stored RMSE changed.
#[test]
fn nesting_and_figures_are_found_both_ways() {
    same_violations(
        "unnested",
        "is a vertex of level 0 but its first level",
        |p| {
            let v = p.point_first_level.iter().position(|&f| f == Some(0));
            p.point_first_level[v.unwrap()] = Some(1);
        },
    );
    same_violations("rmse", "RMSE recomputed", |p| p.levels[1].rmse *= 1.5);
}
