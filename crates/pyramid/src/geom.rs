//! Small geometric helpers shared by the builder, the check, the queries and the store.
//!
//! A box is `[min_x, min_y, max_x, max_y]` and is closed: touching counts. Every test here
//! is exact for finite input (orientations through [`cdp_cdt::predicates`]).

use cdp_cdt::predicates::{orient, Orientation};
pub use cdp_cdt::Point;

use crate::grid::{CellGrid, Layout};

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

/// The height at `q` of the triangle `t` (corners x, y, z; `q` inside or on it), by
/// barycentric weights from orientation determinants evaluated with adaptive precision.
/// Unlike [`Plane`], this stays accurate for a thin triangle: on an edge the weight of the
/// opposite corner is exactly zero, so the height is the edge's, whichever of the two
/// triangles at the edge is asked.
pub fn interpolate(t: [[f64; 3]; 3], q: Point) -> f64 {
    let c = |k: usize| robust::Coord {
        x: t[k][0],
        y: t[k][1],
    };
    let p = robust::Coord { x: q.x, y: q.y };
    let w = [
        robust::orient2d(p, c(1), c(2)),
        robust::orient2d(c(0), p, c(2)),
        robust::orient2d(c(0), c(1), p),
    ];
    let total = w[0] + w[1] + w[2];
    if total == 0.0 {
        return (t[0][2] + t[1][2] + t[2][2]) / 3.0;
    }
    (w[0] * t[0][2] + w[1] * t[1][2] + w[2] * t[2][2]) / total
}

/// The full-resolution surface of a point set: the Delaunay triangulation of its points,
/// with their heights, linear in each triangle. It gives heights where there is no data
/// point (breakline and footprint vertices).
pub(crate) struct Tin(cdp_cdt::Cdt);

impl Tin {
    /// The surface of `points` (`[x, y, z]`), or `None` if they span no area.
    pub(crate) fn new(points: &[[f64; 3]]) -> Option<Tin> {
        let xy = points.iter().map(|p| Point::new(p[0], p[1])).collect();
        let z = points.iter().map(|p| p[2]).collect();
        let mut cdt = cdp_cdt::Cdt::with_points(xy, z).ok()?;
        let ids: Vec<u32> = (0..points.len() as u32).collect();
        cdt.insert_bulk(&ids).ok()?;
        (cdt.num_triangles() > 0).then_some(Tin(cdt))
    }

    /// The height of the surface at `p` ([`interpolate`] in the triangle that holds it): a
    /// data point's own z on it, NaN outside the points' convex hull.
    pub(crate) fn height(&self, p: Point) -> f64 {
        self.height_at(p, false)
    }

    /// [`Tin::height`], but outside the hull the plane of the hull triangle that sees `p`
    /// continued there: for points that are off the hull by a rounding only.
    pub(crate) fn height_extended(&self, p: Point) -> f64 {
        self.height_at(p, true)
    }

    fn height_at(&self, p: Point, extend: bool) -> f64 {
        use cdp_cdt::Location;
        let s = &self.0;
        let t = match s.locate(p, None) {
            Location::InTriangle(t) => t,
            Location::OnEdge(e) => e.triangle(),
            Location::OnVertex(v) => return s.height(v),
            Location::Outside(e) if extend => e.triangle(),
            _ => return f64::NAN,
        };
        let c = s.triangle(t).map(|v| {
            let q = s.point(v);
            [q.x, q.y, s.height(v)]
        });
        interpolate(c, p)
    }
}

/// The height at `q` of the triangle `t` (corners x, y, z; either orientation) if the
/// closed triangle contains `q`; `None` if it does not or if `t` is degenerate.
///
/// Containment is exact. The height is the barycentric combination of the corner heights
/// with weights `orient(opposite edge, q) / sum`, so it is exactly a corner's z at that
/// corner and a combination of the two ends on an edge. This is the store's point query;
/// it rounds differently from [`interpolate`] (other weights, divided before the sum), so
/// the two are kept apart rather than one serving both.
pub fn height_in_triangle(t: [[f64; 3]; 3], q: Point) -> Option<f64> {
    let c = |k: usize| robust::Coord {
        x: t[k][0],
        y: t[k][1],
    };
    let p = robust::Coord { x: q.x, y: q.y };
    let sign = match orient(
        Point::new(t[0][0], t[0][1]),
        Point::new(t[1][0], t[1][1]),
        Point::new(t[2][0], t[2][1]),
    ) {
        Orientation::CounterClockwise => 1.0,
        Orientation::Clockwise => -1.0,
        Orientation::Collinear => return None,
    };
    // Opposite each corner: the orientation of its opposite edge with q.
    let da = sign * robust::orient2d(c(1), c(2), p);
    let db = sign * robust::orient2d(c(2), c(0), p);
    let dc = sign * robust::orient2d(c(0), c(1), p);
    if da < 0.0 || db < 0.0 || dc < 0.0 {
        return None;
    }
    let sum = da + db + dc;
    // sum > 0: q cannot lie on the lines of all three edges of a proper triangle.
    Some((da / sum) * t[0][2] + (db / sum) * t[1][2] + (dc / sum) * t[2][2])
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
    // Boxes that at most touch: interiors are disjoint (float comparisons are exact).
    let (ba, bb) = (bbox(a), bbox(b));
    if ba[2] <= bb[0] || bb[2] <= ba[0] || ba[3] <= bb[1] || bb[3] <= ba[1] {
        return false;
    }
    !separates(a, b) && !separates(b, a)
}

fn separates(a: [Point; 3], b: [Point; 3]) -> bool {
    (0..3).any(|k| {
        let (p, q) = (a[k], a[(k + 1) % 3]);
        b.iter()
            .all(|&r| orient(p, q, r) != Orientation::CounterClockwise)
    })
}

/// Whether the closed segment pq meets the interior of the counter-clockwise triangle `t`
/// (exact): no edge line of `t` has the segment in its closed outer half-plane and the
/// segment's line does not have `t` in one of its closed half-planes.
pub fn segment_crosses_triangle(t: [Point; 3], p: Point, q: Point) -> bool {
    segment_meets_interior(t, (p, sides(t, p)), (q, sides(t, q)))
}

/// The side of each edge line of the counter-clockwise triangle `t` that `p` is on: entry
/// `k` is the orientation of (`t[k]`, `t[k + 1]`, `p`), counter-clockwise inside (exact).
#[inline]
pub fn sides(t: [Point; 3], p: Point) -> [Orientation; 3] {
    [
        orient(t[0], t[1], p),
        orient(t[1], t[2], p),
        orient(t[2], t[0], p),
    ]
}

/// [`segment_crosses_triangle`] for ends given with their [`sides`] of `t`, so that a walk
/// meeting an end again need not orient it again.
#[inline]
pub fn segment_meets_interior(
    t: [Point; 3],
    (p, sp): (Point, [Orientation; 3]),
    (q, sq): (Point, [Orientation; 3]),
) -> bool {
    use Orientation::*;
    if (0..3).any(|k| sp[k] != CounterClockwise && sq[k] != CounterClockwise) {
        return false;
    }
    // An end inside: the segment's line splits t.
    if sp.iter().all(|&o| o == CounterClockwise) || sq.iter().all(|&o| o == CounterClockwise) {
        return true;
    }
    let sides = t.map(|v| orient(p, q, v));
    !(sides.iter().all(|&o| o != CounterClockwise) || sides.iter().all(|&o| o != Clockwise))
}

/// Whether the closed segments ab and cd meet anywhere but at an end they share: a
/// crossing, a touch, or an overlap along a common line (exact).
pub fn segments_cross(a: Point, b: Point, c: Point, d: Point) -> bool {
    let shared = [(a, b, c, d), (a, b, d, c), (b, a, c, d), (b, a, d, c)]
        .into_iter()
        .find(|(s, _, t, _)| s == t);
    match shared {
        // From the shared end s, the other ends u and w: they meet elsewhere only along one
        // line in one direction (comparisons of floats are exact).
        Some((s, u, _, w)) => {
            let same = |x: f64, y: f64| {
                (x > 0.0 && y > 0.0) || (x < 0.0 && y < 0.0) || (x == 0.0 && y == 0.0)
            };
            orient(s, u, w) == Orientation::Collinear
                && same(u.x - s.x, w.x - s.x)
                && same(u.y - s.y, w.y - s.y)
        }
        None => segments_meet(a, b, c, d),
    }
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

/// A uniform grid of buckets over the triangles of one level (their bounding boxes), for
/// locating points independently of the builder's structures: a [`CellGrid`] of about one
/// cell per two triangles.
pub(crate) struct TriangleGrid {
    grid: CellGrid,
    /// Local index -> stored triangle id (filled after the error pass).
    pub(crate) ids: Vec<u32>,
}

impl TriangleGrid {
    /// The grid of the triangles `tris`, their corners at `xy(v)`.
    pub(crate) fn new(xy: impl Fn(u32) -> Point, tris: &[[u32; 3]]) -> Self {
        let boxes: Vec<[f64; 4]> = tris.iter().map(|t| bbox(t.map(&xy))).collect();
        let cells = (tris.len() / 2).max(1) as f64;
        let layout = Layout::by_count(
            bounds(boxes.iter().copied()),
            cells,
            4096,
            f64::MIN_POSITIVE,
        );
        TriangleGrid {
            grid: CellGrid::new(layout, &boxes),
            ids: Vec::new(),
        }
    }

    /// The local indices of the triangles whose boxes meet the cell of `p`.
    pub(crate) fn candidates(&self, p: Point) -> &[u32] {
        self.grid.at(p.x, p.y)
    }

    /// The local indices of the triangles whose boxes meet the cells of the box `b` (a
    /// triangle once per cell).
    pub(crate) fn candidates_in_box(&self, b: [f64; 4]) -> impl Iterator<Item = u32> + '_ {
        self.grid.in_box(b)
    }
}

/// The typical edge length of a mesh given by its triangles: the side of an equilateral
/// triangle of their mean area, h = sqrt(4 A / (√3 T)) (T taken as 1 when there are none).
/// The one formula behind [`crate::generalize::typical_edge_length`] (a level being built)
/// and [`crate::fidelity::typical_edge_length`] (a stored level).
pub fn typical_edge_length(triangles: impl IntoIterator<Item = [Point; 3]>) -> f64 {
    let (mut area, mut count) = (0.0, 0u64);
    for [a, b, c] in triangles {
        area += ((b.x - a.x) * (c.y - a.y) - (c.x - a.x) * (b.y - a.y)).abs() / 2.0;
        count += 1;
    }
    (4.0 * area / (3f64.sqrt() * count.max(1) as f64)).sqrt()
}

/// The bounding box `[min_x, min_y, max_x, max_y]` of boxes (of points: `[x, y, x, y]`);
/// infinite and empty, min above max, when there are none.
pub fn bounds(boxes: impl IntoIterator<Item = [f64; 4]>) -> [f64; 4] {
    let mut out = [
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    ];
    for b in boxes {
        out[0] = out[0].min(b[0]);
        out[1] = out[1].min(b[1]);
        out[2] = out[2].max(b[2]);
        out[3] = out[3].max(b[3]);
    }
    out
}

/// The bounding box `[min_x, min_y, max_x, max_y]` of a triangle.
pub fn bbox(t: [Point; 3]) -> [f64; 4] {
    [
        t[0].x.min(t[1].x).min(t[2].x),
        t[0].y.min(t[1].y).min(t[2].y),
        t[0].x.max(t[1].x).max(t[2].x),
        t[0].y.max(t[1].y).max(t[2].y),
    ]
}

/// Whether `p` lies in the closed box `b`.
#[inline]
pub fn point_in_box(p: Point, b: [f64; 4]) -> bool {
    b[0] <= p.x && p.x <= b[2] && b[1] <= p.y && p.y <= b[3]
}

/// Whether two boxes are apart (no common point); float comparisons are exact.
fn apart(a: [f64; 4], b: [f64; 4]) -> bool {
    a[2] < b[0] || a[0] > b[2] || a[3] < b[1] || a[1] > b[3]
}

/// The corners of a box, counter-clockwise from `(min_x, min_y)`.
fn corners(b: [f64; 4]) -> [Point; 4] {
    [
        Point::new(b[0], b[1]),
        Point::new(b[2], b[1]),
        Point::new(b[2], b[3]),
        Point::new(b[0], b[3]),
    ]
}

/// Whether the closed segment ab meets a side of the box with corners `k`.
fn meets_boundary(a: Point, b: Point, k: &[Point; 4]) -> bool {
    (0..4).any(|j| segments_meet(a, b, k[j], k[(j + 1) % 4]))
}

/// Whether the closed segment ab (a point if a = b) meets the closed box `b` (exact).
pub fn segment_meets_box(a: Point, b: Point, bx: [f64; 4]) -> bool {
    if point_in_box(a, bx) || point_in_box(b, bx) {
        return true;
    }
    let sb = [a.x.min(b.x), a.y.min(b.y), a.x.max(b.x), a.y.max(b.y)];
    !apart(sb, bx) && meets_boundary(a, b, &corners(bx))
}

/// Whether the closed triangle `t` (either orientation, degenerate allowed) and the closed
/// box `b` meet (exact): a corner of `t` lies in the box, a corner of the box in `t`, or an
/// edge of `t` crosses a side of the box.
pub fn triangle_meets_box(t: [Point; 3], b: [f64; 4]) -> bool {
    if apart(bbox(t), b) {
        return false;
    }
    if t.iter().any(|&p| point_in_box(p, b)) {
        return true;
    }
    let k = corners(b);
    let ccw = match orient(t[0], t[1], t[2]) {
        Orientation::CounterClockwise => Some(t),
        Orientation::Clockwise => Some([t[0], t[2], t[1]]),
        Orientation::Collinear => None,
    };
    if ccw.is_some_and(|t| k.iter().any(|&c| in_closed_triangle(t, c))) {
        return true;
    }
    (0..3).any(|i| meets_boundary(t[i], t[(i + 1) % 3], &k))
}

/// Whether two closed segments share a point (exact).
pub fn segments_meet(a: Point, b: Point, c: Point, d: Point) -> bool {
    use Orientation::*;
    let (o1, o2, o3, o4) = (
        orient(a, b, c),
        orient(a, b, d),
        orient(c, d, a),
        orient(c, d, b),
    );
    if o1 != o2
        && o3 != o4
        && o1 != Collinear
        && o2 != Collinear
        && o3 != Collinear
        && o4 != Collinear
    {
        return true;
    }
    let on = |p: Point, q: Point, r: Point| {
        orient(p, q, r) == Collinear
            && p.x.min(q.x) <= r.x
            && r.x <= p.x.max(q.x)
            && p.y.min(q.y) <= r.y
            && r.y <= p.y.max(q.y)
    };
    on(a, b, c) || on(a, b, d) || on(c, d, a) || on(c, d, b) || (o1 != o2 && o3 != o4)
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

    fn p(x: f64, y: f64) -> Point {
        Point::new(x, y)
    }

    #[test]
    fn triangle_box_cases() {
        let t = [p(0.0, 0.0), p(4.0, 0.0), p(0.0, 4.0)];
        let tc = [t[0], t[2], t[1]]; // clockwise
        for t in [t, tc] {
            assert!(triangle_meets_box(t, [1.0, 1.0, 1.5, 1.5])); // box inside
            assert!(triangle_meets_box(t, [-1.0, -1.0, 5.0, 5.0])); // tri inside
            assert!(triangle_meets_box(t, [2.0, 2.0, 3.0, 3.0])); // touches hypotenuse
            assert!(!triangle_meets_box(t, [2.0 + 1e-12, 2.0 + 1e-12, 3.0, 3.0]));
            assert!(triangle_meets_box(t, [4.0, 0.0, 4.0, 0.0])); // point box on vertex
            assert!(triangle_meets_box(t, [1.0, 1.0, 1.0, 1.0])); // point box inside
            assert!(triangle_meets_box(t, [-1.0, 1.0, 5.0, 1.5])); // crossing band
            assert!(!triangle_meets_box(t, [3.0, 3.0, 5.0, 5.0]));
            assert!(!triangle_meets_box(t, [-2.0, -2.0, -1.0, 5.0]));
        }
        // degenerate triangle: a segment from (0,0) to (4,4)
        let d = [p(0.0, 0.0), p(2.0, 2.0), p(4.0, 4.0)];
        assert!(triangle_meets_box(d, [1.0, 0.0, 3.0, 1.0]));
        assert!(!triangle_meets_box(d, [2.0, 0.0, 3.0, 1.0]));
        assert!(!triangle_meets_box(d, [5.0, 5.0, 6.0, 6.0]));
    }

    #[test]
    fn heights_in_triangles() {
        let t = [[0.0, 0.0, 1.0], [4.0, 0.0, 5.0], [0.0, 4.0, 9.0]];
        let tc = [t[0], t[2], t[1]];
        for t in [t, tc] {
            for v in t {
                assert_eq!(height_in_triangle(t, p(v[0], v[1])), Some(v[2]));
            }
            assert_eq!(height_in_triangle(t, p(2.0, 0.0)), Some(3.0));
            assert_eq!(height_in_triangle(t, p(1.0, 1.0)), Some(1.0 + 1.0 + 2.0));
            assert_eq!(height_in_triangle(t, p(2.0, 2.0)), Some(7.0)); // on the hypotenuse
            assert_eq!(height_in_triangle(t, p(2.0, 2.0 + 1e-12)), None);
            assert_eq!(height_in_triangle(t, p(-1e-300, 1.0)), None);
        }
        let d = [[0.0, 0.0, 0.0], [2.0, 2.0, 0.0], [4.0, 4.0, 0.0]];
        assert_eq!(height_in_triangle(d, p(1.0, 1.0)), None);
    }

    #[test]
    fn segment_box_cases() {
        let (a, b) = (p(0.0, 0.0), p(4.0, 4.0));
        assert!(segment_meets_box(a, b, [1.0, 0.0, 3.0, 1.0]));
        assert!(segment_meets_box(a, b, [1.0, 1.0, 1.0, 1.0]));
        assert!(!segment_meets_box(a, b, [2.0, 0.0, 3.0, 1.0]));
        assert!(segment_meets_box(a, a, [0.0, 0.0, 0.0, 0.0]));
        assert!(!segment_meets_box(a, a, [0.5, 0.0, 1.0, 0.0]));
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
