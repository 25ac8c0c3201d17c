//! Constraint insertion (Anglada's pseudo-polygon retriangulation) and removal.

use std::collections::HashMap;

use crate::locate::Location;
use crate::predicates::{in_circle, orient, Orientation};
use crate::{
    Cdt, CdtError, ChangeReport, ConstraintId, ConstraintRecord, Point, TriangleId, VertexId, NONE,
};

/// One straight piece of a constraint between two vertices: either an existing edge
/// (`crossed` empty) or a run of crossed edges to clear.
#[derive(Debug)]
struct Piece {
    from: u32,
    to: u32,
    /// Crossed half-edges `c -> d`, in order from `from` to `to`; `c` lies to the right
    /// of `from -> to`, `d` to the left.
    crossed: Vec<u32>,
}

/// Why a plan stopped: an error, or (for the splitting variant) the first crossed constraint.
enum Stop {
    Error(CdtError),
    Crossing { edge: u32 },
}

impl Cdt {
    /// Inserts the constraint `a-b` between two mesh vertices and returns its id.
    ///
    /// * If the segment passes exactly through other vertices it becomes several constraint
    ///   edges, all carrying the returned id.
    /// * Triangles crossed by the segment are replaced by the constrained Delaunay
    ///   triangulation of the two pseudo-polygons on either side (Anglada 1997).
    ///
    /// # Errors
    /// Nothing is changed on error: [`CdtError::ConstraintCrossing`] names the constraint the
    /// segment would cross, [`CdtError::ConstraintOverlap`] the one it would run along;
    /// [`CdtError::ZeroLengthConstraint`], [`CdtError::VertexNotInMesh`].
    pub fn insert_constraint(
        &mut self,
        a: VertexId,
        b: VertexId,
    ) -> Result<(ConstraintId, &ChangeReport), CdtError> {
        let id = self.constraints.len() as u32;
        let pieces = self.plan(a, b, id).map_err(|s| self.stop_error(s, a, b))?;
        self.begin_op();
        self.constraints
            .push(ConstraintRecord { a, b, alive: true });
        for piece in pieces {
            self.apply_piece(piece, id);
        }
        self.end_op();
        Ok((ConstraintId(id), &self.report))
    }

    /// Whether [`Cdt::insert_constraint`] would succeed, and if not, why.
    pub fn can_insert_constraint(&self, a: VertexId, b: VertexId) -> Result<(), CdtError> {
        let id = self.constraints.len() as u32;
        self.plan(a, b, id)
            .map(|_| ())
            .map_err(|s| self.stop_error(s, a, b))
    }

    /// Inserts the constraint `a-b`, splitting every constraint it crosses at the crossing:
    /// a new vertex is made at the intersection, with its height interpolated linearly
    /// along the crossed constraint, and both constraints pass through it (the crossed
    /// one keeps its id on both halves).
    ///
    /// Returns the id, the combined change report and the vertices made.
    ///
    /// # Errors
    /// As [`Cdt::insert_constraint`] except for crossings; an overlap found after some
    /// crossings were split leaves those splits in place.
    pub fn insert_constraint_splitting(
        &mut self,
        a: VertexId,
        b: VertexId,
    ) -> Result<(ConstraintId, ChangeReport, Vec<VertexId>), CdtError> {
        let id = self.constraints.len() as u32;
        let mut total = ChangeReport::default();
        let mut made = Vec::new();
        let mut work = vec![(a.0, b.0)];
        let mut registered = false;
        let mut rounds = 0usize;
        while let Some((u, w)) = work.pop() {
            match self.plan(VertexId(u), VertexId(w), id) {
                Ok(pieces) => {
                    self.begin_op();
                    if !registered {
                        self.constraints
                            .push(ConstraintRecord { a, b, alive: true });
                        registered = true;
                    }
                    for piece in pieces {
                        self.apply_piece(piece, id);
                    }
                    self.end_op();
                    total.merge(&self.report);
                }
                Err(Stop::Crossing { edge }) => {
                    rounds += 1;
                    if rounds > 4 * self.constraints.len() + 64 {
                        unreachable!("each split adds a vertex on the segment's way");
                    }
                    let x = match self.split_crossed_constraint(u, w, edge) {
                        Split::New(x) => {
                            total.merge(&self.report);
                            made.push(VertexId(x));
                            x
                        }
                        Split::Existing(x) => x,
                    };
                    work.push((x, w));
                    work.push((u, x));
                }
                Err(stop) => {
                    let err = self.stop_error(stop, VertexId(u), VertexId(w));
                    if registered {
                        self.abandon_constraint(id);
                    }
                    return Err(err);
                }
            }
        }
        self.report = total.clone();
        Ok((ConstraintId(id), total, made))
    }

    /// Removes a constraint: its edges become ordinary edges and the Delaunay property is
    /// restored around them by flips. Vertices stay.
    pub fn remove_constraint(&mut self, c: ConstraintId) -> Result<&ChangeReport, CdtError> {
        let rec = match self.constraints.get(c.index()) {
            Some(r) if r.alive => *r,
            _ => return Err(CdtError::NoSuchConstraint(c)),
        };
        let chain = self.constraint_chain(c.0, rec.a.0, rec.b.0);
        self.begin_op();
        let mut stack = Vec::with_capacity(chain.len());
        for h in chain {
            self.set_constraint(h, NONE);
            let t = self.twin(h);
            if t != NONE {
                self.set_constraint(t, NONE);
            }
            stack.push(h);
        }
        self.constraints[c.index()].alive = false;
        self.restore_delaunay(stack);
        self.end_op();
        Ok(&self.report)
    }

    /// Takes back the pieces of a constraint whose insertion failed half-way.
    fn abandon_constraint(&mut self, id: u32) {
        self.begin_op();
        let mut stack = Vec::new();
        for e in 0..self.constraint_ids.len() as u32 {
            if self.constraint_ids[e as usize] == id {
                self.constraint_ids[e as usize] = NONE;
                stack.push(e);
            }
        }
        self.constraints[id as usize].alive = false;
        self.restore_delaunay(stack);
        self.end_op();
    }

    /// The number of constraints alive.
    pub fn num_constraints(&self) -> usize {
        self.constraints.iter().filter(|r| r.alive).count()
    }

    /// The constraints alive, with their end points as inserted.
    pub fn constraints(&self) -> impl Iterator<Item = (ConstraintId, VertexId, VertexId)> + '_ {
        self.constraints
            .iter()
            .enumerate()
            .filter(|(_, r)| r.alive)
            .map(|(i, r)| (ConstraintId(i as u32), r.a, r.b))
    }

    // ----- internals -------------------------------------------------------------------

    fn stop_error(&self, stop: Stop, a: VertexId, b: VertexId) -> CdtError {
        match stop {
            Stop::Error(e) => e,
            Stop::Crossing { edge } => CdtError::ConstraintCrossing {
                a,
                b,
                existing: ConstraintId(self.raw_constraint(edge)),
                edge_a: VertexId(self.org(edge)),
                edge_b: VertexId(self.dest(edge)),
            },
        }
    }

    /// Every edge at `v` as (a half-edge of it, the other end): the outgoing half-edges,
    /// and for a hull vertex also its incoming hull edge.
    pub(crate) fn edges_at(&self, v: u32) -> Vec<(u32, u32)> {
        let out = self.outgoing(v);
        let mut edges: Vec<(u32, u32)> = out.iter().map(|&e| (e, self.dest(e))).collect();
        if let Some(&last) = out.last() {
            let incoming = Self::prev(last);
            if self.twin(incoming) == NONE {
                edges.push((incoming, self.org(incoming)));
            }
        }
        edges
    }

    /// The half-edges of constraint `c`, from `a` to `b` (one half-edge per edge).
    pub(crate) fn constraint_chain(&self, c: u32, a: u32, b: u32) -> Vec<u32> {
        let mut chain = Vec::new();
        let (mut at, mut came) = (a, NONE);
        while at != b && chain.len() <= self.tri_vertices.len() {
            let step = self
                .edges_at(at)
                .into_iter()
                .find(|&(h, w)| w != came && self.constraint_of(h) == Some(c));
            let Some((h, w)) = step else { break };
            chain.push(h);
            came = at;
            at = w;
        }
        chain
    }

    /// Plans the constraint `a -> b` (to carry id `id`) without changing anything.
    fn plan(&self, a: VertexId, b: VertexId, id: u32) -> Result<Vec<Piece>, Stop> {
        for v in [a, b] {
            if v.index() >= self.num_points() {
                return Err(Stop::Error(CdtError::NoSuchVertex(v)));
            }
            if !self.is_in_mesh(v) {
                return Err(Stop::Error(CdtError::VertexNotInMesh(v)));
            }
        }
        if a == b {
            return Err(Stop::Error(CdtError::ZeroLengthConstraint(a)));
        }
        let (a, b) = (a.0, b.0);
        let mut pieces = Vec::new();
        let mut from = a;
        let mut guard = 0usize;
        while from != b {
            guard += 1;
            if guard > self.num_points() + 2 {
                unreachable!("a constraint walk visits each vertex at most once");
            }
            match self.first_step(from, b) {
                FirstStep::Along(h, v) => {
                    if let Some(k) = self.constraint_of(h) {
                        if k != id {
                            return Err(Stop::Error(CdtError::ConstraintOverlap {
                                a: VertexId(a),
                                b: VertexId(b),
                                existing: ConstraintId(k),
                                edge_a: VertexId(from),
                                edge_b: VertexId(v),
                            }));
                        }
                    }
                    pieces.push(Piece {
                        from,
                        to: v,
                        crossed: Vec::new(),
                    });
                    from = v;
                }
                FirstStep::Across(e0) => {
                    let (pf, pb) = (self.pt(from), self.pt(b));
                    let mut crossed = Vec::new();
                    let mut e = e0;
                    loop {
                        if self.constraint_of(e).is_some() {
                            return Err(Stop::Crossing { edge: e });
                        }
                        crossed.push(e);
                        let f = self.twin(e);
                        debug_assert!(
                            f != NONE,
                            "a segment between mesh vertices stays inside the hull"
                        );
                        let v = self.apex(f);
                        if v == b {
                            pieces.push(Piece {
                                from,
                                to: b,
                                crossed,
                            });
                            from = b;
                            break;
                        }
                        match orient(pf, pb, self.pt(v)) {
                            Orientation::Collinear => {
                                pieces.push(Piece {
                                    from,
                                    to: v,
                                    crossed,
                                });
                                from = v;
                                break;
                            }
                            Orientation::CounterClockwise => e = Self::next(f),
                            Orientation::Clockwise => e = Self::prev(f),
                        }
                    }
                }
            }
        }
        Ok(pieces)
    }

    /// How the segment `from -> b` leaves vertex `from`.
    fn first_step(&self, from: u32, b: u32) -> FirstStep {
        let (pf, pb) = (self.pt(from), self.pt(b));
        let ahead = |q: Point| {
            let (dx1, dy1, dx2, dy2) = (q.x - pf.x, q.y - pf.y, pb.x - pf.x, pb.y - pf.y);
            dx1 * dx2 + dy1 * dy2 > 0.0
        };
        let edges = self.edges_at(from);
        for &(h, w) in &edges {
            if w == b {
                return FirstStep::Along(h, w);
            }
        }
        for &(h, w) in &edges {
            if orient(pf, pb, self.pt(w)) == Orientation::Collinear && ahead(self.pt(w)) {
                return FirstStep::Along(h, w);
            }
        }
        for &(h, w) in &edges {
            if self.org(h) != from {
                continue; // the incoming hull edge has no triangle on this side
            }
            let y = self.apex(h);
            if orient(pf, pb, self.pt(w)) == Orientation::Clockwise
                && orient(pf, pb, self.pt(y)) == Orientation::CounterClockwise
            {
                return FirstStep::Across(Self::next(h));
            }
        }
        unreachable!("some triangle at a mesh vertex contains each direction inside the hull")
    }

    /// Clears the triangles crossed by a piece, retriangulates both sides and marks the
    /// piece's edge with constraint `id`.
    fn apply_piece(&mut self, piece: Piece, id: u32) {
        let Piece { from, to, crossed } = piece;
        if crossed.is_empty() {
            let h = self
                .edges_at(from)
                .into_iter()
                .find(|&(_, w)| w == to)
                .map(|(h, _)| h)
                .expect("planned edge exists");
            self.set_constraint(h, id);
            let t = self.twin(h);
            if t != NONE {
                self.set_constraint(t, id);
            }
            return;
        }
        let mut dead: Vec<u32> = Vec::with_capacity(crossed.len() + 1);
        dead.push(crossed[0] / 3);
        for &e in &crossed {
            dead.push(self.twin(e) / 3);
        }
        let (mut left, mut right) = (Vec::new(), Vec::new());
        for &e in &crossed {
            let (c, d) = (self.org(e), self.dest(e));
            if right.last() != Some(&c) {
                right.push(c);
            }
            if left.last() != Some(&d) {
                left.push(d);
            }
        }
        right.reverse();
        // A vertex very close to the segment can have every triangle around it crossed but
        // one edge, or a few such vertices can enclose uncrossed triangles (a pocket): the
        // chains then loop (... s, v, ..., s ...). The loops are cut off, the pockets join
        // the cavity, and the vertices left inside are inserted again afterwards, together
        // with the constraint edges that lay inside.
        let (left, _) = without_spikes(left);
        let (right, _) = without_spikes(right);
        let mut dangling = Vec::new();
        let mut hanging = Vec::new();
        let polygon_len = left.len() + right.len() + 2;
        let mut on_polygon: Vec<u32> = Vec::with_capacity(polygon_len);
        on_polygon.extend([from, to]);
        on_polygon.extend(&left);
        on_polygon.extend(&right);
        let dead_vertices = dead
            .iter()
            .flat_map(|&t| (0..3).map(move |k| 3 * t + k))
            .map(|e| self.org(e));
        if dead_vertices.clone().any(|v| !on_polygon.contains(&v)) {
            let mut sides: Vec<(u32, u32)> = Vec::with_capacity(polygon_len);
            // `left` runs from `from` to `to`, `right` (reversed above) from `to` to `from`.
            for (start, chain, end) in [(from, &left, to), (to, &right, from)] {
                let mut prev = start;
                for &v in chain.iter().chain(std::iter::once(&end)) {
                    sides.push((prev.min(v), prev.max(v)));
                    prev = v;
                }
            }
            let mut stack: Vec<u32> = Vec::new();
            for &t in &dead {
                for e in 3 * t..3 * t + 3 {
                    let f = self.twin(e);
                    let (u, w) = (self.org(e), self.dest(e));
                    if f != NONE
                        && !dead.contains(&(f / 3))
                        && !sides.contains(&(u.min(w), u.max(w)))
                    {
                        stack.push(f / 3);
                    }
                }
            }
            while let Some(t) = stack.pop() {
                if dead.contains(&t) {
                    continue;
                }
                dead.push(t);
                for e in 3 * t..3 * t + 3 {
                    let f = self.twin(e);
                    debug_assert!(f != NONE, "a pocket is enclosed by the cavity");
                    if f != NONE && !dead.contains(&(f / 3)) {
                        stack.push(f / 3);
                    }
                }
            }
            for &t in &dead {
                for e in 3 * t..3 * t + 3 {
                    let v = self.org(e);
                    if !on_polygon.contains(&v) && !dangling.contains(&v) {
                        dangling.push(v);
                    }
                    let f = self.twin(e);
                    if f != NONE
                        && e < f
                        && dead.contains(&(f / 3))
                        && !crossed.contains(&e)
                        && !crossed.contains(&f)
                    {
                        if let Some(k) = self.constraint_of(e) {
                            hanging.push((self.org(e), self.dest(e), k));
                        }
                    }
                }
            }
        }
        self.retriangulate(&dead, &[(from, to, left), (to, from, right)]);
        let h = self
            .edges_at(from)
            .into_iter()
            .find(|&(_, w)| w == to)
            .map(|(h, _)| h)
            .expect("inserted edge");
        self.set_constraint(h, id);
        let t = self.twin(h);
        self.set_constraint(t, id);
        for &v in &dangling {
            self.vertex_edge[v as usize] = NONE;
            self.mesh_vertices -= 1;
        }
        for &v in &dangling {
            let loc = self.locate(self.pt(v), None);
            self.insert_located_within_op(v, loc);
        }
        for (u, w, k) in hanging {
            match self.plan(VertexId(u), VertexId(w), k) {
                Ok(pieces) => {
                    for piece in pieces {
                        self.apply_piece(piece, k);
                    }
                }
                Err(_) => debug_assert!(false, "a hanging constraint edge {u}-{w} cannot return"),
            }
        }
    }

    /// Replaces the triangles `dead` by the triangulations of the pseudo-polygons given as
    /// (base u, base w, chain from the u side to the w side, all left of u -> w), and
    /// stitches the new triangles to the old boundary.
    pub(crate) fn retriangulate(&mut self, dead: &[u32], polygons: &[(u32, u32, Vec<u32>)]) {
        let mut boundary: HashMap<(u32, u32), (u32, u32)> = HashMap::new();
        for &t in dead {
            for e in 3 * t..3 * t + 3 {
                let f = self.twin(e);
                if f == NONE || !dead.contains(&(f / 3)) {
                    boundary.insert((self.org(e), self.dest(e)), (f, self.raw_constraint(e)));
                }
            }
        }
        for &t in dead {
            self.kill(t);
        }
        let mut made = Vec::new();
        for (u, w, chain) in polygons {
            let mut work = vec![(*u, *w, 0usize, chain.len())];
            while let Some((u, w, lo, hi)) = work.pop() {
                if lo >= hi {
                    continue;
                }
                // The Delaunay vertex of base u-w: no other chain vertex in its circle.
                let mut ci = lo;
                for i in lo + 1..hi {
                    if in_circle(
                        self.pt(u),
                        self.pt(w),
                        self.pt(chain[ci]),
                        self.pt(chain[i]),
                    ) {
                        ci = i;
                    }
                }
                let c = chain[ci];
                made.push(self.alloc(u, w, c));
                work.push((u, c, lo, ci));
                work.push((c, w, ci + 1, hi));
            }
        }
        self.stitch(&made, &boundary);
    }

    /// Links the half-edges of new triangles to each other and to the boundary they fill.
    pub(crate) fn stitch(&mut self, made: &[u32], boundary: &HashMap<(u32, u32), (u32, u32)>) {
        let mut inner: HashMap<(u32, u32), u32> = HashMap::with_capacity(3 * made.len());
        for &t in made {
            for e in 3 * t..3 * t + 3 {
                inner.insert((self.org(e), self.dest(e)), e);
            }
        }
        for &t in made {
            for e in 3 * t..3 * t + 3 {
                let (u, w) = (self.org(e), self.dest(e));
                if let Some(&f) = inner.get(&(w, u)) {
                    self.twins[e as usize] = f;
                } else if let Some(&(outer, c)) = boundary.get(&(u, w)) {
                    self.attach(e, outer, c);
                } else {
                    debug_assert!(false, "new edge {u}-{w} is neither inner nor boundary");
                }
            }
        }
    }

    /// Splits the constraint edge `edge` where the segment `u -> w` crosses it, and returns
    /// the new vertex (change report in `self.report`). When rounding puts the crossing
    /// point onto, or too close to, an end of the edge for a valid split, the new constraint
    /// is routed through that end instead.
    fn split_crossed_constraint(&mut self, u: u32, w: u32, edge: u32) -> Split {
        let (c, d) = (self.org(edge), self.dest(edge));
        let (pu, pw, pc, pd) = (self.pt(u), self.pt(w), self.pt(c), self.pt(d));
        let cross = |ax: f64, ay: f64, bx: f64, by: f64| ax * by - ay * bx;
        let (rx, ry, sx, sy) = (pw.x - pu.x, pw.y - pu.y, pd.x - pc.x, pd.y - pc.y);
        let denom = cross(rx, ry, sx, sy);
        let t = (cross(pc.x - pu.x, pc.y - pu.y, rx, ry) / denom).clamp(0.0, 1.0);
        let x = Point::new(pc.x + t * sx, pc.y + t * sy);
        let nearest_end = if (x.x - pc.x).powi(2) + (x.y - pc.y).powi(2)
            <= (x.x - pd.x).powi(2) + (x.y - pd.y).powi(2)
        {
            c
        } else {
            d
        };
        if x == pc || x == pd || !t.is_finite() {
            return Split::Existing(nearest_end);
        }
        let (zc, zd) = (self.height(VertexId(c)), self.height(VertexId(d)));
        let z = zc + t * (zd - zc);
        let v = self.num_points() as u32;
        self.points.push(x);
        self.heights.push(z);
        self.vertex_edge.push_none();
        if self.can_split_at(edge, x) {
            self.split_near_edge(v, edge);
            return Split::New(v);
        }
        // Rounding put x off the edge's lens: insert it where it is, if that is on the edge.
        let found = self.locate(x, Some(TriangleId(edge / 3)));
        if let Location::OnEdge(e) = found {
            if self.constraint_of(e.0) == self.constraint_of(edge) {
                self.split_near_edge(v, e.0);
                return Split::New(v);
            }
        }
        self.points.pop();
        self.heights.pop();
        self.vertex_edge.pop();
        match found {
            Location::OnVertex(x) if x.0 != u && x.0 != w => Split::Existing(x.0),
            _ => Split::Existing(nearest_end),
        }
    }

    /// Splits edge `e` at vertex `v`, which may lie off the edge by rounding. Then the
    /// edges at `v` may be illegal too (they are not when `v` is exactly on `e`), so
    /// Lawson's flips start from every edge of the new triangles.
    fn split_near_edge(&mut self, v: u32, e: u32) {
        self.begin_op();
        self.insert_located_within_op(v, Location::OnEdge(crate::EdgeId(e)));
        let around: Vec<u32> = self
            .report
            .created
            .iter()
            .flat_map(|t| 3 * t.0..3 * t.0 + 3)
            .collect();
        self.restore_delaunay(around);
        self.end_op();
    }

    /// Whether splitting the edge of `e` at `x` keeps all four new triangles
    /// counter-clockwise (true for `x` on the edge, and for `x` within rounding of it).
    fn can_split_at(&self, e: u32, x: Point) -> bool {
        let f = self.twin(e);
        let (a, b, c) = (
            self.pt(self.org(e)),
            self.pt(self.dest(e)),
            self.pt(self.apex(e)),
        );
        let ccw = |p: Point, q: Point, r: Point| orient(p, q, r) == Orientation::CounterClockwise;
        let mut ok = ccw(c, a, x) && ccw(b, c, x);
        if f != NONE {
            let d = self.pt(self.apex(f));
            ok &= ccw(a, d, x) && ccw(d, b, x);
        }
        ok
    }
}

/// Removes the loops `s, ..., s` from a chain; returns the chain and the vertices removed.
fn without_spikes(chain: Vec<u32>) -> (Vec<u32>, Vec<u32>) {
    let mut out: Vec<u32> = Vec::with_capacity(chain.len());
    let mut removed = Vec::new();
    for v in chain {
        if let Some(i) = out.iter().position(|&x| x == v) {
            removed.extend(out.drain(i + 1..));
        } else {
            out.push(v);
        }
    }
    removed.sort_unstable();
    removed.dedup();
    removed.retain(|v| !out.contains(v));
    (out, removed)
}

enum Split {
    New(u32),
    Existing(u32),
}

enum FirstStep {
    /// Along an existing edge (a half-edge of it) to the vertex it reaches.
    Along(u32, u32),
    /// Through the triangle whose edge opposite `from` is this half-edge.
    Across(u32),
}
