//! Divide & conquer, the merge (paper §3): the pyramids of the tiles of a subdivision of the
//! data space, merged level by level from level 0 into the pyramid of all the data.
//!
//! # One level
//! Each tile brings CDT_i of its own points. A tile triangle is **kept** when its closed
//! circumcircle holds no possible vertex of the merged level that the tile lacks (a vertex of
//! another tile, or a repair vertex, below): it is Delaunay in the merged level as it is.
//! Only the tile triangles whose circumcircles reach out of their tile's rectangle (the
//! tile's *seam* triangles) and those around repair vertices are looked at. The triangles not
//! kept and the gaps between the tiles' hulls form the **seam region**, triangulated afresh:
//! the Delaunay triangulation of the region's vertices with the region's boundary (edges of
//! kept triangles) as constraints, of which the triangles outside the kept triangles are the
//! region's. Its data points are measured against it: the **seam repair** makes the worst
//! point of every region triangle above ε_i a vertex (of level i and, for nesting, of every
//! finer one), drops the tile triangles whose circumcircles hold it, and triangulates the
//! region again, until no data point is above ε_i (a breakline vertex's error weighted by
//! its line or river tolerance, as the builder weighs it). A round hands the next the dropped
//! tile triangles' tile neighbors, the data points it found in them and the region triangle
//! each was strictly inside: the next looks only at the triangles dropped since, and walks
//! its mesh only to the points whose triangle (by its vertices) it lacks.
//!
//! # Constraints
//! A tile holds the segments of L with both ends in it, and its CDT their constraints and
//! its own generalized ones. Dropping a tile triangle for a foreign vertex ignores
//! visibility, which only drops more. A segment of L with both ends possible vertices of
//! the level that no tile holds **joins** (its ends are in two tiles, or a seam repair took
//! one): the tile triangles it crosses are dropped, and the tiles' generalized edges it
//! meets are discarded (paper §3), with every tile triangle whose circumcircle meets them
//! (without the edge a point behind it may be seen from them; they are connected to the two
//! triangles at it). The seam region is triangulated with the joining segments and the
//! tiles' constraint edges inside it as constraints; a generalized edge that a vertex of the
//! region splits is discarded too. Once the level's vertices are settled, the runs of L not
//! in the level that cross seams are searched for **generalized constraints across seams**
//! with §2.2's search graph over the level's vertices near them; one that meets no
//! constraint of the level joins the region like a segment (its crossed triangles dropped),
//! and the rounds of seam repair go on with it. The level's radius and γ are the largest of
//! its tiles' (each tile generalizes with its own h).
//!
//! # Across levels
//! The work of a level is in proportion to what changes: a kept tile triangle carries a
//! merged record for as long as it stays kept; a tile triangle born at the level, or kept again,
//! opens one (or continues the region triangle of the level before with its vertices); a
//! region triangle continues the record with its vertices or opens one. Every record replaced
//! is linked to the triangles born at the level that overlap it: from the tile's own links
//! when all its tile children are kept, by exact overlap tests otherwise. A level's figures
//! come from the tiles' (their records' errors, see `RecordFigures`) less the triangles not
//! kept, plus the region's points as measured. A point's first level is the first level at
//! which the merge took it: as a vertex of a kept triangle or of the region, or by a seam
//! repair; it stays a vertex of every finer level (the region's vertices include those taken
//! before, and a vertex a tile lacks drops the triangles around it).

use cdp_cdt::{Cdt, Location, Point, TriangleId, VertexId};
use rayon::prelude::*;
use rustc_hash::{FxHashMap as HashMap, FxHashSet as HashSet};
use std::sync::atomic::{AtomicUsize, Ordering};

use crate::build::profile::Profile;
use crate::build::records::{canonical, RecordFigures};
use crate::build::{BuildError, ErrorWeights, GridLayout, Progress};
use crate::compact::{LevelIndex, Marks};
use crate::geom::{
    bbox, bounds, convex_hull, in_closed_triangle, interpolate, overlap, point_in_box,
    segment_crosses_triangle, segments_cross, TriangleGrid,
};
use crate::grid::{CellGrid, Layout, PointCells};
use crate::merged::{MergedPyramid, Parts};
use crate::model::{
    Bounds, ConstraintEdge, EdgeKind, LevelInfo, Link, Meta, Pyramid, Segment, Triangle,
};
use crate::points::Points;
use crate::tile_points::TilePoints;
use cdp_cdt::predicates::{orient, Orientation};

/// No point, no level, no record.
const NONE: u32 = u32::MAX;

/// The seam region's data points are measured on the rayon pool in chunks of this many.
const CHUNK: usize = 1024;

/// The seam region's data points are measured this many at a time (a multiple of
/// [`CHUNK`]), and the points of this many dropped triangles are found at a time.
const MEASURE_BATCH: usize = 64 * CHUNK;
const FOUND_BATCH: usize = 4096;

/// The pyramid of one tile of a tiled build, over the tile's own points (the output of
/// [`crate::tiled::TiledBuild::tile`], the input of its merge; serializable, to go through a
/// file).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TilePyramid {
    /// The [`crate::tiled::TiledBuild::key`] of the build it is a tile of.
    pub(crate) key: u64,
    /// Tile point `i` is data point `ids.get(i)`.
    pub(crate) ids: TilePoints,
    /// The part of the data space the tile holds: `[x0, y0, x1, y1]`, half-open
    /// (`x0 <= x < x1`, `y0 <= y < y1`), infinite on the outer sides.
    pub(crate) rect: [f64; 4],
    /// Without its points (they are the data points of `ids`) and their first levels (a
    /// vertex list instead: most points are no vertex).
    pub(crate) pyramid: Pyramid,
    pub(crate) figures: RecordFigures,
    /// The tile's vertices (tile point ids) by first level, then id: those of level `l` are
    /// `vertices[level_start[l]..level_start[l + 1]]`.
    vertices: Vec<u32>,
    level_start: Vec<u32>,
}

impl TilePyramid {
    /// The pyramid of a tile over its points `ids` (its levels those of the whole build),
    /// holding its points' first levels as a vertex list.
    pub(crate) fn new(
        key: u64,
        mut ids: TilePoints,
        rect: [f64; 4],
        mut pyramid: Pyramid,
        mut figures: RecordFigures,
    ) -> Self {
        let first = std::mem::take(&mut pyramid.point_first_level);
        pyramid.points = Vec::new();
        // The builder's vectors grew by doubling (and its ids list may hold a window's
        // reserve): kept until the merge, only their lengths are held.
        pyramid.triangles.shrink_to_fit();
        pyramid.links.shrink_to_fit();
        pyramid.edges.shrink_to_fit();
        for e in &mut pyramid.edges {
            e.path.shrink_to_fit();
            e.line_ids.shrink_to_fit();
        }
        pyramid.segments.shrink_to_fit();
        figures.of.shrink_to_fit();
        for t in &mut figures.top {
            t.shrink_to_fit();
        }
        if let TilePoints::List(v) = &mut ids {
            v.shrink_to_fit();
        }
        let levels = pyramid.levels.len();
        let mut vertices: Vec<u32> = (0..first.len() as u32)
            .filter(|&i| first[i as usize].is_some())
            .collect();
        vertices.sort_by_key(|&i| (first[i as usize], i));
        let mut level_start = vec![0u32; levels + 1];
        for &i in &vertices {
            level_start[first[i as usize].unwrap_or(0) as usize + 1] += 1;
        }
        for l in 0..levels {
            level_start[l + 1] += level_start[l];
        }
        TilePyramid {
            key,
            ids,
            rect,
            pyramid,
            figures,
            vertices,
            level_start,
        }
    }

    /// The [`crate::tiled::TiledBuild::key`] of the build it is a tile of.
    pub fn key(&self) -> u64 {
        self.key
    }

    /// The bytes its vectors hold (their capacities), for the build's profile.
    pub(crate) fn heap_bytes(&self) -> usize {
        fn of<T>(v: &[T], capacity: usize) -> usize {
            debug_assert!(capacity >= v.len());
            capacity * std::mem::size_of::<T>()
        }
        let p = &self.pyramid;
        let ids = match &self.ids {
            TilePoints::List(v) => of(v, v.capacity()),
            TilePoints::Window { .. } => 0,
        };
        let edges: usize = p
            .edges
            .iter()
            .map(|e| of(&e.path, e.path.capacity()) + of(&e.line_ids, e.line_ids.capacity()))
            .sum();
        let top: usize = self.figures.top.iter().map(|t| of(t, t.capacity())).sum();
        ids + of(&p.triangles, p.triangles.capacity())
            + of(&p.links, p.links.capacity())
            + of(&p.edges, p.edges.capacity())
            + edges
            + of(&p.segments, p.segments.capacity())
            + of(&p.levels, p.levels.capacity())
            + of(&self.figures.of, self.figures.of.capacity())
            + top
            + of(&self.vertices, self.vertices.capacity())
            + of(&self.level_start, self.level_start.capacity())
    }
}

/// Merges the `tiles` of `points` (x, y, z) level by level, from the level after the
/// `coarse` ones on, into one pyramid with tolerances `eps` (the tiles' levels).
/// The coarse levels' vertices are `coarse_vertices` (point, first level; ascending), not
/// the coarse pyramid's point levels; `grid` is the build's grid, if the points start with
/// its nodes.
///
/// # Errors
/// [`BuildError::Degenerate`] if a seam region cannot be triangulated (it always can for
/// valid tiles).
#[allow(clippy::too_many_arguments)]
pub(crate) fn merge(
    points: Points,
    segments: Vec<Segment>,
    weights: ErrorWeights,
    tiles: Vec<TilePyramid>,
    coarse: Pyramid,
    coarse_vertices: &[(u32, u32)],
    grid: Option<GridLayout>,
    eps: &[f64],
    bounds_of_data: Bounds,
    meta: Meta,
    progress: &mut dyn FnMut(&Progress),
) -> Result<MergedPyramid, BuildError> {
    let profile = Profile::from_env();
    let mut m = profile.time(
        || "merge: init".into(),
        || {
            Merger::new(
                points,
                segments,
                weights,
                tiles,
                &coarse,
                coarse_vertices,
                grid,
                &bounds_of_data,
            )
        },
    );
    let mut levels = coarse.levels;
    for (i, &e) in eps.iter().enumerate().skip(levels.len()) {
        progress(&Progress::Merging {
            level: i,
            levels: eps.len(),
        });
        let info = profile.time(|| format!("merge level {i}"), || m.level(i as u32, e))?;
        progress(&Progress::level_done(i, &info));
        levels.push(info);
    }
    let last = eps.len() as u32 - 1;
    // What the pyramid takes of the merger (its points as the merger holds them, the first
    // levels of its vertices); the rest of it, the tiles and the coarse levels go.
    let points = std::mem::replace(&mut m.points, Points::List(Vec::new()));
    let first = LevelIndex::new(points.len(), eps.len(), std::mem::take(&mut m.takes));
    let mut triangles = std::mem::take(&mut m.records);
    for t in &mut triangles {
        if t.last_level == NONE {
            t.last_level = last;
        }
    }
    // In any order, some more than once: the storage order sorts them and drops the repeats.
    let links = std::mem::take(&mut m.links);
    let mut edges = std::mem::take(&mut m.edges);
    for e in &mut edges {
        if e.last_level == NONE {
            e.last_level = last;
        }
    }
    let segments = std::mem::take(&mut m.segments);
    drop(m);
    drop((coarse.triangles, coarse.links, coarse.edges));
    profile.time(
        || "merge: freed memory released".into(),
        crate::allocator::release_freed,
    );
    let parts = Parts {
        levels,
        bounds: bounds_of_data,
        meta,
        triangles,
        edges,
        links,
        segments,
    };
    Ok(profile.time(
        || "order".into(),
        || MergedPyramid::new(points, first, parts).into_storage_order(),
    ))
}

/// A tile's records over data point ids, with what the merge asks of them.
struct Tile {
    /// Without its point ids and vertex list (the merge holds them by data point).
    src: TilePyramid,
    /// The number of its points.
    points: usize,
    /// Per record: its vertices (data point ids).
    tris: Vec<[u32; 3]>,
    /// Per level: the records born there, and those whose last level it is.
    born: Vec<Vec<u32>>,
    ended: Vec<Vec<u32>>,
    /// The records whose circumcircle may reach out of the tile, with a box of it (`None`:
    /// too flat to bound, never kept).
    seam: Vec<(u32, Option<[f64; 4]>)>,
    /// All records by box, to find the one across an edge.
    finder: TriangleGrid,
    /// The points on the tile's hull, collinear ones included, counter-clockwise.
    hull: Vec<u32>,
    /// The tile's points by first level: those of level `l` are `by_first[start[l]..start[l + 1]]`.
    by_first: Vec<u32>,
    start: Vec<usize>,
    /// Per record: its merged record while it is kept, `NONE` otherwise.
    merged: Vec<u32>,
    /// Per record: whether it is dropped at the level being merged.
    dropped: Vec<bool>,
    /// The tile's constraint edges over data point ids, with their lifetimes.
    edges: Vec<ConstraintEdge>,
}

impl Tile {
    fn new(mut src: TilePyramid, xy: &Points, levels: usize) -> Self {
        let ids = std::mem::replace(&mut src.ids, TilePoints::List(Vec::new()));
        let p = &src.pyramid;
        let tris: Vec<[u32; 3]> = p
            .triangles
            .iter()
            .map(|t| t.v.map(|v| ids.get(v as usize)))
            .collect();
        let (mut born, mut ended) = (vec![Vec::new(); levels], vec![Vec::new(); levels]);
        let mut seam = Vec::new();
        for (r, t) in p.triangles.iter().enumerate() {
            born[t.first_level as usize].push(r as u32);
            ended[t.last_level as usize].push(r as u32);
            let disc = circle_box(tris[r].map(|v| xy.xy(v)));
            if !disc.is_some_and(|d| strictly_inside(d, src.rect)) {
                seam.push((r as u32, disc));
            }
        }
        let finder = TriangleGrid::new(|v| xy.xy(v), &tris);
        let by_first = std::mem::take(&mut src.vertices)
            .into_iter()
            .map(|i| ids.get(i as usize))
            .collect();
        let start = std::mem::take(&mut src.level_start)
            .into_iter()
            .map(|s| s as usize)
            .collect();
        let n = tris.len();
        let global = |v: u32| ids.get(v as usize);
        let edges = std::mem::take(&mut src.pyramid.edges)
            .into_iter()
            .map(|e| ConstraintEdge {
                a: global(e.a),
                b: global(e.b),
                path: e.path.iter().map(|&v| global(v)).collect(),
                ..e
            })
            .collect();
        Tile {
            src,
            points: ids.len(),
            hull: hull_boundary(&ids, xy),
            tris,
            born,
            ended,
            seam,
            finder,
            by_first,
            start,
            merged: vec![NONE; n],
            dropped: vec![false; n],
            edges,
        }
    }

    fn alive(&self, r: u32, l: u32) -> bool {
        let t = &self.src.pyramid.triangles[r as usize];
        t.first_level <= l && l <= t.last_level
    }

    /// The record alive at `l` with the directed edge `a -> b`, found near its middle.
    fn with_edge(&self, a: u32, b: u32, l: u32, xy: &Points) -> Option<u32> {
        let (p, q) = (xy.xy(a), xy.xy(b));
        let mid = Point::new(0.5 * (p.x + q.x), 0.5 * (p.y + q.y));
        self.finder.candidates(mid).iter().copied().find(|&r| {
            let v = self.tris[r as usize];
            self.alive(r, l) && (0..3).any(|j| v[j] == a && v[(j + 1) % 3] == b)
        })
    }

    /// The points of the tile that are vertices of its level `l` and not of `l - 1`.
    fn new_vertices(&self, l: u32) -> &[u32] {
        &self.by_first[self.start[l as usize]..self.start[l as usize + 1]]
    }
}

/// The points of `ids` on their convex hull's boundary, collinear ones included, in
/// counter-clockwise order (exact tests).
fn hull_boundary(ids: &TilePoints, xy: &Points) -> Vec<u32> {
    let pts: Vec<Point> = ids.iter().map(|p| xy.xy(p)).collect();
    let corners = convex_hull(&pts);
    let mut out = Vec::new();
    for i in 0..corners.len() {
        let (a, b) = (
            pts[corners[i] as usize],
            pts[corners[(i + 1) % corners.len()] as usize],
        );
        let b_box = bbox([a, b, a]);
        let mut on: Vec<(f64, u32)> = (0..pts.len())
            .filter(|&k| {
                let q = pts[k];
                k as u32 != corners[(i + 1) % corners.len()]
                    && q.x >= b_box[0]
                    && q.x <= b_box[2]
                    && q.y >= b_box[1]
                    && q.y <= b_box[3]
                    && orient(a, b, q) == Orientation::Collinear
            })
            .map(|k| ((pts[k].x - a.x).abs() + (pts[k].y - a.y).abs(), ids.get(k)))
            .collect();
        on.sort_by(|x, y| x.0.total_cmp(&y.0));
        out.extend(on.into_iter().map(|(_, p)| p));
    }
    out
}

/// Records alive at the level before that a level may end, by their vertices: the record,
/// and its tile and tile record when its tile ended it.
type Ending = HashMap<[u32; 3], (u32, Option<(u32, u32)>)>;

/// A constraint edge by what it is: its ends (smaller first), kind, lines and path (from the
/// smaller end).
type EdgeKey = (u32, u32, EdgeKind, Vec<i64>, Vec<u32>);

fn edge_key(e: &ConstraintEdge) -> EdgeKey {
    let mut path = e.path.clone();
    if e.a > e.b {
        path.reverse();
    }
    (e.a.min(e.b), e.a.max(e.b), e.kind, e.line_ids.clone(), path)
}

/// An undirected edge: its ends, smaller first.
fn undirected(a: u32, b: u32) -> (u32, u32) {
    (a.min(b), a.max(b))
}

/// The state of a merge.
struct Merger {
    points: Points,
    tiles: Vec<Tile>,
    /// Per data point: its first level in its tile (`NONE`: never); its tile is the one
    /// whose rectangle holds it ([`Merger::tile_of`]). Indexed over the tiles' vertices.
    tile_first: LevelIndex,
    /// Per data point: whether the merge took it (a vertex of the level being merged and of
    /// every finer one: the levels are merged in order); the points taken, with the level
    /// they were taken at (their first level), in the order taken.
    taken: Marks,
    takes: Vec<(u32, u32)>,
    /// The repair vertices so far, and the tile vertices not taken yet.
    repairs: Vec<u32>,
    pending: Vec<u32>,
    /// All data points, by position (a grid's nodes by the grid itself), and their bounding
    /// box.
    grid: PointCells,
    data_box: [f64; 4],
    /// A mark per data point (cleared by [`Merger::unmark`]).
    marks: Marks,
    /// The merged records and links.
    records: Vec<Triangle>,
    links: Vec<Link>,
    /// The region triangles of the level before, by their vertices.
    region_before: HashMap<[u32; 3], u32>,
    /// The tile records dropped at the level before: (tile, record).
    dropped_before: Vec<(u32, u32)>,
    /// The breakline segments L and the error weights of the data points.
    segments: Vec<Segment>,
    weights: ErrorWeights,
    /// The merged constraint edge records, and those alive at the level before by what
    /// they are.
    edges: Vec<ConstraintEdge>,
    open_edges: HashMap<EdgeKey, u32>,
    /// At the level being merged: the tiles' constraint edges alive there (tile, edge) by
    /// their ends, the tiles' generalized edges discarded (they cross a joining segment or
    /// are not one edge of the seam region), and the segments of L that join what the
    /// tiles lack (ends in two tiles, or an end a seam repair took), each once.
    tile_edges: HashMap<(u32, u32), (u32, u32)>,
    discarded: HashSet<(u32, u32)>,
    joins: Vec<u32>,
    joined: Vec<bool>,
    /// The generalized constraints found across seams at the level being merged.
    seam_generalized: Vec<ConstraintEdge>,
}

/// A tile's seam triangles alive at a level: (tile, record), with the boxes of their
/// circumcircles, and those too flat to bound.
#[derive(Default)]
struct SeamOfTile {
    seam: Vec<(u32, u32)>,
    boxes: Vec<[f64; 4]>,
    flat: Vec<(u32, u32)>,
}

/// The seam triangles alive at a level: (tile, record), and a grid of their circumcircles'
/// boxes.
struct Seam {
    triangles: Vec<(u32, u32)>,
    grid: Option<CellGrid>,
}

/// One round of a level: the seam region's triangulation and the data points in it.
struct Round {
    /// The seam region's mesh; local vertex `i` is data point `global[i]`.
    cdt: Cdt,
    global: Vec<u32>,
    /// Per local triangle slot: whether it lies in a kept part (not the region's).
    outside: Vec<bool>,
    /// The number of data points of the region (in the closed tile triangles not kept, each
    /// once), their largest error in the region (0 for a vertex), and the level's sum of
    /// squared errors: the tiles' (in tile order), then per point of the region (in its
    /// order) its square in the region less its square in its tile (0 for a tile vertex).
    measured: usize,
    max_error: f64,
    sum_sq: f64,
    /// The worst data point of each region triangle above ε (its error weighted), by point id.
    over: Vec<u32>,
    /// The tiles' generalized edges in the region that are not one edge of its mesh (a
    /// vertex lies on them): to be discarded.
    split: Vec<(u32, u32)>,
}

/// What one round of a level hands the next (the list of dropped tile triangles only grows
/// within a level, and so does the list of the region's data points, in its order): the tile
/// neighbors of each dropped tile triangle (across its edges, at the level), the data points
/// of the region, each once, by the first dropped triangle found to hold it (those of
/// dropped triangle `j` are `found[found_start[j]..found_start[j + 1]]`), and per data point
/// of the region the region triangle it was strictly inside, if it was (its slot in the
/// round's mesh, and per slot the triangle's vertices, canonical: 4 bytes a point, not 12).
/// A point still strictly inside a triangle of the same vertices is there in the next
/// round's mesh too, and needs no walk.
#[derive(Default)]
struct Known {
    neighbors: Vec<[Option<u32>; 3]>,
    found: Vec<u32>,
    found_start: Vec<u32>,
    within: Vec<u32>,
    triangles: Vec<[u32; 3]>,
}

impl Merger {
    /// The merge of the tiles `src`, from the `coarse` levels of all the data on (their
    /// vertices `coarse_vertices`); `grid`: the build's grid, if any.
    #[allow(clippy::too_many_arguments)]
    fn new(
        points: Points,
        segments: Vec<Segment>,
        weights: ErrorWeights,
        src: Vec<TilePyramid>,
        coarse: &Pyramid,
        coarse_vertices: &[(u32, u32)],
        grid: Option<GridLayout>,
        bounds: &Bounds,
    ) -> Self {
        let n = points.len();
        let xy = points;
        let levels = src.first().map_or(0, |t| t.pyramid.levels.len());
        let tiles: Vec<Tile> = src
            .into_par_iter()
            .map(|t| Tile::new(t, &xy, levels))
            .collect();
        let all_levels = levels.max(coarse.levels.len());
        let tile_vertices: Vec<(u32, u32)> = tiles
            .iter()
            .flat_map(|tile| {
                (0..levels as u32)
                    .flat_map(move |l| tile.new_vertices(l).iter().map(move |&p| (p, l)))
            })
            .collect();
        let tile_first = LevelIndex::new(n, all_levels, tile_vertices);
        // The corners of the data's hull are corners of their tiles' hulls.
        let on_tile_hulls: Vec<u32> = tiles.iter().flat_map(|t| t.hull.iter().copied()).collect();
        let hull: Vec<u32> =
            convex_hull(&on_tile_hulls.iter().map(|&p| xy.xy(p)).collect::<Vec<_>>())
                .into_iter()
                .map(|i| on_tile_hulls[i as usize])
                .collect();
        let mut m = Merger {
            grid: point_grid(&xy, grid),
            data_box: [bounds.min_x, bounds.min_y, bounds.max_x, bounds.max_y],
            points: xy,
            tiles,
            tile_first,
            taken: Marks::new(n),
            takes: Vec::new(),
            repairs: Vec::new(),
            pending: Vec::new(),
            marks: Marks::new(n),
            records: Vec::new(),
            links: Vec::new(),
            region_before: HashMap::default(),
            dropped_before: Vec::new(),
            joined: vec![false; segments.len()],
            segments,
            weights,
            edges: Vec::new(),
            open_edges: HashMap::default(),
            tile_edges: HashMap::default(),
            discarded: HashSet::default(),
            joins: Vec::new(),
            seam_generalized: Vec::new(),
        };
        // The corners of the data's hull are vertices of every level (they are their tiles'
        // too): the levels tile the hull of all the data even where the seam region reaches it.
        for p in hull {
            m.take(p, 0);
        }
        // The coarse levels: their vertices taken, their records and links, the triangles of
        // the last of them as the region of the level before the first merged one.
        let Some(last) = (coarse.levels.len() as u32).checked_sub(1) else {
            return m;
        };
        for &(p, f) in coarse_vertices {
            m.take(p, f);
        }
        for (r, t) in coarse.triangles.iter().enumerate() {
            let mut t = *t;
            if t.last_level == last {
                t.last_level = NONE;
                m.region_before.insert(canonical(t.v), r as u32);
            }
            m.records.push(t);
        }
        m.links.extend_from_slice(&coarse.links);
        for e in &coarse.edges {
            let mut e = e.clone();
            if e.last_level == last {
                e.last_level = NONE;
                m.open_edges.insert(edge_key(&e), m.edges.len() as u32);
            }
            m.edges.push(e);
        }
        // Tile vertices from before the first merged level not taken (the corners of the
        // tiles' hulls) wait for a kept triangle or the seam region.
        let taken = &m.taken;
        m.pending = m
            .tile_first
            .members()
            .filter(|&(p, f)| f <= last && !taken.is_marked(p))
            .map(|(p, _)| p)
            .collect();
        m
    }

    /// Whether data point `p` may be a vertex of merged level `l`: a vertex of its tile's
    /// level or taken already.
    fn candidate(&self, p: u32, l: u32) -> bool {
        self.tile_first.get(p) <= l || self.taken.is_marked(p)
    }

    /// Whether data point `p` may be a vertex of merged level `l` that tile `k` lacks at `l`.
    fn foreign(&self, p: u32, k: u32, l: u32) -> bool {
        self.candidate(p, l)
            && !(self.tile_first.get(p) <= l
                && holds(self.tiles[k as usize].src.rect, self.points.xy(p)))
    }

    /// The tile that holds data point `p`: the one whose rectangle holds it (the plan's
    /// tiles are those of their rectangles' points).
    fn tile_of(&self, p: u32) -> u32 {
        let q = self.points.xy(p);
        self.tiles
            .iter()
            .position(|t| holds(t.src.rect, q))
            .expect("the tiles' rectangles cover the plane") as u32
    }

    /// Makes data point `p` a vertex from level `l` on, unless it is one already.
    fn take(&mut self, p: u32, l: u32) {
        if self.taken.mark(p) {
            self.takes.push((p, l));
        }
    }

    /// Unmarks every data point.
    fn unmark(&mut self) {
        self.marks.clear();
    }

    fn corners(&self, v: [u32; 3]) -> [Point; 3] {
        v.map(|p| self.points.xy(p))
    }

    fn with_z(&self, v: [u32; 3]) -> [[f64; 3]; 3] {
        v.map(|p| {
            let q = self.points.xy(p);
            [q.x, q.y, self.points.z(p)]
        })
    }

    /// Drops record `r` of tile `k` at the level being merged.
    fn drop_record(&mut self, dropped: &mut Vec<(u32, u32)>, k: u32, r: u32) {
        let flag = &mut self.tiles[k as usize].dropped[r as usize];
        if !std::mem::replace(flag, true) {
            dropped.push((k, r));
        }
    }

    /// Merges level `l` (tolerance `eps`) and returns its figures.
    fn level(&mut self, l: u32, eps: f64) -> Result<LevelInfo, BuildError> {
        // The flags say which tile triangles are dropped at this level; the list of the
        // level before stays for its records.
        for &(k, r) in &self.dropped_before {
            self.tiles[k as usize].dropped[r as usize] = false;
        }
        let mut dropped: Vec<(u32, u32)> = Vec::new();
        // The seam triangles alive at the level (those too flat to bound are dropped), and a
        // grid of the boxes of their circumcircles.
        // Tile by tile on the rayon pool, the tiles' lists joined in tile order. The boxes are
        // clipped to the data's: every point asked about lies in it, and one sliver's circle
        // would otherwise stretch the grid until one cell held the seam.
        let data_box = self.data_box;
        let per_tile: Vec<SeamOfTile> = self
            .tiles
            .par_iter()
            .enumerate()
            .map(|(k, tile)| {
                let mut of = SeamOfTile::default();
                for &(r, disc) in &tile.seam {
                    if tile.alive(r, l) {
                        match disc {
                            Some(disc) => {
                                of.seam.push((k as u32, r));
                                of.boxes.push(clip(disc, data_box));
                            }
                            None => of.flat.push((k as u32, r)),
                        }
                    }
                }
                of
            })
            .collect();
        let mut seam: Vec<(u32, u32)> = Vec::new();
        let mut seam_boxes: Vec<[f64; 4]> = Vec::new();
        let mut flat: Vec<(u32, u32)> = Vec::new();
        for of in per_tile {
            seam.extend(of.seam);
            seam_boxes.extend(of.boxes);
            flat.extend(of.flat);
        }
        for (k, r) in flat {
            self.drop_record(&mut dropped, k, r);
        }
        let seam_grid = (!seam_boxes.is_empty()).then(|| box_grid(&seam_boxes));
        // A seam triangle with a possible vertex of the level that its tile lacks in its
        // closed circumcircle is dropped: each possible vertex meets the seam triangles of
        // its cell of the grid. They are dropped in the order of their first such vertex
        // (by its place in the list of possible vertices, then by seam triangle), which a
        // triangle keeps as the least place found; a place after it is not tested.
        if let Some(grid) = &seam_grid {
            let possible: Vec<&[u32]> = self
                .tiles
                .iter()
                .map(|t| &t.by_first[..t.start[l as usize + 1]])
                .chain([self.repairs.as_slice()])
                .collect();
            let starts: Vec<usize> = possible
                .iter()
                .scan(0, |start, ps| {
                    let s = *start;
                    *start += ps.len();
                    Some(s)
                })
                .collect();
            let first_hit: Vec<AtomicUsize> = (0..seam.len())
                .map(|_| AtomicUsize::new(usize::MAX))
                .collect();
            let (this, seam, seam_boxes) = (&*self, &seam, &seam_boxes);
            possible
                .par_iter()
                .zip(&starts)
                .flat_map_iter(|(ps, &start)| {
                    ps.iter().enumerate().map(move |(j, &p)| (start + j, p))
                })
                .for_each(|(place, p)| {
                    let q = this.points.xy(p);
                    for &i in grid.at(q.x, q.y) {
                        let hit = &first_hit[i as usize];
                        if hit.load(Ordering::Relaxed) < place {
                            continue;
                        }
                        let (k, r) = seam[i as usize];
                        if point_in_box(q, seam_boxes[i as usize])
                            && this.foreign(p, k, l)
                            && in_closed_circle(
                                this.corners(this.tiles[k as usize].tris[r as usize]),
                                q,
                            )
                        {
                            hit.fetch_min(place, Ordering::Relaxed);
                        }
                    }
                });
            let mut hits: Vec<(usize, u32)> = first_hit
                .iter()
                .enumerate()
                .filter_map(|(i, h)| {
                    let h = h.load(Ordering::Relaxed);
                    (h != usize::MAX).then_some((h, i as u32))
                })
                .collect();
            hits.sort_unstable();
            for (_, i) in hits {
                let (k, r) = seam[i as usize];
                self.drop_record(&mut dropped, k, r);
            }
        }
        self.weights.update(l as usize);
        self.tile_constraints(l);
        self.join(l, &mut dropped);
        let repairs: Vec<u32> = self
            .repairs
            .iter()
            .copied()
            .filter(|&r| self.tile_first.get(r) > l)
            .collect();
        for r in repairs {
            self.drop_around(&mut dropped, &seam, seam_grid.as_ref(), r, l);
        }
        let seam = Seam {
            triangles: seam,
            grid: seam_grid,
        };
        let profile = Profile::from_env();
        profile.note(|| format!("  seam found ({})", crate::build::profile::memory()));
        let mut round = self.rounds(l, eps, &mut dropped, &seam)?;
        self.take_kept_vertices(l, &dropped);
        let (mut radius, mut gamma) = (0.0f64, 0.0f64);
        for tile in &self.tiles {
            let t = &tile.src.pyramid.levels[l as usize];
            radius = radius.max(t.radius);
            gamma = gamma.max(t.gamma);
        }
        if self.generalize_across(l, radius, gamma, &mut dropped)? {
            round = self.rounds(l, eps, &mut dropped, &seam)?;
            self.take_kept_vertices(l, &dropped);
        }
        // What the rounds freed (their meshes, their batches of points found, much of it in
        // the rayon threads' arenas) goes back before the level's records grow.
        profile.time(
            || "  rounds' freed memory released".into(),
            crate::allocator::release_freed,
        );
        let mut info = self.figures(l, eps, dropped.len(), &round);
        (info.real_constraints, info.generalized_constraints) = self.edges_of_level(l);
        (info.radius, info.gamma) = (radius, gamma);
        profile.time(
            || "  records of the level".into(),
            || self.records_of_level(l, &dropped, &round),
        );
        self.dropped_before = dropped;
        Ok(info)
    }

    /// Rounds of the seam region and its repair at level `l`, until no data point of the
    /// region is above ε (weighted); returns the last.
    fn rounds(
        &mut self,
        l: u32,
        eps: f64,
        dropped: &mut Vec<(u32, u32)>,
        seam: &Seam,
    ) -> Result<Round, BuildError> {
        let profile = Profile::from_env();
        let mut known = Known::default();
        let round = loop {
            let round = self.round(l, eps, dropped, &mut known)?;
            profile.note(|| {
                format!(
                    "  round: {} tile triangles dropped, region {} vertices, {} points measured, {} over ε ({})",
                    dropped.len(),
                    round.global.len(),
                    round.measured,
                    round.over.len(),
                    crate::build::profile::memory()
                )
            });
            if !round.split.is_empty() {
                for &key in &round.split {
                    let before = self.seam_generalized.len();
                    self.seam_generalized
                        .retain(|e| undirected(e.a, e.b) != key);
                    if self.seam_generalized.len() == before {
                        self.discard(key, l, dropped);
                    }
                }
                continue;
            }
            if round.over.is_empty() {
                break round;
            }
            for &p in &round.over {
                self.take(p, l);
                self.repairs.push(p);
                if self.tile_first.get(p) > l {
                    self.drop_around(dropped, &seam.triangles, seam.grid.as_ref(), p, l);
                }
            }
            // A repair vertex may complete segments of L.
            self.join(l, dropped);
        };
        Ok(round)
    }

    /// The tiles' constraint edges alive at level `l`; nothing discarded or joined yet.
    fn tile_constraints(&mut self, l: u32) {
        self.tile_edges.clear();
        self.discarded.clear();
        self.joins.clear();
        self.joined.fill(false);
        self.seam_generalized.clear();
        for (k, tile) in self.tiles.iter().enumerate() {
            for (i, e) in tile.edges.iter().enumerate() {
                if e.first_level <= l && l <= e.last_level {
                    self.tile_edges
                        .insert(undirected(e.a, e.b), (k as u32, i as u32));
                }
            }
        }
    }

    /// The segments of L with both ends possible vertices of level `l` that no tile holds as
    /// a constraint (their ends are in two tiles, or a seam repair took one): each joins the
    /// level, the tile triangles it crosses are dropped, and the tiles' generalized edges
    /// it meets are discarded (paper §3: the joining real constraints go into both sides,
    /// generalized ones that cross them go).
    fn join(&mut self, l: u32, dropped: &mut Vec<(u32, u32)>) {
        let mut new: Vec<u32> = Vec::new();
        for (i, s) in self.segments.iter().enumerate() {
            if self.joined[i] || !(self.candidate(s.a, l) && self.candidate(s.b, l)) {
                continue;
            }
            let held = self
                .tile_edges
                .get(&undirected(s.a, s.b))
                .is_some_and(|&(k, e)| {
                    self.tiles[k as usize].edges[e as usize].kind == EdgeKind::Real
                });
            if !held {
                new.push(i as u32);
            }
        }
        for i in new {
            self.joined[i as usize] = true;
            self.joins.push(i);
            let s = self.segments[i as usize];
            let (p, q) = (self.points.xy(s.a), self.points.xy(s.b));
            self.drop_crossed(l, s.a, s.b, dropped);
            self.seam_generalized
                .retain(|e| !segments_cross(p, q, self.points.xy(e.a), self.points.xy(e.b)));
            let mut crossing: Vec<(u32, u32)> = self
                .tile_edges
                .iter()
                .filter(|(key, &(k, e))| {
                    let e = &self.tiles[k as usize].edges[e as usize];
                    e.kind == EdgeKind::Generalized
                        && !self.discarded.contains(key)
                        && segments_cross(p, q, self.points.xy(e.a), self.points.xy(e.b))
                })
                .map(|(&key, _)| key)
                .collect();
            crossing.sort_unstable();
            for key in crossing {
                self.discard(key, l, dropped);
            }
        }
    }

    /// Drops the tile triangles alive at `l` whose interiors the segment between points `a`
    /// and `b` crosses.
    fn drop_crossed(&mut self, l: u32, a: u32, b: u32, dropped: &mut Vec<(u32, u32)>) {
        let (p, q) = (self.points.xy(a), self.points.xy(b));
        let b = bbox([p, q, p]);
        let mut hits: Vec<(u32, u32)> = Vec::new();
        for (k, tile) in self.tiles.iter().enumerate() {
            let r = tile.src.rect;
            if b[2] < r[0] || b[0] > r[2] || b[3] < r[1] || b[1] > r[3] {
                continue;
            }
            for t in tile.finder.candidates_in_box(b) {
                if tile.alive(t, l)
                    && segment_crosses_triangle(self.corners(tile.tris[t as usize]), p, q)
                {
                    hits.push((k as u32, t));
                }
            }
        }
        for (k, t) in hits {
            self.drop_record(dropped, k, t);
        }
    }

    /// Generalization across seams (paper §3, with §2.2's search): the runs of segments of L
    /// not in level `l` whose ends lie in two tiles (or that pass through another) are
    /// searched for generalized constraints over the level's vertices near them (U(·) of
    /// `radius`, γ = `gamma`); one found with its ends and path not all in one tile and
    /// meeting no constraint of the level becomes a constraint of the seam region, the tile
    /// triangles it crosses dropped. Returns whether it found any.
    fn generalize_across(
        &mut self,
        l: u32,
        radius: f64,
        gamma: f64,
        dropped: &mut Vec<(u32, u32)>,
    ) -> Result<bool, BuildError> {
        if gamma <= 0.0 || self.segments.is_empty() {
            return Ok(false);
        }
        let taken = &self.taken;
        let in_level = |p: u32| taken.is_marked(p);
        // The runs of consecutive segments of one line not in the level.
        let mut runs: Vec<Vec<Segment>> = Vec::new();
        let mut prev: Option<Segment> = None;
        for &s in &self.segments {
            if in_level(s.a) && in_level(s.b) {
                prev = None;
                continue;
            }
            match (prev, runs.last_mut()) {
                (Some(p), Some(run)) if p.line_id == s.line_id && p.b == s.a => run.push(s),
                _ => runs.push(vec![s]),
            }
            prev = Some(s);
        }
        runs.retain(|run| {
            let k = self.tile_of(run[0].a);
            run.iter()
                .any(|s| self.tile_of(s.a) != k || self.tile_of(s.b) != k)
        });
        if runs.is_empty() {
            return Ok(false);
        }
        // The level's vertices near them, triangulated (the search asks the mesh for the
        // vertices within the radius of a point).
        let reach = 2.0 * (radius + gamma);
        let mut near: Vec<u32> = Vec::new();
        let mut open: Vec<Segment> = Vec::new();
        for run in &runs {
            let b = bounds(run.iter().flat_map(|s| {
                [s.a, s.b].map(|p| {
                    let q = self.points.xy(p);
                    [q.x, q.y, q.x, q.y]
                })
            }));
            let b = [b[0] - reach, b[1] - reach, b[2] + reach, b[3] + reach];
            near.extend(self.grid.in_box(b).filter(|&p| in_level(p)));
            open.extend_from_slice(run);
        }
        near.sort_unstable();
        near.dedup();
        // The search runs on a mesh of those points and the runs' ends alone, numbered in the
        // order of their data point ids (so that every tie the search breaks by id goes the
        // same way), and its findings are mapped back.
        let mut ids: Vec<u32> = near.clone();
        ids.extend(open.iter().flat_map(|s| [s.a, s.b]));
        ids.sort_unstable();
        ids.dedup();
        let local = |p: u32| ids.binary_search(&p).expect("a point of the search") as u32;
        let mut mesh = Cdt::with_points(
            ids.iter().map(|&p| self.points.xy(p)).collect(),
            ids.iter().map(|&p| self.points.z(p)).collect(),
        )
        .map_err(|e| BuildError::Degenerate(e.to_string()))?;
        let near: Vec<u32> = near.iter().map(|&p| local(p)).collect();
        if mesh.insert_bulk(&near).is_err() {
            // Too few vertices to span an area: nothing to generalize over.
            return Ok(false);
        }
        let open: Vec<Segment> = open
            .iter()
            .map(|s| Segment {
                a: local(s.a),
                b: local(s.b),
                line_id: s.line_id,
            })
            .collect();
        let in_mesh_level = |v: u32| in_level(ids[v as usize]);
        let global = |v: u32| ids[v as usize];
        let found: Vec<crate::generalize::Candidate> =
            crate::generalize::find(&mesh, &open, &in_mesh_level, radius, gamma)
                .into_iter()
                .map(|c| crate::generalize::Candidate {
                    p: global(c.p),
                    q: global(c.q),
                    path: c.path.into_iter().map(global).collect(),
                    line_ids: c.line_ids,
                })
                .collect();
        drop(mesh);
        // The constraints of the level a generalized one must not meet: the tiles' (not
        // discarded), the joining segments, those accepted before.
        let mut blocking = self.kept_tile_edges();
        blocking.extend(self.joins.iter().map(|&i| {
            let s = self.segments[i as usize];
            undirected(s.a, s.b)
        }));
        let mut added = false;
        for c in found {
            let one_tile = {
                let k = self.tile_of(c.p);
                self.tile_of(c.q) == k && c.path.iter().all(|&v| self.tile_of(v) == k)
            };
            let key = undirected(c.p, c.q);
            if one_tile || self.tile_edges.contains_key(&key) {
                continue;
            }
            let (p, q) = (self.points.xy(c.p), self.points.xy(c.q));
            let meets =
                |&(a, b): &(u32, u32)| segments_cross(p, q, self.points.xy(a), self.points.xy(b));
            if blocking.iter().any(meets) {
                continue;
            }
            blocking.push(key);
            self.drop_crossed(l, c.p, c.q, dropped);
            self.seam_generalized.push(ConstraintEdge {
                a: c.p,
                b: c.q,
                kind: EdgeKind::Generalized,
                first_level: l,
                last_level: NONE,
                line_ids: c.line_ids,
                path: c.path,
            });
            added = true;
        }
        Ok(added)
    }

    /// Discards the tile's generalized edge `key` at level `l`: the tile triangles whose
    /// closed circumcircles meet it are dropped (without it a point behind it may be seen
    /// from them; they are found from the two triangles at it, a connected set).
    fn discard(&mut self, key: (u32, u32), l: u32, dropped: &mut Vec<(u32, u32)>) {
        if !self.discarded.insert(key) {
            return;
        }
        let (k, _) = self.tile_edges[&key];
        let tile = &self.tiles[k as usize];
        let (a, b) = key;
        let (pa, pb) = (self.points.xy(a), self.points.xy(b));
        let mut stack: Vec<u32> = [
            tile.with_edge(a, b, l, &self.points),
            tile.with_edge(b, a, l, &self.points),
        ]
        .into_iter()
        .flatten()
        .collect();
        let mut seen: HashSet<u32> = stack.iter().copied().collect();
        let mut hits: Vec<(u32, u32)> = Vec::new();
        while let Some(t) = stack.pop() {
            let v = tile.tris[t as usize];
            if !circle_meets_segment(self.corners(v), pa, pb) {
                continue;
            }
            hits.push((k, t));
            for j in 0..3 {
                if let Some(u) = tile.with_edge(v[(j + 1) % 3], v[j], l, &self.points) {
                    if seen.insert(u) {
                        stack.push(u);
                    }
                }
            }
        }
        hits.sort_unstable();
        for (k, t) in hits {
            self.drop_record(dropped, k, t);
        }
    }

    /// The tiles' constraint edges alive at the level and not discarded, by their ends, in
    /// order.
    fn kept_tile_edges(&self) -> Vec<(u32, u32)> {
        let mut keys: Vec<(u32, u32)> = self
            .tile_edges
            .keys()
            .filter(|key| !self.discarded.contains(key))
            .copied()
            .collect();
        keys.sort_unstable();
        keys
    }

    /// The constraint edge records of level `l`: the tiles' edges not discarded and the
    /// joining segments; an edge alive at `l - 1` as it is continues its record. Returns the
    /// numbers of real and generalized edges.
    fn edges_of_level(&mut self, l: u32) -> (u64, u64) {
        let mut present: Vec<ConstraintEdge> = self
            .kept_tile_edges()
            .iter()
            .map(|key| {
                let (k, e) = self.tile_edges[key];
                self.tiles[k as usize].edges[e as usize].clone()
            })
            .collect();
        present.extend(self.seam_generalized.iter().cloned());
        present.extend(self.joins.iter().map(|&i| {
            let s = self.segments[i as usize];
            ConstraintEdge {
                a: s.a,
                b: s.b,
                kind: EdgeKind::Real,
                first_level: l,
                last_level: NONE,
                line_ids: vec![s.line_id],
                path: Vec::new(),
            }
        }));
        let (mut real, mut generalized) = (0, 0);
        let mut open: HashMap<EdgeKey, u32> = HashMap::default();
        for mut e in present {
            match e.kind {
                EdgeKind::Real => real += 1,
                EdgeKind::Generalized => generalized += 1,
            }
            let key = edge_key(&e);
            let rec = match self.open_edges.remove(&key) {
                Some(rec) => rec,
                None => {
                    e.first_level = l;
                    e.last_level = NONE;
                    self.edges.push(e);
                    self.edges.len() as u32 - 1
                }
            };
            open.insert(key, rec);
        }
        for (_, rec) in std::mem::replace(&mut self.open_edges, open) {
            self.edges[rec as usize].last_level = l - 1;
        }
        (real, generalized)
    }

    /// Drops the tile triangles whose closed circumcircles hold the vertex `r`, which its tile
    /// lacks at level `l`: those of the seam, and those of its own tile from the triangles
    /// holding it (a connected set).
    fn drop_around(
        &mut self,
        dropped: &mut Vec<(u32, u32)>,
        seam: &[(u32, u32)],
        seam_grid: Option<&CellGrid>,
        r: u32,
        l: u32,
    ) {
        let q = self.points.xy(r);
        let mut hits: Vec<(u32, u32)> = Vec::new();
        if let Some(grid) = seam_grid {
            for &i in grid.at(q.x, q.y) {
                let (k, t) = seam[i as usize];
                let c = self.corners(self.tiles[k as usize].tris[t as usize]);
                if self.foreign(r, k, l) && in_closed_circle(c, q) {
                    hits.push((k, t));
                }
            }
        }
        let k = self.tile_of(r);
        let tile = &self.tiles[k as usize];
        let mut stack: Vec<u32> = tile
            .finder
            .candidates(q)
            .iter()
            .copied()
            .filter(|&t| {
                tile.alive(t, l) && in_closed_triangle(self.corners(tile.tris[t as usize]), q)
            })
            .collect();
        let mut seen: Vec<u32> = stack.clone();
        while let Some(t) = stack.pop() {
            let v = tile.tris[t as usize];
            if !in_closed_circle(self.corners(v), q) {
                continue;
            }
            hits.push((k, t));
            for j in 0..3 {
                if let Some(u) = tile.with_edge(v[(j + 1) % 3], v[j], l, &self.points) {
                    if !seen.contains(&u) {
                        seen.push(u);
                        stack.push(u);
                    }
                }
            }
        }
        for (k, t) in hits {
            self.drop_record(dropped, k, t);
        }
    }

    /// One round of level `l`: triangulate the seam region (the `dropped` tile triangles and
    /// the gaps), measure its data points.
    fn round(
        &mut self,
        l: u32,
        eps: f64,
        dropped: &[(u32, u32)],
        known: &mut Known,
    ) -> Result<Round, BuildError> {
        // The region: its boundary (edges of kept triangles, kept side on the left) and its
        // vertices: the boundary's, and the vertices taken at coarser levels or by repairs
        // inside it. A tile vertex only in triangles not kept is not taken: the seam repair
        // takes what the level needs (the corners of a tile are vertices of the tile, not of
        // the data).
        self.unmark();
        let mut global: Vec<u32> = Vec::new();
        let mut boundary: Vec<(u32, u32)> = Vec::new();
        let add = |p: u32, marks: &mut Marks, global: &mut Vec<u32>| {
            if marks.mark(p) {
                global.push(p);
            }
        };
        let new_neighbors: Vec<[Option<u32>; 3]> = dropped[known.neighbors.len()..]
            .par_iter()
            .map(|&(k, t)| {
                let tile = &self.tiles[k as usize];
                let v = tile.tris[t as usize];
                [0, 1, 2].map(|j| tile.with_edge(v[(j + 1) % 3], v[j], l, &self.points))
            })
            .collect();
        known.neighbors.extend(new_neighbors);
        for (&(k, t), neighbors) in dropped.iter().zip(&known.neighbors) {
            let tile = &self.tiles[k as usize];
            let v = tile.tris[t as usize];
            for j in 0..3 {
                if self.taken.is_marked(v[j]) {
                    add(v[j], &mut self.marks, &mut global);
                }
                let (a, b) = (v[(j + 1) % 3], v[j]);
                if let Some(u) = neighbors[j] {
                    if !tile.dropped[u as usize] {
                        boundary.push((a, b));
                        add(a, &mut self.marks, &mut global);
                        add(b, &mut self.marks, &mut global);
                    }
                }
            }
        }
        // The tiles' hull edges of kept triangles, tile by tile on the rayon pool, taken in
        // tile order.
        let hull_edges: Vec<Vec<(u32, u32)>> = self
            .tiles
            .par_iter()
            .map(|tile| {
                let hull: Vec<u32> = tile
                    .hull
                    .iter()
                    .copied()
                    .filter(|&p| self.tile_first.get(p) <= l)
                    .collect();
                (0..hull.len())
                    .map(|i| (hull[i], hull[(i + 1) % hull.len()]))
                    .filter(|&(a, b)| {
                        tile.with_edge(a, b, l, &self.points)
                            .is_some_and(|t| !tile.dropped[t as usize])
                    })
                    .collect()
            })
            .collect();
        for (a, b) in hull_edges.into_iter().flatten() {
            boundary.push((a, b));
            add(a, &mut self.marks, &mut global);
            add(b, &mut self.marks, &mut global);
        }
        for &r in &self.repairs {
            if self.tile_first.get(r) > l {
                add(r, &mut self.marks, &mut global);
            }
        }
        // The constraints inside the region: the tiles' edges of dropped triangles (not
        // discarded) and the joining segments.
        let mut inner: Vec<(u32, u32)> = Vec::new();
        for &(k, t) in dropped {
            let v = self.tiles[k as usize].tris[t as usize];
            for j in 0..3 {
                let key = undirected(v[j], v[(j + 1) % 3]);
                if self.tile_edges.get(&key).is_some_and(|&(k2, _)| k2 == k)
                    && !self.discarded.contains(&key)
                {
                    inner.push(key);
                }
            }
        }
        inner.extend(self.joins.iter().map(|&i| {
            let s = self.segments[i as usize];
            undirected(s.a, s.b)
        }));
        inner.extend(self.seam_generalized.iter().map(|e| undirected(e.a, e.b)));
        inner.sort_unstable();
        inner.dedup();
        let on_boundary: HashSet<(u32, u32)> =
            boundary.iter().map(|&(a, b)| undirected(a, b)).collect();
        inner.retain(|key| !on_boundary.contains(key));
        for &(a, b) in &inner {
            add(a, &mut self.marks, &mut global);
            add(b, &mut self.marks, &mut global);
        }
        for &p in &global {
            self.take(p, l);
        }
        let local: HashMap<u32, u32> = global
            .iter()
            .enumerate()
            .map(|(i, &p)| (p, i as u32))
            .collect();
        let local_xy: Vec<Point> = global.iter().map(|&p| self.points.xy(p)).collect();
        let segments: Vec<(u32, u32)> = boundary
            .iter()
            .map(|&(a, b)| (local[&a], local[&b]))
            .collect();
        let constraints: Vec<(u32, u32)> = segments
            .iter()
            .copied()
            .chain(inner.iter().map(|&(a, b)| (local[&a], local[&b])))
            .collect();
        let (cdt, _) = Cdt::bulk_with_constraints(local_xy, &constraints)
            .map_err(|e| BuildError::Degenerate(format!("a seam region of level {l}: {e}")))?;
        let mut split: Vec<(u32, u32)> = Vec::new();
        for &(a, b) in &inner {
            if cdt
                .find_edge(VertexId(local[&a]), VertexId(local[&b]))
                .is_some()
            {
                continue;
            }
            let seam_generalized = self
                .seam_generalized
                .iter()
                .any(|e| undirected(e.a, e.b) == (a, b));
            if self.tile_edges.contains_key(&(a, b)) || seam_generalized {
                split.push((a, b));
            } else {
                let s = self
                    .joins
                    .iter()
                    .map(|&i| self.segments[i as usize])
                    .find(|s| undirected(s.a, s.b) == (a, b))
                    .expect("a joining segment");
                return Err(BuildError::Constraint {
                    a: s.a,
                    b: s.b,
                    line: s.line_id,
                    reason: format!("it passes through another vertex of level {l}"),
                });
            }
        }
        // The parts of the region's mesh inside kept triangles: from the kept side of every
        // boundary edge, up to the boundary.
        let mut outside = vec![false; cdt.triangle_slots()];
        let mut stack: Vec<TriangleId> = Vec::new();
        for &(a, b) in &segments {
            if let Some((t, _)) = cdt.find_edge(VertexId(a), VertexId(b)) {
                stack.push(t);
            }
        }
        while let Some(t) = stack.pop() {
            if std::mem::replace(&mut outside[t.index()], true) {
                continue;
            }
            for j in 0..3 {
                if cdt.edge_constraint(t, j).is_none() {
                    if let Some(u) = cdt.neighbor(t, j) {
                        if !outside[u.index()] {
                            stack.push(u);
                        }
                    }
                }
            }
        }
        // The data points of the region (in the closed tile triangles not kept), each once,
        // with the dropped triangle it was found in (those of the triangles dropped in a
        // round before as found then); then measured on the rayon pool (in fixed chunks: a
        // point on an edge of the region's mesh belongs to the edge's triangle of lower id,
        // so the walk's hint changes nothing; a point strictly inside a triangle of the
        // round before whose vertices make a triangle of this mesh is in it, without a walk).
        // The points of the triangles dropped since, found on the rayon pool a batch of
        // triangles at a time, each kept at its first triangle.
        if known.found_start.is_empty() {
            known.found_start.push(0);
        }
        self.unmark();
        for &p in &known.found {
            self.marks.mark(p);
        }
        let before = known.found_start.len() - 1;
        for batch in dropped[before..].chunks(FOUND_BATCH) {
            let new_found: Vec<Vec<u32>> = batch
                .par_iter()
                .map(|&(k, t)| {
                    let c = self.corners(self.tiles[k as usize].tris[t as usize]);
                    self.grid
                        .in_box(bbox(c))
                        .filter(|&p| in_closed_triangle(c, self.points.xy(p)))
                        .collect()
                })
                .collect();
            for ps in new_found {
                for p in ps {
                    if self.marks.mark(p) {
                        known.found.push(p);
                    }
                }
                known.found_start.push(known.found.len() as u32);
            }
        }
        // Per slot of the mesh, its triangle's vertices (data point ids, canonical).
        let mut vertices_of = vec![[NONE; 3]; cdt.triangle_slots()];
        for (t, v) in cdt.triangles() {
            vertices_of[t.index()] = canonical(v.map(|w| global[w.index()]));
        }
        let by_vertices: HashMap<[u32; 3], TriangleId> = if known.within.is_empty() {
            HashMap::default()
        } else {
            cdt.triangles()
                .map(|(t, _)| (vertices_of[t.index()], t))
                .collect()
        };
        // A batch of points at a time: measured in place on the rayon pool, a chunk at a
        // time (per point its error in the region and in its tile, and the region triangle
        // it is in, `NONE` for a vertex; the one it is strictly inside is kept for the next
        // round, [`Known::within`], in place of the round before's), then summed in order.
        let n = known.found.len();
        known.within.resize(n, NONE);
        let mut measured: Vec<(f64, f64, u32)> = vec![(0.0, 0.0, NONE); n.min(MEASURE_BATCH)];
        let (max_error, sum_sq, worst) = {
            let (found, found_start) = (&known.found, &known.found_start);
            let (within, triangles_before) = (&mut known.within, &known.triangles);
            let this = &*self;
            let mut sum_sq = self.tiles_sum_sq(l);
            let mut max_error = 0.0f64;
            let mut worst: HashMap<u32, (f64, u32)> = HashMap::default();
            for (b, (batch, within)) in found
                .chunks(MEASURE_BATCH)
                .zip(within.chunks_mut(MEASURE_BATCH))
                .enumerate()
            {
                let measured = &mut measured[..batch.len()];
                batch
                    .par_chunks(CHUNK)
                    .zip(measured.par_chunks_mut(CHUNK))
                    .zip(within.par_chunks_mut(CHUNK))
                    .enumerate()
                    .try_for_each(|(c, ((chunk, measured), within))| {
                        let first = b * MEASURE_BATCH + c * CHUNK;
                        // The dropped triangle the chunk's first point was found in.
                        let mut j = found_start.partition_point(|&s| s as usize <= first) - 1;
                        let mut hint: Option<TriangleId> = None;
                        for (i, &p) in chunk.iter().enumerate() {
                            while found_start[j + 1] as usize <= first + i {
                                j += 1;
                            }
                            let (k, t) = dropped[j];
                            let q = this.points.xy(p);
                            let in_tile = if this.tile_first.get(p) <= l {
                                0.0
                            } else {
                                let cz = this.with_z(this.tiles[k as usize].tris[t as usize]);
                                (this.points.z(p) - interpolate(cz, q)).abs()
                            };
                            let s = std::mem::replace(&mut within[i], NONE);
                            if this.taken.is_marked(p) {
                                measured[i] = (0.0, in_tile, NONE);
                                continue;
                            }
                            let before = (s != NONE)
                                .then(|| by_vertices.get(&triangles_before[s as usize]))
                                .flatten();
                            let (lt, strictly) = match before {
                                Some(&lt) => (lt, true),
                                None => match cdt.locate(q, hint) {
                                    Location::InTriangle(lt) => (lt, true),
                                    Location::OnEdge(e) => {
                                        let t = e.triangle();
                                        match cdt.neighbor(t, e.0 as usize % 3) {
                                            Some(u) if u.0 < t.0 => (u, false),
                                            _ => (t, false),
                                        }
                                    }
                                    other => {
                                        return Err(BuildError::Degenerate(format!(
                                            "data point {p} of a seam region of level {l} is not in its mesh ({other:?})"
                                        )))
                                    }
                                },
                            };
                            hint = Some(lt);
                            let lv = cdt.triangle(lt).map(|w| global[w.index()]);
                            let e = (this.points.z(p) - interpolate(this.with_z(lv), q)).abs();
                            measured[i] = (e, in_tile, lt.index() as u32);
                            if strictly {
                                within[i] = lt.index() as u32;
                            }
                        }
                        Ok(())
                    })?;
                for (&p, &(e, in_tile, lt)) in batch.iter().zip(measured.iter()) {
                    max_error = max_error.max(e);
                    sum_sq += e * e - in_tile * in_tile;
                    // Breakline vertices are held to their line (or river) tolerance.
                    let e = e * self.weights.of(p);
                    if lt != NONE && e > eps {
                        let w = worst.entry(lt).or_insert((e, p));
                        if e > w.0 || (e == w.0 && p < w.1) {
                            *w = (e, p);
                        }
                    }
                }
            }
            (max_error, sum_sq, worst)
        };
        known.triangles = vertices_of;
        let mut over: Vec<u32> = worst.into_values().map(|(_, p)| p).collect();
        over.sort_unstable();
        Ok(Round {
            cdt,
            global,
            outside,
            measured: n,
            max_error,
            sum_sq,
            over,
            split,
        })
    }

    /// Takes the tile vertices of level `l` that are vertices of kept triangles (those only
    /// in dropped triangles wait, unless the region took them).
    fn take_kept_vertices(&mut self, l: u32, dropped: &[(u32, u32)]) {
        self.unmark();
        for &(k, t) in dropped {
            for p in self.tiles[k as usize].tris[t as usize] {
                self.marks.mark(p);
            }
        }
        let mut waiting = std::mem::take(&mut self.pending);
        for tile in &self.tiles {
            waiting.extend_from_slice(tile.new_vertices(l));
        }
        // Which wait and which are taken, looked at on the rayon pool (taking one changes
        // only its own first level; one taken twice is taken once), in the order of `waiting`.
        let (taken, marks) = (&self.taken, &self.marks);
        let (wait, take): (Vec<u32>, Vec<u32>) = waiting
            .par_iter()
            .filter(|&&p| !taken.is_marked(p))
            .partition(|&&p| marks.is_marked(p));
        self.pending = wait;
        for p in take {
            self.take(p, l);
        }
    }

    /// Level `l`'s figures: the tiles' less their dropped triangles, plus the region's.
    /// The sum of the squared errors of the tiles' points at level `l`, in tile order.
    fn tiles_sum_sq(&self, l: u32) -> f64 {
        let mut sum_sq = 0.0f64;
        for tile in &self.tiles {
            let info = &tile.src.pyramid.levels[l as usize];
            sum_sq += info.rmse * info.rmse * tile.points as f64;
        }
        sum_sq
    }

    fn figures(&self, l: u32, eps: f64, dropped: usize, round: &Round) -> LevelInfo {
        let n = self.points.len().max(1) as f64;
        let mut max_error = 0.0f64;
        let mut triangles = 0u64;
        // The largest error of each tile's kept triangles, on the rayon pool; the sums in
        // tile order.
        let kept_max: Vec<f64> = self
            .tiles
            .par_iter()
            .map(|tile| {
                let of = &tile.src.figures.of;
                let top = &tile.src.figures.top[l as usize];
                match top.iter().find(|&&r| !tile.dropped[r as usize]) {
                    Some(&r) => of[r as usize],
                    // Every one of the largest is dropped: look at all of the level's.
                    None => (0..tile.tris.len() as u32)
                        .filter(|&r| tile.alive(r, l) && !tile.dropped[r as usize])
                        .map(|r| of[r as usize])
                        .fold(0.0, f64::max),
                }
            })
            .collect();
        for (tile, kept_max) in self.tiles.iter().zip(kept_max) {
            triangles += tile.src.pyramid.levels[l as usize].triangles;
            max_error = max_error.max(kept_max);
        }
        let (max_error, sum_sq) = (max_error.max(round.max_error), round.sum_sq);
        let region = round
            .cdt
            .triangles()
            .filter(|(t, _)| !round.outside[t.index()])
            .count() as u64;
        let first = &self.tiles[0].src.pyramid.levels[l as usize];
        LevelInfo {
            epsilon: eps,
            max_error,
            rmse: (sum_sq.max(0.0) / n).sqrt(),
            vertices: self.takes.len() as u64,
            triangles: triangles - dropped as u64 + region,
            real_constraints: 0,
            generalized_constraints: 0,
            radius: 0.0,
            gamma: 0.0,
            line_tolerance: first.line_tolerance,
            river_tolerance: first.river_tolerance,
        }
    }

    /// Opens a merged record for `v` born at `l`, or continues the record with its vertices
    /// among those alive at `l - 1` that the level does not keep otherwise (`ending`).
    fn open(&mut self, v: [u32; 3], l: u32, ending: &mut Ending) -> u32 {
        if let Some((rec, _)) = ending.remove(&canonical(v)) {
            return rec;
        }
        self.records.push(Triangle {
            v,
            first_level: l,
            last_level: NONE,
        });
        self.records.len() as u32 - 1
    }

    /// The records of level `l`: lifetimes continued, ended and opened, and the links of the
    /// records replaced.
    fn records_of_level(&mut self, l: u32, dropped: &[(u32, u32)], round: &Round) {
        // The records alive at l - 1 that the level may end: those of tile triangles its tile
        // ended at l - 1 (with the tile record), of tile triangles kept then and dropped now,
        // and the region's of l - 1. A triangle of level l with the vertices of one of them
        // continues it.
        let mut ending: Ending = HashMap::default();
        for &(k, r) in dropped {
            let tile = &mut self.tiles[k as usize];
            let rec = std::mem::replace(&mut tile.merged[r as usize], NONE);
            if rec != NONE {
                ending.insert(canonical(tile.tris[r as usize]), (rec, None));
            }
        }
        if l > 0 {
            for (k, tile) in self.tiles.iter_mut().enumerate() {
                for &r in &tile.ended[l as usize - 1] {
                    let rec = std::mem::replace(&mut tile.merged[r as usize], NONE);
                    if rec != NONE {
                        ending.insert(canonical(tile.tris[r as usize]), (rec, Some((k as u32, r))));
                    }
                }
            }
        }
        for (key, rec) in std::mem::take(&mut self.region_before) {
            ending.insert(key, (rec, None));
        }
        // Born in the tile at l and kept; dropped at l - 1, alive and kept at l.
        let mut opening: Vec<(u32, u32)> = Vec::new();
        for (k, tile) in self.tiles.iter().enumerate() {
            for &r in &tile.born[l as usize] {
                if !tile.dropped[r as usize] {
                    opening.push((k as u32, r));
                }
            }
        }
        for &(k, r) in &self.dropped_before {
            let tile = &self.tiles[k as usize];
            if tile.alive(r, l) && !tile.dropped[r as usize] && tile.merged[r as usize] == NONE {
                opening.push((k, r));
            }
        }
        // The records they continue, looked up on the rayon pool (`ending` only read); then
        // in turn as `open` takes them: a record continued once is gone from `ending` (the
        // records `continued`), a triangle with the vertices of one continued before opens
        // its own.
        let found: Vec<Option<u32>> = {
            let (tiles, ending) = (&self.tiles, &ending);
            opening
                .par_iter()
                .map(|&(k, r)| {
                    let v = tiles[k as usize].tris[r as usize];
                    ending.get(&canonical(v)).map(|&(rec, _)| rec)
                })
                .collect()
        };
        let mut continued = vec![false; self.records.len()];
        let mut born_in_tiles: Vec<u32> = Vec::new();
        for (&(k, r), found) in opening.iter().zip(found) {
            let v = self.tiles[k as usize].tris[r as usize];
            let rec = match found {
                Some(rec) if !std::mem::replace(&mut continued[rec as usize], true) => rec,
                _ => {
                    self.records.push(Triangle {
                        v,
                        first_level: l,
                        last_level: NONE,
                    });
                    self.records.len() as u32 - 1
                }
            };
            self.tiles[k as usize].merged[r as usize] = rec;
            if self.records[rec as usize].first_level == l {
                born_in_tiles.push(rec);
            }
        }
        ending.retain(|_, &mut (rec, _)| !continued.get(rec as usize).is_some_and(|&c| c));
        // The region's triangles.
        let mut region_now: HashMap<[u32; 3], u32> = HashMap::default();
        let mut born_in_region: Vec<u32> = Vec::new();
        for (t, v) in round.cdt.triangles() {
            if round.outside[t.index()] {
                continue;
            }
            let v = v.map(|w| round.global[w.index()]);
            let rec = self.open(v, l, &mut ending);
            if self.records[rec as usize].first_level == l {
                born_in_region.push(rec);
            }
            region_now.insert(canonical(v), rec);
        }
        self.region_before = region_now;
        let mut replaced: Vec<(u32, Option<(u32, u32)>)> = ending.into_values().collect();
        replaced.par_sort_unstable();
        if l > 0 {
            Profile::from_env().note(|| {
                format!(
                    "  records: before the links ({})",
                    crate::build::profile::memory()
                )
            });
            self.link(l, &born_in_region, &born_in_tiles, &replaced);
        }
    }

    /// Ends the `replaced` records at `l - 1` and links each to the records born at `l` that
    /// overlap it: the tile's links when every tile child is kept and born, exact overlap
    /// tests otherwise: the records born in the region (`born_in_region`) against a grid of
    /// the parents, and those of kept tile triangles (`born_in_tiles`) too when the parents are
    /// many (the first merged level replaces the whole last coarse level), else found from each
    /// parent in its tiles' grids (so the many tile triangles away from the records replaced
    /// cost nothing). Either way the same links.
    fn link(
        &mut self,
        l: u32,
        born_in_region: &[u32],
        born_in_tiles: &[u32],
        replaced: &[(u32, Option<(u32, u32)>)],
    ) {
        for &(rec, _) in replaced {
            self.records[rec as usize].last_level = l - 1;
        }
        // The children of each replaced record that the tiles' links settle, on the rayon
        // pool (only first levels read); the links and the records they do not settle
        // taken in the order of `replaced`.
        let settled: Vec<Option<Vec<u32>>> = {
            let this = &*self;
            replaced
                .par_iter()
                .map(|&(_, from_tile)| {
                    let (k, r) = from_tile?;
                    let tile = &this.tiles[k as usize];
                    let links = &tile.src.pyramid.links;
                    let lo = links.partition_point(|x| x.parent < r);
                    let hi = links.partition_point(|x| x.parent <= r);
                    let kids: Vec<u32> = links[lo..hi]
                        .iter()
                        .map(|x| tile.merged[x.child as usize])
                        .collect();
                    kids.iter()
                        .all(|&c| c != NONE && this.records[c as usize].first_level == l)
                        .then_some(kids)
                })
                .collect()
        };
        let mut unsettled: Vec<u32> = Vec::new();
        for (&(rec, _), kids) in replaced.iter().zip(settled) {
            match kids {
                Some(kids) => self
                    .links
                    .extend(kids.into_iter().map(|child| Link { parent: rec, child })),
                None => unsettled.push(rec),
            }
        }
        if unsettled.is_empty() {
            return;
        }
        let this = &*self;
        let corners = |rec: u32| this.corners(this.records[rec as usize].v);
        // The region's children against a grid of the unsettled parents' boxes.
        let boxes: Vec<[f64; 4]> = unsettled.iter().map(|&rec| bbox(corners(rec))).collect();
        let parents = box_grid(&boxes);
        let (unsettled, boxes) = (&unsettled, &boxes);
        let from_parents = unsettled.len() * 16 < born_in_tiles.len();
        let tiles_against_parents = if from_parents { &[][..] } else { born_in_tiles };
        let in_region: Vec<Link> = born_in_region
            .par_iter()
            .chain(tiles_against_parents.par_iter())
            .flat_map_iter(|&child| {
                let c = corners(child);
                let b = bbox(c);
                let mut found: Vec<u32> = parents
                    .in_box(b)
                    .filter(|&i| boxes_meet(boxes[i as usize], b))
                    .collect();
                found.sort_unstable();
                found.dedup();
                found.into_iter().filter_map(move |i| {
                    let parent = unsettled[i as usize];
                    overlap(corners(parent), c).then_some(Link { parent, child })
                })
            })
            .collect();
        // The kept tile triangles born at l, from each unsettled parent: a tile triangle lies
        // in its tile's closed rectangle, and its box meets the parent's if they overlap.
        let looking = if from_parents { unsettled.len() } else { 0 };
        let in_tiles: Vec<Link> = unsettled[..looking]
            .par_iter()
            .zip(boxes)
            .flat_map_iter(|(&parent, &b)| {
                let p = corners(parent);
                let mut found: Vec<Link> = Vec::new();
                for tile in this.tiles.iter().filter(|t| boxes_meet(b, t.src.rect)) {
                    let mut near: Vec<u32> = tile.finder.candidates_in_box(b).collect();
                    near.sort_unstable();
                    near.dedup();
                    for r in near {
                        let child = tile.merged[r as usize];
                        if child != NONE
                            && this.records[child as usize].first_level == l
                            && overlap(p, this.corners(tile.tris[r as usize]))
                        {
                            found.push(Link { parent, child });
                        }
                    }
                }
                found
            })
            .collect();
        self.links.extend(in_region);
        self.links.extend(in_tiles);
    }
}

/// A grid of the items `boxes`, about two a cell.
fn box_grid(boxes: &[[f64; 4]]) -> CellGrid {
    let layout = Layout::by_count(
        bounds(boxes.iter().copied()),
        (boxes.len() / 2).max(1) as f64,
        4096,
        f64::MIN_POSITIVE,
    );
    CellGrid::new(layout, boxes)
}

/// Box `a` clipped to box `b` (which it meets).
fn clip(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
    [
        a[0].max(b[0]),
        a[1].max(b[1]),
        a[2].min(b[2]),
        a[3].min(b[3]),
    ]
}

fn boxes_meet(a: [f64; 4], b: [f64; 4]) -> bool {
    a[0] <= b[2] && b[0] <= a[2] && a[1] <= b[3] && b[1] <= a[3]
}

/// A grid of the data points by position (about two per cell); the nodes of the build's
/// `grid`, if they are its first points, are found by the grid itself.
fn point_grid(xy: &Points, grid: Option<GridLayout>) -> PointCells {
    let b = crate::build::bounds_of(xy);
    let layout = Layout::by_count(
        [b.min_x, b.min_y, b.max_x, b.max_y],
        (xy.len() / 2).max(1) as f64,
        4096,
        f64::MIN_POSITIVE,
    );
    PointCells::new(layout, xy.len(), grid.map(|g| (g.cols, g.rows)), |i| {
        xy.xy(i as u32)
    })
}

/// Whether the half-open rectangle `rect` (`x0 <= x < x1`, `y0 <= y < y1`) holds `q`.
fn holds(rect: [f64; 4], q: Point) -> bool {
    rect[0] <= q.x && q.x < rect[2] && rect[1] <= q.y && q.y < rect[3]
}

/// A box that holds the closed circumcircle of the counter-clockwise triangle `t` (computed
/// in floating point, widened well past its rounding), or `None` for a triangle too flat to
/// bound it.
fn circle_box(t: [Point; 3]) -> Option<[f64; 4]> {
    let (a, b, c) = (t[0], t[1], t[2]);
    let (bx, by, cx, cy) = (b.x - a.x, b.y - a.y, c.x - a.x, c.y - a.y);
    let (b2, c2) = (bx * bx + by * by, cx * cx + cy * cy);
    let d = 2.0 * (bx * cy - by * cx);
    // Too flat (or not finite): no useful bound.
    if d.is_nan() || d <= 1e-9 * (b2 + c2) {
        return None;
    }
    let (ux, uy) = ((cy * b2 - by * c2) / d, (bx * c2 - cx * b2) / d);
    let r = (ux * ux + uy * uy).sqrt();
    let (x, y) = (a.x + ux, a.y + uy);
    let slack = 1e-6 * r + 1e-12 * (x.abs() + y.abs());
    let r = r + slack;
    let b = [x - r, y - r, x + r, y + r];
    b.iter().all(|v| v.is_finite()).then_some(b)
}

/// Whether the closed circumcircle of the counter-clockwise triangle `t` may meet the closed
/// segment ab: the distance from its centre to the segment is at most its radius, computed
/// in floating point and widened well past its rounding (true for a triangle too flat to
/// bound).
fn circle_meets_segment(t: [Point; 3], a: Point, b: Point) -> bool {
    let Some(c) = circle_box(t) else {
        return true;
    };
    let (x, y, r) = (
        0.5 * (c[0] + c[2]),
        0.5 * (c[1] + c[3]),
        0.5 * (c[2] - c[0]),
    );
    let d = crate::generalize::dist_to_segment(Point::new(x, y), a, b);
    d <= r * (1.0 + 1e-9)
}

/// Whether the box `b` lies in the open interior of the half-open rectangle `rect`: no
/// point outside `rect` is in `b`.
fn strictly_inside(b: [f64; 4], rect: [f64; 4]) -> bool {
    b[0] >= rect[0] && b[1] >= rect[1] && b[2] < rect[2] && b[3] < rect[3]
}

/// Whether `p` lies in the closed circumcircle of the counter-clockwise triangle `t` (exact).
fn in_closed_circle(t: [Point; 3], p: Point) -> bool {
    let c = |q: Point| robust::Coord { x: q.x, y: q.y };
    robust::incircle(c(t[0]), c(t[1]), c(t[2]), c(p)) >= 0.0
}
