//! The pyramid's self-check: every violation, with exact predicates for all topology.
//!
//! [`check`] calls one function per property, in this order; the paper's terms are ε_i
//! (the tolerance of level i), CDT_i (its mesh), S_i (its vertices), L_i (the breakline
//! segments with both ends in S_i), γ (how far a generalized edge may stray from its path),
//! lifetimes and links (§2.1, pyramid properties 1–3):
//!
//! * `well_formed` — there are levels and a first level per point, every id refers to a
//!   record, and every **lifetime** lies within the levels; the check stops here if not;
//! * `stored_once` — identical triangles are stored once (**lifetimes** do not meet);
//! * `real_edges_are_segments` — a real constraint edge is a segment of L and lives from
//!   the level both its ends enter S_i (**L_i**);
//! * `generalized_within_gamma` — a generalized edge's path stays within **γ**(ε_i) of it;
//! * `replace_areas_flat` — every data point inside or on a replace area (flat water; an
//!   exact winding-number test of its rings) has exactly the area's height, so every vertex
//!   of every level there has it;
//!
//! then per level k, on one `Level` (its triangles and vertices, gathered once):
//!
//! * `counts_match` — the level's triangle and vertex counts are the stored ones;
//! * `nested` — the vertices are exactly the points with `first_level <= k`
//!   (S_k ⊆ S_{k+1}, **nesting**);
//! * `breaklines_present` — every segment with both ends in S_k is a real constraint edge
//!   of the level (**L_k** present);
//! * `kernel` — the triangles rebuilt as a mesh pass the kernel's check (twins,
//!   orientation, Euler, convex hull, locally Delaunay except across constraints, all
//!   constraints present): **CDT_k** is a constrained Delaunay triangulation;
//! * `tiles_hull` — the mesh's corners are the corners of the data's convex hull (a
//!   pyramid without a footprint);
//! * `level_rings` (the reading the next two judge) — with a footprint, the level's rings:
//!   each footprint ring through those of its vertices in S_k, in its order; a ring with
//!   none is not in the level, one with one or two is a violation;
//! * `outline_kept` — each edge of a level's ring is a constraint edge of the level: a real
//!   one when its ends are neighbours on the footprint ring, else a generalized one whose
//!   path is exactly the ring's vertices between its ends (so with
//!   `generalized_within_gamma` the chain lies within **γ** of it); at the finest level
//!   every ring vertex is a vertex (the level's rings are the footprint's);
//! * `footprint_kept` — every vertex of a replace area's ring is a vertex of the level and
//!   every ring edge a real constraint edge of it (with `replace_areas_flat`: no triangle
//!   crosses them, so every triangle inside one has its three corners at its height, a flat
//!   surface);
//! * `tiles_footprint` — with a footprint, the edges that bound the level (those of one
//!   triangle only) are exactly the level's ring edges, each with its triangle on its left
//!   (with `covered_once`, every data point in a triangle: the level's rings contain the
//!   footprint's data): as every
//!   triangle is counter-clockwise, the level covers the points inside the rings once and
//!   nothing outside them (a triangle covers a point once, and the triangles' boundaries add
//!   up to the rings', whose winding number is 1 inside and 0 outside). The kernel check's
//!   convex hull and Euler count do not apply then;
//! * `locate` (no property: the measurement the next three judge) — every data point that
//!   is not a vertex located afresh in the level's triangles, by its own grid, and its
//!   vertical error measured;
//! * `within_line_tolerances` — breakline vertices within `line_tolerance × ε_k`, and the
//!   vertices of the lines that are rivers at ε_k within `river_tolerance × ε_k` (rivers
//!   by the check's own reading of L: `chains`, `is_river`);
//! * `covered_once` — every data point lies in a triangle, none strictly inside two (the
//!   level tiles the hull);
//! * `error_within_epsilon` — E(CDT_k) ≤ **ε_k**, E and the RMSE match the stored figures,
//!   and E does not grow from level to level;
//! * `epsilon_decreasing` — ε_{k+1} < ε_k;
//!
//! and across levels:
//!
//! * `links_cover_parents` — each replaced triangle is **linked** to exactly the triangles
//!   of the next level that overlap it, and only across one level.
//!
//! The check shares nothing with the builder but the model, the kernel and the geometry of
//! [`crate::geom`], so that a builder bug cannot hide from it.
//!
//! Vertical errors are floating-point quantities; they are compared with a relative
//! tolerance of 1e-9 (a point on a shared edge may be interpolated from either triangle).

use std::collections::{HashMap, HashSet};

use cdp_cdt::predicates::{orient, Orientation::CounterClockwise};
use cdp_cdt::{Cdt, Point};

use crate::geom::{bbox, convex_hull, in_closed_triangle, interpolate, overlap, TriangleGrid};
use crate::model::{EdgeKind, LevelInfo, Pyramid, Ring, Segment};

/// One violation found by [`check`].
#[derive(Clone, Debug, PartialEq)]
pub struct Violation {
    /// The level it concerns, if one.
    pub level: Option<u32>,
    pub message: String,
}

impl std::fmt::Display for Violation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.level {
            Some(k) => write!(f, "level {k}: {}", self.message),
            None => write!(f, "{}", self.message),
        }
    }
}

/// Report at most this many violations of one kind per level, then a count.
const PER_KIND: usize = 20;

struct Out {
    list: Vec<Violation>,
    counts: HashMap<(Option<u32>, &'static str), usize>,
}

impl Out {
    fn push(&mut self, level: Option<u32>, kind: &'static str, message: String) {
        let c = self.counts.entry((level, kind)).or_insert(0);
        *c += 1;
        if *c <= PER_KIND {
            self.list.push(Violation { level, message });
        }
    }
    fn finish(mut self) -> Vec<Violation> {
        let mut extra: Vec<_> = self
            .counts
            .iter()
            .filter(|(_, &c)| c > PER_KIND)
            .map(|(k, &c)| (*k, c))
            .collect();
        extra.sort_by_key(|((l, k), _)| (*l, *k));
        for ((level, kind), c) in extra {
            self.list.push(Violation {
                level,
                message: format!("{} more violations of kind '{kind}'", c - PER_KIND),
            });
        }
        self.list
    }
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * a.abs().max(b.abs()).max(1.0)
}

/// Whether `e` is beyond `limit` by more than the tolerance of [`close`].
fn beyond(e: f64, limit: f64) -> bool {
    e > limit && !close(e, limit)
}

/// Checks everything a pyramid promises and returns every violation found (empty when
/// the pyramid is valid). Long lists are cut at 20 per kind and level, with a count.
pub fn check(p: &Pyramid) -> Vec<Violation> {
    let mut out = Out {
        list: Vec::new(),
        counts: HashMap::new(),
    };
    if !well_formed(p, &mut out) {
        return out.finish();
    }
    let data = Data::new(p);
    stored_once(p, &mut out);
    real_edges_are_segments(p, &mut out);
    generalized_within_gamma(p, &data, &mut out);
    replace_areas_flat(p, &data, &mut out);
    let mut previous_error = f64::INFINITY;
    let mut finders = Vec::with_capacity(p.levels.len());
    for k in 0..p.levels.len() as u32 {
        let level = Level::new(p, k);
        counts_match(&level, &mut out);
        nested(p, &level, &mut out);
        breaklines_present(p, k, &mut out);
        let mesh = kernel(p, &data, &level, &mut out);
        if p.footprint.is_empty() {
            if let Some(mesh) = mesh {
                tiles_hull(&data, k, &mesh, &mut out);
            }
        } else {
            let rings = level_rings(p, &level, &mut out);
            outline_kept(p, &level, &rings, &mut out);
            tiles_footprint(&level, &rings, &mut out);
        }
        for a in &p.flat {
            footprint_kept(p, &level, &a.rings, "replace area", &mut out);
        }
        let finder = Finder::new(&data.xy, &level);
        let located = locate(&data, &level, &finder);
        within_line_tolerances(&data, &level, &located, &mut out);
        covered_once(k, &located, &mut out);
        previous_error = error_within_epsilon(&level, &located, previous_error, &mut out);
        epsilon_decreasing(p, k, &mut out);
        finders.push(finder);
    }
    links_cover_parents(p, &data, &finders, &mut out);
    out.finish()
}

/// What the check needs of the data once for all levels.
struct Data {
    xy: Vec<Point>,
    z: Vec<f64>,
    /// The corners of the data's convex hull.
    hull: HashSet<u32>,
    /// Per point: whether it is an end of a breakline segment.
    on_line: Vec<bool>,
    /// The breaklines as chains of point ids, read from L (see [`chains`]).
    chains: Vec<Vec<u32>>,
}

impl Data {
    fn new(p: &Pyramid) -> Self {
        let xy: Vec<Point> = p.points.iter().map(|q| Point::new(q.x, q.y)).collect();
        let mut on_line = vec![false; xy.len()];
        for v in p.segments.iter().flat_map(|s| [s.a, s.b]) {
            if let Some(f) = on_line.get_mut(v as usize) {
                *f = true;
            }
        }
        Data {
            z: p.points.iter().map(|q| q.z).collect(),
            hull: convex_hull(&xy).into_iter().collect(),
            on_line,
            chains: chains(&p.segments),
            xy,
        }
    }

    fn corners(&self, t: [u32; 3]) -> [Point; 3] {
        t.map(|v| self.xy[v as usize])
    }
}

/// The breaklines as the check reads them from L: each chain is a maximal run of segments
/// of one line, consecutive in L, each starting where the one before ends; the chain is
/// the point ids of the run's vertices in order.
fn chains(segments: &[Segment]) -> Vec<Vec<u32>> {
    segments
        .chunk_by(|s, t| s.line_id == t.line_id && s.b == t.a)
        .map(|run| {
            std::iter::once(run[0].a)
                .chain(run.iter().map(|s| s.b))
                .collect()
        })
        .collect()
}

/// Whether `chain` is a river at tolerance `eps`: open, its first vertex higher than its
/// last, and none of its maximal non-decreasing runs of heights (in order along it) rising
/// by more than `eps / 10` (docs/FORMAT.md, `river_tolerance`).
fn is_river(chain: &[u32], z: &[f64], eps: f64) -> bool {
    let h = |v: u32| z[v as usize];
    let (first, last) = (chain[0], chain[chain.len() - 1]);
    let climbs = |run: &[u32]| h(run[run.len() - 1]) - h(run[0]) > eps / 10.0;
    first != last && h(first) > h(last) && !chain.chunk_by(|&a, &b| h(a) <= h(b)).any(climbs)
}

/// Every data point inside or on a replace area has exactly its height (the check's own
/// point-in-polygon test: [`winding`]).
fn replace_areas_flat(p: &Pyramid, data: &Data, out: &mut Out) {
    for (i, a) in p.flat.iter().enumerate() {
        let rings: Vec<Vec<Point>> = a
            .rings
            .iter()
            .map(|r| r.points.iter().map(|&v| data.xy[v as usize]).collect())
            .collect();
        let b = crate::geom::bounds(rings.iter().flatten().map(|q| [q.x, q.y, q.x, q.y]));
        let (mut wrong, mut example) = (0usize, None);
        for (v, &q) in data.xy.iter().enumerate() {
            if !crate::geom::point_in_box(q, b) || data.z[v] == a.height {
                continue;
            }
            if winding(&rings, q).is_none_or(|w| w != 0) {
                wrong += 1;
                example.get_or_insert(v);
            }
        }
        if let Some(v) = example {
            out.push(
                None,
                "replace area",
                format!(
                    "{wrong} data points inside or on replace area {i} do not have its height {} (point {v} at ({}, {}) has {})",
                    a.height, data.xy[v].x, data.xy[v].y, data.z[v]
                ),
            );
        }
    }
}

/// The winding number of `rings` (closed, the first vertex not repeated) about `q`, or
/// `None` when `q` lies on one of them. Exact: orientation predicates and comparisons of
/// coordinates only.
fn winding(rings: &[Vec<Point>], q: Point) -> Option<i64> {
    use cdp_cdt::predicates::Orientation::{Clockwise, Collinear};
    let mut w = 0i64;
    for r in rings {
        for i in 0..r.len() {
            let (a, b) = (r[i], r[(i + 1) % r.len()]);
            let o = orient(a, b, q);
            if o == Collinear
                && a.x.min(b.x) <= q.x
                && q.x <= a.x.max(b.x)
                && a.y.min(b.y) <= q.y
                && q.y <= a.y.max(b.y)
            {
                return None;
            }
            if a.y <= q.y && q.y < b.y && o == CounterClockwise {
                w += 1;
            } else if b.y <= q.y && q.y < a.y && o == Clockwise {
                w -= 1;
            }
        }
    }
    Some(w)
}

/// The distance in the plane from `q` to the segment `ab`.
fn distance_to_segment(q: Point, a: Point, b: Point) -> f64 {
    let (ux, uy) = (b.x - a.x, b.y - a.y);
    let len2 = ux * ux + uy * uy;
    let along = (q.x - a.x) * ux + (q.y - a.y) * uy;
    let t = if len2 > 0.0 {
        (along / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let (ex, ey) = (q.x - (a.x + t * ux), q.y - (a.y + t * uy));
    (ex * ex + ey * ey).sqrt()
}

/// There are levels and a first level per point; every triangle, constraint edge and link
/// refers to existing records; every lifetime lies within the levels (lifetimes). The rest
/// of the check relies on this: false when violated.
fn well_formed(p: &Pyramid, out: &mut Out) -> bool {
    let m = p.levels.len() as u32;
    let n = p.points.len();
    if m == 0 {
        out.push(None, "levels", "the pyramid has no levels".into());
        return false;
    }
    if p.point_first_level.len() != n {
        out.push(
            None,
            "points",
            format!(
                "{} points but {} first levels",
                n,
                p.point_first_level.len()
            ),
        );
        return false;
    }
    let mut sound = true;
    for (i, t) in p.triangles.iter().enumerate() {
        if t.v.iter().any(|&v| v as usize >= n) {
            out.push(
                None,
                "triangle ids",
                format!("triangle {i} refers to a point beyond the {n} points"),
            );
            sound = false;
        }
        if t.first_level > t.last_level || t.last_level >= m {
            out.push(
                None,
                "lifetimes",
                format!(
                    "triangle {i} has the lifetime [{}, {}] outside [0, {}]",
                    t.first_level,
                    t.last_level,
                    m - 1
                ),
            );
            sound = false;
        }
    }
    for (i, e) in p.edges.iter().enumerate() {
        if e.a as usize >= n
            || e.b as usize >= n
            || e.first_level > e.last_level
            || e.last_level >= m
        {
            out.push(
                None,
                "edges",
                format!("constraint edge {i} refers to missing points or has a bad lifetime"),
            );
            sound = false;
        }
    }
    for (i, seg) in p.segments.iter().enumerate() {
        if seg.a as usize >= n || seg.b as usize >= n {
            out.push(
                None,
                "segment ids",
                format!(
                    "segment {i} ({}-{}) refers to a point beyond the {n} points",
                    seg.a, seg.b
                ),
            );
            sound = false;
        }
    }
    for r in &p.footprint {
        if r.points.len() < 3 || r.points.iter().any(|&v| v as usize >= n) {
            out.push(
                None,
                "footprint",
                format!(
                    "footprint ring {} has {} points, or refers to a point beyond the {n} points",
                    r.line_id,
                    r.points.len()
                ),
            );
            sound = false;
        }
    }
    for (i, a) in p.flat.iter().enumerate() {
        let bad_ring = |r: &Ring| r.points.len() < 3 || r.points.iter().any(|&v| v as usize >= n);
        if a.rings.is_empty() || a.rings.iter().any(bad_ring) || !a.height.is_finite() {
            out.push(
                None,
                "replace area",
                format!(
                    "replace area {i} (height {}) has no rings, a ring of fewer than 3 points, or one that refers to a point beyond the {n} points",
                    a.height
                ),
            );
            sound = false;
        }
    }
    for l in &p.links {
        if l.parent as usize >= p.triangles.len() || l.child as usize >= p.triangles.len() {
            out.push(
                None,
                "links",
                format!(
                    "link {}->{} refers to a missing triangle",
                    l.parent, l.child
                ),
            );
            sound = false;
        }
    }
    sound
}

/// Identical triangles are stored once: two records of one triangle have lifetimes that
/// neither overlap nor touch (lifetimes).
fn stored_once(p: &Pyramid, out: &mut Out) {
    let mut by_shape: HashMap<[u32; 3], Vec<usize>> = HashMap::new();
    for (i, t) in p.triangles.iter().enumerate() {
        let k = (0..3).min_by_key(|&j| t.v[j]).unwrap();
        by_shape
            .entry([t.v[k], t.v[(k + 1) % 3], t.v[(k + 2) % 3]])
            .or_default()
            .push(i);
    }
    // In shape order, so that a report is the same from run to run.
    let mut shapes: Vec<(&[u32; 3], &Vec<usize>)> = by_shape.iter().collect();
    shapes.sort_unstable();
    for (shape, ids) in shapes {
        for a in 0..ids.len() {
            for b in a + 1..ids.len() {
                let (s, t) = (&p.triangles[ids[a]], &p.triangles[ids[b]]);
                if s.first_level <= t.last_level + 1 && t.first_level <= s.last_level + 1 {
                    out.push(None, "stored twice", format!("triangle {shape:?} is stored twice ({} and {}) for adjacent or overlapping lifetimes", ids[a], ids[b]));
                }
            }
        }
    }
}

/// A real constraint edge is a segment of L, and starts at the level at which both its ends
/// are in S_i (L_i).
fn real_edges_are_segments(p: &Pyramid, out: &mut Out) {
    let segments: HashSet<(u32, u32)> = p
        .segments
        .iter()
        .map(|s| (s.a.min(s.b), s.a.max(s.b)))
        .collect();
    for (i, e) in p.edges.iter().enumerate() {
        if e.kind != EdgeKind::Real {
            continue;
        }
        if !segments.contains(&(e.a.min(e.b), e.a.max(e.b))) {
            out.push(
                None,
                "breaklines",
                format!(
                    "real constraint edge {i} ({}-{}) is not a breakline segment",
                    e.a, e.b
                ),
            );
        }
        let born = p.point_first_level[e.a as usize].max(p.point_first_level[e.b as usize]);
        if p.point_first_level[e.a as usize].is_none()
            || p.point_first_level[e.b as usize].is_none()
            || born != Some(e.first_level)
        {
            out.push(None, "breaklines", format!("real constraint edge {i} ({}-{}) starts at level {} but its ends are in from level {born:?}", e.a, e.b, e.first_level));
        }
    }
}

/// §2.2, property 3: a generalized edge's path stays within γ of it (γ of the level it was
/// found at).
fn generalized_within_gamma(p: &Pyramid, data: &Data, out: &mut Out) {
    for (i, e) in p.edges.iter().enumerate() {
        if e.kind != EdgeKind::Generalized {
            continue;
        }
        let gamma = p.levels[e.first_level as usize].gamma;
        let (a, b) = (data.xy[e.a as usize], data.xy[e.b as usize]);
        for &c in &e.path {
            let Some(&q) = data.xy.get(c as usize) else {
                out.push(
                    None,
                    "generalized",
                    format!("generalized edge {i}: path vertex {c} does not exist"),
                );
                continue;
            };
            let d = distance_to_segment(q, a, b);
            if beyond(d, gamma) {
                out.push(Some(e.first_level), "generalized", format!("generalized edge {i} ({}-{}): path vertex {c} is {d} from it, beyond γ = {gamma}", e.a, e.b));
            }
        }
    }
}

/// One level as the per-level properties see it, gathered once.
struct Level<'a> {
    k: u32,
    info: &'a LevelInfo,
    /// The stored ids of the level's triangles.
    ids: Vec<u32>,
    /// Their corners (point ids), in the same order.
    tris: Vec<[u32; 3]>,
    /// Per point: whether it is a corner of a triangle of the level.
    is_vertex: Vec<bool>,
}

impl<'a> Level<'a> {
    fn new(p: &'a Pyramid, k: u32) -> Self {
        let ids: Vec<u32> = p.level_triangles(k).collect();
        let tris: Vec<[u32; 3]> = ids.iter().map(|&i| p.triangles[i as usize].v).collect();
        let mut is_vertex = vec![false; p.points.len()];
        for &v in tris.iter().flatten() {
            is_vertex[v as usize] = true;
        }
        Level {
            k,
            info: &p.levels[k as usize],
            ids,
            tris,
            is_vertex,
        }
    }
}

/// The level's triangle and vertex counts are the ones its info states.
fn counts_match(level: &Level, out: &mut Out) {
    let (k, info) = (level.k, level.info);
    if info.triangles != level.tris.len() as u64 {
        out.push(
            Some(k),
            "counts",
            format!(
                "{} triangles stored but the level info says {}",
                level.tris.len(),
                info.triangles
            ),
        );
    }
    let vertices = level.is_vertex.iter().filter(|&&b| b).count();
    if info.vertices != vertices as u64 {
        out.push(
            Some(k),
            "counts",
            format!(
                "{vertices} vertices in the triangles but the level info says {}",
                info.vertices
            ),
        );
    }
}

/// Nesting: the level's vertices are exactly the points with `first_level <= k`.
fn nested(p: &Pyramid, level: &Level, out: &mut Out) {
    let k = level.k;
    for (v, (&fl, &vertex)) in p.point_first_level.iter().zip(&level.is_vertex).enumerate() {
        let should = fl.is_some_and(|f| f <= k);
        if should != vertex {
            out.push(
                Some(k),
                "nesting",
                if should {
                    format!(
                        "point {v} became a vertex at level {} but is not in level {k}",
                        fl.unwrap()
                    )
                } else {
                    format!("point {v} is a vertex of level {k} but its first level is {fl:?}")
                },
            );
        }
    }
}

/// The real constraint edges of level k, as (smaller end, larger end).
fn real_edges(p: &Pyramid, k: u32) -> HashSet<(u32, u32)> {
    p.edges
        .iter()
        .filter(|e| e.kind == EdgeKind::Real && e.first_level <= k && k <= e.last_level)
        .map(|e| (e.a.min(e.b), e.a.max(e.b)))
        .collect()
}

/// L_k: every segment with both ends in S_k is a real constraint edge of level k.
fn breaklines_present(p: &Pyramid, k: u32, out: &mut Out) {
    let real = real_edges(p, k);
    for s in &p.segments {
        let both = [s.a, s.b].iter().all(|&v| {
            p.point_first_level
                .get(v as usize)
                .copied()
                .flatten()
                .is_some_and(|f| f <= k)
        });
        if both && !real.contains(&(s.a.min(s.b), s.a.max(s.b))) {
            out.push(Some(k), "breaklines", format!("segment {}-{} of line {} has both ends in the level but is not a real constraint edge of it", s.a, s.b, s.line_id));
        }
    }
}

/// CDT_k: the level's triangles, rebuilt as a mesh with the level's constraint edges, pass
/// the kernel's check. Returns the mesh when it could be rebuilt.
fn kernel(p: &Pyramid, data: &Data, level: &Level, out: &mut Out) -> Option<Cdt> {
    let k = level.k;
    let cons: Vec<(u32, u32)> = p
        .edges
        .iter()
        .filter(|e| e.first_level <= k && k <= e.last_level)
        .map(|e| (e.a, e.b))
        .collect();
    match Cdt::from_triangles(data.xy.clone(), data.z.clone(), &level.tris, &cons) {
        Err(e) => {
            out.push(Some(k), "mesh", e);
            None
        }
        Ok(mesh) => {
            // A footprint's level is no convex disc: `tiles_footprint` stands for these.
            let holed = !p.footprint.is_empty();
            for v in mesh.check() {
                if holed
                    && matches!(
                        v,
                        cdp_cdt::Violation::Hull { .. } | cdp_cdt::Violation::Euler { .. }
                    )
                {
                    continue;
                }
                out.push(Some(k), "mesh", format!("{v}"));
            }
            Some(mesh)
        }
    }
}

/// The level tiles the data's hull: the convex corners of its boundary are the hull's.
fn tiles_hull(data: &Data, k: u32, mesh: &Cdt, out: &mut Out) {
    let ring = mesh.hull();
    let at = |i: usize| data.xy[ring[i % ring.len()].index()];
    let corners: HashSet<u32> = (0..ring.len())
        .filter(|&i| orient(at(i + ring.len() - 1), at(i), at(i + 1)) == CounterClockwise)
        .map(|i| ring[i].0)
        .collect();
    if corners != data.hull {
        out.push(Some(k), "hull", format!("the level's boundary has {} corners, the data's convex hull {}: the level does not tile the hull", corners.len(), data.hull.len()));
    }
}

/// A ring of level k as the check reads it: its line, its vertices in S_k (in the
/// footprint ring's order) and, for each edge from the vertex at the same place, the ring
/// vertices between its ends.
struct LevelRing {
    line_id: i64,
    points: Vec<u32>,
    chains: Vec<Vec<u32>>,
}

/// The level's rings: each footprint ring through its vertices in S_k; a ring with none
/// is not in the level, one with one or two is a violation (and not in the level).
fn level_rings(p: &Pyramid, level: &Level, out: &mut Out) -> Vec<LevelRing> {
    let k = level.k;
    let mut rings = Vec::new();
    for r in &p.footprint {
        let n = r.points.len();
        let ins: Vec<usize> = (0..n)
            .filter(|&i| level.is_vertex[r.points[i] as usize])
            .collect();
        match ins.len() {
            0 => continue,
            1 | 2 => {
                out.push(Some(k), "footprint", format!("footprint ring {} has {} vertices in the level: a ring is in a level with three or more, or not at all", r.line_id, ins.len()));
                continue;
            }
            _ => {}
        }
        let chains = (0..ins.len())
            .map(|m| {
                let (i, j) = (ins[m], ins[(m + 1) % ins.len()]);
                let len = (j + n - i) % n;
                (1..if len == 0 { n } else { len })
                    .map(|d| r.points[(i + d) % n])
                    .collect()
            })
            .collect();
        rings.push(LevelRing {
            line_id: r.line_id,
            points: ins.iter().map(|&i| r.points[i]).collect(),
            chains,
        });
    }
    rings
}

/// Each edge of a level's ring is a constraint edge of level k: real between neighbours
/// on the footprint ring, else generalized with the ring's vertices between its ends as
/// its path. At the finest level every footprint ring vertex is a vertex.
fn outline_kept(p: &Pyramid, level: &Level, rings: &[LevelRing], out: &mut Out) {
    let k = level.k;
    let real = real_edges(p, k);
    let generalized: HashMap<(u32, u32), Vec<u32>> = p
        .edges
        .iter()
        .filter(|e| e.kind == EdgeKind::Generalized && e.first_level <= k && k <= e.last_level)
        .map(|e| ((e.a.min(e.b), e.a.max(e.b)), e.path.clone()))
        .collect();
    for r in rings {
        for (m, &a) in r.points.iter().enumerate() {
            let b = r.points[(m + 1) % r.points.len()];
            let chain = &r.chains[m];
            let kept = if chain.is_empty() {
                real.contains(&(a.min(b), a.max(b)))
            } else {
                // A path is stored from one end or the other.
                let reversed: Vec<u32> = chain.iter().rev().copied().collect();
                generalized
                    .get(&(a.min(b), a.max(b)))
                    .is_some_and(|path| path == chain || *path == reversed)
            };
            if !kept {
                out.push(Some(k), "footprint", format!("edge {a}-{b} of footprint ring {} ({} ring vertices between its ends) is not {} constraint edge of the level", r.line_id, chain.len(), if chain.is_empty() { "a real" } else { "a generalized" }));
            }
        }
    }
    if k + 1 == p.levels.len() as u32 {
        for r in &p.footprint {
            if let Some(v) = r.points.iter().find(|&&v| !level.is_vertex[v as usize]) {
                out.push(
                    Some(k),
                    "footprint",
                    format!(
                        "point {v} of footprint ring {} is not a vertex of the finest level",
                        r.line_id
                    ),
                );
            }
        }
    }
}

/// Every vertex of the rings (of a replace area: `what`) is a vertex of level k and every
/// ring edge a real constraint edge of it.
fn footprint_kept(p: &Pyramid, level: &Level, rings: &[Ring], what: &'static str, out: &mut Out) {
    let k = level.k;
    let real = real_edges(p, k);
    for r in rings {
        for (i, &a) in r.points.iter().enumerate() {
            let b = r.points[(i + 1) % r.points.len()];
            if !level.is_vertex[a as usize] {
                out.push(
                    Some(k),
                    what,
                    format!(
                        "point {a} of {what} ring {} is not a vertex of the level",
                        r.line_id
                    ),
                );
            }
            if !real.contains(&(a.min(b), a.max(b))) {
                out.push(
                    Some(k),
                    what,
                    format!(
                        "edge {a}-{b} of {what} ring {} is not a real constraint edge of the level",
                        r.line_id
                    ),
                );
            }
        }
    }
}

/// The level's boundary (its directed edges whose reverse is no edge of the level) is the
/// level's rings, each edge with the surface on its left.
fn tiles_footprint(level: &Level, level_rings: &[LevelRing], out: &mut Out) {
    let k = level.k;
    let mut directed: HashSet<(u32, u32)> = HashSet::with_capacity(3 * level.tris.len());
    for t in &level.tris {
        for j in 0..3 {
            directed.insert((t[j], t[(j + 1) % 3]));
        }
    }
    let mut rings: HashSet<(u32, u32)> = HashSet::new();
    for r in level_rings {
        for (i, &a) in r.points.iter().enumerate() {
            rings.insert((a, r.points[(i + 1) % r.points.len()]));
        }
    }
    for &(a, b) in &rings {
        if !directed.contains(&(a, b)) || directed.contains(&(b, a)) {
            out.push(
                Some(k),
                "footprint",
                format!(
                    "footprint edge {a}->{b} does not bound the level with a triangle on its left {}",
                    if directed.contains(&(b, a)) {
                        "(the level covers its outer side)"
                    } else {
                        "(no triangle of the level has it)"
                    }
                ),
            );
        }
    }
    let mut extra: Vec<(u32, u32)> = directed
        .iter()
        .filter(|&&(a, b)| !directed.contains(&(b, a)) && !rings.contains(&(a, b)))
        .copied()
        .collect();
    extra.sort_unstable();
    for (a, b) in extra {
        out.push(
            Some(k),
            "footprint",
            format!("the edge {a}->{b} bounds the level but is no footprint edge: the level does not cover the footprint exactly"),
        );
    }
}

/// The triangles of one level, found by position with a grid of the check's own (all the
/// check's use of [`TriangleGrid`] is here).
struct Finder {
    grid: TriangleGrid,
    /// Local index (in the grid) -> stored triangle id.
    ids: Vec<u32>,
}

impl Finder {
    fn new(xy: &[Point], level: &Level) -> Self {
        Finder {
            grid: TriangleGrid::new(|v| xy[v as usize], &level.tris),
            ids: level.ids.clone(),
        }
    }

    /// The local indices of the triangles whose boxes hold `q`.
    fn near(&self, q: Point) -> &[u32] {
        self.grid.candidates(q)
    }

    /// The stored ids of the triangles whose boxes may meet the box `b`, with repeats.
    fn near_box(&self, b: [f64; 4]) -> impl Iterator<Item = u32> + '_ {
        self.grid.candidates_in_box(b).map(|i| self.ids[i as usize])
    }
}

/// The data points of one level located afresh.
struct Located {
    /// Per point: its vertical error at the level, for the points that are not vertices
    /// and lie in a triangle (the first that holds it); `None` for the others.
    error: Vec<Option<f64>>,
    /// Points that are not vertices and lie in no triangle.
    uncovered: usize,
    /// Points that lie strictly inside more than one triangle.
    doubly: usize,
}

/// Locates every point that is not a vertex of the level in its triangles and measures its
/// vertical error there.
fn locate(data: &Data, level: &Level, finder: &Finder) -> Located {
    let mut located = Located {
        error: vec![None; data.xy.len()],
        uncovered: 0,
        doubly: 0,
    };
    for (v, &vertex) in level.is_vertex.iter().enumerate() {
        if vertex {
            continue;
        }
        let q = data.xy[v];
        let mut found = None;
        let mut strictly = 0;
        for &t in finder.near(q) {
            let tri = data.corners(level.tris[t as usize]);
            if in_closed_triangle(tri, q) {
                found = found.or(Some(t));
                if strictly_inside(tri, q) {
                    strictly += 1;
                }
            }
        }
        if strictly > 1 {
            located.doubly += 1;
        }
        match found {
            None => located.uncovered += 1,
            Some(t) => {
                let c = level.tris[t as usize].map(|i| {
                    [
                        data.xy[i as usize].x,
                        data.xy[i as usize].y,
                        data.z[i as usize],
                    ]
                });
                located.error[v] = Some((data.z[v] - interpolate(c, q)).abs());
            }
        }
    }
    located
}

/// Breakline vertices are within `line_tolerance × ε_k` of the level's surface, and the
/// vertices of the lines that are rivers at ε_k within `river_tolerance × ε_k`.
fn within_line_tolerances(data: &Data, level: &Level, located: &Located, out: &mut Out) {
    let (k, info) = (level.k, level.info);
    let line_limit = info.line_tolerance * info.epsilon;
    let river_limit = info.river_tolerance * info.epsilon;
    // The river rule matters only where it is tighter than the line tolerance.
    let mut on_river = vec![
        false;
        if river_limit < line_limit {
            data.xy.len()
        } else {
            0
        }
    ];
    if !on_river.is_empty() {
        for c in data
            .chains
            .iter()
            .filter(|c| is_river(c, &data.z, info.epsilon))
        {
            for &v in c {
                on_river[v as usize] = true;
            }
        }
    }
    // How many of the points `on` are further than `limit`, and the worst.
    let over = |on: &[bool], limit: f64| {
        let errors = located.error.iter().zip(on);
        errors
            .filter_map(|(e, &on)| e.filter(|&e| on && beyond(e, limit)))
            .fold((0usize, 0.0f64), |(n, worst), e| (n + 1, worst.max(e)))
    };
    let (over_line, worst_line) = over(&data.on_line, line_limit);
    let (over_river, worst_river) = over(&on_river, river_limit);
    if over_line > 0 {
        out.push(
            Some(k),
            "line tolerance",
            format!(
                "{over_line} breakline vertices are further than {} × ε = {line_limit} from the level's surface (the worst {worst_line})",
                info.line_tolerance
            ),
        );
    }
    if over_river > 0 {
        out.push(
            Some(k),
            "river tolerance",
            format!(
                "{over_river} vertices of rivers are further than {} × ε = {river_limit} from the level's surface (the worst {worst_river})",
                info.river_tolerance
            ),
        );
    }
}

/// Every data point lies in a triangle of the level and none strictly inside two: with
/// `tiles_hull`, the level tiles the hull.
fn covered_once(k: u32, located: &Located, out: &mut Out) {
    if located.uncovered > 0 {
        out.push(
            Some(k),
            "coverage",
            format!(
                "{} data points lie in no triangle of the level",
                located.uncovered
            ),
        );
    }
    if located.doubly > 0 {
        out.push(
            Some(k),
            "coverage",
            format!(
                "{} data points lie strictly inside two triangles: triangles overlap",
                located.doubly
            ),
        );
    }
}

/// E(CDT_k) ≤ ε_k, E and the RMSE (over all data points) are the stored figures, and E is
/// not larger than `previous_error`, the previous level's. Returns E.
fn error_within_epsilon(
    level: &Level,
    located: &Located,
    previous_error: f64,
    out: &mut Out,
) -> f64 {
    let (k, info) = (level.k, level.info);
    let (mut max_error, mut sum_sq) = (0.0f64, 0.0f64);
    for e in located.error.iter().flatten() {
        max_error = max_error.max(*e);
        sum_sq += e * e;
    }
    let rmse = (sum_sq / located.error.len().max(1) as f64).sqrt();
    if beyond(max_error, info.epsilon) {
        out.push(
            Some(k),
            "error",
            format!("E = {max_error} exceeds ε = {}", info.epsilon),
        );
    }
    if !close(max_error, info.max_error) {
        out.push(
            Some(k),
            "error",
            format!("E recomputed is {max_error}, stored {}", info.max_error),
        );
    }
    if !close(rmse, info.rmse) {
        out.push(
            Some(k),
            "error",
            format!("RMSE recomputed is {rmse}, stored {}", info.rmse),
        );
    }
    if beyond(max_error, previous_error) {
        out.push(
            Some(k),
            "error",
            format!("E = {max_error} is larger than the previous level's {previous_error}"),
        );
    }
    max_error
}

/// ε_{k+1} < ε_k (reported at level k + 1).
fn epsilon_decreasing(p: &Pyramid, k: u32, out: &mut Out) {
    let (info, Some(next)) = (&p.levels[k as usize], p.levels.get(k as usize + 1)) else {
        return;
    };
    if next.epsilon >= info.epsilon {
        out.push(
            Some(k + 1),
            "levels",
            format!(
                "ε = {} is not below the previous level's {}",
                next.epsilon, info.epsilon
            ),
        );
    }
}

/// Links: each link joins a triangle to one born just after it is replaced; each replaced
/// triangle is linked to exactly the next level's triangles that overlap it; nothing else
/// is linked. `finders[k]` finds the triangles of level k.
fn links_cover_parents(p: &Pyramid, data: &Data, finders: &[Finder], out: &mut Out) {
    let m = p.levels.len() as u32;
    let mut children: HashMap<u32, Vec<u32>> = HashMap::new();
    for l in &p.links {
        let (par, ch) = (
            &p.triangles[l.parent as usize],
            &p.triangles[l.child as usize],
        );
        if par.last_level + 1 != ch.first_level {
            out.push(
                None,
                "links",
                format!(
                    "link {}->{}: the parent ends at level {} but the child starts at {}",
                    l.parent, l.child, par.last_level, ch.first_level
                ),
            );
        }
        children.entry(l.parent).or_default().push(l.child);
    }
    for (i, t) in p.triangles.iter().enumerate() {
        let linked = children.remove(&(i as u32)).unwrap_or_default();
        if t.last_level + 1 >= m {
            if !linked.is_empty() {
                out.push(
                    None,
                    "links",
                    format!("triangle {i} lives to the finest level but has children"),
                );
            }
            continue;
        }
        let k = t.last_level + 1;
        let tri = data.corners(t.v);
        let mut want: Vec<u32> = finders[k as usize]
            .near_box(bbox(tri))
            .filter(|&id| overlap(tri, data.corners(p.triangles[id as usize].v)))
            .collect();
        want.sort_unstable();
        want.dedup();
        let mut got = linked;
        got.sort_unstable();
        if want != got {
            out.push(None, "links", format!("triangle {i} (replaced after level {}) is linked to {got:?} but overlaps {want:?} at level {k}", t.last_level));
        }
    }
}

fn strictly_inside(t: [Point; 3], p: Point) -> bool {
    orient(t[0], t[1], p) == CounterClockwise
        && orient(t[1], t[2], p) == CounterClockwise
        && orient(t[2], t[0], p) == CounterClockwise
}

#[cfg(test)]
mod tests {
    use super::*;

    fn seg(a: u32, b: u32, line_id: i64) -> Segment {
        Segment { a, b, line_id }
    }

    /// Chains break where the line changes and where a segment does not start at the end
    /// of the one before.
    #[test]
    fn chains_are_maximal_runs_of_one_line() {
        let l = [
            seg(0, 1, 1),
            seg(1, 2, 1),
            seg(2, 3, 2),
            seg(3, 4, 2),
            seg(7, 8, 2),
            seg(8, 0, 2),
        ];
        assert_eq!(chains(&l), [vec![0, 1, 2], vec![2, 3, 4], vec![7, 8, 0]]);
        assert!(chains(&[]).is_empty());
    }

    /// Point i has height z[i]; ε = 1, so a climb of more than 0.1 of its own spoils a river.
    #[test]
    fn rivers_fall_without_climbs_of_their_own() {
        let z = [5.0, 4.0, 4.05, 4.08, 3.0, 3.2, 4.5];
        assert!(is_river(&[0, 1, 4], &z, 1.0));
        // A climb of 0.08 in two steps and a plateau: not more than ε/10.
        assert!(is_river(&[0, 1, 2, 3, 3, 4], &z, 1.0));
        // A climb of 0.2 at the end.
        assert!(!is_river(&[0, 1, 4, 5], &z, 1.0));
        // Drawn uphill, and closed.
        assert!(!is_river(&[4, 1, 0], &z, 1.0));
        assert!(!is_river(&[0, 1, 4, 0], &z, 1.0));
        // Higher at the end than at the start.
        assert!(!is_river(&[1, 6], &z, 100.0));
    }

    /// A square with a square hole: inside the ring and outside the hole, on either ring,
    /// in the hole, outside.
    #[test]
    fn winding_numbers_of_a_holed_square() {
        let p = |x: f64, y: f64| Point::new(x, y);
        let outer = vec![p(0.0, 0.0), p(4.0, 0.0), p(4.0, 4.0), p(0.0, 4.0)];
        let hole = vec![p(1.0, 1.0), p(1.0, 3.0), p(3.0, 3.0), p(3.0, 1.0)];
        let rings = [outer, hole];
        assert_eq!(winding(&rings, p(0.5, 2.0)), Some(1));
        assert_eq!(winding(&rings, p(2.0, 2.0)), Some(0));
        assert_eq!(winding(&rings, p(5.0, 2.0)), Some(0));
        assert_eq!(winding(&rings, p(4.0, 2.0)), None);
        assert_eq!(winding(&rings, p(2.0, 3.0)), None);
        assert_eq!(winding(&rings, p(0.0, 0.0)), None);
        // On the line through an edge but beyond it.
        assert_eq!(winding(&rings, p(6.0, 0.0)), Some(0));
    }

    #[test]
    fn distance_to_a_segment_is_to_its_nearest_point() {
        let (a, b) = (Point::new(0.0, 0.0), Point::new(4.0, 0.0));
        assert_eq!(distance_to_segment(Point::new(2.0, 3.0), a, b), 3.0);
        assert_eq!(distance_to_segment(Point::new(7.0, 4.0), a, b), 5.0);
        assert_eq!(distance_to_segment(Point::new(-3.0, 4.0), a, a), 5.0);
    }
}
