//! The same inputs scaled by 1e-9 ... 1e9 and shifted by 1e7: the same combinatorics.
mod common;

use cdp_cdt::{Cdt, Point};
use common::*;

fn transform(points: &[Point], scale: f64, shift: f64) -> Vec<Point> {
    points
        .iter()
        .map(|p| Point::new(p.x * scale + shift, p.y * scale + shift))
        .collect()
}

/// Collapsed points can make two segments one: that overlap is refused, nothing else is.
fn overlap_is_the_only_refusal<T: std::fmt::Debug>(r: Result<T, cdp_cdt::CdtError>) {
    if let Err(e) = r {
        assert!(
            matches!(e, cdp_cdt::CdtError::ConstraintOverlap { .. }),
            "{e}"
        );
    }
}

#[test]
fn scaled_and_shifted_inputs() {
    let random = uniform(3000, 11);
    let g = grid(40, 30);
    let segs = noncrossing_segments(&random, 200, 5);
    let reference = Cdt::bulk_with_constraints(random.clone(), &segs).unwrap().0;
    for &scale in &[1e-9, 1e-6, 1e-3, 1.0, 1e3, 1e6, 1e9] {
        for &shift in &[0.0, 1e7] {
            // Power-of-two scales keep the combinatorics exactly; others may round, so
            // compare exactly only where exact, and always check.
            let pts = transform(&random, scale, shift);
            // Far from the origin, tiny scales collapse points onto the float grid: duplicates
            // and near-collinear constraints appear, so constraints go in with splitting.
            let mut cdt = Cdt::bulk(pts.clone()).unwrap();
            assert_valid(&cdt, &format!("random scale {scale} shift {shift}"));
            for &(a, b) in &segs {
                let (a, b) = (
                    cdt.mesh_vertex_at(vid(a)).unwrap(),
                    cdt.mesh_vertex_at(vid(b)).unwrap(),
                );
                if a != b {
                    overlap_is_the_only_refusal(cdt.insert_constraint_splitting(a, b));
                }
            }
            assert_valid(
                &cdt,
                &format!("random + constraints scale {scale} shift {shift}"),
            );
            assert_eq!(
                cdt.num_vertices(),
                pts.iter()
                    .map(|p| (p.x.to_bits(), p.y.to_bits()))
                    .collect::<std::collections::HashSet<_>>()
                    .len()
            );
            let mut inc = Cdt::new();
            let ids: Vec<_> = pts
                .iter()
                .map(|p| inc.insert(*p, 0.0, None).unwrap().vertex)
                .collect();
            for &(a, b) in &segs {
                let (a, b) = (ids[a as usize], ids[b as usize]);
                if a != b {
                    overlap_is_the_only_refusal(inc.insert_constraint_splitting(a, b));
                }
            }
            assert_valid(&inc, &format!("incremental scale {scale} shift {shift}"));
            let gp = transform(&g, scale, shift);
            let gc = Cdt::bulk(gp).unwrap();
            assert_valid(&gc, &format!("grid scale {scale} shift {shift}"));
        }
    }
    // Exact powers of two: identical triangle sets.
    for &scale in &[2f64.powi(-30), 2f64.powi(30)] {
        let pts = transform(&random, scale, 0.0);
        let cdt = Cdt::bulk_with_constraints(pts, &segs).unwrap().0;
        assert_eq!(our_triangles(&cdt), our_triangles(&reference));
    }
}

#[test]
fn projected_coordinates_like_utm() {
    // A 200 x 200 DEM grid at 10 m in UTM, and jittered LiDAR-like points around it.
    let mut pts = Vec::new();
    for j in 0..200 {
        for i in 0..200 {
            pts.push(Point::new(
                600_000.0 + 10.0 * i as f64,
                5_000_000.0 + 10.0 * j as f64,
            ));
        }
    }
    let cdt = Cdt::bulk(pts.clone()).unwrap();
    assert_valid(&cdt, "utm grid");
    assert_eq!(cdt.num_triangles(), 2 * 199 * 199);
    let mut r = rng(3);
    use rand::Rng;
    let mut inc = cdt.clone();
    for _ in 0..5000 {
        let p = Point::new(
            600_000.0 + r.gen::<f64>() * 1990.0,
            5_000_000.0 + r.gen::<f64>() * 1990.0,
        );
        inc.insert(p, 0.0, None).unwrap();
    }
    assert_valid(&inc, "utm jitter");
}
