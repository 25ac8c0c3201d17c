//! Small geometric helpers shared by the builder, the check and the queries.

use cdp_cdt::predicates::{orient, Orientation};
use cdp_cdt::Point;

/// The plane through three points, for linear interpolation of heights on a triangle.
///
/// Heights are interpolated as `z_a + gx (x - x_a) + gy (y - y_a)`; every layer that
/// measures vertical error uses this one formula, so that they agree to the last bit.
#[derive(Clone, Copy, Debug)]
pub struct Plane {
    x0: f64,
    y0: f64,
    z0: f64,
    gx: f64,
    gy: f64,
}

impl Plane {
    pub fn new(a: [f64; 3], b: [f64; 3], c: [f64; 3]) -> Self {
        let (bx, by, bz) = (b[0] - a[0], b[1] - a[1], b[2] - a[2]);
        let (cx, cy, cz) = (c[0] - a[0], c[1] - a[1], c[2] - a[2]);
        let det = bx * cy - cx * by;
        let (gx, gy) = if det != 0.0 {
            ((bz * cy - cz * by) / det, (bx * cz - cx * bz) / det)
        } else {
            (0.0, 0.0)
        };
        Plane {
            x0: a[0],
            y0: a[1],
            z0: a[2],
            gx,
            gy,
        }
    }

    #[inline]
    pub fn at(&self, x: f64, y: f64) -> f64 {
        self.z0 + self.gx * (x - self.x0) + self.gy * (y - self.y0)
    }
}

/// Whether `p` lies in the closed counter-clockwise triangle `t` (exact).
#[inline]
pub fn in_closed_triangle(t: [Point; 3], p: Point) -> bool {
    orient(t[0], t[1], p) != Orientation::Clockwise
        && orient(t[1], t[2], p) != Orientation::Clockwise
        && orient(t[2], t[0], p) != Orientation::Clockwise
}

/// Whether two counter-clockwise triangles overlap with positive area (exact).
///
/// Two convex polygons have disjoint interiors exactly when one of their edges has the
/// other polygon entirely in its closed outer half-plane (the separating axis theorem).
pub fn overlap(a: [Point; 3], b: [Point; 3]) -> bool {
    !separates(a, b) && !separates(b, a)
}

fn separates(a: [Point; 3], b: [Point; 3]) -> bool {
    (0..3).any(|k| {
        let (p, q) = (a[k], a[(k + 1) % 3]);
        b.iter()
            .all(|&r| orient(p, q, r) != Orientation::CounterClockwise)
    })
}

/// The vertices of the convex hull of `points`, counter-clockwise, without collinear
/// points, found with exact orientation tests. Fewer than three when the points do not
/// span an area.
///
/// Points strictly inside the octagon of extreme points (Akl–Toussaint) are dropped before
/// the monotone chain, which makes this about linear on terrain data.
pub fn convex_hull(points: &[Point]) -> Vec<u32> {
    let n = points.len();
    if n == 0 {
        return Vec::new();
    }
    let pick = |f: &dyn Fn(Point) -> f64| -> usize {
        (0..n)
            .max_by(|&i, &j| f(points[i]).total_cmp(&f(points[j])).then(j.cmp(&i)))
            .unwrap()
    };
    let octagon: Vec<usize> = [
        pick(&|p| p.x),
        pick(&|p| p.x + p.y),
        pick(&|p| p.y),
        pick(&|p| p.y - p.x),
        pick(&|p| -p.x),
        pick(&|p| -p.x - p.y),
        pick(&|p| -p.y),
        pick(&|p| p.x - p.y),
    ]
    .into_iter()
    .collect();
    let mut q: Vec<Point> = Vec::new();
    for &i in &octagon {
        if q.last() != Some(&points[i]) && q.first() != Some(&points[i]) {
            q.push(points[i]);
        }
    }
    let strictly_inside = |p: Point| {
        q.len() >= 3
            && (0..q.len())
                .all(|k| orient(q[k], q[(k + 1) % q.len()], p) == Orientation::CounterClockwise)
    };
    let mut cand: Vec<u32> = (0..n as u32)
        .filter(|&i| !strictly_inside(points[i as usize]))
        .collect();
    cand.sort_unstable_by(|&a, &b| {
        let (p, q) = (points[a as usize], points[b as usize]);
        p.x.total_cmp(&q.x).then(p.y.total_cmp(&q.y))
    });
    cand.dedup_by(|a, b| points[*a as usize] == points[*b as usize]);
    if cand.len() < 3 {
        return cand;
    }
    let mut hull: Vec<u32> = Vec::with_capacity(2 * cand.len());
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &u32>> = if pass == 0 {
            Box::new(cand.iter())
        } else {
            Box::new(cand.iter().rev())
        };
        for &i in iter {
            while hull.len() >= start + 2 {
                let (a, b) = (hull[hull.len() - 2], hull[hull.len() - 1]);
                if orient(points[a as usize], points[b as usize], points[i as usize])
                    == Orientation::CounterClockwise
                {
                    break;
                }
                hull.pop();
            }
            hull.push(i);
        }
        hull.pop(); // the last point starts the other chain
    }
    if hull.len() < 3 {
        hull.truncate(hull.len().min(2));
    }
    hull
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hull_of_a_grid_is_its_corners() {
        let mut pts = Vec::new();
        for j in 0..50 {
            for i in 0..40 {
                pts.push(Point::new(i as f64, j as f64));
            }
        }
        let h = convex_hull(&pts);
        let corners: Vec<Point> = h.iter().map(|&i| pts[i as usize]).collect();
        assert_eq!(corners.len(), 4, "{corners:?}");
        for k in 0..4 {
            assert_eq!(
                orient(corners[k], corners[(k + 1) % 4], corners[(k + 2) % 4]),
                Orientation::CounterClockwise
            );
        }
        let line: Vec<Point> = (0..10)
            .map(|i| Point::new(i as f64, 2.0 * i as f64))
            .collect();
        assert!(convex_hull(&line).len() < 3);
    }

    #[test]
    fn overlap_is_exact() {
        let t = [
            Point::new(0.0, 0.0),
            Point::new(1.0, 0.0),
            Point::new(0.0, 1.0),
        ];
        let touching = [
            Point::new(1.0, 0.0),
            Point::new(1.0, 1.0),
            Point::new(0.0, 1.0),
        ];
        let inside = [
            Point::new(0.1, 0.1),
            Point::new(0.2, 0.1),
            Point::new(0.1, 0.2),
        ];
        assert!(!overlap(t, touching));
        assert!(overlap(t, inside) && overlap(inside, t));
        assert!(overlap(t, t));
    }
}
