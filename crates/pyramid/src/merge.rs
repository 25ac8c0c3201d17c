//! Divide & conquer, the merge (paper §3): the pyramids of the tiles of a subdivision of the
//! data space, merged level by level from level 0 into the pyramid of all the data.
//!
//! # One level
//! Each tile brings CDT_i of its own points. A tile triangle is **kept** when its closed
//! circumcircle holds no vertex of the merged level that the tile lacks (a vertex of
//! another tile, or a repair vertex, below): it is Delaunay in the merged level as it is.
//! The other tile triangles and the gaps between the tiles' hulls form the **seam region**,
//! triangulated afresh: the Delaunay triangulation of the region's vertices with the
//! region's boundary (the edges of kept triangles) as constraints, of which the triangles
//! outside the kept triangles are the region's. Its data points are measured against it:
//! the **seam repair** makes the worst point of every region triangle above ε_i a vertex
//! (of level i and, for nesting, of every finer one), and the level is classified again
//! with these as vertices the tiles lack, until no data point is above ε_i.
//!
//! # Across levels
//! A triangle of level i with the vertices of a triangle of level i − 1 is that triangle,
//! living on; the others are new records, and every record replaced is linked to the new
//! triangles that overlap it (exact tests). A point's first level is the first level at which
//! the merge took it: as a vertex of a kept triangle or of the region's boundary, or by a
//! seam repair; it stays a vertex of every finer level (the region's vertices include those
//! taken before).

use std::collections::HashMap;

use cdp_cdt::{Cdt, Location, Point, TriangleId, VertexId};

use crate::build::profile::Profile;
use crate::build::records::canonical;
use crate::build::{BuildError, Progress};
use crate::geom::{bbox, bounds, in_closed_triangle, interpolate, overlap, TriangleGrid};
use crate::grid::{CellGrid, Layout};
use crate::model::{Bounds, LevelInfo, Link, Meta, Point3, Pyramid, Triangle};

/// No point, no level.
const NONE: u32 = u32::MAX;

/// The pyramid of one tile, over the tile's own points.
pub(crate) struct TilePyramid {
    /// Tile point `i` is data point `ids[i]`.
    pub(crate) ids: Vec<u32>,
    /// The part of the data space the tile holds: `[x0, y0, x1, y1]`, half-open
    /// (`x0 <= x < x1`, `y0 <= y < y1`), infinite on the outer sides.
    pub(crate) rect: [f64; 4],
    pub(crate) pyramid: Pyramid,
}

/// Merges the `tiles` of `points` (x, y, z) level by level into one pyramid with tolerances
/// `eps` (the tiles' levels).
///
/// # Errors
/// [`BuildError::Degenerate`] if a seam region cannot be triangulated (it always can for
/// valid tiles).
pub(crate) fn merge(
    points: Vec<[f64; 3]>,
    tiles: Vec<TilePyramid>,
    eps: &[f64],
    bounds_of_data: Bounds,
    meta: Meta,
    progress: &mut dyn FnMut(&Progress),
) -> Result<Pyramid, BuildError> {
    let profile = Profile::from_env();
    let mut m = profile.time(|| "merge: init".into(), || Merger::new(&points, &tiles));
    let mut records = Records::default();
    let mut levels = Vec::with_capacity(eps.len());
    for (i, &e) in eps.iter().enumerate() {
        progress(&Progress::Merging {
            level: i,
            levels: eps.len(),
        });
        let level = i as u32;
        let (tris, max_error, sum_sq) =
            profile.time(|| format!("merge level {i}"), || m.level(level, e))?;
        records.level(level, &tris, &m.xy);
        let first = &tiles[0].pyramid.levels[i];
        let vertices = (0..points.len() as u32)
            .filter(|&p| m.is_vertex(p, level))
            .count();
        let info = LevelInfo {
            epsilon: e,
            max_error,
            rmse: (sum_sq / points.len().max(1) as f64).sqrt(),
            vertices: vertices as u64,
            triangles: tris.len() as u64,
            real_constraints: 0,
            generalized_constraints: 0,
            radius: 0.0,
            gamma: 0.0,
            line_tolerance: first.line_tolerance,
            river_tolerance: first.river_tolerance,
        };
        progress(&Progress::LevelDone {
            level: i,
            epsilon: e,
            vertices,
            triangles: tris.len(),
            max_error,
        });
        levels.push(info);
    }
    let point_first_level = (0..points.len())
        .map(|p| (m.first[p] != NONE).then_some(m.first[p]))
        .collect();
    let (triangles, links) = records.finish(eps.len() as u32 - 1);
    Ok(Pyramid {
        levels,
        bounds: bounds_of_data,
        meta,
        points: points
            .iter()
            .map(|p| Point3 {
                x: p[0],
                y: p[1],
                z: p[2],
            })
            .collect(),
        point_first_level,
        triangles,
        edges: Vec::new(),
        links,
        segments: Vec::new(),
    })
}

/// The state of a merge: the data points, which tile holds each, and the first levels.
struct Merger<'a> {
    xy: Vec<Point>,
    z: Vec<f64>,
    tiles: &'a [TilePyramid],
    /// Per data point: the tile that holds it.
    tile_of: Vec<u32>,
    /// Per data point: its first level in its tile (`NONE`: never a vertex there).
    tile_first: Vec<u32>,
    /// Per data point: the level whose seam repair made it a vertex (`NONE`: none did).
    first: Vec<u32>,
    /// The repair vertices so far, in the order they were made.
    repairs: Vec<u32>,
    /// All data points, by position.
    grid: CellGrid,
    /// Marks per data point, valid when equal to `epoch`.
    stamp: Vec<u32>,
    epoch: u32,
}

/// The tile triangles of one level over data point ids, and which of them are kept.
struct LevelMesh {
    tris: Vec<[u32; 3]>,
    /// Per triangle: its tile.
    owner: Vec<u32>,
    /// Per triangle and edge `j` (from vertex `j` to `j + 1`): the triangle across, or `NONE`.
    twin: Vec<[u32; 3]>,
    /// The edges without a triangle across (on a tile's hull): (triangle, j).
    hull_edges: Vec<(u32, usize)>,
    /// The triangles by box, to find those holding a point.
    finder: TriangleGrid,
    /// The triangles whose circumcircle may reach out of their tile, and a grid of the boxes
    /// of those circles.
    seam: Vec<u32>,
    seam_grid: Option<CellGrid>,
    kept: Vec<bool>,
    /// The triangles not kept, in the order they were found.
    dropped: Vec<u32>,
}

impl LevelMesh {
    fn drop_triangle(&mut self, t: u32) {
        if std::mem::replace(&mut self.kept[t as usize], false) {
            self.dropped.push(t);
        }
    }
}

/// One round of a level: the seam region's triangulation and the data points in it.
struct Round {
    /// The seam region's mesh; local vertex `i` is data point `global[i]`.
    cdt: Cdt,
    global: Vec<u32>,
    /// Per local triangle slot: whether it lies in a kept part (not the region's).
    outside: Vec<bool>,
    /// The data points of the region that are not vertices, with their errors.
    measured: Vec<(u32, f64)>,
    /// The worst data point of each region triangle above ε, by point id.
    over: Vec<u32>,
}

impl<'a> Merger<'a> {
    fn new(points: &[[f64; 3]], tiles: &'a [TilePyramid]) -> Self {
        let n = points.len();
        let xy: Vec<Point> = points.iter().map(|p| Point::new(p[0], p[1])).collect();
        let z = points.iter().map(|p| p[2]).collect();
        let (mut tile_of, mut tile_first) = (vec![NONE; n], vec![NONE; n]);
        for (k, tile) in tiles.iter().enumerate() {
            for (local, &g) in tile.ids.iter().enumerate() {
                tile_of[g as usize] = k as u32;
                tile_first[g as usize] = tile.pyramid.point_first_level[local].unwrap_or(NONE);
            }
        }
        let grid = point_grid(&xy, (0..n as u32).collect::<Vec<_>>().as_slice());
        Merger {
            xy,
            z,
            tiles,
            tile_of,
            tile_first,
            first: vec![NONE; n],
            repairs: Vec::new(),
            grid,
            stamp: vec![0; n],
            epoch: 0,
        }
    }

    /// Whether data point `p` is a vertex of merged level `l` (so far).
    fn is_vertex(&self, p: u32, l: u32) -> bool {
        self.first[p as usize] <= l
    }

    /// Whether data point `p` may be a vertex of merged level `l`: a vertex of its tile's
    /// level or a vertex already.
    fn candidate(&self, p: u32, l: u32) -> bool {
        self.tile_first[p as usize] <= l || self.first[p as usize] <= l
    }

    /// Whether data point `p` may be a vertex of merged level `l` that tile `k` lacks at `l`.
    fn foreign(&self, p: u32, k: u32, l: u32) -> bool {
        self.candidate(p, l) && !(self.tile_of[p as usize] == k && self.tile_first[p as usize] <= l)
    }

    /// Makes data point `p` a vertex from level `l` on, unless it is one already.
    fn take(&mut self, p: u32, l: u32) {
        let f = &mut self.first[p as usize];
        *f = (*f).min(l);
    }

    fn next_epoch(&mut self) -> u32 {
        self.epoch += 1;
        self.epoch
    }

    fn corners(&self, v: [u32; 3]) -> [Point; 3] {
        v.map(|p| self.xy[p as usize])
    }

    fn with_z(&self, v: [u32; 3]) -> [[f64; 3]; 3] {
        v.map(|p| {
            let q = self.xy[p as usize];
            [q.x, q.y, self.z[p as usize]]
        })
    }

    /// The tile triangles of level `l`, classified: a triangle is kept unless its closed
    /// circumcircle holds a possible vertex of the level that its tile lacks.
    fn level_mesh(&self, l: u32) -> LevelMesh {
        let mut tris: Vec<[u32; 3]> = Vec::new();
        let mut owner: Vec<u32> = Vec::new();
        for (k, tile) in self.tiles.iter().enumerate() {
            for t in &tile.pyramid.triangles {
                if t.first_level <= l && l <= t.last_level {
                    tris.push(t.v.map(|v| tile.ids[v as usize]));
                    owner.push(k as u32);
                }
            }
        }
        let mut edge_of: HashMap<(u32, u32), u32> = HashMap::with_capacity(tris.len() * 3);
        for (t, v) in tris.iter().enumerate() {
            for j in 0..3 {
                edge_of.insert((v[j], v[(j + 1) % 3]), t as u32);
            }
        }
        let mut hull_edges = Vec::new();
        let twin: Vec<[u32; 3]> = tris
            .iter()
            .enumerate()
            .map(|(t, v)| {
                [0, 1, 2].map(|j| match edge_of.get(&(v[(j + 1) % 3], v[j])) {
                    Some(&u) => u,
                    None => {
                        hull_edges.push((t as u32, j));
                        NONE
                    }
                })
            })
            .collect();
        drop(edge_of);
        let n = self.xy.len() as u32;
        let candidates: Vec<u32> = (0..n).filter(|&p| self.candidate(p, l)).collect();
        let vgrid = point_grid(&self.xy, &candidates);
        let finder = TriangleGrid::new(&self.xy, &tris);
        let mut mesh = LevelMesh {
            kept: vec![true; tris.len()],
            tris,
            owner,
            twin,
            hull_edges,
            finder,
            seam: Vec::new(),
            seam_grid: None,
            dropped: Vec::new(),
        };
        let mut boxes = Vec::new();
        for t in 0..mesh.tris.len() {
            let k = mesh.owner[t];
            let c = self.corners(mesh.tris[t]);
            let Some(disc) = circle_box(c) else {
                mesh.drop_triangle(t as u32);
                continue;
            };
            if strictly_inside(disc, self.tiles[k as usize].rect) {
                continue;
            }
            mesh.seam.push(t as u32);
            boxes.push(disc);
            if vgrid
                .in_box(disc)
                .any(|p| self.foreign(p, k, l) && in_closed_circle(c, self.xy[p as usize]))
            {
                mesh.drop_triangle(t as u32);
            }
        }
        if !boxes.is_empty() {
            let layout = Layout::by_count(
                bounds(boxes.iter().copied()),
                (boxes.len() / 2).max(1) as f64,
                4096,
                f64::MIN_POSITIVE,
            );
            mesh.seam_grid = Some(CellGrid::new(layout, &boxes));
        }
        for &r in &self.repairs {
            if self.tile_first[r as usize] > l {
                self.drop_around(&mut mesh, r, l);
            }
        }
        mesh
    }

    /// Drops the triangles whose closed circumcircles hold the vertex `r`, which its tile
    /// lacks at level `l`: those of the seam, and those of its own tile from the triangles
    /// holding it (a connected set).
    fn drop_around(&self, mesh: &mut LevelMesh, r: u32, l: u32) {
        let q = self.xy[r as usize];
        let hits: Vec<u32> = mesh
            .seam_grid
            .iter()
            .flat_map(|grid| {
                grid.at(q.x, q.y)
                    .iter()
                    .map(|&i| mesh.seam[i as usize])
                    .filter(|&t| {
                        self.foreign(r, mesh.owner[t as usize], l)
                            && in_closed_circle(self.corners(mesh.tris[t as usize]), q)
                    })
            })
            .collect();
        for t in hits {
            mesh.drop_triangle(t);
        }
        let k = self.tile_of[r as usize];
        let mut stack: Vec<u32> = mesh
            .finder
            .candidates(q)
            .iter()
            .copied()
            .filter(|&t| {
                mesh.owner[t as usize] == k
                    && in_closed_triangle(self.corners(mesh.tris[t as usize]), q)
            })
            .collect();
        let mut seen: Vec<u32> = stack.clone();
        while let Some(t) = stack.pop() {
            if !in_closed_circle(self.corners(mesh.tris[t as usize]), q) {
                continue;
            }
            mesh.drop_triangle(t);
            for u in mesh.twin[t as usize] {
                if u != NONE && !seen.contains(&u) {
                    seen.push(u);
                    stack.push(u);
                }
            }
        }
    }

    /// Merges level `l` (tolerance `eps`): its triangles, E and the sum of squared errors
    /// over all data points.
    fn level(&mut self, l: u32, eps: f64) -> Result<(Vec<[u32; 3]>, f64, f64), BuildError> {
        let mut mesh = self.level_mesh(l);
        let profile = Profile::from_env();
        let round = loop {
            let round = self.round(l, eps, &mesh)?;
            profile.note(|| {
                format!(
                    "  round: {} of {} tile triangles dropped, region {} vertices, {} points measured, {} over ε",
                    mesh.dropped.len(),
                    mesh.tris.len(),
                    round.global.len(),
                    round.measured.len(),
                    round.over.len()
                )
            });
            if round.over.is_empty() {
                break round;
            }
            for &p in &round.over {
                self.take(p, l);
                self.repairs.push(p);
                if self.tile_first[p as usize] > l {
                    self.drop_around(&mut mesh, p, l);
                }
            }
        };
        // The vertices of kept triangles are vertices of the level.
        for (t, v) in mesh.tris.iter().enumerate() {
            if mesh.kept[t] {
                for &p in v {
                    self.take(p, l);
                }
            }
        }
        // The figures: the region's points as measured, then those of the kept triangles.
        let epoch = self.next_epoch();
        let (mut max_error, mut sum_sq) = (0.0f64, 0.0f64);
        for &(p, e) in &round.measured {
            self.stamp[p as usize] = epoch;
            max_error = max_error.max(e);
            sum_sq += e * e;
        }
        let mut out: Vec<[u32; 3]> = Vec::with_capacity(mesh.tris.len());
        let mut near: Vec<u32> = Vec::new();
        for (t, &v) in mesh.tris.iter().enumerate() {
            if !mesh.kept[t] {
                continue;
            }
            out.push(v);
            let (c, cz) = (self.corners(v), self.with_z(v));
            near.clear();
            near.extend(self.grid.in_box(bbox(c)));
            for &p in &near {
                if self.stamp[p as usize] == epoch
                    || self.is_vertex(p, l)
                    || !in_closed_triangle(c, self.xy[p as usize])
                {
                    continue;
                }
                self.stamp[p as usize] = epoch;
                let e = (self.z[p as usize] - interpolate(cz, self.xy[p as usize])).abs();
                max_error = max_error.max(e);
                sum_sq += e * e;
            }
        }
        for (t, v) in round.cdt.triangles() {
            if !round.outside[t.index()] {
                out.push(v.map(|v| round.global[v.index()]));
            }
        }
        Ok((out, max_error, sum_sq))
    }

    /// One round of level `l`: triangulate the seam region of `mesh`, measure its data
    /// points.
    fn round(&mut self, l: u32, eps: f64, mesh: &LevelMesh) -> Result<Round, BuildError> {
        // The region: its boundary (edges of kept triangles, kept side on the left) and its
        // vertices: the boundary's, and the vertices taken at coarser levels or by repairs
        // inside it. A tile vertex only in triangles not kept is not taken: the seam repair
        // takes what the level needs (the corners of a tile are vertices of the tile, not of
        // the data).
        let epoch = self.next_epoch();
        let mut global: Vec<u32> = Vec::new();
        let mut boundary: Vec<(u32, u32)> = Vec::new();
        let add = |p: u32, stamp: &mut [u32], global: &mut Vec<u32>| {
            if stamp[p as usize] != epoch {
                stamp[p as usize] = epoch;
                global.push(p);
            }
        };
        for &t in &mesh.dropped {
            let v = mesh.tris[t as usize];
            for j in 0..3 {
                if self.first[v[j] as usize] <= l {
                    add(v[j], &mut self.stamp, &mut global);
                }
                let u = mesh.twin[t as usize][j];
                if u != NONE && mesh.kept[u as usize] {
                    let (a, b) = (v[(j + 1) % 3], v[j]);
                    boundary.push((a, b));
                    add(a, &mut self.stamp, &mut global);
                    add(b, &mut self.stamp, &mut global);
                }
            }
        }
        for &(t, j) in &mesh.hull_edges {
            if mesh.kept[t as usize] {
                let v = mesh.tris[t as usize];
                let (a, b) = (v[j], v[(j + 1) % 3]);
                boundary.push((a, b));
                add(a, &mut self.stamp, &mut global);
                add(b, &mut self.stamp, &mut global);
            }
        }
        for &r in &self.repairs {
            if self.tile_first[r as usize] > l {
                add(r, &mut self.stamp, &mut global);
            }
        }
        for &p in &global {
            let f = &mut self.first[p as usize];
            *f = (*f).min(l);
        }
        let local: HashMap<u32, u32> = global
            .iter()
            .enumerate()
            .map(|(i, &p)| (p, i as u32))
            .collect();
        let local_xy: Vec<Point> = global.iter().map(|&p| self.xy[p as usize]).collect();
        let segments: Vec<(u32, u32)> = boundary
            .iter()
            .map(|&(a, b)| (local[&a], local[&b]))
            .collect();
        let (cdt, _) = Cdt::bulk_with_constraints(local_xy, &segments)
            .map_err(|e| BuildError::Degenerate(format!("a seam region of level {l}: {e}")))?;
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
        // The data points of the region (in the tile triangles not kept), measured.
        let epoch = self.next_epoch();
        let mut measured: Vec<(u32, f64)> = Vec::new();
        let mut worst: HashMap<usize, (f64, u32)> = HashMap::new();
        let mut hint: Option<TriangleId> = None;
        let mut near: Vec<u32> = Vec::new();
        for &t in &mesh.dropped {
            let c = self.corners(mesh.tris[t as usize]);
            near.clear();
            near.extend(self.grid.in_box(bbox(c)));
            for &p in &near {
                let q = self.xy[p as usize];
                if self.stamp[p as usize] == epoch
                    || self.is_vertex(p, l)
                    || !in_closed_triangle(c, q)
                {
                    continue;
                }
                self.stamp[p as usize] = epoch;
                let lt = match cdt.locate(q, hint) {
                    Location::InTriangle(lt) => lt,
                    Location::OnEdge(e) => e.triangle(),
                    other => {
                        return Err(BuildError::Degenerate(format!(
                            "data point {p} of a seam region of level {l} is not in its mesh ({other:?})"
                        )))
                    }
                };
                hint = Some(lt);
                let lv = cdt.triangle(lt).map(|w| global[w.index()]);
                let e = (self.z[p as usize] - interpolate(self.with_z(lv), q)).abs();
                measured.push((p, e));
                if e > eps {
                    let w = worst.entry(lt.index()).or_insert((e, p));
                    if e > w.0 || (e == w.0 && p < w.1) {
                        *w = (e, p);
                    }
                }
            }
        }
        let mut over: Vec<u32> = worst.into_values().map(|(_, p)| p).collect();
        over.sort_unstable();
        Ok(Round {
            cdt,
            global,
            outside,
            measured,
            over,
        })
    }
}

/// A grid of the data points `ids` by position (about two per cell).
fn point_grid(xy: &[Point], ids: &[u32]) -> CellGrid {
    let boxes: Vec<[f64; 4]> = ids
        .iter()
        .map(|&p| {
            let q = xy[p as usize];
            [q.x, q.y, q.x, q.y]
        })
        .collect();
    let layout = Layout::by_count(
        bounds(boxes.iter().copied()),
        (ids.len() / 2).max(1) as f64,
        4096,
        f64::MIN_POSITIVE,
    );
    let grid = CellGrid::new(layout, &boxes);
    // The grid's items are indices into `ids`: make them point ids.
    grid.map_items(|i| ids[i as usize])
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

/// The merged pyramid's triangle records with their lifetimes, and the links.
#[derive(Default)]
struct Records {
    triangles: Vec<Triangle>,
    /// The records alive at the last level, by their vertices.
    open: HashMap<[u32; 3], u32>,
    links: Vec<Link>,
}

impl Records {
    /// Level `l` has the triangles `tris`: each continues the record with its vertices or
    /// opens one; the records not continued end at `l - 1` and are linked to the new ones
    /// they overlap.
    fn level(&mut self, l: u32, tris: &[[u32; 3]], xy: &[Point]) {
        let mut now: HashMap<[u32; 3], u32> = HashMap::with_capacity(tris.len());
        let mut born: Vec<u32> = Vec::new();
        for &v in tris {
            let key = canonical(v);
            let rec = match self.open.remove(&key) {
                Some(rec) => rec,
                None => {
                    self.triangles.push(Triangle {
                        v,
                        first_level: l,
                        last_level: NONE,
                    });
                    born.push(self.triangles.len() as u32 - 1);
                    self.triangles.len() as u32 - 1
                }
            };
            now.insert(key, rec);
        }
        let mut replaced: Vec<u32> = std::mem::replace(&mut self.open, now)
            .into_values()
            .collect();
        replaced.sort_unstable();
        if replaced.is_empty() {
            return;
        }
        let children: Vec<[u32; 3]> = born.iter().map(|&r| self.triangles[r as usize].v).collect();
        let finder = TriangleGrid::new(xy, &children);
        let corners = |v: [u32; 3]| v.map(|p| xy[p as usize]);
        let mut found: Vec<u32> = Vec::new();
        for &rec in &replaced {
            self.triangles[rec as usize].last_level = l - 1;
            let parent = corners(self.triangles[rec as usize].v);
            found.clear();
            found.extend(finder.candidates_in_box(bbox(parent)));
            found.sort_unstable();
            found.dedup();
            for &i in &found {
                if overlap(parent, corners(children[i as usize])) {
                    self.links.push(Link {
                        parent: rec,
                        child: born[i as usize],
                    });
                }
            }
        }
    }

    /// The records with every open lifetime closed at `last`, and the links sorted.
    fn finish(mut self, last: u32) -> (Vec<Triangle>, Vec<Link>) {
        for t in &mut self.triangles {
            if t.last_level == NONE {
                t.last_level = last;
            }
        }
        self.links.sort_unstable();
        self.links.dedup();
        (self.triangles, self.links)
    }
}
