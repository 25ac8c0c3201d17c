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
        if let Some(&v) = ids.iter().find(|&&v| v as usize >= self.points.len()) {
            return Err(CdtError::NoSuchVertex(crate::VertexId(v)));
        }
        let Some([i0, i1, i2]) = self.seed_triangle(ids) else {
            return Err(CdtError::Degenerate);
        };
        self.begin_op();
        let m = ids.len();
        let center = circumcenter(self.pt(ids[i0]), self.pt(ids[i1]), self.pt(ids[i2]));
        let mut order: Vec<u32> = (0..m as u32).collect();
        let dists: Vec<f64> = ids
            .iter()
            .map(|&v| {
                let p = self.pt(v);
                (p.x - center.x).powi(2) + (p.y - center.y).powi(2)
            })
            .collect();
        order.sort_unstable_by(|&a, &b| dists[a as usize].total_cmp(&dists[b as usize]));
        drop(dists);

        self.tri_vertices.reserve(6 * m);
        self.twins.reserve(6 * m);
        let hash_size = (m as f64).sqrt().ceil().max(1.0) as usize;
        let mut hull = Hull {
            next: vec![NONE; m],
            prev: vec![NONE; m],
            hash: vec![NONE; hash_size],
            center,
        };
        let (g0, g1, g2) = (ids[i0], ids[i1], ids[i2]);
        self.bulk_triangle(g0, g1, g2);
        for (a, b) in [(i0, i1), (i1, i2), (i2, i0)] {
            hull.next[a] = b as u32;
            hull.prev[b] = a as u32;
        }
        for &i in &[i0, i1, i2] {
            let k = hull.key(self.pt(ids[i]));
            hull.hash[k] = i as u32;
        }

        let mut deferred = Vec::new();
        let mut stack = Vec::new();
        let mut last = Point::new(f64::NAN, f64::NAN);
        for &li in &order {
            let li = li as usize;
            if li == i0 || li == i1 || li == i2 {
                continue;
            }
            let g = ids[li];
            let p = self.pt(g);
            if p == last {
                deferred.push(g);
                continue;
            }
            last = p;
            // A hull vertex near p's angle, then the first hull edge that sees p.
            let key = hull.key(p);
            let mut start = NONE;
            for j in 0..hash_size {
                start = hull.hash[(key + j) % hash_size];
                if start != NONE && hull.next[start as usize] != start {
                    break;
                }
            }
            let start = hull.prev[start as usize] as usize;
            let mut e = start;
            let sees = |cdt: &Cdt, a: usize, b: usize| {
                orient(cdt.pt(ids[a]), cdt.pt(ids[b]), p) == Orientation::Clockwise
            };
            let mut found = false;
            loop {
                let q = hull.next[e] as usize;
                if sees(self, e, q) {
                    found = true;
                    break;
                }
                e = q;
                if e == start {
                    break;
                }
            }
            if !found {
                deferred.push(g); // inside or on the hull after rounding: insert later
                continue;
            }
            // Triangles on the visible hull edge e -> q, then forward.
            let q = hull.next[e] as usize;
            let h = self.bulk_hull_edge(ids[e]);
            let t = self.bulk_triangle(ids[q], ids[e], g);
            self.link(3 * t, h);
            self.bulk_legalize(3 * t, &mut stack);
            let mut n = q;
            loop {
                let r = hull.next[n] as usize;
                if !sees(self, n, r) {
                    break;
                }
                let h = self.bulk_hull_edge(ids[n]);
                let pn = self.bulk_hull_edge(g); // g -> n
                let t = self.bulk_triangle(ids[r], ids[n], g);
                self.link(3 * t, h);
                self.link(3 * t + 1, pn);
                self.bulk_legalize(3 * t, &mut stack);
                hull.next[n] = n as u32; // removed from the hull
                n = r;
            }
            // Backward from e.
            let mut e = e;
            if e == start {
                loop {
                    let x = hull.prev[e] as usize;
                    if !sees(self, x, e) {
                        break;
                    }
                    let h = self.bulk_hull_edge(ids[x]);
                    let ep = self.bulk_hull_edge(ids[e]); // e -> g
                    let t = self.bulk_triangle(ids[e], ids[x], g);
                    self.link(3 * t, h);
                    self.link(3 * t + 2, ep);
                    self.bulk_legalize(3 * t, &mut stack);
                    hull.next[e] = e as u32;
                    e = x;
                }
            }
            hull.prev[li] = e as u32;
            hull.next[li] = n as u32;
            hull.prev[n] = li as u32;
            hull.next[e] = li as u32;
            let k = hull.key(p);
            hull.hash[k] = li as u32;
            let k = hull.key(self.pt(ids[e]));
            hull.hash[k] = e as u32;
        }
        self.report.created.clear(); // bulk construction reports nothing
        self.mesh_vertices = (0..m).filter(|&i| self.vertex_edge[ids[i] as usize] != NONE).count();
        self.last_triangle = 0;
        self.end_op();
        for g in deferred {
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
        let (mut min_x, mut min_y, mut max_x, mut max_y) =
            (f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY);
        for &v in ids {
            let p = self.pt(v);
            min_x = min_x.min(p.x);
            min_y = min_y.min(p.y);
            max_x = max_x.max(p.x);
            max_y = max_y.max(p.y);
        }
        let c = Point::new(min_x + (max_x - min_x) / 2.0, min_y + (max_y - min_y) / 2.0);
        let d2 = |a: Point, b: Point| (a.x - b.x).powi(2) + (a.y - b.y).powi(2);
        let i0 = (0..ids.len()).min_by(|&a, &b| d2(self.pt(ids[a]), c).total_cmp(&d2(self.pt(ids[b]), c)))?;
        let p0 = self.pt(ids[i0]);
        let i1 = (0..ids.len())
            .filter(|&i| self.pt(ids[i]) != p0)
            .min_by(|&a, &b| d2(self.pt(ids[a]), p0).total_cmp(&d2(self.pt(ids[b]), p0)))?;
        let p1 = self.pt(ids[i1]);
        let mut best: Option<(usize, f64)> = None;
        for i in 0..ids.len() {
            let p = self.pt(ids[i]);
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

    /// Appends triangle `(a, b, c)` during bulk construction.
    fn bulk_triangle(&mut self, a: u32, b: u32, c: u32) -> u32 {
        let t = (self.tri_vertices.len() / 3) as u32;
        self.tri_vertices.extend_from_slice(&[a, b, c]);
        self.twins.extend_from_slice(&[NONE; 3]);
        self.vertex_edge[a as usize] = 3 * t;
        self.vertex_edge[b as usize] = 3 * t + 1;
        self.vertex_edge[c as usize] = 3 * t + 2;
        self.live_triangles += 1;
        t
    }

    #[inline]
    fn link(&mut self, e: u32, f: u32) {
        self.twins[e as usize] = f;
        if f != NONE {
            self.twins[f as usize] = e;
        }
    }

    /// The outgoing hull half-edge of hull vertex `v`.
    fn bulk_hull_edge(&self, v: u32) -> u32 {
        let mut e = self.vertex_edge[v as usize];
        for _ in 0..self.twins.len() {
            let t = self.twins[e as usize];
            if t == NONE {
                return e;
            }
            e = Self::next(t);
        }
        unreachable!("vertex {v} is not on the hull")
    }

    /// In-place Lawson flips from half-edge `a`, whose apex is the point just added.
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
    fn bulk_legalize(&mut self, a: u32, stack: &mut Vec<u32>) {
        let mut a = a;
        loop {
            let b = self.twins[a as usize];
            if b != NONE {
                let (al, ar) = (Self::next(a), Self::prev(a));
                let (br, bl) = (Self::next(b), Self::prev(b));
                let (p0, pr, pl, p1) = (self.org(ar), self.org(a), self.org(al), self.org(bl));
                if in_circle(self.pt(pr), self.pt(pl), self.pt(p0), self.pt(p1)) {
                    self.tri_vertices[a as usize] = p1;
                    self.tri_vertices[b as usize] = p0;
                    let (hbl, har) = (self.twins[bl as usize], self.twins[ar as usize]);
                    self.link(a, hbl);
                    self.link(b, har);
                    self.link(ar, bl);
                    self.vertex_edge[p0 as usize] = ar;
                    self.vertex_edge[p1 as usize] = bl;
                    self.vertex_edge[pr as usize] = br;
                    self.vertex_edge[pl as usize] = al;
                    stack.push(br);
                    continue;
                }
            }
            match stack.pop() {
                Some(x) => a = x,
                None => break,
            }
        }
    }
}

struct Hull {
    /// `next[i]`: the next hull vertex (counter-clockwise) of local vertex `i`; `i` itself
    /// once `i` has left the hull; `NONE` before it joins.
    next: Vec<u32>,
    prev: Vec<u32>,
    /// Hull vertices by pseudo-angle around `center`.
    hash: Vec<u32>,
    center: Point,
}

impl Hull {
    fn key(&self, p: Point) -> usize {
        let (dx, dy) = (p.x - self.center.x, p.y - self.center.y);
        let s = dx.abs() + dy.abs();
        let q = if s > 0.0 { dx / s } else { 0.0 };
        let angle = if dy > 0.0 { 3.0 - q } else { 1.0 + q } / 4.0; // in [0, 1]
        let n = self.hash.len();
        ((angle * n as f64).floor() as usize) % n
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
