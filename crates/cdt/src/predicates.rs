//! Exact geometric predicates (Shewchuk's adaptive arithmetic, via the `robust` crate).
//!
//! Every topological decision in the kernel goes through these two functions; there is no
//! epsilon anywhere. Sign conventions are those of a right-handed (x right, y up) plane.

use crate::Point;

/// The turn made by the path `a -> b -> c`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Orientation {
    /// `c` lies strictly to the left of the directed line `a -> b`.
    CounterClockwise,
    /// `c` lies strictly to the right of the directed line `a -> b`.
    Clockwise,
    /// `a`, `b` and `c` lie on one line (exactly).
    Collinear,
}

#[inline]
fn coord(p: Point) -> robust::Coord<f64> {
    robust::Coord { x: p.x, y: p.y }
}

/// The exact orientation of the triangle `(a, b, c)`.
#[inline]
pub fn orient(a: Point, b: Point, c: Point) -> Orientation {
    let d = robust::orient2d(coord(a), coord(b), coord(c));
    if d > 0.0 {
        Orientation::CounterClockwise
    } else if d < 0.0 {
        Orientation::Clockwise
    } else {
        Orientation::Collinear
    }
}

/// Whether `d` lies strictly inside the circle through `a`, `b`, `c`, which must be in
/// counter-clockwise order. Cocircular points are *not* inside: ties never cause a flip,
/// which is what makes flipping terminate on grids.
#[inline]
pub fn in_circle(a: Point, b: Point, c: Point, d: Point) -> bool {
    robust::incircle(coord(a), coord(b), coord(c), coord(d)) > 0.0
}
