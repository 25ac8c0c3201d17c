//! The pyramid's self-check: every violation, with exact predicates for all topology.
//!
//! The check reads a pyramid part by part through [`Parts`], so that a stored pyramid is
//! never in memory whole: [`check_parts`] holds one level at a time (its triangles, its
//! vertices' coordinates, its constraints, and the links of the level before it), the
//! constraint records, and the coordinates of the points it names (the triangles'
//! corners, the ends and paths of constraint edges, the segments' ends, the rings); the
//! data points themselves are streamed chunk by chunk in id order, once to gather those
//! coordinates and the convex hull, and once per level to locate them. [`check`] is the
//! same check of a [`Pyramid`] in memory.
//!
//! It calls one function per property, in this order; the paper's terms are ε_i (the
//! tolerance of level i), CDT_i (its mesh), S_i (its vertices), L_i (the breakline segments
//! with both ends in S_i), γ (how far a generalized edge may stray from its path),
//! lifetimes and links (§2.1, pyramid properties 1–3):
//!
//! * `well_formed` — there are levels and a first level per point, every id refers to a
//!   record, and every **lifetime** lies within the levels; the check stops here if not;
//! * `real_edges_are_segments` — a real constraint edge is a segment of L and lives from
//!   the level both its ends enter S_i (**L_i**);
//! * `generalized_within_gamma` — a generalized edge's path stays within **γ**(ε_i) of it;
//! * `replace_areas_flat` — every data point inside or on a replace area (flat water; an
//!   exact winding-number test of its rings) has exactly the area's height, so every vertex
//!   of every level there has it;
//!
//! then per level k, on one `Level` (its triangles and vertices, read once):
//!
//! * `stored_once` — identical triangles are stored once (**lifetimes** do not meet): two
//!   records of one triangle both in level k (reported at the later one's first level), or
//!   one ending at level k − 1 and one starting at k;
//! * `counts_match` — the level's triangle and vertex counts are the stored ones;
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
//! * `measure` (one pass over the data points; no property itself: the measurement the next
//!   three judge) — every data point that is not a vertex located afresh in the level's
//!   triangles, by its own grid, and its vertical error measured; on the way `nested`: the
//!   vertices are exactly the points with `first_level <= k` (S_k ⊆ S_{k+1}, **nesting**);
//! * `within_line_tolerances` — breakline vertices within `line_tolerance × ε_k`, and the
//!   vertices of the lines that are rivers at ε_k within `river_tolerance × ε_k` (rivers
//!   by the check's own reading of L: `chains`, `is_river`);
//! * `covered_once` — every data point lies in a triangle, none strictly inside two (the
//!   level tiles the hull);
//! * `error_within_epsilon` — E(CDT_k) ≤ **ε_k**, E and the RMSE match the stored figures,
//!   and E does not grow from level to level;
//! * `epsilon_decreasing` — ε_{k+1} < ε_k;
//! * `links_cover_parents` — each triangle of level k − 1 replaced after it is **linked** to
//!   exactly the triangles of level k that overlap it, and only across one level
//!   (`finest_has_no_children` for the triangles of the finest level).
//!
//! The check shares nothing with the builder but the model, the kernel and the geometry of
//! [`crate::geom`], so that a builder bug cannot hide from it.
//!
//! Vertical errors are floating-point quantities; they are compared with a relative
//! tolerance of 1e-9 (a point on a shared edge may be interpolated from either triangle).

use std::collections::{HashMap, HashSet};
use std::convert::Infallible;

use cdp_cdt::predicates::{orient, Orientation::CounterClockwise};
use cdp_cdt::{Cdt, Point, VertexId};

use crate::geom::{bbox, convex_hull, in_closed_triangle, interpolate, overlap, TriangleGrid};
use crate::model::{
    ConstraintEdge, EdgeKind, FlatArea, LevelInfo, Link, Point3, Pyramid, Ring, Segment, Triangle,
};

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

/// What [`Parts::points`] calls per chunk: the first point id, the chunk's points and
/// their first levels (`None`: never a vertex).
pub type PointsFn<'f> = dyn FnMut(u32, &[Point3], &[Option<u32>]) + 'f;

/// What [`Parts::triangles`] calls per triangle: its id, the record, and its children
/// (the triangles it is linked to, as stored).
pub type TrianglesFn<'f> = dyn FnMut(u32, &Triangle, &[u32]) + 'f;

/// A pyramid as the check reads it, part by part (a [`Pyramid`] in memory, or a store).
pub trait Parts {
    /// Why a part could not be read.
    type Error;
    fn levels(&self) -> &[LevelInfo];
    /// The number of points and of first levels (the same but for a broken pyramid).
    fn point_counts(&self) -> (u64, u64);
    fn triangle_count(&self) -> u64;
    fn edges(&self) -> Result<Vec<ConstraintEdge>, Self::Error>;
    fn segments(&self) -> Result<Vec<Segment>, Self::Error>;
    fn footprint(&self) -> Result<Vec<Ring>, Self::Error>;
    fn flat(&self) -> Result<Vec<FlatArea>, Self::Error>;
    /// The links whose parent is no triangle (which [`Parts::triangles`] cannot hand out).
    fn links_without_parent(&self) -> Vec<Link>;
    /// Every point, in id order from 0, a chunk at a time.
    fn points(&self, f: &mut PointsFn) -> Result<(), Self::Error>;
    /// The triangles in id order, all of them or those of `level` only.
    fn triangles(&self, level: Option<u32>, f: &mut TrianglesFn) -> Result<(), Self::Error>;
}

/// What [`check_parts`] is doing, for a progress display: its passes over the triangles,
/// over the points (gathering coordinates, then testing replace areas), and over the
/// points at each level.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stage {
    Triangles,
    Points,
    ReplaceAreas,
    Level(u32),
}

/// `progress(stage, done, total)`, called as each pass goes.
pub type ProgressFn<'f> = dyn FnMut(Stage, u64, u64) + 'f;

/// A [`Pyramid`] in memory as [`Parts`].
struct InMemory<'a> {
    p: &'a Pyramid,
    /// The links of existing parents, by parent (in their order within one parent).
    by_parent: Vec<Link>,
}

/// Points per chunk of [`InMemory::points`].
const CHUNK: usize = 1 << 16;

impl Parts for InMemory<'_> {
    type Error = Infallible;
    fn levels(&self) -> &[LevelInfo] {
        &self.p.levels
    }
    fn point_counts(&self) -> (u64, u64) {
        (
            self.p.points.len() as u64,
            self.p.point_first_level.len() as u64,
        )
    }
    fn triangle_count(&self) -> u64 {
        self.p.triangles.len() as u64
    }
    fn edges(&self) -> Result<Vec<ConstraintEdge>, Infallible> {
        Ok(self.p.edges.clone())
    }
    fn segments(&self) -> Result<Vec<Segment>, Infallible> {
        Ok(self.p.segments.clone())
    }
    fn footprint(&self) -> Result<Vec<Ring>, Infallible> {
        Ok(self.p.footprint.clone())
    }
    fn flat(&self) -> Result<Vec<FlatArea>, Infallible> {
        Ok(self.p.flat.clone())
    }
    fn links_without_parent(&self) -> Vec<Link> {
        let n = self.p.triangles.len();
        let stray = self.p.links.iter().filter(|l| l.parent as usize >= n);
        stray.copied().collect()
    }
    fn points(&self, f: &mut PointsFn) -> Result<(), Infallible> {
        let (pts, fls) = (&self.p.points, &self.p.point_first_level);
        for (i, (q, l)) in pts.chunks(CHUNK).zip(fls.chunks(CHUNK)).enumerate() {
            f((i * CHUNK) as u32, q, l);
        }
        Ok(())
    }
    fn triangles(&self, level: Option<u32>, f: &mut TrianglesFn) -> Result<(), Infallible> {
        let mut children = Vec::new();
        for (i, t) in self.p.triangles.iter().enumerate() {
            if level.is_some_and(|k| !(t.first_level <= k && k <= t.last_level)) {
                continue;
            }
            let from = self.by_parent.partition_point(|l| (l.parent as usize) < i);
            children.clear();
            children.extend(
                self.by_parent[from..]
                    .iter()
                    .take_while(|l| l.parent as usize == i)
                    .map(|l| l.child),
            );
            f(i as u32, t, &children);
        }
        Ok(())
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

impl Out {
    /// Counts `n` violations of a kind beyond those pushed.
    fn tally(&mut self, level: Option<u32>, kind: &'static str, n: usize) {
        *self.counts.entry((level, kind)).or_insert(0) += n;
    }
}

/// Violations of one kind met level by level but reported in the order of their keys (the
/// order a pass over the whole pyramid meets them in), keeping only the first
/// [`PER_KIND`] and counting the others.
struct Ordered<K: Ord> {
    kept: std::collections::BinaryHeap<(K, String)>,
    more: usize,
}

impl<K: Ord> Ordered<K> {
    fn new() -> Self {
        Ordered {
            kept: std::collections::BinaryHeap::new(),
            more: 0,
        }
    }

    fn push(&mut self, key: K, message: String) {
        self.kept.push((key, message));
        if self.kept.len() > PER_KIND {
            self.kept.pop();
            self.more += 1;
        }
    }

    /// Pushes the kept ones in key order, then counts the others.
    fn report(self, level: Option<u32>, kind: &'static str, out: &mut Out) {
        for (_, m) in self.kept.into_sorted_vec() {
            out.push(level, kind, m);
        }
        out.tally(level, kind, self.more);
    }
}

/// The violations of the kinds met across levels: triangles stored twice (by shape, then
/// ids), links to a child of the wrong level (by parent, then child), and triangles whose
/// links do not cover them (by id), reported in that order.
struct Across {
    twice: Ordered<([u32; 3], u32, u32)>,
    late: Ordered<(u32, u32)>,
    uncovered: Ordered<u32>,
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
    let mut by_parent: Vec<Link> = p.links.clone();
    by_parent.sort_by_key(|l| l.parent);
    match check_parts(&InMemory { p, by_parent }, &mut |_, _, _| {}) {
        Ok(v) => v,
        Err(never) => match never {},
    }
}

/// [`check`] of a pyramid read part by part (see the module's documentation for what it
/// holds in memory), telling `progress` how far it is. Fails only if a part cannot be read.
pub fn check_parts<P: Parts + ?Sized>(
    parts: &P,
    progress: &mut ProgressFn,
) -> Result<Vec<Violation>, P::Error> {
    let mut out = Out {
        list: Vec::new(),
        counts: HashMap::new(),
    };
    let Some(data) = Data::read(parts, &mut out, progress)? else {
        return Ok(out.finish());
    };
    real_edges_are_segments(&data, &mut out);
    generalized_within_gamma(&data, &mut out);
    replace_areas_flat(parts, &data, &mut out, progress)?;
    let mut previous_error = f64::INFINITY;
    // The triangles of the level before that end there, with their children.
    let mut ending: Vec<Ending> = Vec::new();
    let mut across = Across {
        twice: Ordered::new(),
        late: Ordered::new(),
        uncovered: Ordered::new(),
    };
    for k in 0..data.levels.len() as u32 {
        let level = Level::read(parts, &data, k)?;
        stored_once(&level, &ending, &mut across.twice);
        counts_match(&level, &mut out);
        breaklines_present(&data, k, &mut out);
        let mesh = kernel(&data, &level, &mut out);
        if data.footprint.is_empty() {
            if let Some(mesh) = mesh {
                tiles_hull(&data, &level, &mesh, &mut out);
            }
        } else {
            drop(mesh);
            let rings = level_rings(&data, &level, &mut out);
            outline_kept(&data, &level, &rings, &mut out);
            tiles_footprint(&level, &rings, &mut out);
        }
        for a in &data.flat {
            footprint_kept(&data, &level, &a.rings, "replace area", &mut out);
        }
        let finder = Finder::new(&level);
        let measured = measure(parts, &data, &level, &finder, &mut out, progress)?;
        within_line_tolerances(&level, &measured, &mut out);
        covered_once(k, &measured, &mut out);
        previous_error = error_within_epsilon(&level, &measured, data.n, previous_error, &mut out);
        epsilon_decreasing(&data.levels, k, &mut out);
        links_cover_parents(&data, &ending, &level, &finder, &mut across);
        ending = level.ending();
    }
    finest_has_no_children(&data, &ending, &mut across);
    across.twice.report(None, "stored twice", &mut out);
    across.late.report(None, "links", &mut out);
    across.uncovered.report(None, "links", &mut out);
    Ok(out.finish())
}

/// The coordinates and first levels of the points the check names, by point id.
struct Known {
    /// Ascending point ids.
    ids: Vec<u32>,
    at: Vec<Point3>,
    first_level: Vec<Option<u32>>,
}

impl Known {
    fn index(&self, v: u32) -> usize {
        self.ids
            .binary_search(&v)
            .expect("the check gathers every point it names")
    }
    fn xy(&self, v: u32) -> Point {
        let q = self.at[self.index(v)];
        Point::new(q.x, q.y)
    }
    fn z(&self, v: u32) -> f64 {
        self.at[self.index(v)].z
    }
    fn first_level(&self, v: u32) -> Option<u32> {
        self.first_level[self.index(v)]
    }
}

/// What the check needs of the pyramid once for all levels.
struct Data {
    levels: Vec<LevelInfo>,
    /// The number of points.
    n: usize,
    edges: Vec<ConstraintEdge>,
    segments: Vec<Segment>,
    footprint: Vec<Ring>,
    flat: Vec<FlatArea>,
    /// The lifetime of every triangle, as runs: `(first id, first level, last level)`.
    lifetimes: Vec<(u32, u32, u32)>,
    known: Known,
    /// The corners of the data's convex hull.
    hull: HashSet<u32>,
    /// The kernel's refusal of the first point with a non-finite coordinate, if any.
    non_finite: Option<String>,
    /// The ends of the breakline segments, ascending.
    on_line: Vec<u32>,
    /// The breaklines as chains of point ids, read from L (see [`chains`]).
    chains: Vec<Vec<u32>>,
}

impl Data {
    /// Reads the records, checks that they are well formed (`None` if not: the check
    /// stops), and gathers the coordinates of the points the check names and the hull.
    fn read<P: Parts + ?Sized>(
        parts: &P,
        out: &mut Out,
        progress: &mut ProgressFn,
    ) -> Result<Option<Data>, P::Error> {
        let levels = parts.levels().to_vec();
        let (n, first_levels) = parts.point_counts();
        if levels.is_empty() {
            out.push(None, "levels", "the pyramid has no levels".into());
            return Ok(None);
        }
        if first_levels != n {
            out.push(
                None,
                "points",
                format!("{n} points but {first_levels} first levels"),
            );
            return Ok(None);
        }
        let n = n as usize;
        let (m, nt) = (levels.len() as u32, parts.triangle_count());
        let mut sound = true;
        let mut lifetimes: Vec<(u32, u32, u32)> = Vec::new();
        let mut corners: Vec<u32> = Vec::new();
        let mut done = 0u64;
        parts.triangles(None, &mut |i, t, children| {
            sound &= triangle_well_formed(i, t, n, m, out);
            for &c in children {
                if c as u64 >= nt {
                    out.push(
                        None,
                        "links",
                        format!("link {i}->{c} refers to a missing triangle"),
                    );
                    sound = false;
                }
            }
            let life = (t.first_level, t.last_level);
            if lifetimes.last().is_none_or(|r| (r.1, r.2) != life) {
                lifetimes.push((i, life.0, life.1));
            }
            corners.extend(t.v.iter().filter(|&&v| (v as usize) < n));
            done += 1;
            if done.is_multiple_of(CHUNK as u64) || done == nt {
                progress(Stage::Triangles, done, nt);
            }
        })?;
        let edges = parts.edges()?;
        let segments = parts.segments()?;
        let footprint = parts.footprint()?;
        let flat = parts.flat()?;
        sound &= records_well_formed(&edges, &segments, &footprint, &flat, n, m, out);
        for l in parts.links_without_parent() {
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
        if !sound {
            return Ok(None);
        }
        let mut needed = corners;
        needed.extend(edges.iter().flat_map(|e| [e.a, e.b]));
        needed.extend(
            edges
                .iter()
                .flat_map(|e| &e.path)
                .filter(|&&v| (v as usize) < n),
        );
        needed.extend(segments.iter().flat_map(|s| [s.a, s.b]));
        let rings = footprint.iter().chain(flat.iter().flat_map(|a| &a.rings));
        needed.extend(rings.flat_map(|r| &r.points));
        needed.sort_unstable();
        needed.dedup();
        let mut known = Known {
            at: Vec::with_capacity(needed.len()),
            first_level: Vec::with_capacity(needed.len()),
            ids: needed,
        };
        // The hull of the points so far: its corners' ids and places.
        let mut hull: Vec<(u32, Point)> = Vec::new();
        let mut non_finite = None;
        parts.points(&mut |first, pts, fls| {
            let from = known.ids.partition_point(|&v| v < first);
            for &v in known.ids[from..]
                .iter()
                .take_while(|&&v| v - first < pts.len() as u32)
            {
                known.at.push(pts[(v - first) as usize]);
                known.first_level.push(fls[(v - first) as usize]);
            }
            let mut ids: Vec<u32> = hull.iter().map(|h| h.0).collect();
            let mut xy: Vec<Point> = hull.iter().map(|h| h.1).collect();
            ids.extend(first..first + pts.len() as u32);
            xy.extend(pts.iter().map(|q| Point::new(q.x, q.y)));
            if non_finite.is_none() {
                if let Some(i) = xy[hull.len()..]
                    .iter()
                    .position(|q| !(q.x.is_finite() && q.y.is_finite()))
                {
                    let q = xy[hull.len() + i];
                    let e = cdp_cdt::CdtError::NonFinite {
                        index: first as usize + i,
                        x: q.x,
                        y: q.y,
                    };
                    non_finite = Some(e.to_string());
                }
            }
            hull = convex_hull(&xy)
                .into_iter()
                .map(|i| (ids[i as usize], xy[i as usize]))
                .collect();
            progress(Stage::Points, first as u64 + pts.len() as u64, n as u64);
        })?;
        let mut on_line: Vec<u32> = segments.iter().flat_map(|s| [s.a, s.b]).collect();
        on_line.sort_unstable();
        on_line.dedup();
        Ok(Some(Data {
            levels,
            n,
            chains: chains(&segments),
            edges,
            segments,
            footprint,
            flat,
            lifetimes,
            known,
            hull: hull.into_iter().map(|h| h.0).collect(),
            non_finite,
            on_line,
        }))
    }

    /// The lifetime of triangle `t` (an existing one).
    fn lifetime(&self, t: u32) -> (u32, u32) {
        let r = self.lifetimes[self.lifetimes.partition_point(|r| r.0 <= t) - 1];
        (r.1, r.2)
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

/// Whether `chain` is a river at tolerance `eps`, point `v` at height `h(v)`: open, its
/// first vertex higher than its last, and none of its maximal non-decreasing runs of
/// heights (in order along it) rising by more than `eps / 10` (docs/FORMAT.md,
/// `river_tolerance`).
fn is_river(chain: &[u32], h: &dyn Fn(u32) -> f64, eps: f64) -> bool {
    let (first, last) = (chain[0], chain[chain.len() - 1]);
    let climbs = |run: &[u32]| h(run[run.len() - 1]) - h(run[0]) > eps / 10.0;
    first != last && h(first) > h(last) && !chain.chunk_by(|&a, &b| h(a) <= h(b)).any(climbs)
}

/// Every data point inside or on a replace area has exactly its height (the check's own
/// point-in-polygon test: [`winding`]). One pass over the points, if there are areas.
fn replace_areas_flat<P: Parts + ?Sized>(
    parts: &P,
    data: &Data,
    out: &mut Out,
    progress: &mut ProgressFn,
) -> Result<(), P::Error> {
    if data.flat.is_empty() {
        return Ok(());
    }
    struct Area<'a> {
        a: &'a FlatArea,
        rings: Vec<Vec<Point>>,
        bounds: [f64; 4],
        wrong: usize,
        example: Option<(u32, Point3)>,
    }
    let mut areas: Vec<Area> = data
        .flat
        .iter()
        .map(|a| {
            let rings: Vec<Vec<Point>> = a
                .rings
                .iter()
                .map(|r| r.points.iter().map(|&v| data.known.xy(v)).collect())
                .collect();
            let b = crate::geom::bounds(rings.iter().flatten().map(|q| [q.x, q.y, q.x, q.y]));
            Area {
                a,
                rings,
                bounds: b,
                wrong: 0,
                example: None,
            }
        })
        .collect();
    parts.points(&mut |first, pts, _| {
        for (i, p) in pts.iter().enumerate() {
            let q = Point::new(p.x, p.y);
            for area in areas.iter_mut() {
                if !crate::geom::point_in_box(q, area.bounds) || p.z == area.a.height {
                    continue;
                }
                if winding(&area.rings, q).is_none_or(|w| w != 0) {
                    area.wrong += 1;
                    area.example.get_or_insert((first + i as u32, *p));
                }
            }
        }
        progress(
            Stage::ReplaceAreas,
            first as u64 + pts.len() as u64,
            data.n as u64,
        );
    })?;
    for (i, area) in areas.iter().enumerate() {
        if let Some((v, q)) = area.example {
            out.push(
                None,
                "replace area",
                format!(
                    "{} data points inside or on replace area {i} do not have its height {} (point {v} at ({}, {}) has {})",
                    area.wrong, area.a.height, q.x, q.y, q.z
                ),
            );
        }
    }
    Ok(())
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

/// Triangle `i` refers to existing points and its lifetime lies within the `m` levels
/// (lifetimes). With [`records_well_formed`], the part of `well_formed` the rest of the
/// check relies on: false when violated.
fn triangle_well_formed(i: u32, t: &Triangle, n: usize, m: u32, out: &mut Out) -> bool {
    let mut sound = true;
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
    sound
}

/// Every constraint edge, segment, footprint ring and replace area refers to existing
/// points; every edge's lifetime lies within the `m` levels. False when violated.
fn records_well_formed(
    edges: &[ConstraintEdge],
    segments: &[Segment],
    footprint: &[Ring],
    flat: &[FlatArea],
    n: usize,
    m: u32,
    out: &mut Out,
) -> bool {
    let mut sound = true;
    for (i, e) in edges.iter().enumerate() {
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
    for (i, seg) in segments.iter().enumerate() {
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
    for r in footprint {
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
    for (i, a) in flat.iter().enumerate() {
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
    sound
}

/// A triangle as it is stored once: its corners with the smallest id first, the turn kept.
fn shape(v: [u32; 3]) -> [u32; 3] {
    let k = (0..3).min_by_key(|&j| v[j]).unwrap();
    [v[k], v[(k + 1) % 3], v[(k + 2) % 3]]
}

/// Identical triangles are stored once: two records of one triangle have lifetimes that
/// neither overlap nor touch (lifetimes). At level k: two records both in the level, the
/// later starting at k (so each pair is reported once), and one that ends at k − 1
/// (`ending`) with one that starts at k.
fn stored_once(level: &Level, ending: &[Ending], out: &mut Ordered<([u32; 3], u32, u32)>) {
    let k = level.k;
    let mut by_shape: HashMap<[u32; 3], Vec<usize>> = HashMap::new();
    for (i, &t) in level.tris.iter().enumerate() {
        by_shape.entry(shape(t)).or_default().push(i);
    }
    let mut twice: Vec<([u32; 3], u32, u32)> = Vec::new();
    for (s, at) in by_shape.iter().filter(|(_, at)| at.len() > 1) {
        for (a, &i) in at.iter().enumerate() {
            for &j in &at[a + 1..] {
                if level.lives[i].0.max(level.lives[j].0) == k {
                    twice.push((*s, level.ids[i], level.ids[j]));
                }
            }
        }
    }
    for e in ending {
        for &i in by_shape.get(&e.shape).into_iter().flatten() {
            if level.lives[i].0 == k {
                let (a, b) = (e.id.min(level.ids[i]), e.id.max(level.ids[i]));
                twice.push((e.shape, a, b));
            }
        }
    }
    // In shape order, so that a report is the same from run to run.
    for (shape, a, b) in twice {
        out.push((shape, a, b), format!("triangle {shape:?} is stored twice ({a} and {b}) for adjacent or overlapping lifetimes"));
    }
}

/// A real constraint edge is a segment of L, and starts at the level at which both its ends
/// are in S_i (L_i).
fn real_edges_are_segments(data: &Data, out: &mut Out) {
    let segments: HashSet<(u32, u32)> = data
        .segments
        .iter()
        .map(|s| (s.a.min(s.b), s.a.max(s.b)))
        .collect();
    for (i, e) in data.edges.iter().enumerate() {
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
        let (fa, fb) = (data.known.first_level(e.a), data.known.first_level(e.b));
        let born = fa.max(fb);
        if fa.is_none() || fb.is_none() || born != Some(e.first_level) {
            out.push(None, "breaklines", format!("real constraint edge {i} ({}-{}) starts at level {} but its ends are in from level {born:?}", e.a, e.b, e.first_level));
        }
    }
}

/// §2.2, property 3: a generalized edge's path stays within γ of it (γ of the level it was
/// found at).
fn generalized_within_gamma(data: &Data, out: &mut Out) {
    for (i, e) in data.edges.iter().enumerate() {
        if e.kind != EdgeKind::Generalized {
            continue;
        }
        let gamma = data.levels[e.first_level as usize].gamma;
        let (a, b) = (data.known.xy(e.a), data.known.xy(e.b));
        for &c in &e.path {
            if c as usize >= data.n {
                out.push(
                    None,
                    "generalized",
                    format!("generalized edge {i}: path vertex {c} does not exist"),
                );
                continue;
            }
            let d = distance_to_segment(data.known.xy(c), a, b);
            if beyond(d, gamma) {
                out.push(Some(e.first_level), "generalized", format!("generalized edge {i} ({}-{}): path vertex {c} is {d} from it, beyond γ = {gamma}", e.a, e.b));
            }
        }
    }
}

/// One level as the per-level properties see it, read once.
struct Level<'a> {
    k: u32,
    info: &'a LevelInfo,
    /// The stored ids of the level's triangles, ascending.
    ids: Vec<u32>,
    /// Their corners (point ids), in the same order.
    tris: Vec<[u32; 3]>,
    /// Their lifetimes.
    lives: Vec<(u32, u32)>,
    /// The children of the triangles that end at this level: (index in `ids`, children).
    children: Vec<(usize, Vec<u32>)>,
    /// The level's vertices (the corners of its triangles), ascending point ids.
    vertices: Vec<u32>,
    /// Their places and heights.
    xy: Vec<Point>,
    z: Vec<f64>,
    /// The triangles' corners as indices into `vertices`.
    local: Vec<[u32; 3]>,
}

impl<'a> Level<'a> {
    fn read<P: Parts + ?Sized>(parts: &P, data: &'a Data, k: u32) -> Result<Self, P::Error> {
        let (mut ids, mut tris, mut lives, mut children) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        parts.triangles(Some(k), &mut |i, t, c| {
            if t.last_level == k {
                children.push((ids.len(), c.to_vec()));
            }
            ids.push(i);
            tris.push(t.v);
            lives.push((t.first_level, t.last_level));
        })?;
        let mut vertices: Vec<u32> = tris.iter().flatten().copied().collect();
        vertices.sort_unstable();
        vertices.dedup();
        let local = tris
            .iter()
            .map(|t: &[u32; 3]| t.map(|v| vertices.binary_search(&v).unwrap() as u32))
            .collect();
        Ok(Level {
            k,
            info: &data.levels[k as usize],
            xy: vertices.iter().map(|&v| data.known.xy(v)).collect(),
            z: vertices.iter().map(|&v| data.known.z(v)).collect(),
            ids,
            tris,
            lives,
            children,
            vertices,
            local,
        })
    }

    fn is_vertex(&self, v: u32) -> bool {
        self.vertices.binary_search(&v).is_ok()
    }

    /// The places of the corners of the level's `t`-th triangle.
    fn corners(&self, t: usize) -> [Point; 3] {
        self.local[t].map(|i| self.xy[i as usize])
    }

    /// The triangles that end at this level, for the next one's checks.
    fn ending(&self) -> Vec<Ending> {
        let ending = self.children.iter().map(|(t, children)| Ending {
            id: self.ids[*t],
            shape: shape(self.tris[*t]),
            corners: self.corners(*t),
            children: children.clone(),
        });
        ending.collect()
    }
}

/// A triangle that ends at a level, as the next level's checks see it.
struct Ending {
    id: u32,
    shape: [u32; 3],
    corners: [Point; 3],
    children: Vec<u32>,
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
    let vertices = level.vertices.len();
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

/// Nesting at point `v`: it is a vertex of level k exactly if its first level is k or
/// before.
fn nested(k: u32, v: u32, first_level: Option<u32>, vertex: bool, out: &mut Out) {
    let should = first_level.is_some_and(|f| f <= k);
    if should != vertex {
        out.push(
            Some(k),
            "nesting",
            if should {
                format!(
                    "point {v} became a vertex at level {} but is not in level {k}",
                    first_level.unwrap()
                )
            } else {
                format!("point {v} is a vertex of level {k} but its first level is {first_level:?}")
            },
        );
    }
}

/// The real constraint edges of level k, as (smaller end, larger end).
fn real_edges(edges: &[ConstraintEdge], k: u32) -> HashSet<(u32, u32)> {
    edges
        .iter()
        .filter(|e| e.kind == EdgeKind::Real && e.first_level <= k && k <= e.last_level)
        .map(|e| (e.a.min(e.b), e.a.max(e.b)))
        .collect()
}

/// L_k: every segment with both ends in S_k is a real constraint edge of level k.
fn breaklines_present(data: &Data, k: u32, out: &mut Out) {
    let real = real_edges(&data.edges, k);
    for s in &data.segments {
        let both = [s.a, s.b]
            .iter()
            .all(|&v| data.known.first_level(v).is_some_and(|f| f <= k));
        if both && !real.contains(&(s.a.min(s.b), s.a.max(s.b))) {
            out.push(Some(k), "breaklines", format!("segment {}-{} of line {} has both ends in the level but is not a real constraint edge of it", s.a, s.b, s.line_id));
        }
    }
}

/// A kernel violation with its vertex indices into the check's store named by the point
/// ids `ids`.
fn named(v: cdp_cdt::Violation, ids: &[u32]) -> cdp_cdt::Violation {
    use cdp_cdt::Violation as V;
    let id = |v: VertexId| VertexId(ids[v.index()]);
    match v {
        V::VertexEdge { vertex } => V::VertexEdge { vertex: id(vertex) },
        V::MissingVertex { vertex } => V::MissingVertex { vertex: id(vertex) },
        V::Hull { at, what } => V::Hull { at: id(at), what },
        V::NotDelaunay { triangle, opposite } => V::NotDelaunay {
            triangle,
            opposite: id(opposite),
        },
        other => other,
    }
}

/// CDT_k: the level's triangles, rebuilt as a mesh with the level's constraint edges, pass
/// the kernel's check. Returns the mesh when it could be rebuilt: over the level's
/// vertices, then the ends of its constraint edges that are not vertices (so that the
/// kernel can name them), vertex `i` standing for point `level.vertices[i]` (or the end).
fn kernel(data: &Data, level: &Level, out: &mut Out) -> Option<Cdt> {
    let k = level.k;
    if let Some(e) = &data.non_finite {
        out.push(Some(k), "mesh", e.clone());
        return None;
    }
    let mut names = level.vertices.clone();
    let (mut xy, mut z) = (level.xy.clone(), level.z.clone());
    let mut index = |v: u32| match level.vertices.binary_search(&v) {
        Ok(i) => i as u32,
        Err(_) => {
            let i = names[level.vertices.len()..].iter().position(|&w| w == v);
            (level.vertices.len()
                + i.unwrap_or_else(|| {
                    names.push(v);
                    xy.push(data.known.xy(v));
                    z.push(data.known.z(v));
                    names.len() - 1 - level.vertices.len()
                })) as u32
        }
    };
    let cons: Vec<(u32, u32)> = data
        .edges
        .iter()
        .filter(|e| e.first_level <= k && k <= e.last_level)
        .map(|e| (index(e.a), index(e.b)))
        .collect();
    let name = |v: u32| names[v as usize];
    match Cdt::from_triangles_named(xy, z, &level.local, &cons, &name) {
        Err(e) => {
            out.push(Some(k), "mesh", e);
            None
        }
        Ok(mesh) => {
            // A footprint's level is no convex disc: `tiles_footprint` stands for these.
            let holed = !data.footprint.is_empty();
            for v in mesh.check() {
                if holed
                    && matches!(
                        v,
                        cdp_cdt::Violation::Hull { .. } | cdp_cdt::Violation::Euler { .. }
                    )
                {
                    continue;
                }
                out.push(Some(k), "mesh", format!("{}", named(v, &names)));
            }
            Some(mesh)
        }
    }
}

/// The level tiles the data's hull: the convex corners of its boundary are the hull's.
fn tiles_hull(data: &Data, level: &Level, mesh: &Cdt, out: &mut Out) {
    let ring = mesh.hull();
    let at = |i: usize| level.xy[ring[i % ring.len()].index()];
    let corners: HashSet<u32> = (0..ring.len())
        .filter(|&i| orient(at(i + ring.len() - 1), at(i), at(i + 1)) == CounterClockwise)
        .map(|i| level.vertices[ring[i].index()])
        .collect();
    if corners != data.hull {
        out.push(Some(level.k), "hull", format!("the level's boundary has {} corners, the data's convex hull {}: the level does not tile the hull", corners.len(), data.hull.len()));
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
fn level_rings(data: &Data, level: &Level, out: &mut Out) -> Vec<LevelRing> {
    let k = level.k;
    let mut rings = Vec::new();
    for r in &data.footprint {
        let n = r.points.len();
        let ins: Vec<usize> = (0..n).filter(|&i| level.is_vertex(r.points[i])).collect();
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
fn outline_kept(data: &Data, level: &Level, rings: &[LevelRing], out: &mut Out) {
    let k = level.k;
    let real = real_edges(&data.edges, k);
    let generalized: HashMap<(u32, u32), Vec<u32>> = data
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
    if k + 1 == data.levels.len() as u32 {
        for r in &data.footprint {
            if let Some(v) = r.points.iter().find(|&&v| !level.is_vertex(v)) {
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
fn footprint_kept(data: &Data, level: &Level, rings: &[Ring], what: &'static str, out: &mut Out) {
    let k = level.k;
    let real = real_edges(&data.edges, k);
    for r in rings {
        for (i, &a) in r.points.iter().enumerate() {
            let b = r.points[(i + 1) % r.points.len()];
            if !level.is_vertex(a) {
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
}

impl Finder {
    fn new(level: &Level) -> Self {
        Finder {
            grid: TriangleGrid::new(|v| level.xy[v as usize], &level.local),
        }
    }

    /// The level's indices of the triangles whose boxes hold `q`.
    fn near(&self, q: Point) -> &[u32] {
        self.grid.candidates(q)
    }

    /// The level's indices of the triangles whose boxes may meet the box `b`, with repeats.
    fn near_box(&self, b: [f64; 4]) -> impl Iterator<Item = u32> + '_ {
        self.grid.candidates_in_box(b)
    }
}

/// The data points measured at one level.
#[derive(Default)]
struct Measured {
    /// The largest vertical error and the sum of the squares, over the points that are not
    /// vertices and lie in a triangle (measured in the first that holds it).
    max_error: f64,
    sum_sq: f64,
    /// Breakline vertices (river vertices) beyond their tolerance, and the worst error.
    over_line: (usize, f64),
    over_river: (usize, f64),
    /// Points that are not vertices and lie in no triangle.
    uncovered: usize,
    /// Points that lie strictly inside more than one triangle.
    doubly: usize,
}

/// One pass over the data points at level k: checks nesting at each, and locates every
/// point that is not a vertex of the level in its triangles and measures its vertical
/// error there, against the line and river tolerances too.
fn measure<P: Parts + ?Sized>(
    parts: &P,
    data: &Data,
    level: &Level,
    finder: &Finder,
    out: &mut Out,
    progress: &mut ProgressFn,
) -> Result<Measured, P::Error> {
    let (k, info) = (level.k, level.info);
    let line_limit = info.line_tolerance * info.epsilon;
    let river_limit = info.river_tolerance * info.epsilon;
    // The river rule matters only where it is tighter than the line tolerance.
    let mut on_river: Vec<u32> = Vec::new();
    if river_limit < line_limit {
        let h = |v: u32| data.known.z(v);
        let rivers = data.chains.iter().filter(|c| is_river(c, &h, info.epsilon));
        on_river = rivers.flatten().copied().collect();
        on_river.sort_unstable();
        on_river.dedup();
    }
    let on = |set: &[u32], v: u32| !set.is_empty() && set.binary_search(&v).is_ok();
    let count = |(n, worst): &mut (usize, f64), e: f64| {
        *n += 1;
        *worst = worst.max(e);
    };
    let mut m = Measured::default();
    let mut next = 0usize;
    parts.points(&mut |first, pts, fls| {
        for (i, (p, &fl)) in pts.iter().zip(fls).enumerate() {
            let v = first + i as u32;
            while next < level.vertices.len() && level.vertices[next] < v {
                next += 1;
            }
            let vertex = level.vertices.get(next) == Some(&v);
            nested(k, v, fl, vertex, out);
            if vertex {
                continue;
            }
            let q = Point::new(p.x, p.y);
            let mut found = None;
            let mut strictly = 0;
            for &t in finder.near(q) {
                let tri = level.corners(t as usize);
                if in_closed_triangle(tri, q) {
                    found = found.or(Some(t));
                    if strictly_inside(tri, q) {
                        strictly += 1;
                    }
                }
            }
            if strictly > 1 {
                m.doubly += 1;
            }
            let Some(t) = found else {
                m.uncovered += 1;
                continue;
            };
            let c = level.local[t as usize].map(|i| {
                let i = i as usize;
                [level.xy[i].x, level.xy[i].y, level.z[i]]
            });
            let e = (p.z - interpolate(c, q)).abs();
            m.max_error = m.max_error.max(e);
            m.sum_sq += e * e;
            if beyond(e, line_limit) && on(&data.on_line, v) {
                count(&mut m.over_line, e);
            }
            if beyond(e, river_limit) && on(&on_river, v) {
                count(&mut m.over_river, e);
            }
        }
        let done = first as u64 + pts.len() as u64;
        progress(Stage::Level(k), done, data.n as u64);
    })?;
    Ok(m)
}

/// Breakline vertices are within `line_tolerance × ε_k` of the level's surface, and the
/// vertices of the lines that are rivers at ε_k within `river_tolerance × ε_k`.
fn within_line_tolerances(level: &Level, m: &Measured, out: &mut Out) {
    let (k, info) = (level.k, level.info);
    let line_limit = info.line_tolerance * info.epsilon;
    let river_limit = info.river_tolerance * info.epsilon;
    let ((over_line, worst_line), (over_river, worst_river)) = (m.over_line, m.over_river);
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
fn covered_once(k: u32, m: &Measured, out: &mut Out) {
    if m.uncovered > 0 {
        out.push(
            Some(k),
            "coverage",
            format!(
                "{} data points lie in no triangle of the level",
                m.uncovered
            ),
        );
    }
    if m.doubly > 0 {
        out.push(
            Some(k),
            "coverage",
            format!(
                "{} data points lie strictly inside two triangles: triangles overlap",
                m.doubly
            ),
        );
    }
}

/// E(CDT_k) ≤ ε_k, E and the RMSE (over all `n` data points) are the stored figures, and E
/// is not larger than `previous_error`, the previous level's. Returns E.
fn error_within_epsilon(
    level: &Level,
    m: &Measured,
    n: usize,
    previous_error: f64,
    out: &mut Out,
) -> f64 {
    let (k, info) = (level.k, level.info);
    let max_error = m.max_error;
    let rmse = (m.sum_sq / n.max(1) as f64).sqrt();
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
fn epsilon_decreasing(levels: &[LevelInfo], k: u32, out: &mut Out) {
    let (info, Some(next)) = (&levels[k as usize], levels.get(k as usize + 1)) else {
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

/// The links of one triangle ending at level k − 1 that join it to a triangle not born at
/// level k.
fn links_start_after(data: &Data, e: &Ending, k: u32, out: &mut Ordered<(u32, u32)>) {
    for &c in &e.children {
        let born = data.lifetime(c).0;
        if born != k {
            out.push(
                (e.id, c),
                format!(
                    "link {}->{c}: the parent ends at level {} but the child starts at {born}",
                    e.id,
                    k - 1
                ),
            );
        }
    }
}

/// Links: each link joins a triangle to one born just after it is replaced; each triangle
/// replaced after level k − 1 (`ending`) is linked to exactly the triangles of level k
/// (`level`, found by `finder`) that overlap it.
fn links_cover_parents(
    data: &Data,
    ending: &[Ending],
    level: &Level,
    finder: &Finder,
    out: &mut Across,
) {
    let k = level.k;
    for e in ending {
        links_start_after(data, e, k, &mut out.late);
        let tri = e.corners;
        let mut want: Vec<u32> = finder
            .near_box(bbox(tri))
            .filter(|&t| overlap(tri, level.corners(t as usize)))
            .map(|t| level.ids[t as usize])
            .collect();
        want.sort_unstable();
        want.dedup();
        let mut got = e.children.clone();
        got.sort_unstable();
        if want != got {
            out.uncovered.push(e.id, format!("triangle {} (replaced after level {}) is linked to {got:?} but overlaps {want:?} at level {k}", e.id, k - 1));
        }
    }
}

/// The triangles of the finest level (`ending` there) have no children.
fn finest_has_no_children(data: &Data, ending: &[Ending], out: &mut Across) {
    let m = data.levels.len() as u32;
    for e in ending.iter().filter(|e| !e.children.is_empty()) {
        links_start_after(data, e, m, &mut out.late);
        out.uncovered.push(
            e.id,
            format!(
                "triangle {} lives to the finest level but has children",
                e.id
            ),
        );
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
        assert!(is_river(&[0, 1, 4], &|v| z[v as usize], 1.0));
        // A climb of 0.08 in two steps and a plateau: not more than ε/10.
        assert!(is_river(&[0, 1, 2, 3, 3, 4], &|v| z[v as usize], 1.0));
        // A climb of 0.2 at the end.
        assert!(!is_river(&[0, 1, 4, 5], &|v| z[v as usize], 1.0));
        // Drawn uphill, and closed.
        assert!(!is_river(&[4, 1, 0], &|v| z[v as usize], 1.0));
        assert!(!is_river(&[0, 1, 4, 0], &|v| z[v as usize], 1.0));
        // Higher at the end than at the start.
        assert!(!is_river(&[1, 6], &|v| z[v as usize], 100.0));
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
