//! Building a constrained Delaunay pyramid (paper §2.1) by greedy insertion.
//!
//! # The level loop
//! ```text
//! CDT_0 := CDT(convex hull of S)
//! for each ε_i:  refine:      while the worst candidate's error > ε_i: insert it, and the
//!                             segments of L it completes (the real constraints L_i)
//!                generalize:  generalized constraints (§2.2), then refine again (a few rounds)
//!                seal:        level i's figures, records for its new triangles (lifetimes),
//!                             links from the triangles it replaced
//! ```
//! One module per job, each owning its state: [`raster`] (the grid scan), [`refine`] (the
//! candidates and the greedy insertion), [`constraints`] (L_i and the generalized
//! constraints), [`rivers`] (the error weights of breakline vertices), [`records`]
//! (lifetimes and links), [`profile`] (phase timings). The [`Builder`] holds one of each and
//! the kernel's triangulation; a change report of the kernel goes through
//! [`Builder::apply_change`] to the records and the candidates.
//!
//! # Complexity
//! Expected O(n log n) for n data points on terrain-like input; O(n) memory.

mod constraints;
pub(crate) mod footprint;
pub(crate) mod profile;
pub use profile::memory as resident_memory;
pub mod raster;
pub(crate) mod records;
mod refine;
mod rivers;

use std::borrow::Cow;

use cdp_cdt::{Cdt, TriangleId, VertexId};
use rayon::prelude::*;

use crate::breaklines::{
    prepare_with_rings, BreaklineError, BreaklineOptions, Line, PrepareReport,
};
use crate::compact::LevelOf;
use crate::footprint::outline::Outline;
use crate::generalize::GeneralizeOptions;
use crate::levels::{LevelError, LevelSpec};
use crate::model::{self, Bounds, LevelInfo, Meta, Point3, Pyramid, Segment};
use crate::order::into_storage_order;
use crate::points::Points;
use constraints::Constraints;
use profile::Profile;
pub use raster::GridLayout;
use raster::Raster;
use records::{RecordFigures, Records, Vertices, TOP};
use refine::Candidates;
pub(crate) use rivers::ErrorWeights;

pub use rivers::{DEFAULT_LINE_TOLERANCE, DEFAULT_RIVER_TOLERANCE};

/// No point, no triangle, no level.
const NONE: u32 = u32::MAX;

/// How to build.
#[derive(Clone, Debug)]
pub struct BuildOptions {
    pub levels: LevelSpec,
    /// Copied into the pyramid (CRS, sources, build parameters).
    pub meta: Meta,
    /// Breaklines: each segment enters a level as soon as both its ends are vertices.
    pub breaklines: Vec<Line>,
    pub breakline_options: BreaklineOptions,
    /// Constraint generalization (paper §2.2).
    pub generalize: GeneralizeOptions,
    /// The line tolerance (ours, beyond the paper), as a fraction of ε_i in (0, 1]: every
    /// level keeps the breakline vertices within `line_tolerance × ε_i` of its surface
    /// (the greedy insertion sees their errors divided by it), so that the level has
    /// vertices on the lines wherever its surface would stray from them, and its real and
    /// generalized constraints run between them. 1 treats them like every other point.
    /// With or without generalization.
    pub line_tolerance: f64,
    /// The river tolerance (ours), as a fraction of ε_i: vertices of the lines that are
    /// rivers at level i — open, drawn downstream (first vertex higher than the last) and
    /// with no uphill step of their own above ε_i / 10 — are kept within
    /// `river_tolerance × ε_i` of the level's surface, so that the surface along them cannot
    /// climb by more than ε_i / 10 between two of them either way it bends. At or above
    /// `line_tolerance` there is no river rule.
    pub river_tolerance: f64,
    /// When the first `cols * rows` points are the nodes of a grid in row-major order, its
    /// layout: a triangle's bucket of grid nodes is then enumerated by rasterizing the
    /// triangle over the grid (the grid is its own spatial index) instead of kept as a list.
    pub grid: Option<GridLayout>,
    /// The footprint (see [`crate::footprint`]): rings of `[x, y, z]` with the surface on
    /// their left (outer rings counter-clockwise, holes clockwise), that do not cross each
    /// other nor the breaklines. Their vertices are vertices of every level and their edges
    /// constraints; triangles outside them are not part of any level. Every data point must
    /// lie inside or on them. Empty: the surface is the convex hull of the points.
    pub footprint: Vec<Vec<[f64; 3]>>,
    /// The replace areas (flat water, see [`crate::footprint::flat`]): rings inside the
    /// footprint that do not cross each other nor the breaklines, their vertices at their
    /// area's height. Their vertices are vertices of every level and their edges
    /// constraints; every point inside or on them takes their height.
    pub flat: Vec<crate::footprint::flat::FlatRings>,
}

impl Default for BuildOptions {
    fn default() -> Self {
        BuildOptions {
            levels: LevelSpec::default(),
            meta: Meta::default(),
            breaklines: Vec::new(),
            breakline_options: BreaklineOptions::default(),
            generalize: GeneralizeOptions::default(),
            line_tolerance: DEFAULT_LINE_TOLERANCE,
            river_tolerance: DEFAULT_RIVER_TOLERANCE,
            grid: None,
            footprint: Vec::new(),
            flat: Vec::new(),
        }
    }
}

/// Progress reports of a build, for progress bars.
#[derive(Clone, Debug)]
pub enum Progress {
    /// The breaklines were merged into the points.
    Breaklines(PrepareReport),
    /// Refinement of `level` goes on: `vertices` so far, current worst error.
    Refining {
        level: usize,
        epsilon: f64,
        vertices: usize,
        max_error: f64,
    },
    /// `level` is sealed.
    LevelDone {
        level: usize,
        epsilon: f64,
        vertices: usize,
        triangles: usize,
        max_error: f64,
    },
    /// Links between `level - 1` and `level` being computed.
    Linking { level: usize },
    /// A tiled build (divide & conquer): the coarse levels are built for all the data.
    Coarse,
    /// A tiled build (divide & conquer): `done` of `total` tile pyramids are built.
    Tiles { done: usize, total: usize },
    /// A tiled build: the tiles' level `level` (of `levels`) is being merged.
    Merging { level: usize, levels: usize },
}

impl Progress {
    /// Level `level` is sealed with the figures `info`.
    pub(crate) fn level_done(level: usize, info: &LevelInfo) -> Self {
        Progress::LevelDone {
            level,
            epsilon: info.epsilon,
            vertices: info.vertices as usize,
            triangles: info.triangles as usize,
            max_error: info.max_error,
        }
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BuildError {
    #[error(transparent)]
    Levels(#[from] LevelError),
    #[error("point {index} has a non-finite coordinate or height")]
    NonFinite { index: usize },
    #[error("the points do not span an area: {0}")]
    Degenerate(String),
    #[error("points {first} and {second} share the position ({x}, {y}); merge duplicates first")]
    Duplicate {
        first: u32,
        second: u32,
        x: f64,
        y: f64,
    },
    #[error(transparent)]
    Breakline(#[from] BreaklineError),
    #[error("not supported yet: {0}")]
    Unsupported(String),
    /// A read of heights read on demand failed (the message names the file).
    #[error("{0}")]
    Read(String),
    #[error("footprint: {0}")]
    Footprint(String),
    #[error("breakline segment {a}-{b} (line {line}) cannot enter the triangulation: {reason}")]
    Constraint {
        a: u32,
        b: u32,
        line: i64,
        reason: String,
    },
}

/// Builds the pyramid of `points` (x, y, z; the index is the point id).
///
/// # Errors
/// Non-finite input, points that do not span an area, duplicate positions, bad levels.
pub fn build(
    points: &[[f64; 3]],
    opts: &BuildOptions,
    progress: &mut dyn FnMut(&Progress),
) -> Result<Pyramid, BuildError> {
    build_owned(points.to_vec(), opts, progress)
}

/// [`build`] taking the points by value: they are dropped as soon as the triangulation
/// holds its own copy, which lowers the peak memory of a build by one copy of the input.
pub fn build_owned(
    points: Vec<[f64; 3]>,
    opts: &BuildOptions,
    progress: &mut dyn FnMut(&Progress),
) -> Result<Pyramid, BuildError> {
    let (points, segments) = prepared(points, opts, progress)?;
    build_prepared(Cow::Owned(points.into()), segments, opts, progress)
}

/// [`build_owned`] of points and segments [`prepared`] already (borrowed points are not
/// copied).
pub(crate) fn build_prepared(
    points: Cow<'_, Points>,
    segments: Vec<Segment>,
    opts: &BuildOptions,
    progress: &mut dyn FnMut(&Progress),
) -> Result<Pyramid, BuildError> {
    let (mut pyramid, _, first) = run(points, segments, opts, progress, &Part::default())?;
    pyramid.point_first_level = first.to_options();
    drop(first);
    Ok(Profile::from_env().time(|| "order".into(), || into_storage_order(pyramid)))
}

/// The points S and segments L of a build: the breaklines merged into the points (paper
/// §2.1), checked first for non-finite points.
pub(crate) fn prepared(
    points: Vec<[f64; 3]>,
    opts: &BuildOptions,
    progress: &mut dyn FnMut(&Progress),
) -> Result<(Vec<[f64; 3]>, Vec<Segment>), BuildError> {
    if let Some(index) = points.iter().position(|p| !p.iter().all(|c| c.is_finite())) {
        return Err(BuildError::NonFinite { index });
    }
    if opts.breaklines.is_empty() && opts.footprint.is_empty() && opts.flat.is_empty() {
        return Ok((points, Vec::new()));
    }
    // The footprint's ring vertices are points of S (those that are no data point are added
    // here, so that the rings bound the hull the breaklines are checked against: clip
    // polygons leave ring vertices outside the hull of the data points).
    let mut points = points;
    if !opts.footprint.is_empty() || !opts.flat.is_empty() {
        let key = |p: &[f64; 3]| ((p[0] + 0.0).to_bits(), (p[1] + 0.0).to_bits());
        let mut have: std::collections::HashSet<(u64, u64)> = points.iter().map(key).collect();
        let flat = opts.flat.iter().flat_map(|a| &a.rings);
        for v in opts.footprint.iter().chain(flat).flatten() {
            if !(v[0].is_finite() && v[1].is_finite() && v[2].is_finite()) {
                return Err(BuildError::Footprint(format!(
                    "the ring vertex ({}, {}, {}) is not finite",
                    v[0], v[1], v[2]
                )));
            }
            if have.insert(key(v)) {
                points.push(*v);
            }
        }
    }
    // The footprint rings are lines of L of their own (see `footprint`).
    let lines = footprint::lines_with_rings(opts);
    let prepared = prepare_with_rings(
        &points,
        &lines,
        &opts.breakline_options,
        opts.breaklines.len(),
    )?;
    drop(points);
    breaklines_in_footprint(opts)?;
    if !opts.breaklines.is_empty() {
        let mut report = prepared.report.clone();
        report.lines = opts.breaklines.len();
        progress(&Progress::Breaklines(report));
    }
    let (mut points, segments) = (prepared.points, prepared.segments);
    // The points in replace areas take their heights.
    footprint::flatten(&mut points, &segments, opts)?;
    Ok((points, segments))
}

/// Every breakline vertex lies inside or on the footprint's rings (they cross none:
/// [`prepare_with_rings`]), or the breakline is refused with its place.
fn breaklines_in_footprint(opts: &BuildOptions) -> Result<(), BuildError> {
    if opts.footprint.is_empty() || opts.breaklines.is_empty() {
        return Ok(());
    }
    let vertices: Vec<[f64; 3]> = opts
        .breaklines
        .iter()
        .flat_map(|l| l.vertices.iter().copied())
        .collect();
    let inside = crate::footprint::clip::in_rings(&opts.footprint, &vertices)
        .map_err(BuildError::Footprint)?;
    let Some(mut k) = inside.iter().position(|&m| !m) else {
        return Ok(());
    };
    let q = vertices[k];
    for (li, l) in opts.breaklines.iter().enumerate() {
        if k < l.vertices.len() {
            let at = crate::breaklines::At {
                line: li,
                id: l.id,
                vertex: k,
                place: l.place.as_deref().map(std::sync::Arc::from),
            };
            return Err(BuildError::Footprint(format!(
                "breakline {at}: ({}, {}) lies outside the surface (over no-data cells, clipped or erased)",
                q[0], q[1]
            )));
        }
        k -= l.vertices.len();
    }
    unreachable!("the vertex is one of a line's")
}

/// Whether a part stops after the levels built so far (see [`Part::stop`]).
pub(crate) type Stop = dyn Fn(&[LevelInfo]) -> bool;

/// Which part of a build to make (the whole by default): a tiled build makes the coarse
/// levels of all the data, then the finer levels of each tile from them.
#[derive(Default)]
pub(crate) struct Part<'a> {
    /// Keep the records' figures (see [`RecordFigures`]).
    pub(crate) record_figures: bool,
    /// Refine from this level on, the points `forced` made vertices first with their levels.
    pub(crate) start: usize,
    pub(crate) forced: &'a [(u32, u32)],
    /// Stop after the first level this says yes to (given the levels built so far, the
    /// last one just sealed); a part stopped before the last level comes without its points
    /// (the coarse levels of a tiled build: the merge and the tiles take them from the data).
    pub(crate) stop: Option<&'a Stop>,
    /// The error weights of the points (those of the whole build, for a tile), instead of
    /// the weights of the part's own segments.
    pub(crate) weights: Option<&'a ErrorWeights>,
    /// Never give the points back (the caller holds them).
    pub(crate) without_points: bool,
}

/// A part of a build (see [`Part`]): the pyramid of its levels (those before `start` are
/// not in it) and, if asked for, its records' figures.
/// Its points and segments are prepared already ([`prepared`]). Points given by value are
/// dropped as soon as the triangulation holds its own copy; borrowed ones are not copied.
pub(crate) fn build_part(
    points: Cow<'_, Points>,
    segments: Vec<Segment>,
    opts: &BuildOptions,
    part: &Part,
) -> Result<(Pyramid, Option<RecordFigures>), BuildError> {
    let (mut pyramid, figures, first) = run(points, segments, opts, &mut |_| {}, part)?;
    pyramid.point_first_level = first.to_options();
    Ok((pyramid, figures))
}

/// [`build_part`] with the points' first levels apart, a byte a point (the pyramid's
/// `point_first_level` empty): the coarse levels of a tiled build.
pub(crate) fn build_part_levels(
    points: Cow<'_, Points>,
    segments: Vec<Segment>,
    opts: &BuildOptions,
    part: &Part,
    progress: &mut dyn FnMut(&Progress),
) -> Result<(Pyramid, LevelOf), BuildError> {
    let (pyramid, _, first) = run(points, segments, opts, progress, part)?;
    Ok((pyramid, first))
}

/// The weights of a build's points (see [`ErrorWeights`]).
pub(crate) fn error_weights(
    points: &Points,
    segments: &[Segment],
    eps: &[f64],
    opts: &BuildOptions,
) -> ErrorWeights {
    ErrorWeights::new(
        points.len(),
        segments,
        &|p| points.z(p),
        opts.line_tolerance,
        opts.river_tolerance,
        eps,
    )
}

fn run(
    points: Cow<'_, Points>,
    segments: Vec<Segment>,
    opts: &BuildOptions,
    progress: &mut dyn FnMut(&Progress),
    part: &Part,
) -> Result<(Pyramid, Option<RecordFigures>, LevelOf), BuildError> {
    let bounds = bounds_of(&points);
    let eps = opts.levels.resolve(bounds.max_z - bounds.min_z)?;
    let profile = Profile::from_env();
    let weights = match part.weights {
        Some(w) => w.clone(),
        None => error_weights(&points, &segments, &eps, opts),
    };
    let rings = footprint::rings(&segments, &footprint::ring_ids(opts))?;
    let flat = footprint::flat_areas(&segments, opts)?;
    // The replace areas' ring vertices are vertices of level 0, and so are those of the
    // first level's outline, inserted before the points are bucketed.
    let mut seen = std::collections::HashSet::new();
    let flat_vertices: Vec<u32> = flat
        .iter()
        .flat_map(|a| &a.rings)
        .flat_map(|r| r.points.iter().copied())
        .filter(|&v| seen.insert(v))
        .collect();
    let outline = (!rings.is_empty()).then(|| {
        let xy = |v: u32| points.xy(v);
        let mut o = Outline::new(&rings, &xy, &flat_vertices);
        // Before the first level is refined its outline has no tolerance: the fewest
        // vertices that keep the rule (exact without generalization, or for one level).
        let exact = !opts.generalize.enabled || part.start + 1 >= eps.len();
        o.start(f64::INFINITY, exact);
        o
    });
    let mut b = profile.time(
        || "init".into(),
        || {
            Builder::new(
                &points,
                segments,
                weights,
                &eps,
                opts,
                &flat_vertices,
                outline,
                part.stop.is_some(),
            )
        },
    )?;
    // The triangulation holds the points now.
    drop(points);
    if part.record_figures {
        b.figures = Some(RecordFigures::default());
    }
    b.force(part.forced)?;
    if b.outline.is_some() {
        profile.time(|| "footprint".into(), || b.keep_footprint())?;
    }
    b.flat = flat;
    let mut levels = Vec::with_capacity(eps.len());
    let mut stopped = false;
    for (i, &e) in eps.iter().enumerate().skip(part.start) {
        let level = i as u32;
        let name = |phase: &str| format!("level {i}: {phase}");
        if i + 1 == eps.len() && i > part.start {
            // The finest level's outline is the footprint's, every ring vertex in.
            profile.time(|| name("outline"), || b.exact_outline(level))?;
        }
        profile.time(|| name("rivers"), || b.update_rivers(i))?;
        profile.time(|| name("refine"), || b.refine(level, e, progress))?;
        let (radius, gamma) = profile.time(
            || name("generalize"),
            || b.generalize_level(level, e, &opts.generalize, progress),
        )?;
        progress(&Progress::Linking { level: i });
        let info = profile.time(
            || name("seal"),
            || b.seal(level, e, radius, gamma, i + 1 == eps.len()),
        )?;
        profile.note(|| name(&b.sizes()));
        progress(&Progress::level_done(i, &info));
        levels.push(info);
        if i + 1 < eps.len() && part.stop.is_some_and(|stop| stop(&levels)) {
            stopped = true;
            break;
        }
    }
    let figures = b.figures.take();
    let (pyramid, first) = profile.time(
        || "finish".into(),
        || {
            let last = (part.start + levels.len()) as u32 - 1;
            let with_points = !stopped && !part.without_points;
            b.finish(levels, last, bounds, opts.meta.clone(), with_points)
        },
    );
    Ok((pyramid, figures, first))
}

/// The kernel's stored points as a pyramid holds them, the mesh dropped.
fn points_of(cdt: Cdt) -> Vec<Point3> {
    if cdt.lattice_nodes() == 0 {
        let (xy, z) = cdt.into_points().expect("a list of points");
        return xy
            .iter()
            .zip(&z)
            .map(|(q, &z)| Point3 { x: q.x, y: q.y, z })
            .collect();
    }
    // A grid's nodes, held implicitly.
    (0..cdt.num_points() as u32)
        .map(|v| {
            let q = cdt.point(VertexId(v));
            Point3 {
                x: q.x,
                y: q.y,
                z: cdt.height(VertexId(v)),
            }
        })
        .collect()
}

/// The bounds of the points, on the rayon pool: runs of points folded apart and the runs'
/// bounds joined in id order, with the `min` and `max` of a fold over all the points in
/// turn (each picks one of its two values, ties as that fold does).
pub(crate) fn bounds_of(points: &Points) -> Bounds {
    let empty = || Bounds {
        min_x: f64::INFINITY,
        min_y: f64::INFINITY,
        min_z: f64::INFINITY,
        max_x: f64::NEG_INFINITY,
        max_y: f64::NEG_INFINITY,
        max_z: f64::NEG_INFINITY,
    };
    let join = |mut b: Bounds, q: &Bounds| {
        b.min_x = b.min_x.min(q.min_x);
        b.min_y = b.min_y.min(q.min_y);
        b.min_z = b.min_z.min(q.min_z);
        b.max_x = b.max_x.max(q.max_x);
        b.max_y = b.max_y.max(q.max_y);
        b.max_z = b.max_z.max(q.max_z);
        b
    };
    // Runs of ids, their heights read at once.
    const RUN: usize = 1 << 14;
    let n = points.len();
    (0..n.div_ceil(RUN))
        .into_par_iter()
        .fold(empty, |mut b, r| {
            let first = r * RUN;
            for q in points.point3s(first, RUN.min(n - first)) {
                let q = Bounds {
                    min_x: q.x,
                    min_y: q.y,
                    min_z: q.z,
                    max_x: q.x,
                    max_y: q.y,
                    max_z: q.z,
                };
                b = join(b, &q);
            }
            b
        })
        .reduce(empty, |a, b| join(a, &b))
}

/// The state of a build: the triangulation CDT_i of the level being refined and one owner
/// per job (see the module docs).
pub(crate) struct Builder {
    cdt: Cdt,
    /// The first level of every point.
    vertices: Vertices,
    /// Buckets, candidates and their heap.
    candidates: Candidates,
    /// L and the constraints in the mesh.
    constraints: Constraints,
    /// The error weights of breakline vertices.
    weights: ErrorWeights,
    /// Lifetimes and links.
    records: Records,
    /// The last change report (triangle slots destroyed and created), and the points that
    /// move to new buckets: scratch buffers.
    destroyed: Vec<TriangleId>,
    created: Vec<TriangleId>,
    moving: Vec<u32>,
    /// For a tile: the records' figures, kept while `Some`.
    figures: Option<RecordFigures>,
    /// The footprint's outline at the level, if the surface has one: only the triangles
    /// inside its rings are sealed.
    outline: Option<Outline>,
    /// The outline's edges that stand for chains, in the mesh: (ends) -> kernel constraint.
    outline_edges: std::collections::HashMap<(u32, u32), u32>,
    /// The replace areas, for the pyramid.
    flat: Vec<model::FlatArea>,
}

impl Builder {
    /// CDT_0: the triangulation of the convex hull of `points`, the points `flat` (the
    /// replace areas' ring vertices) and the vertices of the first level's `outline` (with
    /// the hull's vertices on its rings), every other point in a bucket (or found by the
    /// raster scan), and the segments of L between those vertices and the outline's edges.
    /// `few_vertices`: the build may stop at a coarse level (see `Points::kernel`).
    #[allow(clippy::too_many_arguments)]
    fn new(
        points: &Points,
        segments: Vec<Segment>,
        weights: ErrorWeights,
        eps: &[f64],
        opts: &BuildOptions,
        flat: &[u32],
        mut outline: Option<Outline>,
        few_vertices: bool,
    ) -> Result<Builder, BuildError> {
        let hull = points.hull();
        if hull.len() < 3 {
            return Err(BuildError::Degenerate(format!(
                "all {} points lie on one line (or there are fewer than three)",
                points.len()
            )));
        }
        let mut first = flat.to_vec();
        let mut edges = Vec::new();
        if let Some(o) = &mut outline {
            for &v in hull.iter().chain(flat) {
                o.vertex(v);
            }
            let (joined, _, come) = o.take_changes();
            first.extend(joined);
            edges = come;
        }
        let first = &first;
        let raster = opts.grid.and_then(|g| Raster::new(g, points));
        let n = points.len();
        let hull_ids: Vec<VertexId> = hull.iter().map(|&i| VertexId(i)).collect();
        // The kernel's store is the points (a grid's nodes implicit, see `Points::kernel`);
        // a build that may stop at a coarse level (the coarse levels of a tiled build) holds
        // few of them as vertices.
        let mut cdt = points
            .kernel(&hull_ids, few_vertices)
            .map_err(|e| BuildError::Degenerate(e.to_string()))?;
        // At most 2n triangles: address space only, and the arrays never move.
        cdt.reserve_triangles(2 * n);
        // Every insertion and location here starts from a triangle at hand.
        cdt.set_hint_grid(false);
        // Before any point is bucketed: a vertex inserted later would move the points of
        // the large triangles of CDT_0 from bucket to bucket, once per vertex.
        let mut hint = None;
        for &v in first {
            let q = cdt.point(VertexId(v));
            let ins = cdt.insert_vertex(VertexId(v), hint).expect("stored point");
            if ins.existed && ins.vertex.0 != v {
                return Err(BuildError::Duplicate {
                    first: ins.vertex.0,
                    second: v,
                    x: q.x,
                    y: q.y,
                });
            }
            hint = ins.change.created.first().copied().or(hint);
        }
        let floor = *eps.last().expect("levels are not empty");
        let mut b = Builder {
            cdt,
            vertices: Vertices::new(n, eps.len()),
            candidates: Candidates::new(n, raster, floor),
            constraints: Constraints::new(n, segments),
            weights,
            records: Records::new(n),
            destroyed: Vec::new(),
            created: Vec::new(),
            moving: Vec::new(),
            figures: None,
            outline,
            outline_edges: std::collections::HashMap::new(),
            flat: Vec::new(),
        };
        b.grow();
        for &v in hull.iter().chain(first) {
            if !b.vertices.is_vertex(v) {
                b.vertices.mark(v, 0);
            }
        }
        b.bucket_everything()?;
        let mut seen = std::collections::HashSet::new();
        for &v in hull.iter().chain(first) {
            if seen.insert(v) {
                b.connect(v, 0)?;
            }
        }
        for e in edges {
            b.insert_outline_edge(e, 0)?;
        }
        Ok(b)
    }

    /// The footprint (the first level's outline is in CDT_0 already, see
    /// [`Builder::new`]): from now on only the triangles inside its rings are sealed.
    fn keep_footprint(&mut self) -> Result<(), BuildError> {
        let outline = self.outline.as_ref().expect("an outline");
        // Every point lies in the footprint's rings (a coarse level's outline holds more).
        let fine: Vec<Vec<[f64; 2]>> = outline
            .fine_rings()
            .iter()
            .map(|r| {
                r.points
                    .iter()
                    .map(|&v| {
                        let q = self.cdt.point(VertexId(v));
                        [q.x, q.y]
                    })
                    .collect()
            })
            .collect();
        let points: Vec<[f64; 3]> = (0..self.vertices.len() as u32)
            .map(|v| {
                let q = self.cdt.point(VertexId(v));
                [q.x, q.y, 0.0]
            })
            .collect();
        let inside =
            crate::footprint::clip::in_rings(&fine, &points).map_err(BuildError::Footprint)?;
        if let Some(p) = inside.iter().position(|&m| !m) {
            let q = points[p];
            return Err(BuildError::Footprint(format!(
                "point {p} at ({}, {}) lies outside the footprint (a breakline vertex over no-data cells, or rings that leave out data)",
                q[0], q[1]
            )));
        }
        let f = footprint::Footprint::new(outline.rings());
        // Every point lies inside the rings: the triangles outside hold none but on a ring
        // edge (a vertex of the footprint's ring on an edge of the level's).
        let live: Vec<TriangleId> = self.cdt.triangles().map(|(t, _)| t).collect();
        let inside: std::collections::HashSet<TriangleId> =
            f.inside(&self.cdt, live.clone())?.into_iter().collect();
        let on_ring = |t: TriangleId, p: u32| {
            let v = self.cdt.triangle(t);
            let q = self.cdt.point(VertexId(p));
            (0..3).any(|k| {
                let (a, b) = (v[k], v[(k + 1) % 3]);
                f.is_ring_edge(a.0, b.0)
                    && cdp_cdt::predicates::orient(self.cdt.point(a), self.cdt.point(b), q)
                        == cdp_cdt::predicates::Orientation::Collinear
            })
        };
        if let Some(p) = live
            .iter()
            .filter(|t| !inside.contains(t))
            .map(|&t| (t, self.candidates.of(t).0))
            .filter(|&(_, p)| p != NONE)
            .find(|&(t, p)| !on_ring(t, p))
            .map(|(_, p)| p)
        {
            let q = self.cdt.point(VertexId(p));
            return Err(BuildError::Footprint(format!(
                "point {p} at ({}, {}) lies outside the footprint (a breakline vertex over no-data cells, or rings that leave out data)",
                q.x, q.y
            )));
        }
        Ok(())
    }

    /// Makes room in every per-slot array for the kernel's triangle slots.
    fn grow(&mut self) {
        let n = self.cdt.triangle_slots();
        self.candidates.grow(n);
        self.records.grow(n);
    }

    /// At the start of level `level`: the lines that stop being rivers go back to the line
    /// tolerance, and the triangles holding their vertices are looked at again.
    fn update_rivers(&mut self, level: usize) -> Result<(), BuildError> {
        if !self.weights.has_rivers() {
            return Ok(());
        }
        let gone = self.weights.update(level);
        self.rescan_around(gone.iter().flatten().copied())
    }

    /// Follows a change report (in `self.destroyed` / `self.created`): ends the lifetimes of
    /// recorded triangles, empties destroyed buckets into the created triangles.
    fn apply_change(&mut self, level: u32) -> Result<(), BuildError> {
        self.grow();
        for k in 0..self.destroyed.len() {
            let i = self.destroyed[k].index();
            self.records.end(i, level);
            self.candidates.take(i, &mut self.moving);
        }
        for k in 0..self.created.len() {
            self.records.clear(self.created[k].index());
        }
        self.distribute()
    }

    /// Seals level `level` (tolerance `eps`; generalized with `radius` and `gamma`): its
    /// figures, records for its new triangles, links from the triangles it replaced. After
    /// the `last` level nothing is refined any more: the refinement's arrays are freed
    /// before the records and links of the finest level, the largest, are made.
    fn seal(
        &mut self,
        level: u32,
        eps: f64,
        radius: f64,
        gamma: f64,
        last: bool,
    ) -> Result<LevelInfo, BuildError> {
        self.grow();
        let all: Vec<TriangleId> = self.cdt.triangles().map(|(t, _)| t).collect();
        let live = match &self.outline {
            Some(o) => footprint::Footprint::new(o.rings()).inside(&self.cdt, all.clone())?,
            None => all.clone(),
        };
        let has_lines = !self.constraints.segments().is_empty();
        if self.candidates.figures_from_candidates(has_lines) {
            // A candidate that became a vertex through a neighbour (see `refine`) is looked
            // for again first; its triangle's error can only go down.
            for &t in &live {
                if self.candidates.is_stale(&self.vertices, t) {
                    self.rescan(t).expect("a rescan of a live triangle");
                }
            }
        }
        let (max_error, sum_sq) =
            // Over every triangle: a point on an outline edge may be in the bucket of the
            // triangle outside it (the same interpolation along the edge).
            self.candidates
                .figures(&self.cdt, &self.vertices, &all, has_lines);
        drop(all);
        // For a tile, the figures of every live triangle (those of the new records are kept).
        let live_figures: Option<Vec<f64>> = self.figures.as_ref().map(|_| {
            live.par_iter()
                .map(|&t| {
                    self.candidates
                        .triangle_figure(&self.cdt, &self.vertices, t, has_lines)
                })
                .collect()
        });
        if last {
            self.candidates.free();
            self.vertices.free_bits();
        }
        if self.outline.is_some() && level > 0 {
            self.records.end_left_out(&self.cdt, &live, level);
        }
        let new = self.records.open(&self.cdt, &live, level);
        if let (Some(f), Some(live_figures)) = (&mut self.figures, live_figures) {
            let rec = |i: usize| self.records.record_of(live[i].index());
            f.of.resize(self.records.sizes().0, 0.0);
            for &i in &new {
                f.of[rec(i) as usize] = live_figures[i];
            }
            let mut order: Vec<usize> = (0..live.len()).collect();
            let larger = |i: &usize, j: &usize| live_figures[*j].total_cmp(&live_figures[*i]);
            if order.len() > TOP {
                order.select_nth_unstable_by(TOP, larger);
                order.truncate(TOP);
            }
            order.sort_by(larger);
            f.top.push(order.into_iter().map(rec).collect());
        }
        self.records.link_replaced(&self.cdt, level);
        self.records
            .record_edges(&self.cdt, &self.constraints, level);
        let (real_constraints, generalized_constraints) = self.records.open_edge_counts();
        let n = self.vertices.len().max(1) as f64;
        Ok(LevelInfo {
            epsilon: eps,
            max_error,
            rmse: (sum_sq / n).sqrt(),
            vertices: self.cdt.num_vertices() as u64,
            triangles: live.len() as u64,
            real_constraints,
            generalized_constraints,
            radius,
            gamma,
            line_tolerance: self.weights.line_tolerance(),
            river_tolerance: self.weights.river_tolerance(),
        })
    }

    /// For the profile: the sizes of the build's largest parts.
    fn sizes(&self) -> String {
        let (heap, capacity) = self.candidates.heap_size();
        let (records, links) = self.records.sizes();
        format!(
            "heap {heap} of {capacity}, slots {}, records {records}, links {links}",
            self.cdt.triangle_slots()
        )
    }

    /// The pyramid: the points (unless not `with_points`), the records with every open
    /// lifetime closed at the last level, the links; the first levels of the points apart,
    /// a byte a point (the pyramid's `point_first_level` is empty).
    fn finish(
        mut self,
        levels: Vec<LevelInfo>,
        last: u32,
        bounds: Bounds,
        meta: Meta,
        with_points: bool,
    ) -> (Pyramid, LevelOf) {
        // The seal of the last level freed the refinement's arrays; the slot records go
        // now, before the output is assembled.
        self.records.free_slots();
        // The mesh goes first: only its points are kept.
        let cdt = std::mem::take(&mut self.cdt);
        let points = if with_points {
            points_of(cdt)
        } else {
            drop(cdt);
            Vec::new()
        };
        let (triangles, edges, links) = self.records.finish(last);
        let pyramid = Pyramid {
            levels,
            bounds,
            meta,
            points,
            point_first_level: Vec::new(),
            triangles,
            edges,
            links,
            segments: self.constraints.into_segments(),
            footprint: self.outline.map(|o| o.fine_rings()).unwrap_or_default(),
            flat: self.flat,
        };
        (pyramid, self.vertices.into_first_levels())
    }
}
