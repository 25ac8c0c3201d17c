//! The footprint in the builder: its rings as segments of L (with line ids of their own),
//! their vertices made vertices of level 0 and their segments constraints there, and at
//! every seal the level's triangles inside them (a flood fill over the mesh that crosses a
//! ring edge only to change sides).
//!
//! The replace areas' rings (flat water, [`crate::footprint::flat`]) are lines of L the same
//! way, with line ids after the footprint's, their vertices vertices of level 0 and their
//! segments constraints; they bound no part of the surface.
//!
//! The rings' segments are real constraints from level 0 on and are never removed, so a
//! triangle of the builder's mesh lies wholly inside or wholly outside the footprint.

use std::collections::HashSet;

use cdp_cdt::{Cdt, TriangleId};

use super::constraints::Kind;
use crate::breaklines::Line;
use crate::build::{BuildError, BuildOptions, Builder};
use crate::footprint::outline::OutlineEdge;
use crate::model::{EdgeKind, FlatArea, Ring, Segment};

/// The line ids of the footprint rings of `opts`: one each, after the largest id of its
/// breaklines (from 0 when there are none).
pub(crate) fn ring_ids(opts: &BuildOptions) -> Vec<i64> {
    let first = opts
        .breaklines
        .iter()
        .map(|l| l.id.saturating_add(1))
        .max()
        .unwrap_or(0)
        .max(0);
    (0..opts.footprint.len() as i64)
        .map(|k| first.saturating_add(k))
        .collect()
}

/// The line ids of the rings of each replace area of `opts`: one per ring, after the
/// footprint rings' ids.
pub(crate) fn flat_ids(opts: &BuildOptions) -> Vec<Vec<i64>> {
    let mut next = ring_ids(opts).last().map_or_else(
        || {
            opts.breaklines
                .iter()
                .map(|l| l.id.saturating_add(1))
                .max()
                .unwrap_or(0)
                .max(0)
        },
        |&id| id.saturating_add(1),
    );
    opts.flat
        .iter()
        .map(|a| {
            a.rings
                .iter()
                .map(|_| {
                    next = next.saturating_add(1);
                    next - 1
                })
                .collect()
        })
        .collect()
}

/// The breaklines of `opts` followed by its footprint rings and the replace areas' rings as
/// closed lines, each ring named for messages.
pub(crate) fn lines_with_rings(opts: &BuildOptions) -> Vec<Line> {
    let mut lines = opts.breaklines.clone();
    let footprint = opts
        .footprint
        .iter()
        .enumerate()
        .map(|(k, r)| (r, format!("the footprint's ring {k}")));
    let flat = opts.flat.iter().flat_map(|a| {
        a.rings
            .iter()
            .enumerate()
            .map(move |(k, r)| (r, format!("the replace polygon {}, ring {k}", a.place)))
    });
    let ids = ring_ids(opts).into_iter().chain(flat_ids(opts).concat());
    for ((ring, place), id) in footprint.chain(flat).zip(ids) {
        lines.push(Line {
            id,
            vertices: ring.clone(),
            closed: true,
            place: Some(place),
        });
    }
    lines
}

/// The replace areas of `opts` with their rings as point ids (read from `segments` as
/// [`rings`] does).
pub(crate) fn flat_areas(
    segments: &[Segment],
    opts: &BuildOptions,
) -> Result<Vec<FlatArea>, BuildError> {
    opts.flat
        .iter()
        .zip(flat_ids(opts))
        .map(|(a, ids)| {
            Ok(FlatArea {
                height: a.height,
                rings: rings(segments, &ids)?,
            })
        })
        .collect()
}

/// The points inside or on the replace areas of `opts` (see [`flat_areas`]) given their
/// heights (see [`crate::footprint::flat`]).
pub(crate) fn flatten(
    points: &mut [[f64; 3]],
    segments: &[Segment],
    opts: &BuildOptions,
) -> Result<(), BuildError> {
    let mut owner: Vec<Option<usize>> = vec![None; points.len()];
    for (k, area) in flat_areas(segments, opts)?.into_iter().enumerate() {
        let xy: Vec<Vec<[f64; 2]>> = area
            .rings
            .iter()
            .map(|r| {
                r.points
                    .iter()
                    .map(|&v| [points[v as usize][0], points[v as usize][1]])
                    .collect()
            })
            .collect();
        let inside = crate::footprint::clip::in_rings(&xy, points)
            .map_err(|e| BuildError::Footprint(format!("replace area {k}: {e}")))?;
        for (i, _) in inside.iter().enumerate().filter(|&(_, &m)| m) {
            if let Some(other) = owner[i] {
                return Err(BuildError::Footprint(format!(
                    "point {i} at ({}, {}) lies in replace areas {other} and {k}",
                    points[i][0], points[i][1]
                )));
            }
            owner[i] = Some(k);
            points[i][2] = area.height;
        }
    }
    Ok(())
}

/// The footprint rings as point ids, read from the segments of L with their line ids (in
/// order, each starting where the one before ends, the last ending at the first's start).
pub(crate) fn rings(segments: &[Segment], ids: &[i64]) -> Result<Vec<Ring>, BuildError> {
    ids.iter()
        .map(|&id| {
            let run: Vec<&Segment> = segments.iter().filter(|s| s.line_id == id).collect();
            let closed = !run.is_empty()
                && run.windows(2).all(|w| w[0].b == w[1].a)
                && run.last().map(|s| s.b) == run.first().map(|s| s.a);
            if !closed {
                return Err(BuildError::Footprint(format!(
                    "ring {id} is not a closed chain of segments after the breaklines were merged in"
                )));
            }
            Ok(Ring {
                line_id: id,
                points: run.iter().map(|s| s.a).collect(),
            })
        })
        .collect()
}

/// The rings' directed edges, the surface on their left.
pub(crate) struct Footprint {
    edges: HashSet<(u32, u32)>,
}

impl Footprint {
    pub(crate) fn new(rings: Vec<Ring>) -> Self {
        let mut edges = HashSet::new();
        for r in &rings {
            for i in 0..r.points.len() {
                edges.insert((r.points[i], r.points[(i + 1) % r.points.len()]));
            }
        }
        Footprint { edges }
    }

    /// Whether `a`-`b` is a ring edge, either way.
    pub(crate) fn is_ring_edge(&self, a: u32, b: u32) -> bool {
        self.edges.contains(&(a, b)) || self.edges.contains(&(b, a))
    }

    /// The triangles of `live` inside the footprint, in their order: those on the left of a
    /// ring edge, and every triangle reached from one without crossing a ring edge.
    ///
    /// # Errors
    /// A triangle reached as inside and as outside (rings that do not bound an area, or a
    /// ring edge missing from the mesh).
    pub(crate) fn inside(
        &self,
        cdt: &Cdt,
        live: Vec<TriangleId>,
    ) -> Result<Vec<TriangleId>, BuildError> {
        const UNKNOWN: u8 = 0;
        const IN: u8 = 1;
        const OUT: u8 = 2;
        let mut side = vec![UNKNOWN; cdt.triangle_slots()];
        let mut stack: Vec<TriangleId> = Vec::new();
        let edge = |t: TriangleId, k: usize| {
            let v = cdt.triangle(t);
            (v[k].0, v[(k + 1) % 3].0)
        };
        for &t in &live {
            for k in 0..3 {
                let (a, b) = edge(t, k);
                let s = if self.edges.contains(&(a, b)) {
                    IN
                } else if self.edges.contains(&(b, a)) {
                    OUT
                } else {
                    continue;
                };
                if side[t.index()] == UNKNOWN {
                    side[t.index()] = s;
                    stack.push(t);
                } else if side[t.index()] != s {
                    return Err(self.conflict(cdt, t));
                }
            }
        }
        while let Some(t) = stack.pop() {
            let s = side[t.index()];
            for k in 0..3 {
                let (a, b) = edge(t, k);
                if self.edges.contains(&(a, b)) || self.edges.contains(&(b, a)) {
                    continue;
                }
                let Some(n) = cdt.neighbor(t, k) else {
                    continue;
                };
                match side[n.index()] {
                    UNKNOWN => {
                        side[n.index()] = s;
                        stack.push(n);
                    }
                    m if m != s => return Err(self.conflict(cdt, n)),
                    _ => {}
                }
            }
        }
        Ok(live.into_iter().filter(|t| side[t.index()] == IN).collect())
    }

    fn conflict(&self, cdt: &Cdt, t: TriangleId) -> BuildError {
        let v = cdt.triangle(t).map(|v| v.0);
        BuildError::Footprint(format!(
            "the triangle {v:?} is on both sides of the footprint: its rings do not bound an area"
        ))
    }
}

/// The outline in the mesh (see [`crate::footprint::outline`]): its changes made vertices
/// and constraints.
impl Builder {
    /// The ring vertex `p` became a vertex of level `level`: it joins its ring.
    pub(super) fn outline_vertex(&mut self, p: u32, level: u32) -> Result<(), BuildError> {
        if let Some(o) = &mut self.outline {
            o.vertex(p);
            self.apply_outline(level)?;
        }
        Ok(())
    }

    /// The outline keeps the tolerance `tolerance` (γ of level `level`). Returns whether it
    /// changed.
    pub(super) fn outline_tolerance(
        &mut self,
        tolerance: f64,
        level: u32,
    ) -> Result<bool, BuildError> {
        match &mut self.outline {
            Some(o) => {
                o.set_tolerance(tolerance);
                self.apply_outline(level)
            }
            None => Ok(false),
        }
    }

    /// The finest level's outline: every ring vertex in.
    pub(super) fn exact_outline(&mut self, level: u32) -> Result<(), BuildError> {
        if let Some(o) = &mut self.outline {
            o.all_in();
            self.apply_outline(level)?;
        }
        Ok(())
    }

    /// The outline's changes into the mesh: the edges gone out, the vertices that joined
    /// in (with their segments of L), the new edges in. Returns whether anything changed.
    fn apply_outline(&mut self, level: u32) -> Result<bool, BuildError> {
        let Some(o) = &mut self.outline else {
            return Ok(false);
        };
        let (joined, gone, come) = o.take_changes();
        let changed = !(joined.is_empty() && gone.is_empty() && come.is_empty());
        for ends in gone {
            if let Some(id) = self.outline_edges.remove(&ends) {
                self.remove_generalized(id, level)?;
            }
        }
        for p in joined {
            if !self.vertices.is_vertex(p) {
                self.insert_point(p, None, level)?;
                self.apply_change(level)?;
                self.unsplit_generalized(p, level)?;
                self.connect(p, level)?;
            }
        }
        for e in come {
            self.insert_outline_edge(e, level)?;
        }
        Ok(changed)
    }

    /// The outline's edge `e` as a constraint of the mesh, recorded as a generalized edge
    /// standing for its chain.
    pub(super) fn insert_outline_edge(
        &mut self,
        e: OutlineEdge,
        level: u32,
    ) -> Result<(), BuildError> {
        let kind = Kind {
            kind: EdgeKind::Generalized,
            line_ids: vec![e.line_id],
            path: e.path,
            outline: true,
        };
        let id = self
            .insert_constraint(e.a, e.b, kind, level, true)?
            .expect("an outline edge is never dropped");
        if self
            .cdt
            .find_edge(cdp_cdt::VertexId(e.a), cdp_cdt::VertexId(e.b))
            .is_none()
        {
            return Err(BuildError::Footprint(format!(
                "the outline edge {}-{} of ring {} runs through a vertex",
                e.a, e.b, e.line_id
            )));
        }
        self.outline_edges.insert((e.a, e.b), id);
        Ok(())
    }
}
