//! Point location by walking.

use crate::predicates::{orient, Orientation};
use crate::{Cdt, EdgeId, Point, TriangleId, VertexId, NONE};

/// Where a point lies relative to the mesh.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Location {
    /// Strictly inside a triangle.
    InTriangle(TriangleId),
    /// In the relative interior of an edge; the half-edge given belongs to a live triangle
    /// (its twin, if any, is the other side).
    OnEdge(EdgeId),
    /// Exactly on a vertex.
    OnVertex(VertexId),
    /// Strictly outside the hull; the half-edge is a hull edge that sees the point
    /// (the point is strictly to its right).
    Outside(EdgeId),
    /// The mesh has no triangle yet.
    NoTriangle,
}

/// A tiny xorshift generator: the walk picks its first edge at random, which makes it
/// terminate with probability 1 on any triangulation (Devillers, Pion and Teillaud,
/// "Walking in a triangulation", 2002), constrained or not.
struct Rng(u32);
impl Rng {
    fn next(&mut self) -> u32 {
        let mut x = self.0;
        x ^= x << 13;
        x ^= x >> 17;
        x ^= x << 5;
        self.0 = x;
        x
    }
}

impl Cdt {
    /// Locates `p` by a stochastic visibility walk starting from `hint` (a live triangle),
    /// or from the most recently created triangle.
    ///
    /// The result is exact: every test is an exact orientation. The walk is bounded; should
    /// it exceed its bound, a scan over all triangles answers instead, so it never loops.
    pub fn locate(&self, p: Point, hint: Option<TriangleId>) -> Location {
        if self.live_triangles == 0 {
            return Location::NoTriangle;
        }
        let start = match hint {
            Some(t) if self.is_live(t) => t.0,
            _ => self.start_triangle(p),
        };
        self.walk(p, start)
    }

    pub(crate) fn start_triangle(&self, p: Point) -> u32 {
        if let Some(v) = self.hints.lookup(p) {
            let e = self.vertex_edge[v as usize];
            if e != NONE {
                return e / 3;
            }
        }
        if self.last_triangle != NONE && self.is_live(TriangleId(self.last_triangle)) {
            return self.last_triangle;
        }
        (0..self.triangle_slots() as u32)
            .find(|&t| self.is_live(TriangleId(t)))
            .expect("a live triangle exists")
    }

    fn walk(&self, p: Point, start: u32) -> Location {
        let mut rng = Rng((p.x.to_bits() ^ p.y.to_bits().rotate_left(17)) as u32 | 1);
        let mut t = start;
        let mut came_from = NONE;
        let limit = 4 * self.live_triangles + 64;
        'steps: for _ in 0..limit {
            let r = rng.next() % 3;
            let mut on_line = [false; 3];
            for k in 0..3 {
                let i = (r + k) % 3;
                let e = 3 * t + i;
                if e == came_from {
                    continue;
                }
                let a = self.pt(self.tri_vertices[e as usize]);
                let b = self.pt(self.tri_vertices[Self::next(e) as usize]);
                match orient(a, b, p) {
                    Orientation::Clockwise => {
                        let f = self.twins[e as usize];
                        if f == NONE {
                            return Location::Outside(EdgeId(e));
                        }
                        came_from = f;
                        t = f / 3;
                        continue 'steps;
                    }
                    Orientation::Collinear => on_line[i as usize] = true,
                    Orientation::CounterClockwise => {}
                }
            }
            return self.classify(t, on_line);
        }
        self.locate_by_scan(p)
    }

    /// The location of a point known to be in the closed triangle `t`, from the edges
    /// whose lines contain it.
    fn classify(&self, t: u32, on_line: [bool; 3]) -> Location {
        match on_line {
            [false, false, false] => Location::InTriangle(TriangleId(t)),
            [true, false, false] => Location::OnEdge(EdgeId(3 * t)),
            [false, true, false] => Location::OnEdge(EdgeId(3 * t + 1)),
            [false, false, true] => Location::OnEdge(EdgeId(3 * t + 2)),
            // On the lines of two edges: their common vertex.
            [true, true, false] => {
                Location::OnVertex(VertexId(self.tri_vertices[3 * t as usize + 1]))
            }
            [false, true, true] => {
                Location::OnVertex(VertexId(self.tri_vertices[3 * t as usize + 2]))
            }
            [true, false, true] => Location::OnVertex(VertexId(self.tri_vertices[3 * t as usize])),
            [true, true, true] => unreachable!("live triangles have positive area"),
        }
    }

    /// Exhaustive location: the fallback of a walk that ran too long.
    fn locate_by_scan(&self, p: Point) -> Location {
        for t in 0..self.triangle_slots() as u32 {
            if !self.is_live(TriangleId(t)) {
                continue;
            }
            let mut on_line = [false; 3];
            let mut inside = true;
            for i in 0..3u32 {
                let e = 3 * t + i;
                let a = self.pt(self.org(e));
                let b = self.pt(self.dest(e));
                match orient(a, b, p) {
                    Orientation::Clockwise => {
                        inside = false;
                        break;
                    }
                    Orientation::Collinear => on_line[i as usize] = true,
                    Orientation::CounterClockwise => {}
                }
            }
            if inside {
                return self.classify(t, on_line);
            }
        }
        for e in 0..self.tri_vertices.len() as u32 {
            if self.tri_vertices[e as usize] != NONE
                && self.twins[e as usize] == NONE
                && orient(self.pt(self.org(e)), self.pt(self.dest(e)), p) == Orientation::Clockwise
            {
                return Location::Outside(EdgeId(e));
            }
        }
        unreachable!("a point is inside, on, or outside the hull")
    }
}
