//! Lifetimes and links (paper §2.1, pyramid properties 2 and 3): every point keeps the
//! first level it is a vertex of; a live mesh triangle gets a *record* (a stored triangle
//! with a lifetime) when the first level containing it is sealed, and its lifetime ends
//! when a later level replaces it; each replaced record is linked to the triangles of the
//! next level that overlap it; constraint edges are recorded with lifetimes the same way.

use rayon::prelude::*;
use rustc_hash::FxHashMap as HashMap;

use cdp_cdt::{Cdt, TriangleId, VertexId};

use super::constraints::Constraints;
use super::NONE;
use crate::compact::LevelOf;
use crate::geom::{overlap, segment_meets_interior, sides, Point};
use crate::model::{ConstraintEdge, EdgeKind, Link, Triangle};

/// The first level of every point, as a level per point (a byte, [`LevelOf`]) and a bit
/// per point.
pub(crate) struct Vertices {
    /// The level each point became a vertex at, if it did.
    first_level: LevelOf,
    /// Bit p: whether point p is a vertex, for the raster scans: an eighth of a megabyte
    /// per million points stays in cache where `first_level` does not (its lookup was a
    /// fifth of the scans' time on a 2049² grid).
    bits: Vec<u64>,
    n: usize,
}

impl Vertices {
    /// `n` points of a build of `levels` levels, none a vertex yet.
    pub(crate) fn new(n: usize, levels: usize) -> Self {
        Vertices {
            first_level: LevelOf::new(n, levels),
            bits: vec![0; n.div_ceil(64)],
            n,
        }
    }

    /// Records that point `p` became a vertex at `level`.
    #[inline]
    pub(crate) fn mark(&mut self, p: u32, level: u32) {
        self.first_level.set(p, level);
        self.bits[p as usize / 64] |= 1 << (p % 64);
    }

    /// Whether point `p` is a vertex.
    #[inline]
    pub(crate) fn is_vertex(&self, p: u32) -> bool {
        self.first_level.get(p) != NONE
    }

    /// The vertex bits (empty after [`Vertices::free_bits`]).
    pub(crate) fn bits(&self) -> &[u64] {
        &self.bits
    }

    /// Frees the bits: after the finest level nothing is scanned any more.
    pub(crate) fn free_bits(&mut self) {
        self.bits = Vec::new();
    }

    /// The number of points.
    pub(crate) fn len(&self) -> usize {
        self.n
    }

    /// The first level of every point.
    pub(crate) fn into_first_levels(self) -> LevelOf {
        self.first_level
    }
}

/// A triangle's vertices rotated so that the smallest id comes first (orientation kept).
pub(crate) fn canonical(v: [u32; 3]) -> [u32; 3] {
    let k = (0..3).min_by_key(|&i| v[i]).unwrap_or(0);
    [v[k], v[(k + 1) % 3], v[(k + 2) % 3]]
}

/// The replaced records of one task of [`Records::link_replaced`].
const LINK_CHUNK: usize = 2048;

/// How many records per level [`RecordFigures::top`] keeps.
pub(crate) const TOP: usize = 32;

/// For a tile of a tiled build (see `merge.rs`): every record's largest vertical error over
/// the data points in it, and per level the records of the largest errors, so that a merge
/// can find a level's largest error without its data points.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub(crate) struct RecordFigures {
    pub(crate) of: Vec<f64>,
    /// Per level: up to [`TOP`] records alive there, largest error first.
    pub(crate) top: Vec<Vec<u32>>,
}

/// The triangle and constraint-edge records with their lifetimes, and the links.
pub(crate) struct Records {
    /// Per triangle slot: the record of the slot's triangle, once a sealed level contains it.
    slot: Vec<u32>,
    triangles: Vec<Triangle>,
    /// The links found so far, in parts (one per level and worker), joined by `finish`.
    links: Vec<Vec<Link>>,
    /// Records replaced during the level being refined, and by their vertices (a triangle
    /// destroyed and made again identical within a level keeps its record).
    replaced: Vec<u32>,
    replaced_shapes: HashMap<[u32; 3], u32>,
    /// Constraint edge records, and the open ones (alive at the last seal) by
    /// (smaller end, larger end, kind).
    edges: Vec<ConstraintEdge>,
    open_edges: HashMap<(u32, u32, EdgeKind), u32>,
}

impl Records {
    /// The records of a build of `n` points.
    pub(crate) fn new(n: usize) -> Self {
        Records {
            // At most 2n triangle slots: reserved at once (address space only).
            slot: Vec::with_capacity(2 * n),
            triangles: Vec::with_capacity(n),
            links: Vec::new(),
            replaced: Vec::new(),
            replaced_shapes: HashMap::default(),
            edges: Vec::new(),
            open_edges: HashMap::default(),
        }
    }

    /// Makes room for `slots` triangle slots.
    pub(crate) fn grow(&mut self, slots: usize) {
        if self.slot.len() < slots {
            self.slot.resize(slots, NONE);
        }
    }

    /// Ends the lifetime of the record of destroyed slot `i` (it lived until `level - 1`).
    pub(crate) fn end(&mut self, i: usize, level: u32) {
        let rec = self.slot[i];
        if rec != NONE {
            self.triangles[rec as usize].last_level = level - 1;
            self.replaced.push(rec);
            self.replaced_shapes
                .insert(canonical(self.triangles[rec as usize].v), rec);
            self.slot[i] = NONE;
        }
    }

    /// Slot `i` holds a new triangle, not recorded yet.
    pub(crate) fn clear(&mut self, i: usize) {
        self.slot[i] = NONE;
    }

    /// Gives every live triangle of `level` without a record one: the record it had if it
    /// was destroyed and made again identical within the level, a new one otherwise.
    /// Returns the indices in `live` of the triangles given a new record.
    pub(crate) fn open(&mut self, cdt: &Cdt, live: &[TriangleId], level: u32) -> Vec<usize> {
        let mut new = Vec::new();
        for (i, &t) in live.iter().enumerate() {
            if self.slot[t.index()] == NONE {
                let v = cdt.triangle(t).map(|v| v.0);
                if let Some(rec) = self.replaced_shapes.remove(&canonical(v)) {
                    // Destroyed and made again within the level: the same triangle lives on.
                    self.slot[t.index()] = rec;
                    self.triangles[rec as usize].last_level = NONE;
                    continue;
                }
                self.slot[t.index()] = self.triangles.len() as u32;
                self.triangles.push(Triangle {
                    v,
                    first_level: level,
                    last_level: NONE,
                });
                new.push(i);
            }
        }
        new
    }

    /// Ends the records of the triangles of `cdt` that are not in `live` (the outline left
    /// them out of the level without the mesh destroying them).
    pub(crate) fn end_left_out(&mut self, cdt: &Cdt, live: &[TriangleId], level: u32) {
        let mut is_live = vec![false; self.slot.len()];
        for t in live {
            is_live[t.index()] = true;
        }
        let left: Vec<usize> = cdt
            .triangles()
            .map(|(t, _)| t.index())
            .filter(|&i| self.slot[i] != NONE && !is_live[i])
            .collect();
        for i in left {
            self.end(i, level);
        }
    }

    /// The record of the triangle in slot `i` (`NONE` if it has none).
    pub(crate) fn record_of(&self, i: usize) -> u32 {
        self.slot[i]
    }

    /// The constraint edges of the sealed level, as records with lifetimes: an edge found
    /// again continues its record, a new one opens a record, a missing one is closed.
    pub(crate) fn record_edges(&mut self, cdt: &Cdt, constraints: &Constraints, level: u32) {
        let mut now: HashMap<(u32, u32, EdgeKind), u32> = HashMap::default();
        let current: Vec<(u32, u32, u32)> = cdt
            .constraint_edges()
            .map(|(a, b, c)| (a.0, b.0, c.0))
            .collect();
        for (a, b, c) in current {
            let (kind, line_ids, path) = match constraints.kind(c) {
                Some(k) => (k.kind, k.line_ids.clone(), k.path.clone()),
                None => (EdgeKind::Real, Vec::new(), Vec::new()),
            };
            let key = (a.min(b), a.max(b), kind);
            let rec = match self.open_edges.remove(&key) {
                Some(r) => r,
                None => {
                    self.edges.push(ConstraintEdge {
                        a,
                        b,
                        kind,
                        first_level: level,
                        last_level: NONE,
                        line_ids,
                        path,
                    });
                    (self.edges.len() - 1) as u32
                }
            };
            now.insert(key, rec);
        }
        for (_, rec) in self.open_edges.drain() {
            self.edges[rec as usize].last_level = level - 1;
        }
        self.open_edges = now;
    }

    /// How many real and generalized constraint edges the last sealed level has.
    pub(crate) fn open_edge_counts(&self) -> (u64, u64) {
        let count = |kind| self.open_edges.keys().filter(|k| k.2 == kind).count() as u64;
        (count(EdgeKind::Real), count(EdgeKind::Generalized))
    }

    /// Links each record replaced during `level` to the new triangles overlapping it
    /// (paper §2.1, pyramid property 3), found by a walk over the mesh from one of its
    /// vertices, with exact overlap tests. The mesh is only read here, so the replaced
    /// records are shared out over the build's threads.
    pub(crate) fn link_replaced(&mut self, cdt: &Cdt, level: u32) {
        self.replaced_shapes.clear();
        let mut replaced = std::mem::take(&mut self.replaced);
        // A record revived within the level is alive again; one replaced twice (revived in
        // between) is linked once.
        // In the order of their smallest vertex id: on a grid (ids row by row) consecutive
        // parents are neighbours, and their walks touch the same triangles and points.
        let records = &self.triangles;
        let mut keyed: Vec<(u32, u32)> = replaced
            .iter()
            .filter(|&&rec| records[rec as usize].last_level != NONE)
            .map(|&rec| (canonical(records[rec as usize].v)[0], rec))
            .collect();
        keyed.sort_unstable();
        keyed.dedup();
        replaced.clear();
        replaced.extend(keyed.iter().map(|&(_, rec)| rec));
        // On the build's threads (the global rayon pool, sized by `--threads`), in chunks
        // of a fixed size: the links are sorted when the pyramid is finished.
        let (records, slot) = (&self.triangles, &self.slot);
        let parts: Vec<Vec<Link>> = replaced
            .par_chunks(LINK_CHUNK)
            .map(|part| link_children(cdt, records, slot, part))
            .collect();
        for part in parts {
            debug_assert!(part
                .iter()
                .all(|l| self.triangles[l.child as usize].first_level == level));
            self.links.push(part);
        }
        self.replaced = replaced;
        self.replaced.clear();
    }

    /// For the profile: the number of records and of links.
    pub(crate) fn sizes(&self) -> (usize, usize) {
        (
            self.triangles.len(),
            self.links.iter().map(Vec::len).sum::<usize>(),
        )
    }

    /// Frees the slot records: nothing is sealed any more.
    pub(crate) fn free_slots(&mut self) {
        self.slot = Vec::new();
    }

    /// The records with every open lifetime closed at `last`, and the links joined, sorted
    /// and without repeats: (triangles, constraint edges, links). Call after
    /// [`Records::free_slots`], so the slot records are not held while the links are joined.
    pub(crate) fn finish(mut self, last: u32) -> (Vec<Triangle>, Vec<ConstraintEdge>, Vec<Link>) {
        for r in &mut self.triangles {
            if r.last_level == NONE {
                r.last_level = last;
            }
        }
        // Joined onto the largest part, so that only the rest is ever held twice.
        let mut parts = std::mem::take(&mut self.links);
        parts.sort_by_key(Vec::len);
        let mut links = parts.pop().unwrap_or_default();
        links.reserve(parts.iter().map(Vec::len).sum());
        for part in parts {
            links.extend(part);
        }
        links.par_sort_unstable();
        links.dedup();
        for e in &mut self.edges {
            if e.last_level == NONE {
                e.last_level = last;
            }
        }
        (self.triangles, self.edges, links)
    }
}

/// The links of the replaced records `parents` to the triangles of `cdt` that overlap them.
///
/// For each parent P: a triangle at P's first vertex that overlaps P (the mesh still has
/// that vertex: vertex sets are nested), then a walk from it across the edges that meet
/// P's interior. Every triangle so reached overlaps P (a point of P's interior on the
/// edge has a neighbourhood in P, half of it in the triangle beyond), and every triangle
/// that overlaps P is reached: P's interior less the mesh's vertices is connected, so a
/// path in it joins any two such triangles crossing only edges that meet P's interior.
/// Only those edges are tested, each end's sides of P's edge lines worked out once per
/// triangle (exact orientations throughout).
fn link_children(cdt: &Cdt, records: &[Triangle], slot: &[u32], parents: &[u32]) -> Vec<Link> {
    let mut links = Vec::with_capacity(parents.len() * 6);
    let mut stack: Vec<TriangleId> = Vec::new();
    let mut seen: Vec<TriangleId> = Vec::new();
    for &rec in parents {
        let pv = records[rec as usize].v;
        let parent = pv.map(|v| cdt.point(VertexId(v)));
        let Some(start) = first_child(cdt, VertexId(pv[0]), parent) else {
            continue;
        };
        stack.clear();
        seen.clear();
        seen.push(start);
        stack.push(start);
        while let Some(t) = stack.pop() {
            // A triangle outside the footprint's outline has no record (a parent of a
            // coarse level may reach over the no-data area the next level leaves out).
            if slot[t.index()] != NONE {
                links.push(Link {
                    parent: rec,
                    child: slot[t.index()],
                });
            }
            let corners = cdt.triangle(t).map(|v| {
                let p = cdt.point(v);
                (p, sides(parent, p))
            });
            for k in 0..3 {
                let Some(n) = cdt.neighbor(t, k) else {
                    continue;
                };
                if !seen.contains(&n)
                    && segment_meets_interior(parent, corners[k], corners[(k + 1) % 3])
                {
                    seen.push(n);
                    stack.push(n);
                }
            }
        }
    }
    links
}

/// A triangle of `cdt` at vertex `v` that overlaps the counter-clockwise triangle
/// `parent` with a corner at `v`, found turning around `v` (one exists: the triangles at
/// `v` cover a neighbourhood of it in the hull, which holds the parent).
fn first_child(cdt: &Cdt, v: VertexId, parent: [Point; 3]) -> Option<TriangleId> {
    let t0 = cdt.triangle_of_vertex(v)?;
    // Counter-clockwise around v (across the edge into v), then clockwise from t0 (across
    // the edge out of v) if the hull stopped the first turn.
    for turn in [2, 0] {
        let mut t = t0;
        loop {
            let vs = cdt.triangle(t);
            if overlap(parent, vs.map(|u| cdt.point(u))) {
                return Some(t);
            }
            let i = vs.iter().position(|&u| u == v)?;
            match cdt.neighbor(t, (i + turn) % 3) {
                Some(n) if n != t0 => t = n,
                Some(_) => return None,
                None => break,
            }
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// The links of every triangle of a mesh to the triangles of the mesh after more
    /// points went in, by [`link_children`] and by testing every pair, on grids (collinear
    /// and cocircular nodes, integer and inexact coordinates) and scattered points; some
    /// new triangles without a record.
    #[test]
    fn link_children_finds_every_overlapping_pair() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let mut compared = 0;
        for case in 0..60 {
            let (step, origin) = [(1.0, 0.0), (0.3, 1000.1), (30.0, 512_345.5)][case % 3];
            let mut points = Vec::new();
            if case % 4 != 3 {
                let (cols, rows) = (rng.gen_range(3..16), rng.gen_range(3..16));
                for r in 0..rows {
                    for c in 0..cols {
                        let (x, y) = (c as f64 * step, r as f64 * step);
                        points.push(Point::new(origin + x, origin + y));
                    }
                }
            } else {
                for _ in 0..rng.gen_range(8..200) {
                    let (x, y) = (rng.gen_range(0.0..20.0), rng.gen_range(0.0..20.0));
                    points.push(Point::new(origin + x * step, origin + y * step));
                }
            }
            let n = points.len();
            let mut ids: Vec<u32> = (0..n as u32).collect();
            // Shuffled, the first part the coarse level.
            for i in (1..n).rev() {
                ids.swap(i, rng.gen_range(0..=i));
            }
            let coarse = rng.gen_range(3..n.max(4)).min(n);
            let mut cdt = Cdt::with_points(points, vec![0.0; n]).unwrap();
            if cdt.insert_bulk(&ids[..coarse]).is_err() || cdt.num_triangles() == 0 {
                continue; // the coarse points all on one line
            }
            let mut records: Vec<Triangle> = cdt
                .triangles()
                .map(|(_, v)| Triangle {
                    v: v.map(|v| v.0),
                    first_level: 0,
                    last_level: 0,
                })
                .collect();
            let parents: Vec<u32> = (0..records.len() as u32).collect();
            for &v in &ids[coarse..] {
                cdt.insert_vertex(VertexId(v), None).unwrap();
            }
            let mut slot = vec![NONE; cdt.triangle_slots()];
            for (t, v) in cdt.triangles() {
                if rng.gen_bool(0.9) {
                    slot[t.index()] = records.len() as u32;
                    records.push(Triangle {
                        v: v.map(|v| v.0),
                        first_level: 1,
                        last_level: 1,
                    });
                }
            }
            let mut walked = link_children(&cdt, &records, &slot, &parents);
            walked.sort_unstable();
            let corners = |v: [u32; 3]| v.map(|v| cdt.point(VertexId(v)));
            let mut every = Vec::new();
            for &parent in &parents {
                for (t, _) in cdt.triangles() {
                    let child = slot[t.index()];
                    if child != NONE
                        && overlap(
                            corners(records[parent as usize].v),
                            corners(records[child as usize].v),
                        )
                    {
                        every.push(Link { parent, child });
                    }
                }
            }
            every.sort_unstable();
            assert_eq!(walked, every, "case {case}: {n} points, {coarse} coarse");
            compared += 1;
        }
        assert!(compared >= 50, "only {compared} cases had a coarse mesh");
    }
}
