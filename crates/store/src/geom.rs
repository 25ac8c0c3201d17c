//! Exact predicates between triangles, segments and closed axis-aligned boxes.
//!
//! A box is `[min_x, min_y, max_x, max_y]` and is closed: touching counts. All tests are
//! exact for any finite `f64` input (orientations through [`robust::orient2d`]).

use cdp_pyramid::Point3;
use robust::{orient2d, Coord};
use std::cmp::Ordering;

fn c(p: Point3) -> Coord<f64> {
    Coord { x: p.x, y: p.y }
}

/// The sign of the orientation of (a, b, p): `Greater` if counter-clockwise.
fn orient(a: Coord<f64>, b: Coord<f64>, p: Coord<f64>) -> Ordering {
    let d = orient2d(a, b, p);
    if d > 0.0 {
        Ordering::Greater
    } else if d < 0.0 {
        Ordering::Less
    } else {
        Ordering::Equal
    }
}

/// Whether `p` lies in the closed box.
pub fn point_in_box(p: Point3, b: [f64; 4]) -> bool {
    b[0] <= p.x && p.x <= b[2] && b[1] <= p.y && p.y <= b[3]
}

fn coord_in_box(p: Coord<f64>, b: [f64; 4]) -> bool {
    b[0] <= p.x && p.x <= b[2] && b[1] <= p.y && p.y <= b[3]
}

/// `r`, collinear with p and q, lies on the closed segment pq.
fn within(p: Coord<f64>, q: Coord<f64>, r: Coord<f64>) -> bool {
    p.x.min(q.x) <= r.x && r.x <= p.x.max(q.x) && p.y.min(q.y) <= r.y && r.y <= p.y.max(q.y)
}

/// Whether the closed segments p1p2 and q1q2 share a point (degenerate segments allowed).
fn segments_intersect(p1: Coord<f64>, p2: Coord<f64>, q1: Coord<f64>, q2: Coord<f64>) -> bool {
    let d1 = orient(q1, q2, p1);
    let d2 = orient(q1, q2, p2);
    let d3 = orient(p1, p2, q1);
    let d4 = orient(p1, p2, q2);
    let opposite = |a: Ordering, b: Ordering| {
        (a == Ordering::Greater && b == Ordering::Less)
            || (a == Ordering::Less && b == Ordering::Greater)
    };
    if opposite(d1, d2) && opposite(d3, d4) {
        return true;
    }
    (d1 == Ordering::Equal && within(q1, q2, p1))
        || (d2 == Ordering::Equal && within(q1, q2, p2))
        || (d3 == Ordering::Equal && within(p1, p2, q1))
        || (d4 == Ordering::Equal && within(p1, p2, q2))
}

fn corners(b: [f64; 4]) -> [Coord<f64>; 4] {
    [
        Coord { x: b[0], y: b[1] },
        Coord { x: b[2], y: b[1] },
        Coord { x: b[2], y: b[3] },
        Coord { x: b[0], y: b[3] },
    ]
}

fn segment_crosses_boundary(p: Coord<f64>, q: Coord<f64>, k: &[Coord<f64>; 4]) -> bool {
    (0..4).any(|i| segments_intersect(p, q, k[i], k[(i + 1) % 4]))
}

fn boxes_disjoint(pts: &[Coord<f64>], b: [f64; 4]) -> bool {
    pts.iter().all(|p| p.x < b[0])
        || pts.iter().all(|p| p.x > b[2])
        || pts.iter().all(|p| p.y < b[1])
        || pts.iter().all(|p| p.y > b[3])
}

/// Whether the closed segment ab meets the closed box.
pub fn segment_intersects_box(a: Point3, b: Point3, bbox: [f64; 4]) -> bool {
    let (a, b) = (c(a), c(b));
    if coord_in_box(a, bbox) || coord_in_box(b, bbox) {
        return true;
    }
    if boxes_disjoint(&[a, b], bbox) {
        return false;
    }
    segment_crosses_boundary(a, b, &corners(bbox))
}

/// Whether the closed triangle t (either orientation, degenerate allowed) meets the
/// closed box: a vertex lies in the box, or an edge crosses the box boundary, or the box
/// lies inside the triangle.
pub fn triangle_intersects_box(t: [Point3; 3], bbox: [f64; 4]) -> bool {
    let t = [c(t[0]), c(t[1]), c(t[2])];
    if t.iter().any(|&p| coord_in_box(p, bbox)) {
        return true;
    }
    if boxes_disjoint(&t, bbox) {
        return false;
    }
    let k = corners(bbox);
    let s = orient(t[0], t[1], t[2]);
    if s != Ordering::Equal {
        let inside = |p: Coord<f64>| {
            orient(t[0], t[1], p) != s.reverse()
                && orient(t[1], t[2], p) != s.reverse()
                && orient(t[2], t[0], p) != s.reverse()
        };
        if k.iter().any(|&p| inside(p)) {
            return true;
        }
    }
    (0..3).any(|i| segment_crosses_boundary(t[i], t[(i + 1) % 3], &k))
}

/// The height at `(x, y)` of the plane through the triangle `t` (either orientation), if
/// the closed triangle contains `(x, y)`; `None` if it does not or if `t` is degenerate.
///
/// Containment is exact ([`robust::orient2d`]). The height is the barycentric
/// combination of the vertex heights with weights `orient(edge, p) / sum`, so it is exactly
/// a vertex's `z` at that vertex and a combination of the two endpoints on an edge.
pub fn triangle_height(t: [Point3; 3], x: f64, y: f64) -> Option<f64> {
    let [a, b, q] = [c(t[0]), c(t[1]), c(t[2])];
    let p = Coord { x, y };
    let s = orient(a, b, q);
    if s == Ordering::Equal {
        return None;
    }
    let sign = if s == Ordering::Greater { 1.0 } else { -1.0 };
    // Opposite each vertex: the orientation of its opposite edge with p.
    let da = sign * orient2d(b, q, p);
    let db = sign * orient2d(q, a, p);
    let dc = sign * orient2d(a, b, p);
    if da < 0.0 || db < 0.0 || dc < 0.0 {
        return None;
    }
    let sum = da + db + dc;
    // sum > 0: p cannot lie on the lines of all three edges of a proper triangle.
    Some((da / sum) * t[0].z + (db / sum) * t[1].z + (dc / sum) * t[2].z)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(x: f64, y: f64) -> Point3 {
        Point3 { x, y, z: 0.0 }
    }

    #[test]
    fn triangle_cases() {
        let t = [p(0.0, 0.0), p(4.0, 0.0), p(0.0, 4.0)];
        let tc = [t[0], t[2], t[1]]; // clockwise
        for t in [t, tc] {
            assert!(triangle_intersects_box(t, [1.0, 1.0, 1.5, 1.5])); // box inside
            assert!(triangle_intersects_box(t, [-1.0, -1.0, 5.0, 5.0])); // tri inside
            assert!(triangle_intersects_box(t, [2.0, 2.0, 3.0, 3.0])); // touches hypotenuse
            assert!(!triangle_intersects_box(
                t,
                [2.0 + 1e-12, 2.0 + 1e-12, 3.0, 3.0]
            ));
            assert!(triangle_intersects_box(t, [4.0, 0.0, 4.0, 0.0])); // point box on vertex
            assert!(triangle_intersects_box(t, [1.0, 1.0, 1.0, 1.0])); // point box inside
            assert!(triangle_intersects_box(t, [-1.0, 1.0, 5.0, 1.5])); // crossing band
            assert!(!triangle_intersects_box(t, [3.0, 3.0, 5.0, 5.0]));
            assert!(!triangle_intersects_box(t, [-2.0, -2.0, -1.0, 5.0]));
        }
        // degenerate triangle: a segment from (0,0) to (4,4)
        let d = [p(0.0, 0.0), p(2.0, 2.0), p(4.0, 4.0)];
        assert!(triangle_intersects_box(d, [1.0, 0.0, 3.0, 1.0]));
        assert!(!triangle_intersects_box(d, [2.0, 0.0, 3.0, 1.0]));
    }

    #[test]
    fn heights() {
        let t = [
            Point3 {
                x: 0.0,
                y: 0.0,
                z: 1.0,
            },
            Point3 {
                x: 4.0,
                y: 0.0,
                z: 5.0,
            },
            Point3 {
                x: 0.0,
                y: 4.0,
                z: 9.0,
            },
        ];
        let tc = [t[0], t[2], t[1]];
        for t in [t, tc] {
            for v in t {
                assert_eq!(triangle_height(t, v.x, v.y), Some(v.z));
            }
            assert_eq!(triangle_height(t, 2.0, 0.0), Some(3.0));
            assert_eq!(triangle_height(t, 1.0, 1.0), Some(1.0 + 1.0 + 2.0));
            assert_eq!(triangle_height(t, 2.0, 2.0), Some(7.0)); // on the hypotenuse
            assert_eq!(triangle_height(t, 2.0, 2.0 + 1e-12), None);
            assert_eq!(triangle_height(t, -1e-300, 1.0), None);
        }
        let d = [p(0.0, 0.0), p(2.0, 2.0), p(4.0, 4.0)];
        assert_eq!(triangle_height(d, 1.0, 1.0), None);
    }

    #[test]
    fn segment_cases() {
        let (a, b) = (p(0.0, 0.0), p(4.0, 4.0));
        assert!(segment_intersects_box(a, b, [1.0, 0.0, 3.0, 1.0]));
        assert!(segment_intersects_box(a, b, [1.0, 1.0, 1.0, 1.0]));
        assert!(!segment_intersects_box(a, b, [2.0, 0.0, 3.0, 1.0]));
        assert!(segment_intersects_box(a, a, [0.0, 0.0, 0.0, 0.0]));
        assert!(!segment_intersects_box(a, a, [0.5, 0.0, 1.0, 0.0]));
    }
}
