//! Point insertion: split, then restore the Delaunay property by flipping (Lawson).

use crate::locate::Location;
use crate::predicates::{in_circle, orient, Orientation};
use crate::{Cdt, CdtError, Insertion, Point, TriangleId, VertexId, NONE};

impl Cdt {
    /// Inserts a new point with height `z`, starting the walk at `hint` if given.
    ///
    /// Every case of the result:
    /// * strictly inside a triangle: the triangle is split in three;
    /// * on an edge: the edge and its one or two triangles are split; on a constraint edge,
    ///   both halves keep the constraint's id;
    /// * outside the hull: the point is joined to every hull edge that sees it;
    /// * on an existing vertex: nothing changes; the result names that vertex with
    ///   `existed: true`, and the point is not stored;
    /// * while the mesh has no triangle (all points so far collinear): the point is stored
    ///   and waits; the first point off their line creates the first triangles.
    ///
    /// Then every non-constraint edge made illegal is flipped until the mesh is a CDT.
    ///
    /// # Errors
    /// [`CdtError::NonFinite`] for a NaN or infinite coordinate; nothing is changed.
    pub fn insert(
        &mut self,
        p: Point,
        z: f64,
        hint: Option<TriangleId>,
    ) -> Result<Insertion<'_>, CdtError> {
        if !p.is_finite() {
            return Err(CdtError::NonFinite {
                index: self.num_points(),
                x: p.x,
                y: p.y,
            });
        }
        let loc = self.locate(p, hint);
        if let Location::OnVertex(v) = loc {
            self.begin_op();
            self.end_op();
            return Ok(Insertion {
                vertex: v,
                existed: true,
                change: &self.report,
            });
        }
        if loc == Location::NoTriangle {
            if let Some(v) = self.pending.iter().copied().find(|&v| self.pt(v) == p) {
                self.begin_op();
                self.end_op();
                return Ok(Insertion {
                    vertex: VertexId(v),
                    existed: true,
                    change: &self.report,
                });
            }
        }
        let v = self.num_points() as u32;
        self.points.push(p);
        self.heights.push(z);
        self.vertex_edge.push_none();
        self.insert_located(v, loc);
        Ok(Insertion {
            vertex: VertexId(v),
            existed: false,
            change: &self.report,
        })
    }

    /// Inserts stored point `v` (see [`Cdt::with_points`]) into the mesh, with the same
    /// cases as [`Cdt::insert`]. If a vertex already stands at its position, nothing changes
    /// and that vertex is returned with `existed: true`; if `v` itself is already in the mesh,
    /// likewise.
    ///
    /// # Errors
    /// [`CdtError::NoSuchVertex`] if `v` is not in the store.
    pub fn insert_vertex(
        &mut self,
        v: VertexId,
        hint: Option<TriangleId>,
    ) -> Result<Insertion<'_>, CdtError> {
        if v.index() >= self.num_points() {
            return Err(CdtError::NoSuchVertex(v));
        }
        let p = self.point(v);
        let loc = self.locate(p, hint);
        let existing = match loc {
            Location::OnVertex(w) => Some(w),
            Location::NoTriangle => self
                .pending
                .iter()
                .copied()
                .find(|&w| self.pt(w) == p)
                .map(VertexId),
            _ => None,
        };
        if let Some(w) = existing {
            self.begin_op();
            self.end_op();
            return Ok(Insertion {
                vertex: w,
                existed: true,
                change: &self.report,
            });
        }
        self.insert_located(v.0, loc);
        Ok(Insertion {
            vertex: v,
            existed: false,
            change: &self.report,
        })
    }

    /// Inserts stored vertex `v` at a location already found (not `OnVertex`).
    pub(crate) fn insert_located(&mut self, v: u32, loc: Location) {
        self.begin_op();
        self.insert_located_within_op(v, loc);
        self.end_op();
    }

    /// [`Cdt::insert_located`] as part of a larger operation (no report reset).
    pub(crate) fn insert_located_within_op(&mut self, v: u32, loc: Location) {
        let mut stack = Vec::new();
        match loc {
            Location::InTriangle(t) => self.split_triangle(t.0, v, &mut stack),
            Location::OnEdge(e) => self.split_edge(e.0, v, &mut stack),
            Location::Outside(e) => self.add_outside(e.0, v, &mut stack),
            Location::NoTriangle => self.add_pending(v),
            Location::OnVertex(_) => unreachable!("handled by the callers"),
        }
        if self.vertex_edge[v as usize] != NONE {
            self.mesh_vertices += 1;
            self.note_vertex(v);
        }
        self.legalize_around(v, &mut stack);
    }

    /// Splits triangle `t = (a, b, c)` at `p` into `(a, b, p)`, `(b, c, p)`, `(c, a, p)`.
    fn split_triangle(&mut self, t: u32, p: u32, stack: &mut Vec<u32>) {
        let e = 3 * t;
        let [a, b, c] = [self.org(e), self.org(e + 1), self.org(e + 2)];
        let outer = [self.twin(e), self.twin(e + 1), self.twin(e + 2)];
        let cons = [
            self.raw_constraint(e),
            self.raw_constraint(e + 1),
            self.raw_constraint(e + 2),
        ];
        self.kill(t);
        let t0 = self.alloc(a, b, p);
        let t1 = self.alloc(b, c, p);
        let t2 = self.alloc(c, a, p);
        for (i, &n) in [t0, t1, t2].iter().enumerate() {
            self.attach(3 * n, outer[i], cons[i]);
            stack.push(3 * n);
        }
        // In each new triangle, slot 1 runs to p and slot 2 leaves it.
        self.pair(3 * t0 + 1, 3 * t1 + 2);
        self.pair(3 * t1 + 1, 3 * t2 + 2);
        self.pair(3 * t2 + 1, 3 * t0 + 2);
    }

    /// Splits the edge of half-edge `e` at `p`, which lies in its relative interior.
    ///
    /// ```text
    ///          c                       c
    ///         / \                     /|\
    ///        / e \                   / | \
    ///       a --p-- b      ->       a--p--b
    ///        \ f /                   \ | /
    ///         \ /                     \|/
    ///          d                       d
    /// ```
    /// A constraint on `a-b` is kept by both halves `a-p` and `p-b`.
    pub(crate) fn split_edge(&mut self, e: u32, p: u32, stack: &mut Vec<u32>) {
        let f = self.twin(e);
        let (a, b, c) = (self.org(e), self.dest(e), self.apex(e));
        let k = self.raw_constraint(e);
        let (bc, ca) = (Self::next(e), Self::prev(e));
        let outer_bc = (self.twin(bc), self.raw_constraint(bc));
        let outer_ca = (self.twin(ca), self.raw_constraint(ca));
        let other = if f != NONE {
            let (ad, db) = (Self::next(f), Self::prev(f));
            Some((
                self.apex(f),
                (self.twin(ad), self.raw_constraint(ad)),
                (self.twin(db), self.raw_constraint(db)),
            ))
        } else {
            None
        };
        self.kill(e / 3);
        if f != NONE {
            self.kill(f / 3);
        }
        let n0 = self.alloc(c, a, p);
        let n1 = self.alloc(b, c, p);
        self.attach(3 * n0, outer_ca.0, outer_ca.1);
        self.attach(3 * n1, outer_bc.0, outer_bc.1);
        self.pair(3 * n0 + 2, 3 * n1 + 1);
        self.set_constraint(3 * n0 + 1, k);
        self.set_constraint(3 * n1 + 2, k);
        stack.extend([3 * n0, 3 * n1]);
        if let Some((d, outer_ad, outer_db)) = other {
            let n2 = self.alloc(a, d, p);
            let n3 = self.alloc(d, b, p);
            self.attach(3 * n2, outer_ad.0, outer_ad.1);
            self.attach(3 * n3, outer_db.0, outer_db.1);
            self.pair(3 * n2 + 1, 3 * n3 + 2);
            self.pair(3 * n0 + 1, 3 * n2 + 2);
            self.pair(3 * n3 + 1, 3 * n1 + 2);
            self.set_constraint(3 * n2 + 2, k);
            self.set_constraint(3 * n3 + 1, k);
            stack.extend([3 * n2, 3 * n3]);
        }
    }

    /// Joins `p`, strictly outside the hull, to the chain of hull edges that see it;
    /// `e` is one of them.
    fn add_outside(&mut self, e: u32, p: u32, stack: &mut Vec<u32>) {
        let pp = self.pt(p);
        let sees = |cdt: &Cdt, h: u32| {
            orient(cdt.pt(cdt.org(h)), cdt.pt(cdt.dest(h)), pp) == Orientation::Clockwise
        };
        let mut first = e;
        loop {
            let h = self.hull_prev(first);
            if h == e || !sees(self, h) {
                break;
            }
            first = h;
        }
        let mut chain = vec![first];
        loop {
            let h = self.hull_next(*chain.last().unwrap());
            if h == first || !sees(self, h) {
                break;
            }
            chain.push(h);
        }
        // Hull edge h = a_{j-1} -> a_j gets the triangle (a_j, a_{j-1}, p).
        let mut prev_tri = NONE;
        for h in chain {
            let (a0, a1) = (self.org(h), self.dest(h));
            let k = self.raw_constraint(h);
            let t = self.alloc(a1, a0, p);
            self.attach(3 * t, h, k);
            if prev_tri != NONE {
                self.pair(3 * prev_tri + 2, 3 * t + 1);
            }
            prev_tri = t;
            stack.push(3 * t);
        }
    }

    /// Stores `v` while the mesh is empty; builds the first fan once `v` is off the line
    /// of the points waiting.
    fn add_pending(&mut self, v: u32) {
        let p = self.pt(v);
        let off_line = self.pending.len() >= 2
            && orient(self.pt(self.pending[0]), self.pt(self.pending[1]), p)
                != Orientation::Collinear;
        if !off_line {
            if !self.pending.iter().any(|&w| self.pt(w) == p) {
                self.pending.push(v);
            }
            return;
        }
        let mut line = std::mem::take(&mut self.pending);
        line.sort_by(|&a, &b| {
            let (pa, pb) = (self.pt(a), self.pt(b));
            pa.x.total_cmp(&pb.x).then(pa.y.total_cmp(&pb.y))
        });
        // The fan from p over the sorted line is the only triangulation, hence Delaunay.
        let ccw = orient(self.pt(line[0]), self.pt(line[1]), p) == Orientation::CounterClockwise;
        let mut prev = NONE;
        for w in line.windows(2) {
            let (a, b) = if ccw { (w[0], w[1]) } else { (w[1], w[0]) };
            let t = self.alloc(a, b, v);
            if prev != NONE {
                if ccw {
                    self.pair(3 * prev + 1, 3 * t + 2);
                } else {
                    self.pair(3 * prev + 2, 3 * t + 1);
                }
            }
            prev = t;
        }
        self.mesh_vertices += line.len();
        for w in line {
            self.note_vertex(w);
        }
    }

    /// Lawson's legalization after inserting `p`: each stacked half-edge is opposite `p`
    /// in its triangle.
    ///
    /// ```text
    ///          p                  p
    ///         / \                /|\
    ///        /   \              / | \
    ///       a --e-- b   ->     a  |  b
    ///        \ f /              \ | /
    ///         \ /                \|/
    ///          d                  d
    /// ```
    /// `e = a -> b` is flipped to `p - d` when `d` is strictly inside the circle through
    /// `a, b, p` and `a-b` is not a constraint; the edges `a-d` and `d-b` are then checked.
    fn legalize_around(&mut self, _p: u32, stack: &mut Vec<u32>) {
        while let Some(e) = stack.pop() {
            if let Some((n1, n2)) = self.flip_if_illegal(e) {
                // n1 = (a, d, p), n2 = (d, b, p): slot 0 is opposite p.
                stack.push(3 * n1);
                stack.push(3 * n2);
            }
        }
    }

    /// Flips the edge of half-edge `e = a -> b` in triangle `(a, b, p)` if it is not a
    /// constraint and not locally Delaunay. Returns the new triangles `(a, d, p)` and
    /// `(d, b, p)`.
    pub(crate) fn flip_if_illegal(&mut self, e: u32) -> Option<(u32, u32)> {
        let f = self.twin(e);
        if f == NONE || self.constraint_of(e).is_some() {
            return None;
        }
        let (a, b, p, d) = (self.org(e), self.dest(e), self.apex(e), self.apex(f));
        if !in_circle(self.pt(a), self.pt(b), self.pt(p), self.pt(d)) {
            return None;
        }
        Some(self.flip(e))
    }

    /// Flips `e = a -> b` (triangles `(a, b, p)` and `(b, a, d)`) into `(a, d, p)`, `(d, b, p)`.
    pub(crate) fn flip(&mut self, e: u32) -> (u32, u32) {
        let f = self.twin(e);
        let (a, b, p, d) = (self.org(e), self.dest(e), self.apex(e), self.apex(f));
        let (bp, pa) = (Self::next(e), Self::prev(e));
        let (ad, db) = (Self::next(f), Self::prev(f));
        let o_bp = (self.twin(bp), self.raw_constraint(bp));
        let o_pa = (self.twin(pa), self.raw_constraint(pa));
        let o_ad = (self.twin(ad), self.raw_constraint(ad));
        let o_db = (self.twin(db), self.raw_constraint(db));
        self.kill(e / 3);
        self.kill(f / 3);
        let n1 = self.alloc(a, d, p);
        let n2 = self.alloc(d, b, p);
        self.attach(3 * n1, o_ad.0, o_ad.1);
        self.attach(3 * n1 + 2, o_pa.0, o_pa.1);
        self.attach(3 * n2, o_db.0, o_db.1);
        self.attach(3 * n2 + 1, o_bp.0, o_bp.1);
        self.pair(3 * n1 + 1, 3 * n2 + 2);
        (n1, n2)
    }

    /// Lawson's flip algorithm from a set of suspect edges: flips until every
    /// non-constraint edge is locally Delaunay. Used after removing constraints.
    pub(crate) fn restore_delaunay(&mut self, mut stack: Vec<u32>) {
        while let Some(e) = stack.pop() {
            if self.tri_vertices[e as usize] == NONE {
                continue;
            }
            if let Some((n1, n2)) = self.flip_if_illegal(e) {
                stack.extend([3 * n1, 3 * n1 + 2, 3 * n2, 3 * n2 + 1]);
            }
        }
    }
}
