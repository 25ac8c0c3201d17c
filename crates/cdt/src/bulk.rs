//! Bulk construction: a sweep-hull Delaunay triangulation (the algorithm of delaunator,
//! after Sinclair's s-hull) on exact predicates.
//!
//! Points are added in order of distance from the circumcentre of a seed triangle; each
//! new point lies outside the current convex hull and is joined to the hull edges that
//! see it, then legalized by flips. A hash of pseudo-angles finds a visible hull edge in
//! O(1) expected time.
//!
//! # Robustness
//! Distances are rounded, so a point may turn out to be inside (or on) the hull when its
//! turn comes; such points, and exact duplicates, are set aside and inserted afterwards by
//! the general incremental path, which handles every case exactly.

use crate::predicates::{in_circle, orient, Orientation};
use crate::{Cdt, CdtError, Point, NONE};

impl Cdt {
    /// Triangulates the stored points `ids` in bulk. The mesh must be empty.
    ///
    /// # Errors
    /// [`CdtError::NotEmpty`], [`CdtError::NoSuchVertex`], and [`CdtError::Degenerate`] when
    /// the points are all collinear (nothing is changed then).
    pub fn insert_bulk(&mut self, ids: &[u32]) -> Result<(), CdtError> {
        if self.live_triangles > 0 || !self.pending.is_empty() {
            return Err(CdtError::NotEmpty);
        }
        if let Some(&v) = ids.iter().find(|&&v| v as usize >= self.num_points()) {
            return Err(CdtError::NoSuchVertex(crate::VertexId(v)));
        }
        let Some([i0, i1, i2]) = self.seed_triangle(ids) else {
            return Err(CdtError::Degenerate);
        };
        self.begin_op();
        let m = ids.len();
        let center = circumcenter(self.pt(ids[i0]), self.pt(ids[i1]), self.pt(ids[i2]));
        // Sweep order: by distance from the seed's circumcentre, the seed first. The sweep
        // works on a local copy of the coordinates in that order (local index = rank), which
        // keeps its memory accesses close together; ids are mapped back at the end.
        let mut keyed: Vec<(u64, u32)> = ids
            .iter()
            .enumerate()
            .map(|(i, &v)| {
                let p = self.pt(v);
                let d = (p.x - center.x).powi(2) + (p.y - center.y).powi(2);
                (d.to_bits(), i as u32)
            })
            .collect();
        keyed.sort_unstable();
        let mut global: Vec<u32> = Vec::with_capacity(m);
        for &i in &[i0, i1, i2] {
            global.push(ids[i]);
        }
        global.extend(
            keyed
                .iter()
                .map(|&(_, i)| i as usize)
                .filter(|&i| i != i0 && i != i1 && i != i2)
                .map(|i| ids[i]),
        );
        drop(keyed);
        let coords: Vec<Point> = global.iter().map(|&v| self.pt(v)).collect();

        let mut sweep = Sweep {
            coords: &coords,
            tri: Vec::with_capacity(6 * m),
            twins: Vec::with_capacity(6 * m),
            hull_next: vec![NONE; m],
            hull_prev: vec![NONE; m],
            hull_tri: vec![NONE; m],
            hash: vec![NONE; (m as f64).sqrt().ceil().max(1.0) as usize],
            center,
            stack: Vec::with_capacity(64),
        };
        let deferred_local = sweep.run();
        let Sweep { tri, twins, .. } = sweep;
        drop(coords);

        // Back to store ids.
        self.tri_vertices = tri.into_iter().map(|l| global[l as usize]).collect();
        self.twins = twins;
        for (e, &v) in self.tri_vertices.iter().enumerate() {
            self.vertex_edge[v as usize] = e as u32;
        }
        self.live_triangles = self.tri_vertices.len() / 3;
        self.mesh_vertices = global
            .iter()
            .filter(|&&v| self.vertex_edge[v as usize] != NONE)
            .count();
        self.last_triangle = 0;
        self.end_op();
        for l in deferred_local {
            let g = global[l as usize];
            if self.vertex_edge[g as usize] == NONE {
                self.insert_vertex(crate::VertexId(g), None)?;
            }
        }
        self.begin_op();
        self.end_op();
        Ok(())
    }

    /// The seed of the sweep (indices into `ids`): the point nearest the bounding-box
    /// centre, its nearest distinct neighbour, and the point making the smallest
    /// circumcircle with them, oriented counter-clockwise.
    fn seed_triangle(&self, ids: &[u32]) -> Option<[usize; 3]> {
        if ids.len() < 3 {
            return None;
        }
        let (mut min_x, mut min_y, mut max_x, mut max_y) = (
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        );
        for &v in ids {
            let p = self.pt(v);
            min_x = min_x.min(p.x);
            min_y = min_y.min(p.y);
            max_x = max_x.max(p.x);
            max_y = max_y.max(p.y);
        }
        let c = Point::new(min_x + (max_x - min_x) / 2.0, min_y + (max_y - min_y) / 2.0);
        let d2 = |a: Point, b: Point| (a.x - b.x).powi(2) + (a.y - b.y).powi(2);
        let i0 = (0..ids.len())
            .min_by(|&a, &b| d2(self.pt(ids[a]), c).total_cmp(&d2(self.pt(ids[b]), c)))?;
        let p0 = self.pt(ids[i0]);
        let i1 = (0..ids.len())
            .filter(|&i| self.pt(ids[i]) != p0)
            .min_by(|&a, &b| d2(self.pt(ids[a]), p0).total_cmp(&d2(self.pt(ids[b]), p0)))?;
        let p1 = self.pt(ids[i1]);
        let mut best: Option<(usize, f64)> = None;
        for (i, &v) in ids.iter().enumerate() {
            let p = self.pt(v);
            if orient(p0, p1, p) == Orientation::Collinear {
                continue;
            }
            let r = circumradius2(p0, p1, p);
            if best.is_none_or(|(_, b)| r < b) {
                best = Some((i, r));
            }
        }
        // Degenerate circumradii (overflow) still name a non-collinear point.
        let i2 = match best {
            Some((i, _)) => i,
            None => return None,
        };
        if orient(p0, p1, self.pt(ids[i2])) == Orientation::Clockwise {
            Some([i0, i2, i1])
        } else {
            Some([i0, i1, i2])
        }
    }
}

/// The state of one sweep, over local vertex indices `0..m` (0, 1, 2 are the seed).
struct Sweep<'a> {
    coords: &'a [Point],
    /// `tri[e]`: the local origin of half-edge `e`.
    tri: Vec<u32>,
    /// `twins[e]`: the opposite half-edge or `NONE`.
    twins: Vec<u32>,
    /// `hull_next[i]`: the next hull vertex (counter-clockwise); `i` itself once `i` left
    /// the hull; `NONE` before it joined.
    hull_next: Vec<u32>,
    hull_prev: Vec<u32>,
    /// `hull_tri[i]`: the hull half-edge leaving hull vertex `i`.
    hull_tri: Vec<u32>,
    /// Hull vertices by pseudo-angle around `center`.
    hash: Vec<u32>,
    center: Point,
    stack: Vec<u32>,
}

impl Sweep<'_> {
    #[inline]
    fn sees(&self, a: u32, b: u32, p: Point) -> bool {
        orient(self.coords[a as usize], self.coords[b as usize], p) == Orientation::Clockwise
    }

    fn key(&self, p: Point) -> usize {
        let (dx, dy) = (p.x - self.center.x, p.y - self.center.y);
        let s = dx.abs() + dy.abs();
        let q = if s > 0.0 { dx / s } else { 0.0 };
        let angle = if dy > 0.0 { 3.0 - q } else { 1.0 + q } / 4.0; // in [0, 1]
        let n = self.hash.len();
        ((angle * n as f64) as usize) % n
    }

    fn triangle(&mut self, a: u32, b: u32, c: u32) -> u32 {
        let t = (self.tri.len() / 3) as u32;
        self.tri.extend_from_slice(&[a, b, c]);
        self.twins.extend_from_slice(&[NONE; 3]);
        t
    }

    #[inline]
    fn link(&mut self, e: u32, f: u32) {
        self.twins[e as usize] = f;
        if f != NONE {
            self.twins[f as usize] = e;
        }
    }

    /// Runs the sweep; returns the local vertices set aside (inside or on the hull by the
    /// time their turn came, or duplicates).
    fn run(&mut self) -> Vec<u32> {
        let m = self.coords.len() as u32;
        let t = self.triangle(0, 1, 2);
        for (a, b) in [(0u32, 1u32), (1, 2), (2, 0)] {
            self.hull_next[a as usize] = b;
            self.hull_prev[b as usize] = a;
        }
        for i in 0..3u32 {
            self.hull_tri[i as usize] = 3 * t + i;
            let k = self.key(self.coords[i as usize]);
            self.hash[k] = i;
        }
        let hash_size = self.hash.len();
        let mut deferred = Vec::new();
        for i in 3..m {
            let p = self.coords[i as usize];
            if p == self.coords[i as usize - 1] {
                deferred.push(i);
                continue;
            }
            // A hull vertex near p's angle, then the first hull edge that sees p.
            let key = self.key(p);
            let mut start = NONE;
            for j in 0..hash_size {
                start = self.hash[(key + j) % hash_size];
                if start != NONE && self.hull_next[start as usize] != start {
                    break;
                }
            }
            let start = self.hull_prev[start as usize];
            let mut e = start;
            let found = loop {
                let q = self.hull_next[e as usize];
                if self.sees(e, q, p) {
                    break true;
                }
                e = q;
                if e == start {
                    break false;
                }
            };
            if !found {
                deferred.push(i);
                continue;
            }
            // The visible edge e -> q gets the triangle (q, e, p); then forward and backward.
            let q = self.hull_next[e as usize];
            let t = self.triangle(q, e, i);
            self.link(3 * t, self.hull_tri[e as usize]);
            self.hull_tri[e as usize] = 3 * t + 1;
            self.hull_tri[i as usize] = 3 * t + 2;
            self.legalize(3 * t);
            let mut n = q;
            loop {
                let r = self.hull_next[n as usize];
                if !self.sees(n, r, p) {
                    break;
                }
                let t = self.triangle(r, n, i);
                self.link(3 * t, self.hull_tri[n as usize]);
                self.link(3 * t + 1, self.hull_tri[i as usize]);
                self.hull_tri[i as usize] = 3 * t + 2;
                self.hull_next[n as usize] = n; // n left the hull
                self.legalize(3 * t);
                n = r;
            }
            if e == start {
                loop {
                    let x = self.hull_prev[e as usize];
                    if !self.sees(x, e, p) {
                        break;
                    }
                    let t = self.triangle(e, x, i);
                    self.link(3 * t, self.hull_tri[x as usize]);
                    self.link(3 * t + 2, self.hull_tri[e as usize]);
                    self.hull_tri[x as usize] = 3 * t + 1;
                    self.hull_next[e as usize] = e;
                    self.legalize(3 * t);
                    e = x;
                }
            }
            self.hull_prev[i as usize] = e;
            self.hull_next[i as usize] = n;
            self.hull_prev[n as usize] = i;
            self.hull_next[e as usize] = i;
            let k = self.key(p);
            self.hash[k] = i;
            let k = self.key(self.coords[e as usize]);
            self.hash[k] = e;
        }
        deferred
    }

    /// In-place Lawson flips from half-edge `a`, whose apex `p0` is the point just added.
    ///
    /// ```text
    ///            pl                    pl
    ///           /||\                  /  \
    ///        al/ || \bl            al/    \a
    ///         /  ||  \              /      \
    ///       p0  a||b  p1   ->     p0 ------ p1
    ///         \  ||  /              \  b   /
    ///        ar\ || /br            ar\    /br
    ///           \||/                  \  /
    ///            pr                    pr
    /// ```
    /// A hull edge among the outer four moves with its neighbour: `bl` to `a`, `ar` to
    /// `b`; `hull_tri` of its origin follows.
    fn legalize(&mut self, a: u32) {
        let mut a = a;
        loop {
            let b = self.twins[a as usize];
            if b != NONE {
                let (al, ar) = (Cdt::next(a), Cdt::prev(a));
                let (br, bl) = (Cdt::next(b), Cdt::prev(b));
                let (p0, pr, pl, p1) = (
                    self.tri[ar as usize],
                    self.tri[a as usize],
                    self.tri[al as usize],
                    self.tri[bl as usize],
                );
                let c = self.coords;
                if in_circle(
                    c[pr as usize],
                    c[pl as usize],
                    c[p0 as usize],
                    c[p1 as usize],
                ) {
                    self.tri[a as usize] = p1;
                    self.tri[b as usize] = p0;
                    let (hbl, har) = (self.twins[bl as usize], self.twins[ar as usize]);
                    if hbl == NONE {
                        self.hull_tri[p1 as usize] = a;
                    }
                    if har == NONE {
                        self.hull_tri[p0 as usize] = b;
                    }
                    self.link(a, hbl);
                    self.link(b, har);
                    self.link(ar, bl);
                    self.stack.push(br);
                    continue;
                }
            }
            match self.stack.pop() {
                Some(x) => a = x,
                None => break,
            }
        }
    }
}

fn circumradius2(a: Point, b: Point, c: Point) -> f64 {
    let (dx, dy, ex, ey) = (b.x - a.x, b.y - a.y, c.x - a.x, c.y - a.y);
    let bl = dx * dx + dy * dy;
    let cl = ex * ex + ey * ey;
    let d = 0.5 / (dx * ey - dy * ex);
    let x = (ey * bl - dy * cl) * d;
    let y = (dx * cl - ex * bl) * d;
    let r = x * x + y * y;
    if r.is_finite() {
        r
    } else {
        f64::MAX
    }
}

fn circumcenter(a: Point, b: Point, c: Point) -> Point {
    let (dx, dy, ex, ey) = (b.x - a.x, b.y - a.y, c.x - a.x, c.y - a.y);
    let bl = dx * dx + dy * dy;
    let cl = ex * ex + ey * ey;
    let d = 0.5 / (dx * ey - dy * ex);
    let p = Point::new(a.x + (ey * bl - dy * cl) * d, a.y + (dx * cl - ex * bl) * d);
    if p.is_finite() {
        p
    } else {
        Point::new((a.x + b.x + c.x) / 3.0, (a.y + b.y + c.y) / 3.0)
    }
}
