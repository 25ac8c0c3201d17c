//! The kernel's self-check: every violation, found with exact predicates.

use std::collections::HashSet;

use crate::predicates::{in_circle, orient, Orientation};
use crate::{Cdt, ConstraintId, TriangleId, VertexId, NONE};

/// One thing wrong with a triangulation.
#[derive(Clone, Debug, PartialEq)]
pub enum Violation {
    /// A live triangle refers to a vertex outside the store, or twice to one vertex.
    BadVertex { triangle: TriangleId },
    /// A live triangle is not strictly counter-clockwise.
    NotCounterClockwise { triangle: TriangleId },
    /// `twin(twin(e)) != e`, or the twins do not join the same two vertices.
    TwinMismatch { edge: u32 },
    /// A twin points into a dead triangle.
    DeadTwin { edge: u32 },
    /// The two half-edges of an edge disagree about its constraint.
    ConstraintMismatch { edge: u32 },
    /// `vertex_edge` of a mesh vertex does not leave it, or points at a dead triangle.
    VertexEdge { vertex: VertexId },
    /// A vertex that should be in the mesh is in no triangle.
    MissingVertex { vertex: VertexId },
    /// V - E + F != 1 for the triangulated disc.
    Euler {
        vertices: usize,
        edges: usize,
        faces: usize,
    },
    /// The hull is not one closed convex counter-clockwise cycle.
    Hull { at: VertexId, what: &'static str },
    /// A non-constraint interior edge is not locally Delaunay: `opposite` is strictly inside
    /// the circumcircle of `triangle`.
    NotDelaunay {
        triangle: TriangleId,
        opposite: VertexId,
    },
    /// A live constraint is not a chain of constraint edges from one end to the other.
    ConstraintMissing { constraint: ConstraintId },
    /// An edge carries the id of a constraint that does not exist or was removed.
    StaleConstraint { edge: u32 },
    /// The live-triangle or mesh-vertex counters disagree with the arrays.
    Counters { what: &'static str },
}

impl std::fmt::Display for Violation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{self:?}")
    }
}

impl Cdt {
    /// Checks everything the kernel promises and returns every violation found (empty
    /// when the triangulation is a valid CDT): vertex references, strict counter-clockwise
    /// orientation, twin symmetry, constraint agreement, the Euler count, a convex hull,
    /// local Delaunay-ness of every non-constraint interior edge (exact incircle), every
    /// live constraint present as a chain of edges.
    pub fn check(&self) -> Vec<Violation> {
        let mut out = Vec::new();
        let n_points = self.num_points() as u32;
        let slots = self.triangle_slots() as u32;
        let mut live = 0usize;
        let mut in_tri = vec![false; self.num_points()];
        let mut half_edges = 0usize;
        let mut hull_edges = 0usize;
        for t in 0..slots {
            if !self.is_live(TriangleId(t)) {
                continue;
            }
            live += 1;
            let [a, b, c] = self.triangle(TriangleId(t));
            if [a, b, c].iter().any(|v| v.0 >= n_points) || a == b || b == c || a == c {
                out.push(Violation::BadVertex {
                    triangle: TriangleId(t),
                });
                continue;
            }
            for v in [a, b, c] {
                in_tri[v.index()] = true;
            }
            if orient(self.point(a), self.point(b), self.point(c)) != Orientation::CounterClockwise
            {
                out.push(Violation::NotCounterClockwise {
                    triangle: TriangleId(t),
                });
            }
            for e in 3 * t..3 * t + 3 {
                half_edges += 1;
                let f = self.twin(e);
                if f == NONE {
                    hull_edges += 1;
                } else if f as usize >= self.twins.len() || self.tri_vertices[f as usize] == NONE {
                    out.push(Violation::DeadTwin { edge: e });
                    continue;
                } else if self.twin(f) != e
                    || self.org(f) != self.dest(e)
                    || self.dest(f) != self.org(e)
                {
                    out.push(Violation::TwinMismatch { edge: e });
                    continue;
                }
                if f != NONE && self.constraint_of(e) != self.constraint_of(f) {
                    out.push(Violation::ConstraintMismatch { edge: e });
                }
                if let Some(c) = self.constraint_of(e) {
                    if !self.constraints.get(c as usize).is_some_and(|r| r.alive) {
                        out.push(Violation::StaleConstraint { edge: e });
                    }
                }
                // Local Delaunay test, once per interior edge.
                if f != NONE && e < f && self.constraint_of(e).is_none() {
                    let (pa, pb, pc) = (
                        self.pt(self.org(e)),
                        self.pt(self.dest(e)),
                        self.pt(self.apex(e)),
                    );
                    let d = self.apex(f);
                    if in_circle(pa, pb, pc, self.pt(d)) {
                        out.push(Violation::NotDelaunay {
                            triangle: TriangleId(t),
                            opposite: VertexId(d),
                        });
                    }
                }
            }
        }
        if live != self.live_triangles {
            out.push(Violation::Counters {
                what: "live triangles",
            });
        }
        let mut mesh_vertices = 0usize;
        for (v, &inside) in in_tri.iter().enumerate() {
            let e = self.vertex_edge[v];
            if e == NONE {
                if inside {
                    out.push(Violation::VertexEdge {
                        vertex: VertexId(v as u32),
                    });
                }
                continue;
            }
            mesh_vertices += 1;
            if e as usize >= self.tri_vertices.len() || self.tri_vertices[e as usize] != v as u32 {
                out.push(Violation::VertexEdge {
                    vertex: VertexId(v as u32),
                });
            }
        }
        if live > 0 && mesh_vertices != self.mesh_vertices {
            out.push(Violation::Counters {
                what: "mesh vertices",
            });
        }
        if live > 0 {
            let edges = (half_edges + hull_edges) / 2;
            if mesh_vertices as i64 - edges as i64 + live as i64 != 1 {
                out.push(Violation::Euler {
                    vertices: mesh_vertices,
                    edges,
                    faces: live,
                });
            }
            self.check_hull(hull_edges, &mut out);
        }
        for (i, r) in self.constraints.iter().enumerate() {
            if !r.alive {
                continue;
            }
            let chain = self.constraint_chain(i as u32, r.a.0, r.b.0);
            let end = chain.last().map(|&h| {
                let (o, d) = (self.org(h), self.dest(h));
                if o == r.b.0 || d == r.b.0 {
                    r.b.0
                } else {
                    NONE
                }
            });
            if end != Some(r.b.0) {
                out.push(Violation::ConstraintMissing {
                    constraint: ConstraintId(i as u32),
                });
            }
        }
        out
    }

    fn check_hull(&self, hull_edges: usize, out: &mut Vec<Violation>) {
        let Some(start) = self.any_hull_edge() else {
            out.push(Violation::Hull {
                at: VertexId(NONE),
                what: "no hull edge",
            });
            return;
        };
        let mut seen = HashSet::new();
        let mut e = start;
        loop {
            if !seen.insert(e) {
                out.push(Violation::Hull {
                    at: VertexId(self.org(e)),
                    what: "hull cycle revisits an edge",
                });
                return;
            }
            let n = self.hull_next(e);
            let (a, b, c) = (
                self.pt(self.org(e)),
                self.pt(self.dest(e)),
                self.pt(self.dest(n)),
            );
            if self.org(n) != self.dest(e) {
                out.push(Violation::Hull {
                    at: VertexId(self.dest(e)),
                    what: "hull edges do not chain",
                });
                return;
            }
            if orient(a, b, c) == Orientation::Clockwise {
                out.push(Violation::Hull {
                    at: VertexId(self.dest(e)),
                    what: "hull turns clockwise (not convex)",
                });
            }
            e = n;
            if e == start || seen.len() > hull_edges {
                break;
            }
        }
        if seen.len() != hull_edges {
            out.push(Violation::Hull {
                at: VertexId(self.org(start)),
                what: "more than one hull cycle",
            });
        }
    }
}
