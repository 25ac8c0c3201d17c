//! Divide & conquer (paper §3), the plan and the tile builds: the data space is divided by
//! a k-d subdivision (median cuts across the longer side of the points' box) into
//! rectangular tiles of at most `tile_points` points each, every tile's pyramid is built on
//! its own, on all the threads asked for, and the tiles are merged level by level
//! ([`crate::merge`]).

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc;

use std::borrow::Cow;

use cdp_cdt::Point;
use rayon::prelude::*;

use crate::build::profile::Profile;
use crate::build::{
    bounds_of, build_part, build_part_levels, error_weights, prepared, BuildError, BuildOptions,
    ErrorWeights, GridLayout, Part, Progress, Stop,
};
use crate::compact::{LevelIndex, LevelOf};
use crate::generalize::GeneralizeOptions;
use crate::levels::{LevelSpec, Tolerance};
use crate::merge::merge;
pub use crate::merge::TilePyramid;
pub use crate::merged::MergedPyramid;
use crate::merged::Parts;
use crate::model::LevelInfo;
use crate::model::{Point3, Pyramid, Segment};
use crate::points::{GridPoints, Points};
pub use crate::tile_points::TilePoints;
use cdp_cdt::predicates::{orient, Orientation};

/// The coarse levels of a tiled build are built for all the data at once while they have
/// fewer vertices than this per tile: below it the tiles' own hulls and seams cost a level
/// many vertices (jacksboro, tiles of 128²: +14% at level 0 when every level is merged; with
/// the coarse levels of all the data, within +1.2% at every level; see BENCHMARKS.md).
pub const COARSE_VERTICES_PER_TILE: usize = 1024;

/// Whether the coarse levels `built` (of `levels` in all) are enough, the others to be
/// built from the tiles: the last of them has at least `vertices` vertices
/// ([`COARSE_VERTICES_PER_TILE`] per tile), or the next is the finest level and is expected
/// to reach that many (the last level's count grown once more by its growth over the level
/// before). The finest level is the largest and, built for all the data, would be built on
/// one thread; from the tiles it is built on all of them (the 8193² fractal in 64 tiles:
/// level 4 has 64,897 vertices, just under 65,536, and drew level 5 with 539,834 into the
/// coarse build; tiled, level 5 has 551,491, +2.2%; see BENCHMARKS.md).
fn coarse_enough(built: &[LevelInfo], levels: usize, vertices: usize) -> bool {
    let Some(last) = built.last() else {
        return false;
    };
    let v = last.vertices as f64;
    let target = vertices as f64;
    if v >= target {
        return true;
    }
    let before_finest = built.len() + 1 == levels;
    let grown = match built.len().checked_sub(2).map(|k| built[k].vertices) {
        Some(b) if b > 0 => v * v / b as f64,
        _ => return false,
    };
    before_finest && grown >= target
}

/// How to divide a build.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Tiling {
    /// At most this many points per tile (`N²` for `--tile-size N`).
    pub tile_points: usize,
    /// Tiles built at once.
    pub threads: usize,
    /// The coarse levels are built for all the data while they have fewer vertices than
    /// this per tile; 0 merges every level from the tiles.
    pub coarse_vertices_per_tile: usize,
}

impl Tiling {
    /// Tiles of at most `tile_size²` points, built on `threads` threads, the coarse levels
    /// of all the data at once ([`COARSE_VERTICES_PER_TILE`]).
    pub fn new(tile_size: usize, threads: usize) -> Self {
        Tiling {
            tile_points: tile_size.saturating_mul(tile_size),
            threads,
            coarse_vertices_per_tile: COARSE_VERTICES_PER_TILE,
        }
    }
}

/// A tile of the plan: its part of the data space and its points.
#[derive(Clone, Debug, PartialEq)]
pub struct Tile {
    /// `[x0, y0, x1, y1]`, half-open (`x0 <= x < x1`, `y0 <= y < y1`), infinite on the
    /// outer sides.
    pub rect: [f64; 4],
    /// Its points: a window of the grid for a grid's nodes, their ids otherwise.
    pub points: TilePoints,
}

/// The tiles of `points`: the whole data space is cut at the median across the longer
/// side of the points' box while a part holds more than `tile_points` points; a cut is
/// not made when one side would hold no points or points on one line (it could not be
/// triangulated). Tiles come in the order of a depth-first walk, lower side first.
pub fn plan(points: &[[f64; 3]], tile_points: usize) -> Vec<Tile> {
    plan_of(&Points::List(points.to_vec()), tile_points)
}

/// [`plan`] of the data points `points`: of a grid's nodes (all the points, every cell a
/// node, no rotation) by windows of the grid ([`GridLines`]), without a list of their ids;
/// the same tiles as the cuts of the ids give.
fn plan_of(points: &Points, tile_points: usize) -> Vec<Tile> {
    let max = tile_points.max(3);
    let inf = f64::INFINITY;
    let all = [-inf, -inf, inf, inf];
    if let Some(lines) = points.whole_grid().and_then(|g| GridLines::new(points, g)) {
        return lines.split(all, [0, 0, lines.x.len(), lines.y.len()], max);
    }
    list_plan(points, max)
}

/// The plan by the cuts of the points' ids (any points).
fn list_plan(points: &Points, max: usize) -> Vec<Tile> {
    let all: Vec<u32> = (0..points.len() as u32).collect();
    let inf = f64::INFINITY;
    split(points, [-inf, -inf, inf, inf], all, max)
}

/// The lines of a grid whose nodes are all the points, without rotation: the x of each
/// column and the y of each row, each strictly monotone. A node's x is computed from its
/// column alone and its y from its row alone (the rotation terms are zero), checked at the
/// grid's edges bit for bit; the median cut of a window of the grid is then a cut between
/// two of its lines, and a window's two sides are windows: [`cut`] of the window's ids gives
/// the same sides ([`GridLines::cut`]).
struct GridLines {
    x: Vec<f64>,
    y: Vec<f64>,
}

impl GridLines {
    fn new(points: &Points, g: &GridLayout) -> Option<Self> {
        let (cols, rows) = (g.cols, g.rows);
        if g.geotransform[2] != 0.0 || g.geotransform[4] != 0.0 || cols == 0 || rows == 0 {
            return None;
        }
        let at = |c: usize, r: usize| points.xy((r * cols + c) as u32);
        let x: Vec<f64> = (0..cols).map(|c| at(c, 0).x).collect();
        let y: Vec<f64> = (0..rows).map(|r| at(0, r).y).collect();
        let same = |a: f64, b: f64| a.to_bits() == b.to_bits();
        let edges = (0..cols).all(|c| same(at(c, rows - 1).x, x[c]) && same(at(c, 0).y, y[0]))
            && (0..rows).all(|r| same(at(cols - 1, r).y, y[r]) && same(at(0, r).x, x[0]));
        let monotone =
            |v: &[f64]| v.windows(2).all(|w| w[0] < w[1]) || v.windows(2).all(|w| w[0] > w[1]);
        (edges && monotone(&x) && monotone(&y)).then_some(GridLines { x, y })
    }

    /// The tiles of the part `rect` holding the nodes of the window `w` (`[c0, r0, c1, r1]`,
    /// half-open), as [`split`] divides its ids.
    fn split(&self, rect: [f64; 4], w: [usize; 4], max: usize) -> Vec<Tile> {
        let (cols, rows) = (w[2] - w[0], w[3] - w[1]);
        if cols * rows > max {
            let extent = |v: &[f64], a: usize, b: usize| v[a].max(v[b - 1]) - v[a].min(v[b - 1]);
            let x_first = extent(&self.x, w[0], w[2]) >= extent(&self.y, w[1], w[3]);
            for axis in if x_first { [0, 1] } else { [1, 0] } {
                if let Some((s, low, high)) = self.cut(w, axis) {
                    let (mut r_low, mut r_high) = (rect, rect);
                    r_low[axis + 2] = s;
                    r_high[axis] = s;
                    let mut tiles = self.split(r_low, low, max);
                    tiles.extend(self.split(r_high, high, max));
                    return tiles;
                }
            }
        }
        let points = TilePoints::Window {
            grid_cols: self.x.len(),
            col: w[0],
            row: w[1],
            cols,
            rows,
        };
        vec![Tile { rect, points }]
    }

    /// [`cut`] of the window `w` across `axis`: the value `s` and the windows below it and
    /// at or above it, if both sides span an area. Every line of the window across `axis`
    /// holds `across` nodes of one value, so the value of rank `n / 2` is that of the
    /// `(n / 2) / across`-th line in ascending order; all the values before it equal it only
    /// on the first line, and then the cut is above that line. A side spans an area when it
    /// has two lines each way.
    fn cut(&self, w: [usize; 4], axis: usize) -> Option<(f64, [usize; 4], [usize; 4])> {
        let (v, a, b, across) = if axis == 0 {
            (&self.x, w[0], w[2], w[3] - w[1])
        } else {
            (&self.y, w[1], w[3], w[2] - w[0])
        };
        let lines = b - a;
        // (A first line of the median's value, j = 0, leaves one line below the cut.)
        let j = lines * across / 2 / across;
        if j < 2 || lines - j < 2 || across < 2 {
            return None;
        }
        // The lines in ascending order of their value.
        let ascending = v[a] < v[b - 1];
        let (s, low, high) = if ascending {
            (v[a + j], a..a + j, a + j..b)
        } else {
            (v[b - 1 - j], b - j..b, a..b - j)
        };
        let side = |r: std::ops::Range<usize>| {
            let mut s = w;
            s[axis] = r.start;
            s[axis + 2] = r.end;
            s
        };
        Some((s, side(low), side(high)))
    }
}

/// Coordinate `axis` (0: x, 1: y) of point `p`.
fn coord(points: &Points, p: u32, axis: usize) -> f64 {
    let q = points.xy(p);
    if axis == 0 {
        q.x
    } else {
        q.y
    }
}

/// The tiles of the part `rect` holding the points `ids` (in any order), lower side first;
/// the two sides of a cut are divided at once on the rayon pool (the tiles are the same on
/// any threads).
fn split(points: &Points, rect: [f64; 4], ids: Vec<u32>, max: usize) -> Vec<Tile> {
    let mut ids = ids;
    if ids.len() > max {
        let b = bounds_of_ids(points, &ids);
        let x_first = b[2] - b[0] >= b[3] - b[1];
        for axis in if x_first { [0, 1] } else { [1, 0] } {
            match cut(points, ids, axis) {
                Ok((s, low, high)) => {
                    let (mut r_low, mut r_high) = (rect, rect);
                    r_low[axis + 2] = s;
                    r_high[axis] = s;
                    let (mut tiles, high) = rayon::join(
                        || split(points, r_low, low, max),
                        || split(points, r_high, high, max),
                    );
                    tiles.extend(high);
                    return tiles;
                }
                Err(back) => ids = back,
            }
        }
    }
    ids.sort_unstable();
    vec![Tile {
        rect,
        points: TilePoints::List(ids),
    }]
}

/// The cut of `ids` across `axis` at the median: the value `s` and the points below it and
/// at or above it (in no particular order), if both sides can be triangulated; the points
/// back otherwise. `s` is the median if some points lie below it, the next larger value
/// otherwise (found by selection, in linear time, in place: a cut of all the points holds
/// their ids once and a half).
fn cut(
    points: &Points,
    mut ids: Vec<u32>,
    axis: usize,
) -> Result<(f64, Vec<u32>, Vec<u32>), Vec<u32>> {
    let c = |p: u32| coord(points, p, axis);
    let n = ids.len();
    let median = select(&mut ids, n / 2, &c);
    let s = if ids[..n / 2].iter().any(|&p| c(p) < median) {
        median
    } else {
        // Everything before the median equals it: cut above its run of equal values.
        match ids
            .iter()
            .map(|&p| c(p))
            .filter(|&v| v > median)
            .min_by(f64::total_cmp)
        {
            Some(s) => s,
            None => return Err(ids),
        }
    };
    // The points below `s` first (a two-sided partition in place).
    let (mut i, mut j) = (0, n);
    while i < j {
        if c(ids[i]) < s {
            i += 1;
        } else {
            j -= 1;
            ids.swap(i, j);
        }
    }
    let high = ids.split_off(i);
    ids.shrink_to_fit();
    let low = ids;
    let xy = |p: u32| points.xy(p);
    if spans_area(&low, xy) && spans_area(&high, xy) {
        Ok((s, low, high))
    } else {
        let mut ids = low;
        ids.extend(high);
        Err(ids)
    }
}

/// The value of rank `k` of `c` over `ids` (by `f64::total_cmp`), `ids` reordered so that
/// those before `k` have no larger value and those after no smaller: a quickselect whose
/// pivot is the median of an evenly spaced sample, each pass reading `c` once a point of its
/// range (`c` computes a grid node's position: cheaper read once than compared twice).
fn select(ids: &mut [u32], k: usize, c: &impl Fn(u32) -> f64) -> f64 {
    use std::cmp::Ordering;
    const SAMPLE: usize = 63;
    let (mut lo, mut hi) = (0, ids.len());
    loop {
        let r = &mut ids[lo..hi];
        if r.len() <= 4 * SAMPLE {
            r.sort_unstable_by(|&a, &b| c(a).total_cmp(&c(b)));
            return c(ids[k]);
        }
        let step = r.len() / SAMPLE;
        let mut sample: Vec<f64> = (0..SAMPLE).map(|i| c(r[i * step])).collect();
        sample.sort_unstable_by(f64::total_cmp);
        let pivot = sample[SAMPLE / 2];
        // [below the pivot | equal to it | above it]
        let (mut lt, mut i, mut gt) = (0, 0, r.len());
        while i < gt {
            match c(r[i]).total_cmp(&pivot) {
                Ordering::Less => {
                    r.swap(lt, i);
                    lt += 1;
                    i += 1;
                }
                Ordering::Greater => {
                    gt -= 1;
                    r.swap(i, gt);
                }
                Ordering::Equal => i += 1,
            }
        }
        let (a, b) = (lo + lt, lo + gt);
        if k < a {
            hi = a;
        } else if k >= b {
            lo = b;
        } else {
            return pivot;
        }
    }
}

/// Whether the points `ids` do not all lie on one line (exact orientation tests): they can
/// be triangulated.
fn spans_area(ids: &[u32], xy: impl Fn(u32) -> Point) -> bool {
    let Some(&first) = ids.first() else {
        return false;
    };
    let a = xy(first);
    let Some(b) = ids.iter().map(|&p| xy(p)).find(|&q| q != a) else {
        return false;
    };
    ids.iter()
        .any(|&p| orient(a, b, xy(p)) != Orientation::Collinear)
}

fn bounds_of_ids(points: &Points, ids: &[u32]) -> [f64; 4] {
    let mut b = [
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    ];
    for &p in ids {
        let q = points.xy(p);
        b = [b[0].min(q.x), b[1].min(q.y), b[2].max(q.x), b[3].max(q.y)];
    }
    b
}

/// Builds the pyramid of `points` by divide & conquer: the tiles of [`plan`] built on
/// `tiling.threads` threads, then merged level by level; the steps of a [`TiledBuild`] in
/// one process. One tile is a plain build. The result does not depend on the number of
/// threads.
///
/// # Errors
/// Those of [`crate::build::build_owned`] (a tile's naming data point ids).
pub fn build_tiled(
    points: impl Into<Points>,
    opts: &BuildOptions,
    tiling: Tiling,
    progress: &mut dyn FnMut(&Progress),
) -> Result<Pyramid, BuildError> {
    build_tiled_merged(points, opts, tiling, progress).map(MergedPyramid::into_pyramid)
}

/// [`build_tiled`]'s pyramid as the tiled build holds it, to be written
/// ([`crate::PyramidSource`]) without a whole [`Pyramid`] made.
///
/// # Errors
/// Those of [`build_tiled`].
pub fn build_tiled_merged(
    points: impl Into<Points>,
    opts: &BuildOptions,
    tiling: Tiling,
    progress: &mut dyn FnMut(&Progress),
) -> Result<MergedPyramid, BuildError> {
    let profile = Profile::from_env();
    let build = profile.time(
        || "tiled: prepare and plan".into(),
        || TiledBuild::new(points, opts, tiling, progress),
    )?;
    let (coarse, first) = profile.time(
        || "tiled: coarse levels".into(),
        || build.coarse_levels(progress),
    )?;
    build.heights_read()?;
    let tiles_started = std::time::Instant::now();
    let total = build.tiles.len();
    if build.complete(&coarse) {
        return Ok(build.merged_complete(coarse, first));
    }
    progress(&Progress::Tiles { done: 0, total });
    // The merge takes the points from the data (as from a coarse part file), and the coarse
    // vertices from their list.
    let vertices = build.vertices_of(&coarse, &first);
    drop(first);
    let next = AtomicUsize::new(0);
    let (sender, receiver) = mpsc::channel::<(usize, Result<TilePyramid, BuildError>)>();
    let mut built: Vec<Option<TilePyramid>> = (0..total).map(|_| None).collect();
    let mut failure: Option<(usize, BuildError)> = None;
    std::thread::scope(|s| {
        for _ in 0..tiling.threads.clamp(1, total) {
            let (sender, next, build, vertices) = (sender.clone(), &next, &build, &vertices);
            s.spawn(move || loop {
                let k = next.fetch_add(1, Ordering::Relaxed);
                if k >= total {
                    break;
                }
                let result = build.tile(vertices, k);
                if sender.send((k, result)).is_err() {
                    break;
                }
            });
        }
        drop(sender);
        for (i, (k, result)) in receiver.into_iter().enumerate() {
            let done = i + 1;
            match result {
                Ok(t) => built[k] = Some(t),
                Err(e) => {
                    failure.get_or_insert((k, e));
                    // The other threads stop after their current tile.
                    next.store(total, Ordering::Relaxed);
                }
            }
            progress(&Progress::Tiles { done, total });
        }
    });
    if let Some((_, e)) = failure {
        return Err(e);
    }
    let built: Vec<TilePyramid> = built
        .into_iter()
        .map(|t| t.expect("every tile built"))
        .collect();
    profile.note(|| {
        let bytes: usize = built.iter().map(TilePyramid::heap_bytes).sum();
        format!(
            "tiled: tiles {:?}, their pyramids {bytes} bytes ({})",
            tiles_started.elapsed(),
            crate::build::profile::memory()
        )
    });
    // What the tile builds freed, mostly in the arenas of the threads that built them.
    profile.time(
        || "tiled: freed memory released".into(),
        crate::allocator::release_freed,
    );
    build.merge_tiles(coarse, &vertices.vertices, built, progress)
}

/// A divide & conquer build as steps whose inputs and outputs can be files (the pyramid of
/// the coarse levels, one [`TilePyramid`] per tile): [`TiledBuild::coarse`], then
/// [`TiledBuild::tile`] for every tile (in any order, anywhere), then [`TiledBuild::merge`].
/// Every step starts from the same `TiledBuild` (made again from the same input and options
/// it is the same), so the steps may run in different processes.
pub struct TiledBuild {
    /// The points with the breaklines merged in (S; a grid's nodes implicit) and the
    /// segments L.
    points: Points,
    segments: Vec<Segment>,
    /// The tiles of [`plan`].
    tiles: Vec<Tile>,
    /// The levels' tolerances, resolved, and the options with them as absolute levels.
    eps: Vec<f64>,
    opts: BuildOptions,
    tiling: Tiling,
    weights: ErrorWeights,
    /// What the build's result depends on, hashed ([`TiledBuild::key`]).
    key: u64,
}

impl TiledBuild {
    /// The plan of a tiled build of `points`, a list or a grid's nodes ([`Points`]; the
    /// breaklines of `opts` are merged into them, a grid's made a list first).
    ///
    /// # Errors
    /// Non-finite points, bad breaklines, bad levels.
    pub fn new(
        points: impl Into<Points>,
        opts: &BuildOptions,
        tiling: Tiling,
        progress: &mut dyn FnMut(&Progress),
    ) -> Result<Self, BuildError> {
        if !opts.footprint.is_empty() || !opts.flat.is_empty() {
            return Err(BuildError::Unsupported(
                "a footprint (no-data cells) or replace polygons in a tiled build (--tile-size): build without tiles"
                    .into(),
            ));
        }
        let (points, segments) = match points.into() {
            // A grid's nodes as the reader gave them: S itself when there are no breaklines
            // to merge into it.
            Points::Grid(g) if opts.breaklines.is_empty() => {
                let points = Points::Grid(g);
                // The first non-finite point, looked for on the rayon pool, a run of ids
                // at a time (their heights read at once).
                const RUN: usize = 1 << 14;
                let n = points.len();
                if let Some(index) = (0..n.div_ceil(RUN)).into_par_iter().find_map_first(|r| {
                    let first = r * RUN;
                    let run = points.point3s(first, RUN.min(n - first));
                    let finite = |q: &Point3| q.x.is_finite() && q.y.is_finite() && q.z.is_finite();
                    run.iter().position(|q| !finite(q)).map(|i| first + i)
                }) {
                    return Err(BuildError::NonFinite { index });
                }
                points
                    .read_failure()
                    .map_or(Ok(()), |f| Err(BuildError::Read(f)))?;
                (points, Vec::new())
            }
            points => {
                let (points, segments) = prepared(points.into_list(), opts, progress)?;
                (Points::new(points, opts.grid), segments)
            }
        };
        let tiles = plan_of(&points, tiling.tile_points);
        let bounds = bounds_of(&points);
        let eps = opts.levels.resolve(bounds.max_z - bounds.min_z)?;
        let weights = error_weights(&points, &segments, &eps, opts);
        let opts = BuildOptions {
            levels: LevelSpec(eps.iter().map(|&e| Tolerance::Absolute(e)).collect()),
            ..opts.clone()
        };
        let key = plan_key(&points, &segments, &eps, &opts, tiling);
        points
            .read_failure()
            .map_or(Ok(()), |f| Err(BuildError::Read(f)))?;
        Ok(TiledBuild {
            points,
            segments,
            tiles,
            eps,
            opts,
            tiling,
            weights,
            key,
        })
    }

    /// A hash of everything the build's steps depend on (the points with the breaklines
    /// merged in, the segments, the levels, the options that shape a level, the tiling): the
    /// parts of one plan carry it, so that a step never mixes parts of two plans.
    pub fn key(&self) -> u64 {
        self.key
    }

    /// The tiles.
    pub fn tiles(&self) -> &[Tile] {
        &self.tiles
    }

    /// The first step: the coarse levels of all the data at once, while a level has fewer
    /// than `coarse_vertices_per_tile` vertices per tile (there the tiles would be small next
    /// to the level's triangles, and their own hulls and seams would cost it many vertices);
    /// every level for one tile. The points come with it only when it is
    /// [`complete`](TiledBuild::complete).
    ///
    /// # Errors
    /// Those of a build.
    pub fn coarse(&self, progress: &mut dyn FnMut(&Progress)) -> Result<Pyramid, BuildError> {
        let (mut coarse, first) = self.coarse_levels(progress)?;
        self.heights_read()?;
        coarse.point_first_level = first.to_options();
        if self.complete(&coarse) {
            coarse.points = self.points.clone().into_point3s();
        }
        Ok(coarse)
    }

    /// [`TiledBuild::coarse`] as the build holds it: the pyramid of the coarse levels without
    /// points and first levels, and the first levels a byte a point.
    fn coarse_levels(
        &self,
        progress: &mut dyn FnMut(&Progress),
    ) -> Result<(Pyramid, LevelOf), BuildError> {
        let total = self.tiles.len();
        let per_tile = self.tiling.coarse_vertices_per_tile;
        if per_tile == 0 && total > 1 {
            let coarse = Pyramid {
                levels: Vec::new(),
                bounds: bounds_of(&self.points),
                meta: self.opts.meta.clone(),
                points: Vec::new(),
                point_first_level: Vec::new(),
                triangles: Vec::new(),
                edges: Vec::new(),
                links: Vec::new(),
                segments: Vec::new(),
                footprint: Vec::new(),
                flat: Vec::new(),
            };
            return Ok((coarse, LevelOf::default()));
        }
        if total > 1 {
            progress(&Progress::Coarse);
        }
        let levels = self.eps.len();
        let enough = move |built: &[LevelInfo]| coarse_enough(built, levels, per_tile * total);
        let coarse_part = Part {
            stop: (total > 1).then_some(&enough as &Stop),
            without_points: true,
            ..Part::default()
        };
        build_part_levels(
            Cow::Borrowed(&self.points),
            self.segments.clone(),
            &self.opts,
            &coarse_part,
            progress,
        )
    }

    /// [`BuildError::Read`] if a read of heights read on demand (a float32 GeoTIFF's) has
    /// failed so far: a phase that read them checks at its end.
    fn heights_read(&self) -> Result<(), BuildError> {
        self.points
            .read_failure()
            .map_or(Ok(()), |f| Err(BuildError::Read(f)))
    }

    /// Whether the `coarse` levels are all the levels: no tile is built then.
    pub fn complete(&self, coarse: &Pyramid) -> bool {
        coarse.levels.len() == self.eps.len()
    }

    /// The input of tile `k`'s build: its points, the segments with both ends in it, their
    /// error weights and the options, everything [`TileInput::build`] needs, so that a tile
    /// step can run from it alone (a plan step writes one per tile).
    pub fn tile_input(&self, k: usize) -> TileInput {
        let tile = &self.tiles[k];
        let local = |p: u32| tile.points.local(p);
        // The segments with both ends in the tile, by its own point ids.
        let segments = self
            .segments
            .iter()
            .filter_map(|s| {
                Some(Segment {
                    a: local(s.a)?,
                    b: local(s.b)?,
                    line_id: s.line_id,
                })
            })
            .collect();
        let grid = self.opts.grid.and_then(|g| window(g, &tile.points));
        // A window of the grid whose nodes are all the points: their heights alone.
        let nodes = matches!(tile.points, TilePoints::Window { .. })
            && grid.is_some()
            && self.points.whole_grid() == self.opts.grid.as_ref();
        let points = if nodes {
            TileData::Heights(window_heights(&self.points, &tile.points))
        } else {
            TileData::Points(tile.points.iter().map(|p| self.points.get(p)).collect())
        };
        TileInput {
            key: self.key,
            ids: tile.points.clone(),
            rect: tile.rect,
            points,
            segments,
            weights: self.weights.restrict(&tile.points),
            grid,
            eps: self.eps.clone(),
            generalize: self.opts.generalize,
            line_tolerance: self.opts.line_tolerance,
            river_tolerance: self.opts.river_tolerance,
        }
    }

    /// The `coarse` levels as a part to hand on through a file: what the tiles' builds take of
    /// them, and the pyramid for the merge (without the points, which the merge takes from the
    /// data, unless it is [`complete`](TiledBuild::complete)).
    pub fn coarse_part(&self, mut coarse: Pyramid) -> CoarsePart {
        let vertices = self.coarse_vertices(&coarse);
        let complete = self.complete(&coarse);
        if !complete {
            coarse.points = Vec::new();
            coarse.point_first_level = Vec::new();
        }
        CoarsePart {
            vertices,
            complete,
            pyramid: coarse,
        }
    }

    /// The coarse pyramid of a [`CoarsePart`] of this build.
    ///
    /// # Errors
    /// [`BuildError::Unsupported`] for a part of another plan.
    pub fn coarse_from_part(&self, part: CoarsePart) -> Result<Pyramid, BuildError> {
        if part.vertices.key != self.key {
            return Err(BuildError::Unsupported(
                "coarse levels of another plan (other data or options)".into(),
            ));
        }
        let mut coarse = part.pyramid;
        if !part.complete {
            let mut first = vec![None; self.points.len()];
            for &(p, f) in &part.vertices.vertices {
                first[p as usize] = Some(f);
            }
            coarse.point_first_level = first;
        }
        Ok(coarse)
    }

    /// What the tiles' builds take of the `coarse` levels.
    pub fn coarse_vertices(&self, coarse: &Pyramid) -> CoarseVertices {
        CoarseVertices {
            key: self.key,
            levels: coarse.levels.clone(),
            vertices: coarse
                .point_first_level
                .iter()
                .enumerate()
                .filter_map(|(p, f)| f.map(|f| (p as u32, f)))
                .collect(),
        }
    }

    /// [`TiledBuild::coarse_vertices`] of coarse levels whose points' first levels are `first`.
    fn vertices_of(&self, coarse: &Pyramid, first: &LevelOf) -> CoarseVertices {
        CoarseVertices {
            key: self.key,
            levels: coarse.levels.clone(),
            vertices: (0..first.len() as u32)
                .filter_map(|p| first.level(p).map(|f| (p, f)))
                .collect(),
        }
    }

    /// The second step, for tile `k`: its pyramid from the level after the `coarse` ones on.
    ///
    /// # Errors
    /// Those of a build, naming data point ids.
    pub fn tile(&self, coarse: &CoarseVertices, k: usize) -> Result<TilePyramid, BuildError> {
        let input = self.tile_input(k);
        self.heights_read()?;
        input.build(coarse)
    }

    /// The last step: the tiles (all of them, in the plan's order) merged level by level
    /// onto the `coarse` levels, in storage order; the coarse pyramid itself when it is
    /// [`complete`](TiledBuild::complete).
    ///
    /// # Errors
    /// [`BuildError::Unsupported`] when the tiles are not those of the plan; those of the
    /// merge.
    pub fn merge(
        self,
        coarse: Pyramid,
        tiles: Vec<TilePyramid>,
        progress: &mut dyn FnMut(&Progress),
    ) -> Result<Pyramid, BuildError> {
        self.merged(coarse, tiles, progress)
            .map(MergedPyramid::into_pyramid)
    }

    /// [`TiledBuild::merge`]'s pyramid as the tiled build holds it, to be written
    /// ([`crate::PyramidSource`]) without a whole [`Pyramid`] made.
    ///
    /// # Errors
    /// Those of [`TiledBuild::merge`].
    pub fn merged(
        self,
        coarse: Pyramid,
        tiles: Vec<TilePyramid>,
        progress: &mut dyn FnMut(&Progress),
    ) -> Result<MergedPyramid, BuildError> {
        if self.complete(&coarse) {
            // The coarse levels of a part file, with their points: not in storage order yet.
            let merged = MergedPyramid::from_pyramid(coarse);
            return Ok(Profile::from_env().time(|| "order".into(), || merged.into_storage_order()));
        }
        let vertices = self.coarse_vertices(&coarse);
        let coarse = Pyramid {
            point_first_level: Vec::new(),
            ..coarse
        };
        self.merge_tiles(coarse, &vertices.vertices, tiles, progress)
    }

    /// The pyramid of `coarse` levels that are all the levels, the first levels of the points
    /// `first`, in storage order, over the build's points as it holds them.
    fn merged_complete(self, coarse: Pyramid, first: LevelOf) -> MergedPyramid {
        // The levels of the vertices alone (the byte a point goes).
        let first = {
            let of_points = first;
            LevelIndex::of_levels(&of_points, self.eps.len())
        };
        let parts = Parts {
            levels: coarse.levels,
            bounds: coarse.bounds,
            meta: coarse.meta,
            triangles: coarse.triangles,
            edges: coarse.edges,
            links: coarse.links,
            segments: coarse.segments,
        };
        Profile::from_env().time(
            || "order".into(),
            || MergedPyramid::new(self.points, first, parts).into_storage_order(),
        )
    }

    /// [`TiledBuild::merge`] of the coarse levels that are not all the levels, their vertices
    /// `coarse_vertices` (point, first level; ascending) given apart from the `coarse` pyramid.
    fn merge_tiles(
        self,
        coarse: Pyramid,
        coarse_vertices: &[(u32, u32)],
        tiles: Vec<TilePyramid>,
        progress: &mut dyn FnMut(&Progress),
    ) -> Result<MergedPyramid, BuildError> {
        let fits = tiles.len() == self.tiles.len()
            && tiles
                .iter()
                .zip(&self.tiles)
                .all(|(t, plan)| t.key == self.key && t.ids == plan.points && t.rect == plan.rect);
        if !fits {
            return Err(BuildError::Unsupported(
                "tiles that are not those of this plan".into(),
            ));
        }
        let mut meta = self.opts.meta.clone();
        if let Some(params) = meta.build_params.as_object_mut() {
            params.insert("tiles".into(), self.tiles.len().into());
        }
        let bounds = bounds_of(&self.points);
        self.heights_read()?;
        // The plan's tiles are the tiles' own (their point ids again): they go first.
        let TiledBuild {
            points,
            segments,
            tiles: plan,
            eps,
            opts,
            weights,
            ..
        } = self;
        drop(plan);
        let merged = merge(
            points,
            segments,
            weights,
            tiles,
            coarse,
            coarse_vertices,
            opts.grid,
            &eps,
            bounds,
            meta,
            progress,
        )?;
        match merged.read_failure() {
            Some(f) => Err(BuildError::Read(f)),
            None => Ok(merged),
        }
    }
}

/// The heights of the nodes of a window of the grid (`window` a [`TilePoints::Window`]),
/// in row order, each row read as one run.
fn window_heights(points: &Points, window: &TilePoints) -> Vec<f32> {
    let TilePoints::Window {
        grid_cols,
        col,
        row,
        cols,
        rows,
    } = *window
    else {
        unreachable!("a window's points")
    };
    let mut z = Vec::with_capacity(cols * rows);
    let mut line = vec![0.0; cols];
    for r in row..row + rows {
        points.heights(r * grid_cols + col, &mut line);
        z.extend(line.iter().map(|&h| h as f32));
    }
    z
}

/// The window of the grid `g` that the tile's points are, if those of them that are nodes
/// of `g` are all the nodes of one (the others are breakline vertices): the builder then
/// scans the tile's triangles over it (its checks of the nodes' positions stay).
fn window(g: GridLayout, points: &TilePoints) -> Option<GridLayout> {
    match points {
        TilePoints::Window {
            grid_cols,
            col,
            row,
            cols,
            rows,
        } if *grid_cols == g.cols && row + rows <= g.rows => {
            Some(g.window(*col, *row, *cols, *rows))
        }
        TilePoints::Window { .. } => window_of_ids(g, &points.iter().collect::<Vec<u32>>()),
        TilePoints::List(ids) => window_of_ids(g, ids),
    }
}

/// [`window`] of the tile whose points are `points` (ascending ids).
fn window_of_ids(g: GridLayout, points: &[u32]) -> Option<GridLayout> {
    let nodes = &points[..points.partition_point(|&p| (p as usize) < g.cols * g.rows)];
    let (&first, &last) = (nodes.first()?, nodes.last()?);
    let (first, last) = (first as usize, last as usize);
    let (c0, r0, c1, r1) = (first % g.cols, first / g.cols, last % g.cols, last / g.cols);
    let w = c1.checked_sub(c0)? + 1;
    let rectangle = nodes
        .iter()
        .enumerate()
        .all(|(i, &p)| p as usize == (r0 + i / w) * g.cols + c0 + i % w);
    rectangle.then(|| g.window(c0, r0, w, r1 - r0 + 1))
}

/// A tile's points as its input holds them: a window's heights (f32 values, its nodes' positions
/// those of its window of the grid), or the points.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
enum TileData {
    Heights(Vec<f32>),
    Points(Vec<[f64; 3]>),
}

/// The input of one tile's build ([`TiledBuild::tile_input`]): the tile's points (tile point
/// `i` is data point `ids.get(i)`), the segments of L with both ends in it (by tile point ids),
/// their error weights and the options of the build; serializable, to go through a file.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct TileInput {
    /// The [`TiledBuild::key`] of the build it is a tile of.
    key: u64,
    ids: TilePoints,
    rect: [f64; 4],
    points: TileData,
    segments: Vec<Segment>,
    weights: ErrorWeights,
    /// The tile's window of the grid, when its grid points are one.
    grid: Option<GridLayout>,
    eps: Vec<f64>,
    generalize: GeneralizeOptions,
    line_tolerance: f64,
    river_tolerance: f64,
}

impl TileInput {
    /// The [`TiledBuild::key`] of the build it is a tile of.
    pub fn key(&self) -> u64 {
        self.key
    }

    /// The pyramid of the tile over its own points, from the level after the `coarse` ones
    /// on, with the vertices of the coarse levels in it from the start; its coarse levels are
    /// the `coarse` pyramid's figures, without triangles (errors name data point ids).
    ///
    /// # Errors
    /// [`BuildError::Unsupported`] for coarse levels of another plan; those of a build,
    /// naming data point ids.
    pub fn build(self, coarse: &CoarseVertices) -> Result<TilePyramid, BuildError> {
        if coarse.key != self.key {
            return Err(BuildError::Unsupported(
                "coarse levels of another plan than the tile's".into(),
            ));
        }
        let opts = BuildOptions {
            levels: LevelSpec(self.eps.iter().map(|&e| Tolerance::Absolute(e)).collect()),
            generalize: self.generalize,
            line_tolerance: self.line_tolerance,
            river_tolerance: self.river_tolerance,
            grid: self.grid,
            ..BuildOptions::default()
        };
        // The coarse vertices of the tile, by the tile's own point ids.
        let mut mine: Vec<(u32, u32)> = Vec::new();
        let mut f = coarse.vertices.iter().peekable();
        for (local, p) in self.ids.iter().enumerate() {
            while f.next_if(|x| x.0 < p).is_some() {}
            if let Some(&&(q, level)) = f.peek() {
                if q == p {
                    mine.push((local as u32, level));
                }
            }
        }
        let part = Part {
            record_figures: true,
            start: coarse.levels.len(),
            forced: &mine,
            stop: None,
            weights: Some(&self.weights),
            // The merge takes the points from the data.
            without_points: true,
        };
        let ids = self.ids;
        let global = |p: u32| ids.get(p as usize);
        let (mut pyramid, figures) = build_part(
            Cow::Owned(match self.points {
                TileData::Heights(z) => Points::Grid(GridPoints::new(
                    self.grid.expect("a window's grid"),
                    None,
                    z,
                )),
                TileData::Points(v) => Points::new(v, self.grid),
            }),
            self.segments,
            &opts,
            &part,
        )
        .map_err(|e| match e {
            BuildError::Duplicate {
                first,
                second,
                x,
                y,
            } => BuildError::Duplicate {
                first: global(first),
                second: global(second),
                x,
                y,
            },
            BuildError::Constraint { a, b, line, reason } => BuildError::Constraint {
                a: global(a),
                b: global(b),
                line,
                reason,
            },
            e => e,
        })?;
        let mut figures = figures.expect("a tile's figures are recorded");
        // Its levels line up with the pyramid's: the coarse ones first, with no records.
        let mut levels = coarse.levels.clone();
        levels.append(&mut pyramid.levels);
        pyramid.levels = levels;
        let mut top = vec![Vec::new(); coarse.levels.len()];
        top.append(&mut figures.top);
        figures.top = top;
        // The merge takes the points from the data.
        Ok(TilePyramid::new(self.key, ids, self.rect, pyramid, figures))
    }
}

/// What the tiles' builds take of the coarse levels ([`TiledBuild::coarse_vertices`]): their
/// figures and their vertices with their first levels, ascending by point id; serializable,
/// to go through a file.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct CoarseVertices {
    /// The [`TiledBuild::key`] of the build.
    key: u64,
    levels: Vec<LevelInfo>,
    vertices: Vec<(u32, u32)>,
}

impl CoarseVertices {
    /// The [`TiledBuild::key`] of the build.
    pub fn key(&self) -> u64 {
        self.key
    }
}

/// The coarse levels of a tiled build as a part file holds them ([`TiledBuild::coarse_part`]).
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct CoarsePart {
    vertices: CoarseVertices,
    /// Whether the coarse levels are all the levels (no tile is built).
    complete: bool,
    pyramid: Pyramid,
}

impl CoarsePart {
    /// What the tiles' builds take of the coarse levels.
    pub fn vertices(&self) -> &CoarseVertices {
        &self.vertices
    }

    /// Whether the coarse levels are all the levels: no tile is built then.
    pub fn complete(&self) -> bool {
        self.complete
    }
}

/// The points of a [`plan_key`] are hashed in chunks of this many, on the rayon pool.
const KEY_CHUNK: usize = 1 << 16;

/// The [`TiledBuild::key`] of a build: the FxHash (fixed, unseeded: the same on every run and
/// machine) of its points' and tolerances' bits, its segments, the options that shape a
/// level and the tiling. The points' bits are hashed in chunks of [`KEY_CHUNK`] points on
/// the rayon pool, each chunk on its own, and the chunks' hashes in order into the key: one
/// value on any number of threads.
fn plan_key(
    points: &Points,
    segments: &[Segment],
    eps: &[f64],
    opts: &BuildOptions,
    tiling: Tiling,
) -> u64 {
    use std::hash::Hasher;
    let mut h = rustc_hash::FxHasher::default();
    let floats = |h: &mut rustc_hash::FxHasher, v: &[f64]| {
        h.write_usize(v.len());
        for f in v {
            h.write_u64(f.to_bits());
        }
    };
    h.write_usize(points.len());
    let n = points.len() as u32;
    let chunks: Vec<u64> = (0..n.div_ceil(KEY_CHUNK as u32))
        .into_par_iter()
        .map(|c| {
            let mut h = rustc_hash::FxHasher::default();
            let start = c * KEY_CHUNK as u32;
            let count = n.min(start + KEY_CHUNK as u32) - start;
            for q in points.point3s(start as usize, count as usize) {
                floats(&mut h, &[q.x, q.y, q.z]);
            }
            h.finish()
        })
        .collect();
    for c in chunks {
        h.write_u64(c);
    }
    h.write_usize(segments.len());
    for s in segments {
        h.write_u32(s.a);
        h.write_u32(s.b);
        h.write_i64(s.line_id);
    }
    floats(&mut h, eps);
    let g = &opts.generalize;
    h.write_u8(g.enabled as u8);
    floats(
        &mut h,
        &[g.radius, g.gamma, opts.line_tolerance, opts.river_tolerance],
    );
    if let Some(grid) = &opts.grid {
        h.write_usize(grid.cols);
        h.write_usize(grid.rows);
        floats(&mut h, &grid.geotransform);
        h.write_u8(grid.pixel_is_point as u8);
        h.write_usize(grid.origin[0]);
        h.write_usize(grid.origin[1]);
    }
    h.write_usize(tiling.tile_points);
    h.write_usize(tiling.coarse_vertices_per_tile);
    h.finish()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The plan's selection against a sort: the value of rank k, the ids split around it, none
    /// lost, with many equal values.
    #[test]
    fn select_finds_the_value_of_rank_k() {
        let vals: Vec<f64> = (0..5000)
            .map(|i| ((i * 7919) % 1013) as f64 * 0.5)
            .collect();
        let c = |p: u32| vals[p as usize];
        let mut sorted = vals.clone();
        sorted.sort_by(f64::total_cmp);
        for k in [0, 1, 2499, 2500, 4999] {
            let mut ids: Vec<u32> = (0..5000).rev().collect();
            let v = select(&mut ids, k, &c);
            assert_eq!(v, sorted[k]);
            assert_eq!(c(ids[k]), v);
            assert!(ids[..k].iter().all(|&p| c(p) <= v));
            assert!(ids[k..].iter().all(|&p| c(p) >= v));
            ids.sort_unstable();
            assert_eq!(ids, (0..5000).collect::<Vec<u32>>());
        }
    }

    /// The plan key covers every point, in its place (a height changed in the first chunk,
    /// at either side of a chunk's end or in the last, partial chunk, or two points of two
    /// chunks swapped, changes it), and is one value on pools of any size.
    #[test]
    fn the_plan_key_covers_every_point_on_any_pool() {
        let pts: Vec<[f64; 3]> = (0..KEY_CHUNK + 1000)
            .map(|i| [i as f64, (i % 7) as f64, (i % 13) as f64 * 0.5])
            .collect();
        let opts = BuildOptions::default();
        let tiling = Tiling::new(64, 1);
        let key = |pts: &[[f64; 3]], threads: usize| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| plan_key(&Points::List(pts.to_vec()), &[], &[1.0], &opts, tiling))
        };
        let k = key(&pts, 1);
        assert_eq!(key(&pts, 3), k);
        for i in [0, KEY_CHUNK - 1, KEY_CHUNK, pts.len() - 1] {
            let mut changed = pts.clone();
            changed[i][2] += 0.25;
            assert_ne!(key(&changed, 2), k, "point {i}");
        }
        let mut swapped = pts.clone();
        swapped.swap(5, KEY_CHUNK + 5);
        assert_ne!(key(&swapped, 2), k);
    }

    /// A grid's plan by windows gives the tiles of the cuts of its ids (the same rectangles,
    /// the same points, in the same order), on grids of odd and even sizes, with either sign
    /// of the cell size, pixel-is-point or -area, at tile sizes that cut to single lines and
    /// past them; the list of the same points gives them too.
    #[test]
    fn a_grids_plan_by_windows_is_the_plan_by_ids() {
        use crate::points::GridPoints;
        let key = |tiles: &[Tile]| -> Vec<([u64; 4], Vec<u32>)> {
            tiles
                .iter()
                .map(|t| (t.rect.map(f64::to_bits), t.points.iter().collect()))
                .collect()
        };
        let transforms = [
            ([500.0, 2.0, 0.0, 900.0, 0.0, -2.0], false),
            ([500.0, -0.5, 0.0, 900.0, 0.0, 3.0], true),
            ([-10.25, 0.1, 0.0, 4.75, 0.0, 0.3], false),
        ];
        let mut windows = 0;
        for (cols, rows) in [
            (5, 7),
            (33, 17),
            (65, 65),
            (129, 31),
            (1, 9),
            (9, 1),
            (2, 50),
            (4, 3),
        ] {
            for &(geotransform, pixel_is_point) in &transforms {
                let layout = GridLayout {
                    cols,
                    rows,
                    geotransform,
                    pixel_is_point,
                    origin: [0, 0],
                };
                let z: Vec<f32> = (0..cols * rows).map(|i| (i % 13) as f32).collect();
                let grid = Points::Grid(GridPoints::new(layout, None, z));
                assert!(grid.whole_grid().is_some());
                let list = Points::List(grid.iter().collect());
                for tile_points in [1, 3, 4, 9, 25, 64, 100, 257, 1000, 5000] {
                    let by_windows = plan_of(&grid, tile_points);
                    let by_ids = list_plan(&grid, tile_points.max(3));
                    assert_eq!(
                        key(&by_windows),
                        key(&by_ids),
                        "{cols}×{rows} {geotransform:?}, {tile_points} points a tile"
                    );
                    assert_eq!(key(&plan_of(&list, tile_points)), key(&by_ids));
                    windows += by_windows.len();
                    assert!(by_windows
                        .iter()
                        .all(|t| matches!(t.points, TilePoints::Window { .. })));
                }
            }
        }
        assert!(windows > 1000, "{windows} tiles");
    }

    /// A rotated grid's plan is by its ids.
    #[test]
    fn a_rotated_grids_plan_is_by_ids() {
        use crate::points::GridPoints;
        let layout = GridLayout {
            cols: 20,
            rows: 30,
            geotransform: [0.0, 1.0, 0.25, 0.0, 0.5, -1.0],
            pixel_is_point: false,
            origin: [0, 0],
        };
        let grid = Points::Grid(GridPoints::new(layout, None, vec![1.0; 600]));
        let tiles = plan_of(&grid, 50);
        assert!(tiles.len() > 4);
        assert!(tiles
            .iter()
            .all(|t| matches!(t.points, TilePoints::List(_))));
    }

    /// A build from the vertices of coarse levels on (as a tile's) refines every level to
    /// its ε; on all the data it takes about the vertices of the whole build. (Points that
    /// moved out of a cavity into a triangle next to it once kept their errors off the heap.)
    #[test]
    fn a_part_from_forced_vertices_refines_to_epsilon() {
        let mut pts = Vec::new();
        for j in 0..200 {
            for i in 0..200 {
                let (x, y) = (i as f64, j as f64);
                let z = 30.0 * (x / 17.0).sin() * (y / 23.0).cos() + ((i * 7 + j * 3) % 5) as f64;
                pts.push([x, y, z]);
            }
        }
        let opts = BuildOptions {
            levels: "5,2,1,0.5".parse().unwrap(),
            ..Default::default()
        };
        let enough = |built: &[LevelInfo]| built.last().unwrap().vertices >= 300;
        let coarse_part = Part {
            stop: Some(&enough),
            ..Part::default()
        };
        let points = Points::List(pts.clone());
        let (coarse, _) =
            build_part(Cow::Borrowed(&points), Vec::new(), &opts, &coarse_part).unwrap();
        assert_eq!(coarse.levels.len(), 2);
        let forced: Vec<(u32, u32)> = coarse
            .point_first_level
            .iter()
            .enumerate()
            .filter_map(|(p, f)| f.map(|f| (p as u32, f)))
            .collect();
        let part = Part {
            record_figures: true,
            start: 2,
            forced: &forced,
            stop: None,
            weights: None,
            without_points: false,
        };
        let (p, _) = build_part(Cow::Borrowed(&points), Vec::new(), &opts, &part).unwrap();
        let whole = crate::build::build_owned(pts, &opts, &mut |_| {}).unwrap();
        for (l, w) in p.levels.iter().zip(&whole.levels[2..]) {
            assert!(l.max_error <= l.epsilon, "{l:?}");
            assert!(
                (l.vertices as f64) < 1.01 * w.vertices as f64,
                "{l:?} {w:?}"
            );
        }
    }
}
