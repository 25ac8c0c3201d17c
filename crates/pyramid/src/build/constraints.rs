//! Constraints (paper §2.1, §2.2): the real constraints L_i — a breakline segment enters as
//! soon as both its ends are vertices — and the generalized constraints that stand for the
//! paths of L between vertices of the level, found by [`crate::generalize`]. A generalized
//! constraint never crosses a real one: one in the way of a real constraint is removed, one
//! that would cross a real constraint is dropped, and one split by a new vertex goes.

use std::collections::HashMap;

use cdp_cdt::{CdtError, ConstraintId, VertexId};

use super::{BuildError, Builder, Progress};
use crate::generalize::{self, GeneralizeOptions};
use crate::model::{EdgeKind, Segment};

/// Rounds of "generalize, refine" per level after the first refinement.
const GENERALIZE_ROUNDS: usize = 3;

/// What a kernel constraint stands for.
#[derive(Clone, Debug)]
pub(crate) struct Kind {
    pub(crate) kind: EdgeKind,
    pub(crate) line_ids: Vec<i64>,
    pub(crate) path: Vec<u32>,
    /// An edge of the footprint's outline standing for a chain of a ring (recorded as a
    /// generalized edge; only the outline removes it).
    pub(crate) outline: bool,
}

/// The breakline segments L and the constraints of the mesh.
pub(crate) struct Constraints {
    segments: Vec<Segment>,
    /// For each point the segments at it (`seg_adj[seg_start[p]..seg_start[p + 1]]`).
    seg_start: Vec<u32>,
    seg_adj: Vec<u32>,
    /// `seg_in[s]`: whether segment s is a constraint of the mesh.
    seg_in: Vec<bool>,
    /// What each kernel constraint stands for.
    kinds: HashMap<u32, Kind>,
    /// The generalized constraints in the mesh, by their ends (smaller id first).
    generalized: HashMap<(u32, u32), u32>,
}

impl Constraints {
    /// The segments L of a build of `n` points, indexed by point.
    pub(crate) fn new(n: usize, segments: Vec<Segment>) -> Self {
        // Without breaklines there is nothing to index.
        let mut seg_start = vec![0u32; if segments.is_empty() { 0 } else { n + 1 }];
        for s in &segments {
            seg_start[s.a as usize + 1] += 1;
            seg_start[s.b as usize + 1] += 1;
        }
        for i in 1..seg_start.len() {
            seg_start[i] += seg_start[i - 1];
        }
        let mut fill = seg_start.clone();
        let mut seg_adj = vec![0u32; 2 * segments.len()];
        for (i, s) in segments.iter().enumerate() {
            for v in [s.a, s.b] {
                seg_adj[fill[v as usize] as usize] = i as u32;
                fill[v as usize] += 1;
            }
        }
        let seg_in = vec![false; segments.len()];
        Constraints {
            segments,
            seg_start,
            seg_adj,
            seg_in,
            kinds: HashMap::new(),
            generalized: HashMap::new(),
        }
    }

    /// The breakline segments L.
    pub(crate) fn segments(&self) -> &[Segment] {
        &self.segments
    }

    /// The segments L, for the pyramid.
    pub(crate) fn into_segments(self) -> Vec<Segment> {
        self.segments
    }

    /// What kernel constraint `c` stands for (`None` for one we did not insert).
    pub(crate) fn kind(&self, c: u32) -> Option<&Kind> {
        self.kinds.get(&c)
    }

    fn is_generalized(&self, c: u32) -> bool {
        self.kinds
            .get(&c)
            .is_some_and(|k| k.kind == EdgeKind::Generalized && !k.outline)
    }
}

impl Builder {
    /// Inserts the breakline segments at the new vertex `p` whose other end is a vertex
    /// already (paper §2.1: a constraint enters as soon as both its end points are in).
    /// A generalized constraint in the way is removed (paper §2.2).
    pub(super) fn connect(&mut self, p: u32, level: u32) -> Result<(), BuildError> {
        let c = &self.constraints;
        if c.segments.is_empty() {
            return Ok(());
        }
        let (lo, hi) = (
            c.seg_start[p as usize] as usize,
            c.seg_start[p as usize + 1] as usize,
        );
        for k in lo..hi {
            let s = self.constraints.seg_adj[k] as usize;
            let seg = self.constraints.segments[s];
            let q = if seg.a == p { seg.b } else { seg.a };
            if !self.vertices.is_vertex(q) || self.constraints.seg_in[s] {
                continue;
            }
            let kind = Kind {
                kind: EdgeKind::Real,
                line_ids: vec![seg.line_id],
                path: Vec::new(),
                outline: false,
            };
            match self.insert_constraint(seg.a, seg.b, kind, level, true)? {
                Some(_) => self.constraints.seg_in[s] = true,
                None => unreachable!("a real constraint is never dropped"),
            }
        }
        Ok(())
    }

    /// Inserts the constraint a-b standing for `kind`. A generalized constraint it would
    /// cross is removed first. A generalized constraint that would cross a real one is
    /// dropped (returns `None`); a real one that would is an error (L does not cross
    /// itself). Returns the kernel's constraint id.
    pub(super) fn insert_constraint(
        &mut self,
        a: u32,
        b: u32,
        kind: Kind,
        level: u32,
        real: bool,
    ) -> Result<Option<u32>, BuildError> {
        for _ in 0..1024 {
            match self.cdt.insert_constraint(VertexId(a), VertexId(b)) {
                Ok((id, change)) => {
                    self.destroyed.clear();
                    self.destroyed.extend_from_slice(&change.destroyed);
                    self.created.clear();
                    self.created.extend_from_slice(&change.created);
                    if !real {
                        self.constraints
                            .generalized
                            .insert((a.min(b), a.max(b)), id.0);
                    }
                    self.constraints.kinds.insert(id.0, kind);
                    self.apply_change(level)?;
                    return Ok(Some(id.0));
                }
                Err(CdtError::ConstraintCrossing { existing, .. })
                    if self.constraints.is_generalized(existing.0) =>
                {
                    self.remove_generalized(existing.0, level)?;
                }
                Err(_) if !real => return Ok(None),
                Err(e) => {
                    let line = kind.line_ids.first().copied().unwrap_or(-1);
                    return Err(BuildError::Constraint {
                        a,
                        b,
                        line,
                        reason: e.to_string(),
                    });
                }
            }
        }
        Ok(None)
    }

    /// Removes the generalized constraint `id` (of a breakline, or an edge of the outline).
    pub(super) fn remove_generalized(&mut self, id: u32, level: u32) -> Result<(), BuildError> {
        let (a, b) = self
            .cdt
            .constraint_ends(ConstraintId(id))
            .expect("live constraint");
        let change = self
            .cdt
            .remove_constraint(ConstraintId(id))
            .expect("live constraint");
        self.destroyed.clear();
        self.destroyed.extend_from_slice(&change.destroyed);
        self.created.clear();
        self.created.extend_from_slice(&change.created);
        self.constraints
            .generalized
            .remove(&(a.0.min(b.0), a.0.max(b.0)));
        self.constraints.kinds.remove(&id);
        self.apply_change(level)
    }

    /// A point inserted on a generalized edge splits it; the edge no longer stands for its
    /// path, so it is removed (the next generalization may find better ones).
    pub(super) fn unsplit_generalized(&mut self, p: u32, level: u32) -> Result<(), BuildError> {
        if self.constraints.generalized.is_empty() {
            return Ok(());
        }
        let mut hit = Vec::new();
        for t in self.cdt.triangles_around(VertexId(p)) {
            let v = self.cdt.triangle(t);
            for k in 0..3 {
                // Only the edges at p: a constraint through p was split by it.
                if v[k].0 != p && v[(k + 1) % 3].0 != p {
                    continue;
                }
                if let Some(c) = self.cdt.edge_constraint(t, k) {
                    if self.constraints.is_generalized(c.0) && !hit.contains(&c.0) {
                        hit.push(c.0);
                    }
                }
            }
        }
        for c in hit {
            let (a, b) = self.cdt.constraint_ends(ConstraintId(c)).expect("live");
            if a.0 != p && b.0 != p {
                self.remove_generalized(c, level)?;
            }
        }
        Ok(())
    }

    /// Generalizes level `level` (paper §2.2) and refines it again to `eps`, until
    /// generalization changes nothing (or a few rounds): generalized edges change the
    /// surface, so the error is measured with them in. Returns the radius of U(·) and γ
    /// used last, in the data's units (0 without generalization).
    pub(super) fn generalize_level(
        &mut self,
        level: u32,
        eps: f64,
        opts: &GeneralizeOptions,
        progress: &mut dyn FnMut(&Progress),
    ) -> Result<(f64, f64), BuildError> {
        let (mut radius, mut gamma) = (0.0, 0.0);
        let lines = self
            .constraints
            .segments
            .iter()
            .any(|s| !self.outline.as_ref().is_some_and(|o| o.has_line(s.line_id)));
        if !opts.enabled || !lines && self.outline.is_none() {
            return Ok((radius, gamma));
        }
        for _ in 0..GENERALIZE_ROUNDS {
            let h = generalize::typical_edge_length(&self.cdt);
            radius = opts.radius * h;
            gamma = opts.gamma * h;
            // The outline keeps γ like the breaklines' generalized constraints.
            let mut changed = self.outline_tolerance(gamma, level)?;
            if lines {
                changed |= self.generalize(level, radius, gamma)?;
            }
            if !changed {
                break;
            }
            self.refine(level, eps, progress)?;
        }
        Ok((radius, gamma))
    }

    /// One generalization of level `level` (paper §2.2): the generalized constraints found
    /// now replace those of before (those found again stay). Returns whether anything changed.
    pub(super) fn generalize(
        &mut self,
        level: u32,
        radius: f64,
        gamma: f64,
    ) -> Result<bool, BuildError> {
        let vertices = &self.vertices;
        // The footprint's rings are generalized by the outline.
        let segments: std::borrow::Cow<[Segment]> = match &self.outline {
            Some(o) => self
                .constraints
                .segments
                .iter()
                .filter(|s| !o.has_line(s.line_id))
                .copied()
                .collect::<Vec<_>>()
                .into(),
            None => (&self.constraints.segments[..]).into(),
        };
        let found = generalize::find(
            &self.cdt,
            &segments,
            &|v| vertices.is_vertex(v),
            radius,
            gamma,
        );
        let wanted: HashMap<(u32, u32), usize> = found
            .iter()
            .enumerate()
            .map(|(i, c)| ((c.p.min(c.q), c.p.max(c.q)), i))
            .collect();
        let mut changed = false;
        let mut stale: Vec<u32> = self
            .constraints
            .generalized
            .iter()
            .filter(|(k, _)| !wanted.contains_key(k))
            .map(|(_, &id)| id)
            .collect();
        // In id order: the order of removals changes the mesh where points are cocircular,
        // and a build must not depend on hash order.
        stale.sort_unstable();
        for id in stale {
            self.remove_generalized(id, level)?;
            changed = true;
        }
        for c in found {
            let key = (c.p.min(c.q), c.p.max(c.q));
            if self.constraints.generalized.contains_key(&key) {
                continue;
            }
            // Not where a real constraint already is.
            if let Some((t, k)) = self.cdt.find_edge(VertexId(c.p), VertexId(c.q)) {
                if self.cdt.edge_constraint(t, k).is_some() {
                    continue;
                }
            }
            let kind = Kind {
                kind: EdgeKind::Generalized,
                line_ids: c.line_ids,
                path: c.path,
                outline: false,
            };
            if self
                .insert_constraint(c.p, c.q, kind, level, false)?
                .is_some()
            {
                changed = true;
                // Through another vertex it would be several edges: not one straight edge
                // standing for the path, so it goes again.
                if self.cdt.find_edge(VertexId(c.p), VertexId(c.q)).is_none() {
                    let id = self.constraints.generalized[&key];
                    self.remove_generalized(id, level)?;
                }
            }
        }
        Ok(changed)
    }
}

#[cfg(test)]
mod tests {
    use super::super::records::{Records, Vertices};
    use super::super::refine::Candidates;
    use super::super::rivers::ErrorWeights;
    use super::*;
    use cdp_cdt::{Cdt, Point};

    /// A builder of CDT_0 over the first four points (a convex quadrilateral), every other
    /// point in a bucket.
    fn builder(pts: &[[f64; 3]], segments: Vec<Segment>) -> Builder {
        let xy: Vec<Point> = pts.iter().map(|p| Point::new(p[0], p[1])).collect();
        let z: Vec<f64> = pts.iter().map(|p| p[2]).collect();
        let hull = [0, 1, 2, 3].map(VertexId);
        let n = pts.len();
        let mut b = Builder {
            cdt: Cdt::from_convex_polygon(xy, z, &hull).unwrap(),
            vertices: Vertices::new(n, 8),
            candidates: Candidates::new(n, None, 0.0),
            constraints: Constraints::new(n, segments),
            weights: ErrorWeights::none(),
            records: Records::new(n),
            destroyed: Vec::new(),
            created: Vec::new(),
            moving: Vec::new(),
            figures: None,
            outline: None,
            outline_edges: HashMap::new(),
            flat: Vec::new(),
        };
        b.grow();
        for v in 0..4 {
            b.vertices.mark(v, 0);
        }
        b.bucket_everything().unwrap();
        b
    }

    /// §2.2: a constraint inserted across an earlier generalized one removes it.
    #[test]
    fn a_real_constraint_across_a_generalized_one_removes_it() {
        // A square of four corners, a wiggly line a-b-c-d, and a segment e-f that crosses
        // the chord a-d but not the line.
        let pts = [
            [0.0, 0.0, 0.0],
            [10.0, 0.0, 0.0],
            [10.0, 10.0, 0.0],
            [0.0, 10.0, 0.0],
            [2.0, 5.0, 1.0], // 4 a
            [4.0, 6.0, 1.0], // 5 b
            [6.0, 6.0, 1.0], // 6 c
            [8.0, 5.0, 1.0], // 7 d
            [5.0, 2.0, 1.0], // 8 e
            [5.0, 5.5, 1.0], // 9 f: above the chord a-d (y = 5), below the line (y = 6)
        ];
        let seg = |a, b, line_id| Segment { a, b, line_id };
        let segs = vec![seg(4, 5, 1), seg(5, 6, 1), seg(6, 7, 1), seg(8, 9, 2)];
        let mut b = builder(&pts, segs);
        for v in [4u32, 7] {
            b.cdt.insert_vertex(VertexId(v), None).unwrap();
            b.vertices.mark(v, 0);
        }
        // Generalize with a large radius and γ: the path a-b-c-d becomes the edge a-d.
        assert!(b.generalize(0, 0.5, 2.0).unwrap());
        let generalized = &b.constraints.generalized;
        assert!(generalized.contains_key(&(4, 7)), "{generalized:?}");
        // e and f come in; the real segment e-f crosses a-d and removes it.
        for v in [8u32, 9] {
            b.cdt.insert_vertex(VertexId(v), None).unwrap();
            b.vertices.mark(v, 1);
        }
        b.connect(9, 1).unwrap();
        assert!(
            b.constraints.generalized.is_empty(),
            "the crossed generalized edge is gone"
        );
        assert!(b.cdt.find_edge(VertexId(8), VertexId(9)).is_some());
        assert!(b.cdt.check().is_empty());
        // A generalized edge that would cross a real one is dropped.
        assert!(
            !b.generalize(1, 0.5, 2.0).unwrap() || !b.constraints.generalized.contains_key(&(4, 7))
        );
        assert!(b.cdt.check().is_empty());
    }
}
