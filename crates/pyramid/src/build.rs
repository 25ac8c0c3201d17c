//! Building a constrained Delaunay pyramid (paper §2.1) by greedy insertion.
//!
//! # Terminology
//! * *bucket* of a triangle: the data points not yet inserted that lie in it;
//! * *candidate* of a triangle: its bucket's point of largest vertical error;
//! * a *record* is a stored triangle with a lifetime; a live mesh triangle gets one when
//!   the first level containing it is sealed.
//!
//! # The level loop
//! ```text
//! CDT_0 := CDT(convex hull of S)
//! for each ε_i:  while the worst candidate's error > ε_i: insert it
//!                seal level i: records for new triangles, links from the replaced ones
//! ```
//! After the Garland & Heckbert (1995) greedy insertion, generalized to scattered points:
//! the kernel's change reports say which buckets to redistribute, a max-heap of candidate
//! errors (lazily invalidated by generation counters) says which point is next. No pass
//! over all points happens inside a level.
//!
//! # Complexity
//! Expected O(n log n) for n data points on terrain-like input; O(n) memory.

use dary_heap::QuaternaryHeap as BinaryHeap;
use std::cmp::Ordering;

use cdp_cdt::{Cdt, Point, TriangleId, VertexId};

use std::collections::HashMap;

use crate::breaklines::{prepare, BreaklineError, BreaklineOptions, Line, PrepareReport};
use crate::generalize::{self, GeneralizeOptions};
use crate::geom::{convex_hull, in_closed_triangle, interpolate, overlap, Plane};
use crate::levels::{LevelError, LevelSpec};
use crate::model::{
    Bounds, ConstraintEdge, EdgeKind, LevelInfo, Link, Meta, Point3, Pyramid, Segment, Triangle,
};

const NONE: u32 = u32::MAX;

/// How to build.
#[derive(Clone, Debug, Default)]
pub struct BuildOptions {
    pub levels: LevelSpec,
    /// Copied into the pyramid (CRS, sources, build parameters).
    pub meta: Meta,
    /// Breaklines: each segment enters a level as soon as both its ends are vertices.
    pub breaklines: Vec<Line>,
    pub breakline_options: BreaklineOptions,
    /// Constraint generalization (paper §2.2).
    pub generalize: GeneralizeOptions,
    /// When the first `cols * rows` points are the nodes of a grid in row-major order, its
    /// layout: a triangle's bucket of grid nodes is then enumerated by rasterizing the
    /// triangle over the grid (the grid is its own spatial index) instead of kept as a list.
    pub grid: Option<GridLayout>,
}

/// The layout of a grid of points: point `row * cols + col` is the node (col, row) at
/// `x = x0 + (col + o) * dx`, `y = y0 + (row + o) * dy` with `(x0, dx, 0, y0, 0, dy)` the
/// geotransform and `o` 0.5 (pixel-is-area) or 0 (pixel-is-point).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GridLayout {
    pub cols: usize,
    pub rows: usize,
    pub geotransform: [f64; 6],
    pub pixel_is_point: bool,
}

/// Rounds of "refine, generalize" per level before the final refinement.
const GENERALIZE_ROUNDS: usize = 3;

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
    if let Some(index) = points.iter().position(|p| !p.iter().all(|c| c.is_finite())) {
        return Err(BuildError::NonFinite { index });
    }
    let (points, segments): (Vec<[f64; 3]>, Vec<Segment>) = if opts.breaklines.is_empty() {
        (points, Vec::new())
    } else {
        let prepared = prepare(&points, &opts.breaklines, &opts.breakline_options)?;
        drop(points);
        progress(&Progress::Breaklines(prepared.report.clone()));
        (prepared.points, prepared.segments)
    };
    let bounds = bounds_of(&points);
    let eps = opts.levels.resolve(bounds.max_z - bounds.min_z)?;
    let xy: Vec<Point> = points.iter().map(|p| Point::new(p[0], p[1])).collect();
    let hull = convex_hull(&xy);
    if hull.len() < 3 {
        return Err(BuildError::Degenerate(format!(
            "all {} points lie on one line (or there are fewer than three)",
            points.len()
        )));
    }
    let z: Vec<f64> = points.iter().map(|p| p[2]).collect();
    let raster = opts.grid.and_then(|g| Raster::new(g, &points));
    let n = points.len();
    drop(points);
    let hull_ids: Vec<VertexId> = hull.iter().map(|&i| VertexId(i)).collect();
    let mut cdt = Cdt::from_convex_polygon(xy, z, &hull_ids)
        .map_err(|e| BuildError::Degenerate(e.to_string()))?;
    // At most 2n triangles: address space only, and the arrays never move.
    cdt.reserve_triangles(2 * n);
    // Every insertion and location here starts from a triangle at hand.
    cdt.set_hint_grid(false);
    let t_init = std::time::Instant::now();
    let mut r = Refiner::new(cdt, n, segments);
    if let Some(g) = raster {
        // Grid nodes are found by rasterizing triangles: only other points need buckets.
        r.buckets = Buckets::new(g.nodes, n);
        r.sse.reserve_exact(2 * n);
    }
    r.raster = raster;
    if opts.generalize.enabled && !r.segments.is_empty() {
        r.line_weight = 1.0 / opts.generalize.line_tolerance;
        let river = opts.generalize.river_tolerance;
        if river < opts.generalize.line_tolerance {
            r.river_weight = 1.0 / river;
            // The rivers at the first level; `update_rivers` drops those that stop being.
            let first = eps[0];
            r.rivers = chains(&r.segments)
                .into_iter()
                .filter(|c| is_river(c, r.cdt.heights(), first))
                .collect();
            r.river_bits = vec![0; n.div_ceil(64)];
            r.mark_rivers();
        }
    }
    r.grow();
    r.floor = *eps.last().expect("levels are not empty");
    for &v in &hull {
        r.mark_vertex(v, 0);
    }
    r.bucket_everything()?;
    for &v in &hull {
        r.connect(v, 0)?;
    }
    if std::env::var_os("CDP_PROFILE").is_some() {
        eprintln!("init {:?} ({})", t_init.elapsed(), memory());
    }
    let mut levels = Vec::with_capacity(eps.len());
    for (i, &e) in eps.iter().enumerate() {
        let level = i as u32;
        let t_refine = std::time::Instant::now();
        if r.river_weight > 0.0 {
            r.update_rivers(e)?;
        }
        r.refine(level, e, progress)?;
        let t_refine = t_refine.elapsed();
        let (mut radius, mut gamma) = (0.0, 0.0);
        if opts.generalize.enabled && !r.segments.is_empty() {
            // Refine and generalize until generalization changes nothing (or a few rounds):
            // generalized edges change the surface, so the error is measured with them in.
            for _ in 0..GENERALIZE_ROUNDS {
                let h = generalize::typical_edge_length(&r.cdt);
                radius = opts.generalize.radius * h;
                gamma = opts.generalize.gamma * h;
                if !r.generalize(level, radius, gamma)? {
                    break;
                }
                r.refine(level, e, progress)?;
            }
        }
        progress(&Progress::Linking { level: i });
        let t_seal = std::time::Instant::now();
        let mut info = r.seal(level, e, i + 1 == eps.len());
        if std::env::var_os("CDP_PROFILE").is_some() {
            eprintln!(
                "level {i}: refine {t_refine:?} seal {:?} ({}; heap {} of {}, slots {}, records {}, links {})",
                t_seal.elapsed(),
                memory(),
                r.heap.len(),
                r.heap.capacity(),
                r.cdt.triangle_slots(),
                r.records.len(),
                r.links.iter().map(Vec::len).sum::<usize>(),
            );
        }
        info.radius = radius;
        info.gamma = gamma;
        levels.push(info);
        let l = levels.last().unwrap();
        progress(&Progress::LevelDone {
            level: i,
            epsilon: e,
            vertices: l.vertices as usize,
            triangles: l.triangles as usize,
            max_error: l.max_error,
        });
    }
    let t_finish = std::time::Instant::now();
    let p = r.finish(levels, bounds, opts.meta.clone());
    if std::env::var_os("CDP_PROFILE").is_some() {
        eprintln!("finished in {:?} ({})", t_finish.elapsed(), memory());
    }
    Ok(p)
}

/// With `CDP_PROFILE` set: the current and peak resident memory, for the phase timings.
fn memory() -> String {
    std::fs::read_to_string("/proc/self/status")
        .unwrap_or_default()
        .lines()
        .filter(|l| l.starts_with("VmRSS") || l.starts_with("VmHWM"))
        .map(|l| l.split_whitespace().collect::<Vec<_>>().join(" "))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Whether `chain` (point ids in file order) is a river at tolerance `eps`: open, its first
/// vertex higher than its last, and no uphill step of its own above ε/10 (the rule of
/// [`crate::fidelity`]'s falling lines).
pub(crate) fn is_river(chain: &[u32], z: &[f64], eps: f64) -> bool {
    let (first, last) = (chain[0], chain[chain.len() - 1]);
    first != last
        && z[first as usize] > z[last as usize]
        && crate::fidelity::uphill_steps(chain.iter().map(|&v| z[v as usize]), eps / 10.0) == 0
}

/// The breaklines as chains of point ids: maximal runs of consecutive segments of one line.
pub(crate) fn chains(segments: &[Segment]) -> Vec<Vec<u32>> {
    let mut out: Vec<Vec<u32>> = Vec::new();
    let mut prev: Option<Segment> = None;
    for &s in segments {
        match (prev, out.last_mut()) {
            (Some(p), Some(chain)) if p.line_id == s.line_id && p.b == s.a => chain.push(s.b),
            _ => out.push(vec![s.a, s.b]),
        }
        prev = Some(s);
    }
    out
}

/// A triangle's vertices rotated so that the smallest id comes first (orientation kept).
fn canonical(v: [u32; 3]) -> [u32; 3] {
    let k = (0..3).min_by_key(|&i| v[i]).unwrap_or(0);
    [v[k], v[(k + 1) % 3], v[(k + 2) % 3]]
}

fn bounds_of(points: &[[f64; 3]]) -> Bounds {
    let mut b = Bounds {
        min_x: f64::INFINITY,
        min_y: f64::INFINITY,
        min_z: f64::INFINITY,
        max_x: f64::NEG_INFINITY,
        max_y: f64::NEG_INFINITY,
        max_z: f64::NEG_INFINITY,
    };
    for p in points {
        b.min_x = b.min_x.min(p[0]);
        b.min_y = b.min_y.min(p[1]);
        b.min_z = b.min_z.min(p[2]);
        b.max_x = b.max_x.max(p[0]);
        b.max_y = b.max_y.max(p[1]);
        b.max_z = b.max_z.max(p[2]);
    }
    b
}

/// A heap entry: triangle slot `t` had a candidate of error `err` when pushed. The entry is
/// current while the slot is live with that same candidate error; if a later triangle in
/// the slot happens to have exactly the same error, taking the entry for it is still a
/// correct greedy choice.
#[derive(Clone, Copy, Debug)]
struct Entry {
    err: f64,
    t: u32,
}
impl PartialEq for Entry {
    fn eq(&self, o: &Self) -> bool {
        self.cmp(o) == Ordering::Equal
    }
}
impl Eq for Entry {}
impl PartialOrd for Entry {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Entry {
    fn cmp(&self, o: &Self) -> Ordering {
        // Largest error first; ties to the smaller triangle id, for determinism.
        self.err.total_cmp(&o.err).then(o.t.cmp(&self.t))
    }
}

struct Refiner {
    cdt: Cdt,
    /// `first_level[p]`: the level point p became a vertex at, or `NONE`.
    first_level: Vec<u32>,
    /// Bit p: whether point p is a vertex (`first_level[p] != NONE`), for the raster scans:
    /// an eighth of a megabyte per million points stays in cache where `first_level` does
    /// not (its lookup was a fifth of the scans' time on a 2049² grid).
    vertex_bits: Vec<u64>,
    /// The points that are not grid nodes, in the buckets of the triangles they lie in.
    buckets: Buckets,
    // Per triangle slot:
    /// The candidate point and its error.
    cand: Vec<u32>,
    cand_err: Vec<f64>,
    /// On a grid: the sum of the squared errors of the grid nodes the triangle owns.
    sse: Vec<f64>,
    /// The record of the slot's triangle, once a sealed level contains it.
    record: Vec<u32>,
    heap: BinaryHeap<Entry>,
    records: Vec<Triangle>,
    /// The links found so far, in parts (one per level and worker), joined by `finish`.
    links: Vec<Vec<Link>>,
    /// Records replaced during the level being refined, and by their vertices (a triangle
    /// destroyed and made again identical within a level keeps its record).
    replaced: Vec<u32>,
    replaced_shapes: HashMap<[u32; 3], u32>,
    // Scratch buffers.
    destroyed: Vec<TriangleId>,
    created: Vec<TriangleId>,
    moving: Vec<u32>,
    /// The breakline segments L, and for each point the segments at it
    /// (`seg_adj[seg_start[p]..seg_start[p + 1]]`).
    segments: Vec<Segment>,
    seg_start: Vec<u32>,
    seg_adj: Vec<u32>,
    /// `seg_in[s]`: whether segment s is a constraint of the mesh.
    seg_in: Vec<bool>,
    /// What each kernel constraint stands for.
    kinds: HashMap<u32, Kind>,
    /// The generalized constraints in the mesh, by their ends (smaller id first).
    generalized: HashMap<(u32, u32), u32>,
    /// Constraint edge records, and the open ones (alive at the last seal) by
    /// (smaller end, larger end, kind).
    edges: Vec<ConstraintEdge>,
    open_edges: HashMap<(u32, u32, EdgeKind), u32>,
    /// The grid the first points form, if they do.
    raster: Option<Raster>,
    /// The finest level's tolerance.
    floor: f64,
    /// The factor on the errors of breakline vertices (1 / the line tolerance; 1 = none):
    /// the greedy insertion sees them this much larger, so it keeps them within
    /// ε_i / `line_weight` of each level.
    line_weight: f64,
    /// Rivers: the weight on the errors of vertices of lines that fall monotonically at the
    /// level's threshold ε/10 (0 = no river rule), those lines (as chains of point ids, in
    /// file order), and a bit per point on one of them now.
    river_weight: f64,
    rivers: Vec<Vec<u32>>,
    river_bits: Vec<u64>,
}

/// A grid of points (see [`GridLayout`]) in pixel coordinates: node (col, row) is at
/// (col, row); other points map through the inverse geotransform.
#[derive(Clone, Copy, Debug)]
struct Raster {
    cols: usize,
    rows: usize,
    /// Points `0..nodes` are the grid nodes.
    nodes: u32,
    x0: f64,
    y0: f64,
    dx: f64,
    dy: f64,
}

/// Slack of the raster inside test, in pixel units squared: a node this close outside an
/// edge is taken as inside, so that rounding never leaves a node out of every triangle
/// (counting a node near an edge in both triangles is harmless for maximum errors).
const RASTER_SLACK: f64 = 1e-4;

impl Raster {
    /// The raster of `layout` if the points really start with its nodes (checked on a
    /// sample against the geotransform, bit for bit).
    fn new(layout: GridLayout, points: &[[f64; 3]]) -> Option<Raster> {
        let [x0, dx, rx, y0, ry, dy] = layout.geotransform;
        let nodes = layout.cols.checked_mul(layout.rows)?;
        if rx != 0.0 || ry != 0.0 || nodes > points.len() || nodes == 0 || nodes > u32::MAX as usize
        {
            return None;
        }
        let o = if layout.pixel_is_point { 0.0 } else { 0.5 };
        let step = (nodes / 997).max(1);
        for id in (0..nodes).step_by(step).chain([nodes - 1]) {
            let (c, r) = ((id % layout.cols) as f64, (id / layout.cols) as f64);
            if points[id][0] != x0 + (c + o) * dx || points[id][1] != y0 + (r + o) * dy {
                return None;
            }
        }
        Some(Raster {
            cols: layout.cols,
            rows: layout.rows,
            nodes: nodes as u32,
            x0: x0 + o * dx,
            y0: y0 + o * dy,
            dx,
            dy,
        })
    }

    /// The node of largest vertical error in the triangle that is not a vertex (not one of
    /// `corners`, and not a vertex (`vertex_bits`): rounding of world coordinates can put a
    /// vertex of a neighbour exactly on this triangle's edge in pixel space), its error, and
    /// the sum of the squared errors of the nodes the triangle owns (see [`Raster::scan`]).
    /// `weigh(id, error)` is the error the greedy insertion sees (the sum of squares takes
    /// the plain one).
    #[allow(clippy::too_many_arguments)]
    fn worst_in(
        &self,
        pix: [(f64, f64); 3],
        hull: [bool; 3],
        zc: [f64; 3],
        corners: [u32; 3],
        z: &[f64],
        vertex_bits: &[u64],
        weigh: impl Fn(u32, f64) -> f64,
    ) -> (u32, f64, f64) {
        let excluded = |id: u32| {
            corners.contains(&id) || vertex_bits[id as usize / 64] & (1 << (id % 64)) != 0
        };
        let p = Plane::new(
            [pix[0].0, pix[0].1, zc[0]],
            [pix[1].0, pix[1].1, zc[1]],
            [pix[2].0, pix[2].1, zc[2]],
        );
        let (mut best, mut best_err, mut sse) = (NONE, -1.0f64, 0.0f64);
        self.scan(pix, hull, |first, count, i0, j, (o0, o1)| {
            let mut zp = p.at(i0 as f64, j as f64);
            let gi = p.at(i0 as f64 + 1.0, j as f64) - zp;
            let run = &z[first as usize..(first + count) as usize];
            let (mut k_best, mut e_best) = (usize::MAX, best_err);
            // Owned columns relative to the run (none when the range is empty).
            let (o0, o1) = if o0 <= o1 { (o0 - i0, o1 - i0) } else { (1, 0) };
            for (k, &zz) in run.iter().enumerate() {
                let raw = (zz - zp).abs();
                let e = weigh(first + k as u32, raw);
                if e > e_best {
                    e_best = e;
                    k_best = k;
                }
                if k >= o0 && k <= o1 {
                    sse += raw * raw;
                }
                zp += gi;
            }
            if k_best != usize::MAX {
                let id = first + k_best as u32;
                if !excluded(id) {
                    best = id;
                    best_err = e_best;
                } else {
                    // A vertex won: look again without the vertices.
                    let mut zp = p.at(i0 as f64, j as f64);
                    for (k, &zz) in run.iter().enumerate() {
                        let id = first + k as u32;
                        let e = weigh(id, (zz - zp).abs());
                        if e > best_err && !excluded(id) {
                            best_err = e;
                            best = id;
                        }
                        zp += gi;
                    }
                }
            }
        });
        (best, best_err, sse)
    }

    #[inline]
    fn pixel(&self, id: u32, p: Point) -> (f64, f64) {
        if id < self.nodes {
            (
                (id as usize % self.cols) as f64,
                (id as usize / self.cols) as f64,
            )
        } else {
            ((p.x - self.x0) / self.dx, (p.y - self.y0) / self.dy)
        }
    }

    /// Calls `f(first id, count, column, row, owned)` for every run of grid nodes of one row
    /// in the triangle (pixel coordinates `pix`), row by row, west to east. The run takes in
    /// nodes within [`RASTER_SLACK`] outside the triangle; `owned` is the part of it (a range
    /// of columns, maybe empty) that belongs to this triangle alone: inside, or on an edge
    /// that owns its nodes (those where the inside lies to the east, or to the north on a
    /// horizontal edge), or on an edge of the hull (`hull[k]` for the edge from corner k to
    /// corner k + 1). The triangle across an edge sees it the other way round, so a node on
    /// a shared edge is owned once — exactly so when the vertices are grid nodes.
    fn scan(
        &self,
        pix: [(f64, f64); 3],
        hull: [bool; 3],
        mut f: impl FnMut(u32, u32, usize, usize, (usize, usize)),
    ) {
        let area = (pix[1].0 - pix[0].0) * (pix[2].1 - pix[0].1)
            - (pix[2].0 - pix[0].0) * (pix[1].1 - pix[0].1);
        if area == 0.0 {
            return;
        }
        let s = area.signum();
        let ymin = pix[0].1.min(pix[1].1).min(pix[2].1);
        let ymax = pix[0].1.max(pix[1].1).max(pix[2].1);
        let xmin = pix[0].0.min(pix[1].0).min(pix[2].0);
        let xmax = pix[0].0.max(pix[1].0).max(pix[2].0);
        let j0 = (ymin - 1e-6).ceil().max(0.0) as usize;
        let j1 = ((ymax + 1e-6).floor() as i64).min(self.rows as i64 - 1);
        if j1 < j0 as i64 {
            return;
        }
        let mut edges = [(0.0f64, 0.0f64, 0.0f64); 3];
        for j in j0..=j1 as usize {
            let y = j as f64;
            let (mut lo, mut hi) = (xmin - 1e-6, xmax + 1e-6);
            let mut owns_row = true;
            for k in 0..3 {
                let (a, b) = (pix[k], pix[(k + 1) % 3]);
                // s * E(x) >= -slack with E(x) = (b.x - a.x)(y - a.y) - (b.y - a.y)(x - a.x).
                let aa = -s * (b.1 - a.1);
                let bb = s * ((b.0 - a.0) * (y - a.1) + (b.1 - a.1) * a.0);
                let cc = s * (b.0 - a.0);
                edges[k] = (aa, bb, cc);
                if aa > 0.0 {
                    lo = lo.max((-RASTER_SLACK - bb) / aa);
                } else if aa < 0.0 {
                    hi = hi.min((-RASTER_SLACK - bb) / aa);
                } else if bb < -RASTER_SLACK {
                    hi = lo - 1.0;
                } else if bb < 0.0 || (bb == 0.0 && cc < 0.0 && !hull[k]) {
                    owns_row = false;
                }
            }
            let i0 = lo.ceil().max(0.0);
            let i1 = hi.floor().min(self.cols as f64 - 1.0);
            if i1 < i0 {
                continue;
            }
            let (i0, i1) = (i0 as usize, i1 as usize);
            // The owned part: trim the nodes that are outside (within the slack), and those
            // on an edge that does not own them (the inside to the west: aa < 0).
            let (mut o0, mut o1) = (i0 as i64, i1 as i64);
            if !owns_row {
                o1 = o0 - 1;
            }
            for (k, &(aa, bb, _)) in edges.iter().enumerate() {
                if aa > 0.0 {
                    while o0 <= o1 && aa * o0 as f64 + bb < 0.0 {
                        o0 += 1;
                    }
                } else if aa < 0.0 {
                    let on_edge_owned = hull[k];
                    while o0 <= o1 && {
                        let v = aa * o1 as f64 + bb;
                        v < 0.0 || (v == 0.0 && !on_edge_owned)
                    } {
                        o1 -= 1;
                    }
                }
            }
            let owned = if o0 <= o1 {
                (o0 as usize, o1 as usize)
            } else {
                (1, 0)
            };
            f(
                (j * self.cols + i0) as u32,
                (i1 - i0 + 1) as u32,
                i0,
                j,
                owned,
            );
        }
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

/// What a kernel constraint stands for.
#[derive(Clone, Debug)]
struct Kind {
    kind: EdgeKind,
    line_ids: Vec<i64>,
    path: Vec<u32>,
}

impl Refiner {
    fn new(cdt: Cdt, n: usize, segments: Vec<Segment>) -> Self {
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
        let mut r = Refiner {
            segments,
            seg_start,
            seg_adj,
            seg_in,
            kinds: HashMap::new(),
            generalized: HashMap::new(),
            edges: Vec::new(),
            open_edges: HashMap::new(),
            raster: None,
            floor: 0.0,
            line_weight: 1.0,
            river_weight: 0.0,
            rivers: Vec::new(),
            river_bits: Vec::new(),
            cdt,
            first_level: vec![NONE; n],
            vertex_bits: vec![0; n.div_ceil(64)],
            buckets: Buckets::new(0, n),
            // Per slot, at most 2n triangles: reserved at once (address space only, touched as
            // the mesh grows), so the arrays never move and go back to the system when freed.
            cand: Vec::with_capacity(2 * n),
            cand_err: Vec::with_capacity(2 * n),
            sse: Vec::new(),
            record: Vec::with_capacity(2 * n),
            heap: BinaryHeap::new(),
            records: Vec::with_capacity(n),
            links: Vec::new(),
            replaced: Vec::new(),
            replaced_shapes: HashMap::new(),
            destroyed: Vec::new(),
            created: Vec::new(),
            moving: Vec::new(),
        };
        r.grow();
        r
    }

    fn grow(&mut self) {
        let n = self.cdt.triangle_slots();
        self.buckets.grow(n);
        if self.cand.len() < n {
            self.cand.resize(n, NONE);
            self.cand_err.resize(n, -1.0);
            self.record.resize(n, NONE);
        }
        if self.raster.is_some() && self.sse.len() < n {
            self.sse.resize(n, 0.0);
        }
    }

    /// Records that point `p` became a vertex at `level`.
    #[inline]
    fn mark_vertex(&mut self, p: u32, level: u32) {
        self.first_level[p as usize] = level;
        self.vertex_bits[p as usize / 64] |= 1 << (p % 64);
    }

    /// Whether point `p` is on a river at the level being refined.
    #[inline]
    fn on_river(&self, p: u32) -> bool {
        self.river_weight > 0.0 && self.river_bits[p as usize / 64] & (1 << (p % 64)) != 0
    }

    /// The factor the greedy insertion puts on the error of point `p`: the river or line
    /// weight on breakline vertices, 1 elsewhere.
    #[inline]
    fn weight_of(&self, p: u32) -> f64 {
        if !self.on_line(p) {
            1.0
        } else if self.on_river(p) {
            self.river_weight
        } else {
            self.line_weight
        }
    }

    /// Sets the river bit of every vertex of `rivers`.
    fn mark_rivers(&mut self) {
        for c in &self.rivers {
            for &v in c {
                self.river_bits[v as usize / 64] |= 1 << (v % 64);
            }
        }
    }

    /// At the start of `level` (tolerance `eps`): the rivers that climb more than ε/10
    /// themselves are rivers no longer (thresholds only shrink); their vertices go back to
    /// the line tolerance and the triangles holding them are looked at again.
    fn update_rivers(&mut self, eps: f64) -> Result<(), BuildError> {
        let heights = self.cdt.heights();
        let (keep, gone): (Vec<Vec<u32>>, Vec<Vec<u32>>) = std::mem::take(&mut self.rivers)
            .into_iter()
            .partition(|c| is_river(c, heights, eps));
        self.rivers = keep;
        for c in &gone {
            for &v in c {
                self.river_bits[v as usize / 64] &= !(1 << (v % 64));
            }
        }
        // A vertex shared with a river that stays (a confluence) keeps its bit.
        self.mark_rivers();
        let (mut hint, mut stale) = (None, Vec::new());
        for c in &gone {
            for &v in c {
                if self.first_level[v as usize] != NONE {
                    continue;
                }
                let t = match self.cdt.locate(self.cdt.point(VertexId(v)), hint) {
                    cdp_cdt::Location::InTriangle(t) => t,
                    cdp_cdt::Location::OnEdge(e) => TriangleId(e.0 / 3),
                    _ => continue,
                };
                hint = Some(t);
                // On the raster a node within rounding of an edge may be a neighbour's.
                stale.push(t);
                stale.extend((0..3).filter_map(|k| self.cdt.neighbor(t, k)));
            }
        }
        stale.sort_unstable();
        stale.dedup();
        for t in stale {
            self.rescan(t)?;
        }
        Ok(())
    }

    /// Whether point `p` is a breakline vertex.
    #[inline]
    fn on_line(&self, p: u32) -> bool {
        !self.seg_start.is_empty() && self.seg_start[p as usize] != self.seg_start[p as usize + 1]
    }

    #[inline]
    fn corners(&self, t: TriangleId) -> [[f64; 3]; 3] {
        self.cdt.triangle(t).map(|v| {
            let p = self.cdt.point(v);
            [p.x, p.y, self.cdt.height(v)]
        })
    }

    /// Puts every point that is not a vertex into the bucket of the initial triangle that
    /// contains it.
    fn bucket_everything(&mut self) -> Result<(), BuildError> {
        self.created = self.cdt.triangles().map(|(t, _)| t).collect();
        let first = self.raster.map_or(0, |r| r.nodes);
        self.moving = (first..self.first_level.len() as u32)
            .filter(|&p| self.first_level[p as usize] == NONE)
            .collect();
        self.distribute()
    }

    /// Moves the points in `self.moving` into the buckets of `self.created` and pushes the
    /// new candidates.
    fn distribute(&mut self) -> Result<(), BuildError> {
        let created = std::mem::take(&mut self.created);
        // The planes of the new triangles, for the points that move (none on a grid).
        let planes: Vec<(Plane, [Point; 3])> = created
            .iter()
            .take(if self.moving.is_empty() {
                0
            } else {
                created.len()
            })
            .map(|&t| {
                let c = self.corners(t);
                (
                    Plane::new(c[0], c[1], c[2]),
                    c.map(|q| Point::new(q[0], q[1])),
                )
            })
            .collect();
        for &t in &created {
            let i = t.index();
            self.buckets.clear(i);
            self.cand[i] = NONE;
            self.cand_err[i] = -1.0;
            if let Some(r) = self.raster {
                let corners = self.cdt.triangle(t).map(|v| v.0);
                let pix = corners.map(|v| r.pixel(v, self.cdt.point(VertexId(v))));
                let zc = corners.map(|v| self.cdt.height(VertexId(v)));
                let hull = [0, 1, 2].map(|k| self.cdt.neighbor(t, k).is_none());
                let z = self.cdt.heights();
                let (best, best_err, sse) = if self.line_weight == 1.0 {
                    r.worst_in(pix, hull, zc, corners, z, &self.vertex_bits, |_, e| e)
                } else {
                    r.worst_in(pix, hull, zc, corners, z, &self.vertex_bits, |id, e| {
                        e * self.weight_of(id)
                    })
                };
                self.cand[i] = best;
                self.cand_err[i] = best_err;
                self.sse[i] = sse;
            }
        }
        let moving = std::mem::take(&mut self.moving);
        let mut hint = created.first().copied();
        for &p in &moving {
            if self.first_level[p as usize] != NONE {
                continue;
            }
            let q = self.cdt.point(VertexId(p));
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
                    let t = match self.cdt.locate(q, hint) {
                        cdp_cdt::Location::InTriangle(t) => t,
                        cdp_cdt::Location::OnEdge(e) => TriangleId(e.0 / 3),
                        cdp_cdt::Location::OnVertex(v) => {
                            return Err(BuildError::Duplicate {
                                first: v.0,
                                second: p,
                                x: q.x,
                                y: q.y,
                            })
                        }
                        other => unreachable!("data points lie inside their hull, got {other:?}"),
                    };
                    hint = Some(t);
                    let c = self.corners(t);
                    (t, Plane::new(c[0], c[1], c[2]))
                }
            };
            let i = t.index();
            self.buckets.push(i, p);
            let mut err = (self.cdt.height(VertexId(p)) - plane.at(q.x, q.y)).abs();
            if self.line_weight != 1.0 {
                err *= self.weight_of(p);
            }
            if err > self.cand_err[i] {
                self.cand_err[i] = err;
                self.cand[i] = p;
            }
        }
        for &t in &created {
            let i = t.index();
            // A candidate within the finest tolerance is never inserted: keep it off the heap.
            if self.cand[i] != NONE && self.cand_err[i] > self.floor {
                self.heap.push(Entry {
                    err: self.cand_err[i],
                    t: t.0,
                });
            }
        }
        self.moving = moving;
        self.moving.clear();
        self.created = created;
        Ok(())
    }

    /// The worst candidate error now (0 when every point is a vertex).
    fn worst(&mut self) -> f64 {
        while let Some(top) = self.heap.peek() {
            if self.cdt.is_live(TriangleId(top.t))
                && self.cand_err[top.t as usize].to_bits() == top.err.to_bits()
            {
                return top.err;
            }
            self.heap.pop();
        }
        0.0
    }

    /// Inserts worst points until the worst error is at most `eps` (level `level`).
    fn refine(
        &mut self,
        level: u32,
        eps: f64,
        progress: &mut dyn FnMut(&Progress),
    ) -> Result<(), BuildError> {
        let mut since_report = 0u32;
        while self.worst() > eps {
            let top = self.heap.pop().expect("worst() left a valid top");
            let t = TriangleId(top.t);
            let p = self.cand[t.index()];
            if self.first_level[p as usize] != NONE {
                // A grid node within rounding of the edge this triangle shares with its
                // neighbour was inserted from there: look at this triangle again.
                self.rescan(t)?;
                continue;
            }
            let q = self.cdt.point(VertexId(p));
            let ins = self
                .cdt
                .insert_vertex(VertexId(p), Some(t))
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
            self.mark_vertex(p, level);
            // Its own candidate may lie in a neighbour by exact location (a grid node on
            // this triangle's edge in pixel space, a hair outside it in world coordinates):
            // then this triangle lives on, its heap entry spent, and must look again.
            let survived = self.cdt.is_live(t) && !self.destroyed.contains(&t);
            self.apply_change(level)?;
            if survived && self.cdt.is_live(t) && self.cand[t.index()] == p {
                self.rescan(t)?;
            }
            self.unsplit_generalized(p, level)?;
            self.connect(p, level)?;
            since_report += 1;
            if since_report == 1 << 14 {
                since_report = 0;
                progress(&Progress::Refining {
                    level: level as usize,
                    epsilon: eps,
                    vertices: self.cdt.num_vertices(),
                    max_error: top.err,
                });
            }
        }
        Ok(())
    }

    /// Inserts the breakline segments at the new vertex `p` whose other end is a vertex
    /// already (paper §2.1: a constraint enters as soon as both its end points are in).
    /// A generalized constraint in the way is removed (paper §2.2).
    fn connect(&mut self, p: u32, level: u32) -> Result<(), BuildError> {
        if self.segments.is_empty() {
            return Ok(());
        }
        let (lo, hi) = (
            self.seg_start[p as usize] as usize,
            self.seg_start[p as usize + 1] as usize,
        );
        for k in lo..hi {
            let s = self.seg_adj[k] as usize;
            let seg = self.segments[s];
            let q = if seg.a == p { seg.b } else { seg.a };
            if self.first_level[q as usize] == NONE || self.seg_in[s] {
                continue;
            }
            let kind = Kind {
                kind: EdgeKind::Real,
                line_ids: vec![seg.line_id],
                path: Vec::new(),
            };
            match self.insert_constraint(seg.a, seg.b, kind, level, true)? {
                true => self.seg_in[s] = true,
                false => unreachable!("a real constraint is never dropped"),
            }
        }
        Ok(())
    }

    /// Inserts the constraint a-b standing for `kind`. A generalized constraint it would
    /// cross is removed first. A generalized constraint that would cross a real one is
    /// dropped (returns false); a real one that would is an error (L does not cross itself).
    fn insert_constraint(
        &mut self,
        a: u32,
        b: u32,
        kind: Kind,
        level: u32,
        real: bool,
    ) -> Result<bool, BuildError> {
        for _ in 0..1024 {
            match self.cdt.insert_constraint(VertexId(a), VertexId(b)) {
                Ok((id, change)) => {
                    self.destroyed.clear();
                    self.destroyed.extend_from_slice(&change.destroyed);
                    self.created.clear();
                    self.created.extend_from_slice(&change.created);
                    if !real {
                        self.generalized.insert((a.min(b), a.max(b)), id.0);
                    }
                    self.kinds.insert(id.0, kind);
                    self.apply_change(level)?;
                    return Ok(true);
                }
                Err(cdp_cdt::CdtError::ConstraintCrossing { existing, .. })
                    if self
                        .kinds
                        .get(&existing.0)
                        .is_some_and(|k| k.kind == EdgeKind::Generalized) =>
                {
                    self.remove_generalized(existing.0, level)?;
                }
                Err(e) if !real => {
                    let _ = e;
                    return Ok(false);
                }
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
        Ok(false)
    }

    fn remove_generalized(&mut self, id: u32, level: u32) -> Result<(), BuildError> {
        let (a, b) = self
            .cdt
            .constraint_ends(cdp_cdt::ConstraintId(id))
            .expect("live constraint");
        let change = self
            .cdt
            .remove_constraint(cdp_cdt::ConstraintId(id))
            .expect("live constraint");
        self.destroyed.clear();
        self.destroyed.extend_from_slice(&change.destroyed);
        self.created.clear();
        self.created.extend_from_slice(&change.created);
        self.generalized.remove(&(a.0.min(b.0), a.0.max(b.0)));
        self.kinds.remove(&id);
        self.apply_change(level)
    }

    /// A point inserted on a generalized edge splits it; the edge no longer stands for its
    /// path, so it is removed (the next generalization may find better ones).
    fn unsplit_generalized(&mut self, p: u32, level: u32) -> Result<(), BuildError> {
        if self.generalized.is_empty() {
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
                    if self
                        .kinds
                        .get(&c.0)
                        .is_some_and(|k| k.kind == EdgeKind::Generalized)
                        && !hit.contains(&c.0)
                    {
                        hit.push(c.0);
                    }
                }
            }
        }
        for c in hit {
            let (a, b) = self
                .cdt
                .constraint_ends(cdp_cdt::ConstraintId(c))
                .expect("live");
            if a.0 != p && b.0 != p {
                self.remove_generalized(c, level)?;
            }
        }
        Ok(())
    }

    /// One generalization of level `level` (paper §2.2): the generalized constraints found
    /// now replace those of before (those found again stay). Returns whether anything changed.
    fn generalize(&mut self, level: u32, radius: f64, gamma: f64) -> Result<bool, BuildError> {
        let first_level = &self.first_level;
        let found = generalize::find(
            &self.cdt,
            &self.segments,
            &|v| first_level[v as usize] != NONE,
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
            if self.generalized.contains_key(&key) {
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
            };
            if self.insert_constraint(c.p, c.q, kind, level, false)? {
                changed = true;
                // Through another vertex it would be several edges: not one straight edge
                // standing for the path, so it goes again.
                if self.cdt.find_edge(VertexId(c.p), VertexId(c.q)).is_none() {
                    let id = self.generalized[&key];
                    self.remove_generalized(id, level)?;
                }
            }
        }
        Ok(changed)
    }

    /// Recomputes the candidate of live triangle `t` (its bucket and raster).
    fn rescan(&mut self, t: TriangleId) -> Result<(), BuildError> {
        self.buckets.take(t.index(), &mut self.moving);
        self.created.clear();
        self.created.push(t);
        self.distribute()
    }

    /// Follows a change report (in `self.destroyed` / `self.created`): ends the lifetimes of
    /// recorded triangles, empties destroyed buckets into the created triangles.
    fn apply_change(&mut self, level: u32) -> Result<(), BuildError> {
        self.grow();
        for k in 0..self.destroyed.len() {
            let i = self.destroyed[k].index();
            let rec = self.record[i];
            if rec != NONE {
                self.records[rec as usize].last_level = level - 1;
                self.replaced.push(rec);
                self.replaced_shapes
                    .insert(canonical(self.records[rec as usize].v), rec);
                self.record[i] = NONE;
            }
            self.buckets.take(i, &mut self.moving);
        }
        for k in 0..self.created.len() {
            self.record[self.created[k].index()] = NONE;
        }
        self.distribute()
    }

    /// Seals level `level`: its figures, records for its new triangles, links from the
    /// triangles it replaced. After the `last` level nothing is refined any more: the
    /// refinement's arrays are freed before the records and links of the finest level, the
    /// largest, are made.
    fn seal(&mut self, level: u32, eps: f64, last: bool) -> LevelInfo {
        self.grow();
        let live: Vec<TriangleId> = self.cdt.triangles().map(|(t, _)| t).collect();
        // Figures over all data points: vertices have no error. On a grid, each triangle
        // knows its worst node and the squared errors of the nodes it owns (every node is
        // owned by one triangle). A candidate that became a vertex through a neighbour (see
        // `refine`) is looked for again first; its triangle's error can only go down.
        let (mut max_error, mut sum_sq) = (0.0f64, 0.0f64);
        if self.raster.is_some() && self.buckets.is_empty() && self.segments.is_empty() {
            for &t in &live {
                let c = self.cand[t.index()];
                if c != NONE && self.first_level[c as usize] != NONE {
                    self.rescan(t).expect("a rescan of a live triangle");
                }
            }
            for &t in &live {
                max_error = max_error.max(self.cand_err[t.index()]);
                sum_sq += self.sse[t.index()];
            }
        } else if let Some(r) = self.raster {
            // With breaklines the per-triangle sums disagreed with the check on jacksboro
            // with its streams (a triangle left with a stale candidate, fixed in `refine`),
            // and sums measured in pixel space over triangles with corners that are not grid
            // nodes are not known to agree with it. Each node once instead, located exactly,
            // at its own coordinates, interpolated as the check does.
            let mut seen = vec![false; r.nodes as usize];
            let z = self.cdt.heights();
            for &t in &live {
                let corners = self.cdt.triangle(t).map(|v| v.0);
                let pix = corners.map(|v| r.pixel(v, self.cdt.point(VertexId(v))));
                let hull = [0, 1, 2].map(|k| self.cdt.neighbor(t, k).is_none());
                let world = self.corners(t);
                let tri = world.map(|c| Point::new(c[0], c[1]));
                r.scan(pix, hull, |first, count, _, _, _| {
                    for id in first as usize..(first + count) as usize {
                        let q = self.cdt.point(VertexId(id as u32));
                        // In the closed triangle, exactly (the scan takes in a slack).
                        if !seen[id] && in_closed_triangle(tri, q) {
                            seen[id] = true;
                            // Vertices have no error.
                            if self.first_level[id] == NONE {
                                let e = (z[id] - interpolate(world, q)).abs();
                                max_error = max_error.max(e);
                                sum_sq += e * e;
                            }
                        }
                    }
                });
            }
        }
        if !self.buckets.is_empty() {
            for &t in &live {
                if self.buckets.first(t.index()) == NONE {
                    continue;
                }
                let c = self.corners(t);
                for p in self.buckets.iter(t.index()) {
                    let q = self.cdt.point(VertexId(p));
                    let e = (self.cdt.height(VertexId(p)) - interpolate(c, q)).abs();
                    max_error = max_error.max(e);
                    sum_sq += e * e;
                }
            }
        }
        if last {
            self.heap = BinaryHeap::new();
            self.buckets = Buckets::new(0, 0);
            self.cand = Vec::new();
            self.cand_err = Vec::new();
            self.sse = Vec::new();
            self.vertex_bits = Vec::new();
        }
        for &t in &live {
            if self.record[t.index()] == NONE {
                let v = self.cdt.triangle(t).map(|v| v.0);
                if let Some(rec) = self.replaced_shapes.remove(&canonical(v)) {
                    // Destroyed and made again within the level: the same triangle lives on.
                    self.record[t.index()] = rec;
                    self.records[rec as usize].last_level = NONE;
                    continue;
                }
                self.record[t.index()] = self.records.len() as u32;
                self.records.push(Triangle {
                    v,
                    first_level: level,
                    last_level: NONE,
                });
            }
        }
        let t = std::time::Instant::now();
        self.link_replaced(level);
        self.record_edges(level);
        if std::env::var_os("CDP_PROFILE").is_some() {
            eprintln!("  links+edges {:?}", t.elapsed());
        }
        let n = self.first_level.len().max(1) as f64;
        LevelInfo {
            epsilon: eps,
            max_error,
            rmse: (sum_sq / n).sqrt(),
            vertices: self.cdt.num_vertices() as u64,
            triangles: live.len() as u64,
            real_constraints: self
                .open_edges
                .keys()
                .filter(|k| k.2 == EdgeKind::Real)
                .count() as u64,
            generalized_constraints: self
                .open_edges
                .keys()
                .filter(|k| k.2 == EdgeKind::Generalized)
                .count() as u64,
            radius: 0.0,
            gamma: 0.0,
            line_tolerance: 1.0 / self.line_weight,
            river_tolerance: if self.river_weight > 0.0 {
                1.0 / self.river_weight
            } else {
                1.0 / self.line_weight
            },
        }
    }

    /// The constraint edges of the sealed level, as records with lifetimes: an edge found
    /// again continues its record, a new one opens a record, a missing one is closed.
    fn record_edges(&mut self, level: u32) {
        let mut now: HashMap<(u32, u32, EdgeKind), u32> = HashMap::new();
        let current: Vec<(u32, u32, u32)> = self
            .cdt
            .constraint_edges()
            .map(|(a, b, c)| (a.0, b.0, c.0))
            .collect();
        for (a, b, c) in current {
            let kind = self.kinds.get(&c).cloned().unwrap_or(Kind {
                kind: EdgeKind::Real,
                line_ids: Vec::new(),
                path: Vec::new(),
            });
            let key = (a.min(b), a.max(b), kind.kind);
            let rec = match self.open_edges.remove(&key) {
                Some(r) => r,
                None => {
                    self.edges.push(ConstraintEdge {
                        a,
                        b,
                        kind: kind.kind,
                        first_level: level,
                        last_level: NONE,
                        line_ids: kind.line_ids.clone(),
                        path: kind.path.clone(),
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

    /// Links each record replaced during `level` to the new triangles overlapping it
    /// (paper §2.1, pyramid property 3), found by a walk over the mesh from one of its
    /// vertices, with exact overlap tests. The mesh is only read here, so the replaced
    /// records are shared out over the available cores.
    fn link_replaced(&mut self, level: u32) {
        self.replaced_shapes.clear();
        let mut replaced = std::mem::take(&mut self.replaced);
        // A record revived within the level is alive again; one replaced twice (revived in
        // between) is linked once.
        replaced.retain(|&rec| self.records[rec as usize].last_level != NONE);
        replaced.sort_unstable();
        replaced.dedup();
        // In the order of their smallest vertex id: on a grid (ids row by row) consecutive
        // parents are neighbours, and their walks touch the same triangles and points.
        let records = &self.records;
        replaced.sort_by_key(|&rec| (records[rec as usize].v.iter().min().copied(), rec));
        let threads = std::thread::available_parallelism()
            .map_or(1, |n| n.get())
            .min(replaced.len() / 4096 + 1);
        let chunk = replaced.len().div_ceil(threads.max(1)).max(1);
        let (cdt, records, record) = (&self.cdt, &self.records, &self.record);
        let parts: Vec<Vec<Link>> = std::thread::scope(|s| {
            let handles: Vec<_> = replaced
                .chunks(chunk)
                .map(|part| s.spawn(move || link_children(cdt, records, record, part)))
                .collect();
            handles
                .into_iter()
                .map(|h| h.join().expect("link worker"))
                .collect()
        });
        for part in parts {
            debug_assert!(part
                .iter()
                .all(|l| self.records[l.child as usize].first_level == level));
            self.links.push(part);
        }
        self.replaced = replaced;
        self.replaced.clear();
    }

    fn finish(mut self, levels: Vec<LevelInfo>, bounds: Bounds, meta: Meta) -> Pyramid {
        // The seal of the last level freed the refinement's arrays; the slot records go
        // now, before the output is assembled.
        self.record = Vec::new();
        let last = levels.len() as u32 - 1;
        for r in &mut self.records {
            if r.last_level == NONE {
                r.last_level = last;
            }
        }
        // The mesh goes first: only its points are kept.
        let (xy, z) = std::mem::take(&mut self.cdt).into_points();
        // Joined onto the largest part, so that only the rest is ever held twice.
        let mut parts = std::mem::take(&mut self.links);
        parts.sort_by_key(Vec::len);
        let mut links = parts.pop().unwrap_or_default();
        links.reserve(parts.iter().map(Vec::len).sum());
        for part in parts {
            links.extend(part);
        }
        links.sort_unstable();
        links.dedup();
        for e in &mut self.edges {
            if e.last_level == NONE {
                e.last_level = last;
            }
        }
        let points = xy
            .iter()
            .zip(&z)
            .map(|(q, &z)| Point3 { x: q.x, y: q.y, z })
            .collect();
        drop((xy, z));
        let point_first_level = std::mem::take(&mut self.first_level)
            .into_iter()
            .map(|l| (l != NONE).then_some(l))
            .collect();
        Pyramid {
            levels,
            bounds,
            meta,
            points,
            point_first_level,
            triangles: self.records,
            edges: self.edges,
            links,
            segments: self.segments,
        }
    }
}

/// The links of the replaced records `parents` to the triangles of `cdt` that overlap them.
fn link_children(cdt: &Cdt, records: &[Triangle], record: &[u32], parents: &[u32]) -> Vec<Link> {
    let mut links = Vec::with_capacity(parents.len() * 6);
    let mut stack: Vec<TriangleId> = Vec::new();
    let mut seen: Vec<TriangleId> = Vec::new();
    for &rec in parents {
        let parent = records[rec as usize].v.map(|v| cdt.point(VertexId(v)));
        stack.clear();
        seen.clear();
        for t in cdt.triangles_around(VertexId(records[rec as usize].v[0])) {
            seen.push(t);
            stack.push(t);
        }
        while let Some(t) = stack.pop() {
            let tri = cdt.triangle(t).map(|v| cdt.point(v));
            if !overlap(parent, tri) {
                continue;
            }
            links.push(Link {
                parent: rec,
                child: record[t.index()],
            });
            for k in 0..3 {
                if let Some(n) = cdt.neighbor(t, k) {
                    if !seen.contains(&n) {
                        seen.push(n);
                        stack.push(n);
                    }
                }
            }
        }
    }
    links
}

#[cfg(test)]
mod tests {
    use super::*;

    /// §2.2: a constraint inserted across an earlier generalized one removes it.
    #[test]
    fn a_real_constraint_across_a_generalized_one_removes_it() {
        // A square of four corners, a wiggly line a-b-c-d, and a segment e-f that crosses
        // the chord a-d but not the line.
        let pts = vec![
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
        let segs = vec![
            Segment {
                a: 4,
                b: 5,
                line_id: 1,
            },
            Segment {
                a: 5,
                b: 6,
                line_id: 1,
            },
            Segment {
                a: 6,
                b: 7,
                line_id: 1,
            },
            Segment {
                a: 8,
                b: 9,
                line_id: 2,
            },
        ];
        let xy: Vec<Point> = pts.iter().map(|p| Point::new(p[0], p[1])).collect();
        let z: Vec<f64> = pts.iter().map(|p| p[2]).collect();
        let hull = [0, 1, 2, 3].map(VertexId);
        let cdt = Cdt::from_convex_polygon(xy, z, &hull).unwrap();
        let mut r = Refiner::new(cdt, pts.len(), segs);
        for v in 0..4 {
            r.mark_vertex(v, 0);
        }
        r.bucket_everything().unwrap();
        for v in [4u32, 7] {
            r.cdt.insert_vertex(VertexId(v), None).unwrap();
            r.mark_vertex(v, 0);
        }
        // Generalize with a large radius and γ: the path a-b-c-d becomes the edge a-d.
        assert!(r.generalize(0, 0.5, 2.0).unwrap());
        assert!(r.generalized.contains_key(&(4, 7)), "{:?}", r.generalized);
        // e and f come in; the real segment e-f crosses a-d and removes it.
        for v in [8u32, 9] {
            r.cdt.insert_vertex(VertexId(v), None).unwrap();
            r.mark_vertex(v, 1);
        }
        r.connect(9, 1).unwrap();
        assert!(
            r.generalized.is_empty(),
            "the crossed generalized edge is gone"
        );
        assert!(r.cdt.find_edge(VertexId(8), VertexId(9)).is_some());
        assert!(r.cdt.check().is_empty());
        // A generalized edge that would cross a real one is dropped.
        assert!(!r.generalize(1, 0.5, 2.0).unwrap() || !r.generalized.contains_key(&(4, 7)));
        assert!(r.cdt.check().is_empty());
    }
}
