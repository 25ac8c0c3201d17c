//! The concave outline of scattered points by a maximum edge length (`cdp build --max-edge`).
//!
//! # The rule
//! Start from the Delaunay triangulation of the points and drop boundary triangles, longest
//! boundary edge first: a triangle whose edge on the boundary is longer than `max_edge` is
//! dropped — unless its third corner is on the boundary already, which would pinch the
//! region at that point (Duckham et al.'s χ-shape, 2008). What is left is one simple polygon
//! whose boundary, the outline, runs through data points only (counter-clockwise); every
//! data point is a corner of a triangle left, so every point lies inside or on it and none
//! is dropped. No edge of the outline is longer than `max_edge`, except where dropping a
//! triangle would pinch the region. The outline bounds the outer edge only: gaps inside the
//! data (a lake without returns) stay triangulated; erase them with `--erase`.
//!
//! # Complexity
//! O(n log n): the Delaunay triangulation, and each triangle dropped once through a heap of
//! boundary edges.

use std::collections::BinaryHeap;

use cdp_cdt::{Cdt, Point, TriangleId, VertexId};

/// Why there is no outline.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConcaveError {
    #[error("--max-edge {0}: the length must be a positive number")]
    Length(f64),
    #[error("the points do not span an area: {0}")]
    Degenerate(String),
}

/// A boundary edge waiting in the heap: its squared length, then the triangle and edge
/// (ordered by length, ties by triangle and edge).
struct Waiting(f64, u32, usize);

impl PartialEq for Waiting {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other).is_eq()
    }
}

impl Eq for Waiting {}

impl PartialOrd for Waiting {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for Waiting {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.0
            .total_cmp(&other.0)
            .then(self.1.cmp(&other.1))
            .then(self.2.cmp(&other.2))
    }
}

/// The outline of `points` by `max_edge` (see the module docs): one ring of `[x, y, z]`
/// of the points, counter-clockwise.
///
/// # Errors
/// A length that is not positive; points that do not span an area.
pub fn max_edge_outline(
    points: &[[f64; 3]],
    max_edge: f64,
) -> Result<Vec<Vec<[f64; 3]>>, ConcaveError> {
    if !(max_edge.is_finite() && max_edge > 0.0) {
        return Err(ConcaveError::Length(max_edge));
    }
    let xy: Vec<Point> = points.iter().map(|p| Point::new(p[0], p[1])).collect();
    let cdt = Cdt::bulk(xy).map_err(|e| ConcaveError::Degenerate(e.to_string()))?;
    let limit = max_edge * max_edge;
    let length2 = |a: VertexId, b: VertexId| {
        let (p, q) = (cdt.point(a), cdt.point(b));
        (p.x - q.x).powi(2) + (p.y - q.y).powi(2)
    };
    let ends = |t: TriangleId, k: usize| {
        let v = cdt.triangle(t);
        (v[k], v[(k + 1) % 3])
    };
    let mut dropped = vec![false; cdt.triangle_slots()];
    let mut on_boundary = vec![false; points.len()];
    let mut heap = BinaryHeap::new();
    for (t, _) in cdt.triangles() {
        for k in 0..3 {
            if cdt.neighbor(t, k).is_none() {
                let (a, b) = ends(t, k);
                on_boundary[a.index()] = true;
                on_boundary[b.index()] = true;
                heap.push(Waiting(length2(a, b), t.0, k));
            }
        }
    }
    while let Some(Waiting(len2, t, k)) = heap.pop() {
        if len2 <= limit {
            break;
        }
        let t = TriangleId(t);
        let apex = cdt.triangle(t)[(k + 2) % 3];
        if dropped[t.index()] || on_boundary[apex.index()] {
            continue;
        }
        dropped[t.index()] = true;
        on_boundary[apex.index()] = true;
        // The two other edges bound the region now, seen from the triangles beyond them
        // (both are there and kept: an edge of the boundary would have its apex on it).
        for j in [(k + 1) % 3, (k + 2) % 3] {
            let n = cdt.neighbor(t, j).expect("an inner edge");
            let m = (0..3)
                .find(|&m| cdt.neighbor(n, m) == Some(t))
                .expect("twins");
            let (a, b) = ends(n, m);
            heap.push(Waiting(length2(a, b), n.0, m));
        }
    }
    // The boundary of the triangles left, each edge with them on its left, chained.
    let mut next = vec![u32::MAX; points.len()];
    let mut start = None;
    for (t, _) in cdt.triangles().filter(|(t, _)| !dropped[t.index()]) {
        for k in 0..3 {
            if cdt.neighbor(t, k).is_none_or(|n| dropped[n.index()]) {
                let (a, b) = ends(t, k);
                next[a.index()] = b.0;
                start.get_or_insert(a.0);
            }
        }
    }
    let start = start.expect("a triangle is left");
    let mut ring = vec![points[start as usize]];
    let mut at = next[start as usize];
    while at != start {
        ring.push(points[at as usize]);
        at = next[at as usize];
    }
    Ok(vec![ring])
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 5 x 5 grid of points with the middle of its top row missing: the notch is cut out
    /// when its edges are longer than the limit, and every point stays on or inside.
    #[test]
    fn a_notch_is_cut_when_its_edges_are_longer_than_the_limit() {
        let mut points = Vec::new();
        for y in 0..5 {
            for x in 0..5 {
                let notch = (y == 4 && (1..4).contains(&x)) || (y == 3 && x == 2);
                if !notch {
                    points.push([f64::from(x), f64::from(y), 0.0]);
                }
            }
        }
        let area = |r: &[[f64; 3]]| {
            crate::footprint::signed_area(&r.iter().map(|v| [v[0], v[1]]).collect::<Vec<_>>())
        };
        // Long enough: the convex hull.
        let hull = max_edge_outline(&points, 10.0).unwrap();
        assert_eq!(hull.len(), 1);
        assert_eq!(area(&hull[0]), 16.0);
        // Unit edges only: the notch (the square below the missing points, less its
        // triangles with an edge on the grid) is cut out.
        let cut = max_edge_outline(&points, 1.0).unwrap();
        assert!(area(&cut[0]) < 16.0, "{}", area(&cut[0]));
        assert!(area(&cut[0]) > 0.0);
        // Every point is a vertex of the ring or inside it: the ring keeps the corners.
        for c in [[0.0, 0.0], [4.0, 0.0], [4.0, 4.0], [0.0, 4.0]] {
            assert!(cut[0].iter().any(|v| v[0] == c[0] && v[1] == c[1]));
        }
    }

    #[test]
    fn a_length_that_is_not_positive_is_refused() {
        let p = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
        assert_eq!(max_edge_outline(&p, 0.0), Err(ConcaveError::Length(0.0)));
        assert!(max_edge_outline(&p, f64::NAN).is_err());
    }
}
