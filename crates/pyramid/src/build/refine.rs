//! Greedy insertion (paper §2.1, after Garland & Heckbert 1995, generalized to scattered
//! points): every live triangle has a *bucket* (the data points not yet inserted that lie
//! in it; on a grid its nodes are found by the [raster scan](super::raster) instead) and a
//! *candidate* (its bucket's point of largest weighted vertical error). A lazy 4-ary
//! max-heap of candidate errors says which point is next; the kernel's change reports say
//! which buckets to redistribute. No pass over all points happens inside a level.

use dary_heap::QuaternaryHeap as BinaryHeap;

use cdp_cdt::{Cdt, Location, Point, TriangleId, VertexId};

use super::raster::{HeightBlock, Raster, HEIGHT_BLOCK};
use super::records::Vertices;
use super::rivers::ErrorWeights;
use super::{BuildError, Builder, Progress, NONE};
use crate::geom::{in_closed_triangle, interpolate, Plane};
use cdp_cdt::predicates::{orient, Orientation};
use rayon::prelude::*;

/// The triangles of one task of [`Candidates::figures`]' scan.
const FIGURE_CHUNK: usize = 2048;

/// A heap entry: triangle slot `t` had a candidate of error `err` when pushed. The entry is
/// current while the slot is live with that same candidate error; if a later triangle in
/// the slot happens to have exactly the same error, taking the entry for it is still a
/// correct greedy choice.
///
/// Ordered by one integer: the error's bits above the slot's complement. Errors are never
/// negative (nor `-0.0`), and there the order of the bits is the order of the values, so the
/// largest error comes first, ties to the smaller triangle id (for determinism).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
struct Entry(u128);

impl Entry {
    fn new(err: f64, t: u32) -> Self {
        debug_assert!(
            err.is_sign_positive() && !err.is_nan(),
            "an error is positive"
        );
        Entry(((err.to_bits() as u128) << 32) | !t as u128)
    }
    fn err(self) -> f64 {
        f64::from_bits((self.0 >> 32) as u64)
    }
    fn t(self) -> u32 {
        !(self.0 as u32)
    }
}

/// Buckets of points (ids `base..n`) by triangle slot: singly linked lists threaded through
/// `next`. With no points (`base == n`, a grid without extra points) they take no memory.
struct Buckets {
    base: u32,
    /// Per slot: the first point of the bucket, or `NONE`.
    head: Vec<u32>,
    /// `next[p - base]`: the next point in p's bucket, or `NONE`.
    next: Vec<u32>,
}

impl Buckets {
    fn new(base: u32, n: usize) -> Self {
        Buckets {
            base,
            head: Vec::new(),
            next: vec![NONE; n.saturating_sub(base as usize)],
        }
    }

    /// Whether no point can ever be in a bucket.
    fn is_empty(&self) -> bool {
        self.next.is_empty()
    }

    fn grow(&mut self, slots: usize) {
        if !self.is_empty() && self.head.len() < slots {
            self.head.resize(slots, NONE);
        }
    }

    fn first(&self, slot: usize) -> u32 {
        self.head.get(slot).copied().unwrap_or(NONE)
    }

    fn clear(&mut self, slot: usize) {
        if let Some(h) = self.head.get_mut(slot) {
            *h = NONE;
        }
    }

    fn push(&mut self, slot: usize, p: u32) {
        self.next[(p - self.base) as usize] = self.head[slot];
        self.head[slot] = p;
    }

    /// Moves the points of `slot`'s bucket to `out`, leaving it empty.
    fn take(&mut self, slot: usize, out: &mut Vec<u32>) {
        out.extend(self.iter(slot));
        self.clear(slot);
    }

    fn iter(&self, slot: usize) -> impl Iterator<Item = u32> + '_ {
        let mut p = self.first(slot);
        std::iter::from_fn(move || {
            (p != NONE).then(|| {
                let q = p;
                p = self.next[(q - self.base) as usize];
                q
            })
        })
    }
}

/// The corners of live triangle `t` (x, y, z).
#[inline]
pub(super) fn corners(cdt: &Cdt, t: TriangleId) -> [[f64; 3]; 3] {
    cdt.triangle(t).map(|v| {
        let p = cdt.point(v);
        [p.x, p.y, cdt.height(v)]
    })
}

/// The triangle a location is in: a point on an edge counts in the triangle of the
/// half-edge reported.
fn containing(loc: &Location) -> Option<TriangleId> {
    match *loc {
        Location::InTriangle(t) => Some(t),
        Location::OnEdge(e) => Some(e.triangle()),
        _ => None,
    }
}

/// The candidates of the live triangles (by triangle slot) and the heap that orders them.
pub(crate) struct Candidates {
    /// The grid the first points form, if they do.
    raster: Option<Raster>,
    /// The points that are not grid nodes, in the buckets of the triangles they lie in.
    buckets: Buckets,
    /// Per slot: the candidate point and its (weighted) error.
    cand: Vec<u32>,
    cand_err: Vec<f64>,
    /// Per slot, on a grid: the sum of the squared errors of the grid nodes the triangle owns.
    sse: Vec<f64>,
    heap: BinaryHeap<Entry>,
    /// The finest level's tolerance: a candidate within it is never inserted.
    floor: f64,
    /// The raster scan's buffer of heights.
    block: Box<HeightBlock>,
}

impl Candidates {
    /// The candidates of a build of `n` points, the first of them maybe the nodes of `raster`.
    pub(crate) fn new(n: usize, raster: Option<Raster>, floor: f64) -> Self {
        // Grid nodes are found by rasterizing triangles: only other points need buckets.
        let base = raster.map_or(0, |r| r.nodes);
        // Per slot, at most 2n triangles: reserved at once (address space only, touched as
        // the mesh grows), so the arrays never move and go back to the system when freed.
        Candidates {
            raster,
            buckets: Buckets::new(base, n),
            cand: Vec::with_capacity(2 * n),
            cand_err: Vec::with_capacity(2 * n),
            sse: if raster.is_some() {
                Vec::with_capacity(2 * n)
            } else {
                Vec::new()
            },
            heap: BinaryHeap::new(),
            floor,
            block: Box::new([0.0; HEIGHT_BLOCK]),
        }
    }

    /// Makes room for `slots` triangle slots.
    pub(crate) fn grow(&mut self, slots: usize) {
        self.buckets.grow(slots);
        if self.cand.len() < slots {
            self.cand.resize(slots, NONE);
            self.cand_err.resize(slots, -1.0);
        }
        if self.raster.is_some() && self.sse.len() < slots {
            self.sse.resize(slots, 0.0);
        }
    }

    /// The first point id that needs a bucket (the grid nodes come first).
    pub(crate) fn first_bucketed(&self) -> u32 {
        self.raster.map_or(0, |r| r.nodes)
    }

    /// Moves the points of `slot`'s bucket to `out`.
    pub(crate) fn take(&mut self, slot: usize, out: &mut Vec<u32>) {
        self.buckets.take(slot, out);
    }

    /// The candidate of slot `t` and its error.
    pub(crate) fn of(&self, t: TriangleId) -> (u32, f64) {
        (self.cand[t.index()], self.cand_err[t.index()])
    }

    /// Moves the points `moving` into the buckets of the new triangles `created`, finds
    /// their candidates and pushes them (a candidate within the finest tolerance stays off
    /// the heap). `moving` is left empty.
    pub(crate) fn distribute(
        &mut self,
        cdt: &Cdt,
        vertices: &Vertices,
        weights: &ErrorWeights,
        created: &[TriangleId],
        moving: &mut Vec<u32>,
    ) -> Result<(), BuildError> {
        // The planes of the new triangles, for the points that move (none on a grid).
        let planes: Vec<(Plane, [Point; 3])> = created
            .iter()
            .take(if moving.is_empty() { 0 } else { created.len() })
            .map(|&t| {
                let c = corners(cdt, t);
                (
                    Plane::new(c[0], c[1], c[2]),
                    c.map(|q| Point::new(q[0], q[1])),
                )
            })
            .collect();
        for &t in created {
            let i = t.index();
            self.buckets.clear(i);
            self.cand[i] = NONE;
            self.cand_err[i] = -1.0;
            if let Some(r) = self.raster {
                let corners = cdt.triangle(t).map(|v| v.0);
                let pix = corners.map(|v| r.pixel(v, cdt.point(VertexId(v))));
                let zc = corners.map(|v| cdt.height(VertexId(v)));
                let hull = [0, 1, 2].map(|k| cdt.neighbor(t, k).is_none());
                let z = |first: u32, out: &mut [f64]| cdt.heights(first as usize, out);
                let bits = vertices.bits();
                let (best, best_err, sse) = if weights.uniform() {
                    r.worst_in(pix, hull, zc, corners, z, bits, |_, e| e, &mut self.block)
                } else {
                    let weigh = |id, e| e * weights.of(id);
                    r.worst_in(pix, hull, zc, corners, z, bits, weigh, &mut self.block)
                };
                self.cand[i] = best;
                self.cand_err[i] = best_err;
                self.sse[i] = sse;
            }
        }
        let mut hint = created.first().copied();
        // Triangles found by location, which may lie outside `created` (a point on the
        // boundary of the cavity): their candidates change too.
        let mut located: Vec<TriangleId> = Vec::new();
        for &p in moving.iter() {
            if vertices.is_vertex(p) {
                continue;
            }
            let q = cdt.point(VertexId(p));
            let found = if created.len() <= 16 {
                created
                    .iter()
                    .zip(&planes)
                    .position(|(_, (_, tri))| in_closed_triangle(*tri, q))
            } else {
                None
            };
            let (t, plane) = match found {
                Some(k) => (created[k], planes[k].0),
                None => {
                    let loc = cdt.locate(q, hint);
                    let t = match (containing(&loc), loc) {
                        (Some(t), _) => t,
                        (None, Location::OnVertex(v)) => {
                            return Err(BuildError::Duplicate {
                                first: v.0,
                                second: p,
                                x: q.x,
                                y: q.y,
                            })
                        }
                        (None, other) => {
                            unreachable!("data points lie inside their hull, got {other:?}")
                        }
                    };
                    hint = Some(t);
                    located.push(t);
                    let c = corners(cdt, t);
                    (t, Plane::new(c[0], c[1], c[2]))
                }
            };
            let i = t.index();
            self.buckets.push(i, p);
            let mut err = (cdt.height(VertexId(p)) - plane.at(q.x, q.y)).abs();
            if !weights.uniform() {
                err *= weights.of(p);
            }
            if err > self.cand_err[i] {
                self.cand_err[i] = err;
                self.cand[i] = p;
            }
        }
        located.sort_unstable();
        located.dedup();
        located.retain(|t| !created.contains(t));
        for &t in created.iter().chain(&located) {
            let i = t.index();
            if self.cand[i] != NONE && self.cand_err[i] > self.floor {
                self.heap.push(Entry::new(self.cand_err[i], t.0));
            }
        }
        moving.clear();
        Ok(())
    }

    /// The worst candidate error now (0 when every point is a vertex).
    pub(crate) fn worst(&mut self, cdt: &Cdt) -> f64 {
        while let Some(&top) = self.heap.peek() {
            if cdt.is_live(TriangleId(top.t()))
                && self.cand_err[top.t() as usize].to_bits() == top.err().to_bits()
            {
                return top.err();
            }
            self.heap.pop();
        }
        0.0
    }

    /// Takes the worst candidate off the heap: its triangle, point and error. Call after
    /// [`Candidates::worst`] said it is current.
    fn pop(&mut self) -> (TriangleId, u32, f64) {
        let top = self.heap.pop().expect("worst() left a valid top");
        (TriangleId(top.t()), self.cand[top.t() as usize], top.err())
    }

    /// The level's figures over all data points (vertices have no error): the largest
    /// error and the sum of squared errors. On a grid without other points and without
    /// breaklines each triangle knows its worst node and the squared errors of the nodes it
    /// owns (every node is owned by one triangle); otherwise every point is located exactly
    /// and interpolated as the check does.
    pub(crate) fn figures(
        &self,
        cdt: &Cdt,
        vertices: &Vertices,
        live: &[TriangleId],
        has_lines: bool,
    ) -> (f64, f64) {
        let (mut max_error, mut sum_sq) = (0.0f64, 0.0f64);
        if self.figures_from_candidates(has_lines) {
            for &t in live {
                max_error = max_error.max(self.cand_err[t.index()]);
                sum_sq += self.sse[t.index()];
            }
        } else if let Some(r) = &self.raster {
            // With breaklines the per-triangle sums disagreed with the check on jacksboro
            // with its streams (a triangle left with a stale candidate, fixed in `refine`),
            // and sums measured in pixel space over triangles with corners that are not grid
            // nodes are not known to agree with it. Each node once instead, located exactly,
            // at its own coordinates, interpolated as the check does.
            // On the build's threads, in chunks of a fixed size whose sums are added in
            // order, so that the figures do not depend on the number of threads. A node
            // strictly inside a triangle is in no other; those on an edge are counted once
            // afterwards, in order.
            let chunks: Vec<_> = live
                .par_chunks(FIGURE_CHUNK)
                .map(|part| {
                    let (mut max_error, mut sum_sq, mut on_edge) = (0.0f64, 0.0f64, Vec::new());
                    for &t in part {
                        nodes_in(r, cdt, vertices, t, |id, e, inside| {
                            if inside {
                                max_error = max_error.max(e);
                                sum_sq += e * e;
                            } else {
                                on_edge.push((id, e));
                            }
                        });
                    }
                    (max_error, sum_sq, on_edge)
                })
                .collect();
            let mut seen = vec![false; r.nodes as usize];
            for (m, s, on_edge) in chunks {
                max_error = max_error.max(m);
                sum_sq += s;
                for (id, e) in on_edge {
                    if !std::mem::replace(&mut seen[id as usize], true) {
                        max_error = max_error.max(e);
                        sum_sq += e * e;
                    }
                }
            }
        }
        if !self.buckets.is_empty() {
            for &t in live {
                if self.buckets.first(t.index()) == NONE {
                    continue;
                }
                let c = corners(cdt, t);
                for p in self.buckets.iter(t.index()) {
                    let q = cdt.point(VertexId(p));
                    let e = (cdt.height(VertexId(p)) - interpolate(c, q)).abs();
                    max_error = max_error.max(e);
                    sum_sq += e * e;
                }
            }
        }
        (max_error, sum_sq)
    }

    /// Whether the per-triangle figures of [`Candidates::figures`] are used, so that stale
    /// candidates must be looked for again before the level is sealed.
    /// The largest vertical error of the data points in live triangle `t` (in the closed
    /// triangle; vertices have none): a record's figure, which does not change while it lives.
    pub(crate) fn triangle_figure(
        &self,
        cdt: &Cdt,
        vertices: &Vertices,
        t: TriangleId,
        has_lines: bool,
    ) -> f64 {
        if self.figures_from_candidates(has_lines) {
            return self.cand_err[t.index()].max(0.0);
        }
        let mut max_error = 0.0f64;
        if let Some(r) = &self.raster {
            nodes_in(r, cdt, vertices, t, |_, e, _| max_error = max_error.max(e));
        }
        if !self.buckets.is_empty() && self.buckets.first(t.index()) != NONE {
            let c = corners(cdt, t);
            for p in self.buckets.iter(t.index()) {
                let q = cdt.point(VertexId(p));
                max_error = max_error.max((cdt.height(VertexId(p)) - interpolate(c, q)).abs());
            }
        }
        max_error
    }

    /// Whether the per-triangle figures of [`Candidates::figures`] are used, so that stale
    /// candidates must be looked for again before the level is sealed.
    pub(crate) fn figures_from_candidates(&self, has_lines: bool) -> bool {
        self.raster.is_some() && self.buckets.is_empty() && !has_lines
    }

    /// Whether the candidate of live triangle `t` has become a vertex (through a neighbour).
    pub(crate) fn is_stale(&self, vertices: &Vertices, t: TriangleId) -> bool {
        let c = self.cand[t.index()];
        c != NONE && vertices.is_vertex(c)
    }

    /// Frees everything: after the finest level nothing is refined any more.
    pub(crate) fn free(&mut self) {
        self.heap = BinaryHeap::new();
        self.buckets = Buckets::new(0, 0);
        self.cand = Vec::new();
        self.cand_err = Vec::new();
        self.sse = Vec::new();
    }

    /// For the profile: the heap's length and capacity.
    pub(crate) fn heap_size(&self) -> (usize, usize) {
        (self.heap.len(), self.heap.capacity())
    }
}

/// Calls `f` with the id and the error of every grid node of `r` in the closed live triangle
/// `t` that is not a vertex, located exactly at its own coordinates and interpolated as the
/// check does, and whether the node is strictly inside `t` (not on an edge).
fn nodes_in(
    r: &Raster,
    cdt: &Cdt,
    vertices: &Vertices,
    t: TriangleId,
    mut f: impl FnMut(u32, f64, bool),
) {
    let ids = cdt.triangle(t).map(|v| v.0);
    let pix = ids.map(|v| r.pixel(v, cdt.point(VertexId(v))));
    let hull = [0, 1, 2].map(|k| cdt.neighbor(t, k).is_none());
    let world = corners(cdt, t);
    let tri = world.map(|c| Point::new(c[0], c[1]));
    r.scan(pix, hull, |first, count, _, _, _| {
        for id in first..first + count {
            let q = cdt.point(VertexId(id));
            // In the closed triangle, exactly (the scan takes in a slack).
            if vertices.is_vertex(id) {
                continue;
            }
            let sides = [(0, 1), (1, 2), (2, 0)].map(|(a, b)| orient(tri[a], tri[b], q));
            if !sides.contains(&Orientation::Clockwise) {
                let inside = !sides.contains(&Orientation::Collinear);
                f(
                    id,
                    (cdt.height(VertexId(id)) - interpolate(world, q)).abs(),
                    inside,
                );
            }
        }
    });
}

impl Builder {
    /// Puts every point that is not a vertex into the bucket of the initial triangle that
    /// contains it.
    pub(super) fn bucket_everything(&mut self) -> Result<(), BuildError> {
        self.created = self.cdt.triangles().map(|(t, _)| t).collect();
        let first = self.candidates.first_bucketed();
        self.moving = (first..self.vertices.len() as u32)
            .filter(|&p| !self.vertices.is_vertex(p))
            .collect();
        self.distribute()
    }

    /// Moves the points in `self.moving` into the buckets of `self.created`.
    pub(super) fn distribute(&mut self) -> Result<(), BuildError> {
        self.candidates.distribute(
            &self.cdt,
            &self.vertices,
            &self.weights,
            &self.created,
            &mut self.moving,
        )
    }

    /// Recomputes the candidate of live triangle `t` (its bucket and raster).
    pub(super) fn rescan(&mut self, t: TriangleId) -> Result<(), BuildError> {
        self.candidates.take(t.index(), &mut self.moving);
        self.created.clear();
        self.created.push(t);
        self.distribute()
    }

    /// Looks again at the triangles holding (or touching, on the raster) the points `ps`
    /// that are not vertices: their weights changed.
    pub(super) fn rescan_around(
        &mut self,
        ps: impl Iterator<Item = u32>,
    ) -> Result<(), BuildError> {
        let (mut hint, mut stale) = (None, Vec::new());
        for v in ps {
            if self.vertices.is_vertex(v) {
                continue;
            }
            let Some(t) = containing(&self.cdt.locate(self.cdt.point(VertexId(v)), hint)) else {
                continue;
            };
            hint = Some(t);
            // On the raster a node within rounding of an edge may be a neighbour's.
            stale.push(t);
            stale.extend((0..3).filter_map(|k| self.cdt.neighbor(t, k)));
        }
        stale.sort_unstable();
        stale.dedup();
        for t in stale {
            self.rescan(t)?;
        }
        Ok(())
    }

    /// Makes the points `forced` vertices, each with its first level, before any level is
    /// refined: the tile of a tiled build starts from the coarse levels built for all the
    /// data (a point that is a vertex already, a corner of the tile's hull, stays as it is).
    pub(super) fn force(&mut self, forced: &[(u32, u32)]) -> Result<(), BuildError> {
        let mut hint = None;
        for &(p, level) in forced {
            if self.vertices.is_vertex(p) {
                continue;
            }
            self.insert_point(p, hint, level)?;
            hint = self.created.first().copied();
            self.apply_change(level)?;
        }
        Ok(())
    }

    /// Makes point `p` a vertex of level `level` (located from `hint`), its change report in
    /// `self.destroyed` / `self.created` for [`Builder::apply_change`].
    pub(super) fn insert_point(
        &mut self,
        p: u32,
        hint: Option<TriangleId>,
        level: u32,
    ) -> Result<(), BuildError> {
        let q = self.cdt.point(VertexId(p));
        let ins = self
            .cdt
            .insert_vertex(VertexId(p), hint)
            .expect("stored point");
        if ins.existed {
            return Err(BuildError::Duplicate {
                first: ins.vertex.0,
                second: p,
                x: q.x,
                y: q.y,
            });
        }
        self.destroyed.clear();
        self.destroyed.extend_from_slice(&ins.change.destroyed);
        self.created.clear();
        self.created.extend_from_slice(&ins.change.created);
        self.vertices.mark(p, level);
        Ok(())
    }

    /// Inserts worst points until the worst error is at most `eps` (level `level`); each
    /// new vertex brings in the breakline segments it completes.
    pub(super) fn refine(
        &mut self,
        level: u32,
        eps: f64,
        progress: &mut dyn FnMut(&Progress),
    ) -> Result<(), BuildError> {
        let mut since_report = 0u32;
        while self.candidates.worst(&self.cdt) > eps {
            let (t, p, err) = self.candidates.pop();
            if self.vertices.is_vertex(p) {
                // A grid node within rounding of the edge this triangle shares with its
                // neighbour was inserted from there: look at this triangle again.
                self.rescan(t)?;
                continue;
            }
            self.insert_point(p, Some(t), level)?;
            // Its own candidate may lie in a neighbour by exact location (a grid node on
            // this triangle's edge in pixel space, a hair outside it in world coordinates):
            // then this triangle lives on, its heap entry spent, and must look again.
            let survived = self.cdt.is_live(t) && !self.destroyed.contains(&t);
            self.apply_change(level)?;
            if survived && self.cdt.is_live(t) && self.candidates.of(t).0 == p {
                self.rescan(t)?;
            }
            self.outline_vertex(p, level)?;
            self.unsplit_generalized(p, level)?;
            self.connect(p, level)?;
            since_report += 1;
            if since_report == 1 << 14 {
                since_report = 0;
                progress(&Progress::Refining {
                    level: level as usize,
                    epsilon: eps,
                    vertices: self.cdt.num_vertices(),
                    max_error: err,
                });
            }
        }
        Ok(())
    }
}
