//! Point queries and the consistency check of the blocks and their R*Tree indexes.

use crate::block;
use crate::source::{Box6, Tree};
use crate::{Store, StoreError};
use cdp_pyramid::geom::height_in_triangle;
use cdp_pyramid::Point3;
use std::collections::HashMap;

impl Store {
    /// The height of level `level` at `(x, y)`: the linear interpolation on a triangle of
    /// the level whose closed area contains the point, or `None` if no triangle does (the
    /// point is outside the level's triangulation).
    ///
    /// Candidates are the triangles of the blocks whose R*Tree box contains the point;
    /// containment is exact ([`cdp_pyramid::geom::height_in_triangle`], the boundary
    /// counts). Where several triangles contain the point (on a shared edge or vertex) the
    /// one with the smallest id is used; at a vertex the result is exactly the vertex's `z`.
    ///
    /// Fails with [`StoreError::NoSuchLevel`] for a level that is not in the file and with
    /// [`StoreError::InvalidPoint`] for a non-finite coordinate.
    pub fn height(&self, level: u32, x: f64, y: f64) -> Result<Option<f64>, StoreError> {
        self.level_info(level)?;
        if !(x.is_finite() && y.is_finite()) {
            return Err(StoreError::InvalidPoint { x, y });
        }
        let q = cdp_pyramid::geom::Point::new(x, y);
        for (_, mesh) in self.blocks(level, Some([x, y, x, y]))? {
            for i in 0..mesh.corners.len() {
                let t = mesh.corner_coords(i).map(|p| [p.x, p.y, p.z]);
                if let Some(z) = height_in_triangle(t, q) {
                    return Ok(Some(z));
                }
            }
        }
        Ok(None)
    }

    /// Checks the blocks and the R*Tree indexes against each other and against the points,
    /// and returns one message per problem (empty if all is consistent):
    ///
    /// - the point chunks and the triangle blocks each hold every id of `0..count` once, in
    ///   runs that follow each other; every blob decodes;
    /// - a block's vertex ids are ascending point ids and its coordinates are those of the
    ///   points, bit for bit; its lifetime lies within the levels; its children are
    ///   triangles, and the blocks hold as many links as the meta counts;
    /// - every block (constraint edge) has exactly one entry in `triangle_blocks_rtree`
    ///   (`edges_rtree`) with its first id (its id), whose box contains the exact xy box of
    ///   its vertices (end points) and whose level range equals its lifetime; no entry lacks
    ///   its block (edge); an edge's coordinates are its end points';
    /// - SQLite's own `rtreecheck()` accepts both trees' structure.
    ///
    /// Each message names the block (first triangle id) or edge. Fails only if the file
    /// cannot be read.
    pub fn check_index(&self) -> Result<Vec<String>, StoreError> {
        let mut out = self.source.index_structure()?;
        let points = self.checked_points(self.indexed_points()?, &mut out)?;
        self.check_blocks(&points, &mut out)?;
        self.check_edges(&points, &mut out)?;
        Ok(out)
    }

    /// The ids of the points the blocks and the edges refer to, ascending (those of the
    /// blocks that decode).
    fn indexed_points(&self) -> Result<Vec<u32>, StoreError> {
        let mut ids: Vec<u32> = Vec::new();
        self.source.blocks_in_order(&mut |b| {
            if let Ok(mesh) = block::decode_mesh(&b.mesh, b.count.max(0) as u32) {
                ids.extend_from_slice(&mesh.vertices);
            }
            Ok(())
        })?;
        let ends = self.source.edge_ends()?;
        ids.extend(
            ends.iter()
                .flat_map(|r| r.ends)
                .filter_map(|v| u32::try_from(v).ok()),
        );
        ids.sort_unstable();
        ids.dedup();
        Ok(ids)
    }

    /// The points `ids` (ascending) as the chunks hold them, checking that the chunks
    /// follow each other from 0 and decode; a point of a chunk that does not decode, or
    /// beyond the count, is missing (`None`). Reads the chunks one at a time.
    fn checked_points(&self, ids: Vec<u32>, out: &mut Vec<String>) -> Result<Known, StoreError> {
        let n = self.info().counts.points as usize;
        let mut points = Known {
            at: vec![None; ids.len()],
            ids,
        };
        let mut next = 0i64;
        self.source.point_chunks(&mut |first, count, data| {
            if first != next {
                out.push(format!(
                    "point chunk {first}: starts at {first}, the chunks before end at {next}"
                ));
            }
            next = first + count;
            match block::decode_points(data, count as usize) {
                Err(e) => out.push(format!("point chunk {first}: {e}")),
                Ok((p, _)) => {
                    let end = (first + p.len() as i64).min(n as i64);
                    let from = points.ids.partition_point(|&v| (v as i64) < first);
                    for i in from..points.ids.len() {
                        let v = points.ids[i] as i64;
                        if v >= end {
                            break;
                        }
                        points.at[i] = Some(p[(v - first) as usize]);
                    }
                }
            }
            Ok(())
        })?;
        if next != n as i64 {
            out.push(format!(
                "point chunks end at {next}, the meta counts {n} points"
            ));
        }
        Ok(points)
    }

    fn check_blocks(&self, points: &Known, out: &mut Vec<String>) -> Result<(), StoreError> {
        let c = self.info().counts;
        let levels = self.info().levels.len() as u32;
        let mut entries = self.source.index_entries(Tree::Blocks)?;
        let tree = self.source.index_name(Tree::Blocks);
        let mut next = 0i64;
        let mut links = 0u64;
        self.source.blocks_in_order(&mut |b| {
            let (first, count) = (b.first, b.count);
            let [fl, ll] = b.life;
            let name = format!("triangle block {first}");
            if first != next {
                out.push(format!(
                    "{name}: starts at {first}, the blocks before end at {next} (each triangle must be in exactly one block)"
                ));
            }
            if count < 1 {
                out.push(format!("{name}: holds {count} triangles"));
            }
            next = first + count.max(0);
            if !(0 <= fl && fl <= ll && ll < levels as i64) {
                out.push(format!(
                    "{name}: lifetime [{fl}, {ll}] not within levels 0..{levels}"
                ));
            }
            let count = count.max(0) as u32;
            match block::decode_children(b.children.as_deref(), count) {
                Err(e) => out.push(format!("{name}: children: {e}")),
                Ok(ch) => {
                    links += ch.children.len() as u64;
                    if let Some(t) = ch.children.iter().find(|&&t| t as u64 >= c.triangles) {
                        out.push(format!("{name}: child {t} is not a triangle"));
                    }
                }
            }
            let mesh = match block::decode_mesh(&b.mesh, count) {
                Err(e) => {
                    out.push(format!("{name}: mesh: {e}"));
                    return Ok(());
                }
                Ok(m) => m,
            };
            if mesh.vertices.windows(2).any(|w| w[0] >= w[1]) {
                out.push(format!("{name}: vertex ids not ascending"));
            }
            let mut exact = [
                f64::INFINITY,
                f64::INFINITY,
                f64::NEG_INFINITY,
                f64::NEG_INFINITY,
            ];
            for (&v, q) in mesh.vertices.iter().zip(&mesh.coords) {
                match points.get(v as i64) {
                    Some(p)
                        if [p.x, p.y, p.z].map(f64::to_bits)
                            == [q.x, q.y, q.z].map(f64::to_bits) => {}
                    Some(p) => out.push(format!(
                        "{name}: vertex {v} at {q:?}, the point is at {p:?}"
                    )),
                    _ => out.push(format!("{name}: vertex {v} is not a point")),
                }
                exact = grow(exact, q.x, q.y);
            }
            let e = match entries.remove(&first).as_deref() {
                None | Some([]) => {
                    out.push(format!("{name}: no entry in {tree}"));
                    return Ok(());
                }
                Some([e]) => *e,
                Some(more) => {
                    out.push(format!(
                        "{name}: {} entries in {tree}, expected 1",
                        more.len()
                    ));
                    more[0]
                }
            };
            check_entry(&name, tree, e, exact, [fl, ll], out);
            Ok(())
        })?;
        if next != c.triangles as i64 {
            out.push(format!(
                "triangle blocks end at {next}, the meta counts {} triangles",
                c.triangles
            ));
        }
        if links != c.links {
            out.push(format!(
                "the blocks hold {links} links, the meta counts {}",
                c.links
            ));
        }
        orphans(entries, tree, "has no block", out);
        Ok(())
    }

    fn check_edges(&self, points: &Known, out: &mut Vec<String>) -> Result<(), StoreError> {
        let mut entries = self.source.index_entries(Tree::Edges)?;
        let tree = self.source.index_name(Tree::Edges);
        for row in self.source.edge_ends()? {
            let id = row.id;
            let name = format!("edge {id}");
            let ends = row.ends;
            let life = row.life;
            let mut exact = [
                f64::INFINITY,
                f64::INFINITY,
                f64::NEG_INFINITY,
                f64::NEG_INFINITY,
            ];
            for (k, &v) in ends.iter().enumerate() {
                let row = row.coords[k];
                match points.get(v) {
                    Some(p) => {
                        // REAL columns read -0.0 back as 0.0: compared as values.
                        if [p.x, p.y, p.z] != row {
                            out.push(format!(
                                "{name}: end point {v} at {row:?}, the point is at {p:?}"
                            ));
                        }
                        exact = grow(exact, p.x, p.y);
                    }
                    _ => out.push(format!("{name}: end point {v} is not a point")),
                }
            }
            match entries.remove(&id).as_deref() {
                None | Some([]) => out.push(format!("{name}: no entry in {tree}")),
                Some([e]) => check_entry(&name, tree, *e, exact, life, out),
                Some(more) => out.push(format!(
                    "{name}: {} entries in {tree}, expected 1",
                    more.len()
                )),
            }
        }
        orphans(entries, tree, "has no row in edges", out);
        Ok(())
    }
}

/// Some points by id, as the chunks hold them: `None` for one no chunk holds (decoded).
struct Known {
    /// Ascending point ids.
    ids: Vec<u32>,
    at: Vec<Option<Point3>>,
}

impl Known {
    fn get(&self, v: i64) -> Option<Point3> {
        let v = u32::try_from(v).ok()?;
        self.ids.binary_search(&v).ok().and_then(|i| self.at[i])
    }
}

/// One message per entry left in `entries` (those nothing claimed), by id.
fn orphans(entries: HashMap<i64, Vec<Box6>>, tree: &str, what: &str, out: &mut Vec<String>) {
    let mut ids: Vec<i64> = entries.into_keys().collect();
    ids.sort_unstable();
    out.extend(
        ids.into_iter()
            .map(|id| format!("{tree}: entry {id} {what}")),
    );
}

/// `b` grown to hold the point `(x, y)`.
fn grow(b: [f64; 4], x: f64, y: f64) -> [f64; 4] {
    [b[0].min(x), b[1].min(y), b[2].max(x), b[3].max(y)]
}

/// Checks one R*Tree entry `e` against the exact box `[min_x, min_y, max_x, max_y]` of what
/// it indexes (if known: an empty box is not checked) and its lifetime.
fn check_entry(
    name: &str,
    tree: &str,
    e: Box6,
    exact: [f64; 4],
    life: [i64; 2],
    out: &mut Vec<String>,
) {
    let known = exact[0] <= exact[2];
    if known && !(e[0] <= exact[0] && e[1] >= exact[2] && e[2] <= exact[1] && e[3] >= exact[3]) {
        out.push(format!(
            "{name}: {tree} box x [{}, {}] y [{}, {}] does not contain its vertices' box x [{}, {}] y [{}, {}]",
            e[0], e[1], e[2], e[3], exact[0], exact[2], exact[1], exact[3]
        ));
    }
    if e[4] != life[0] as f64 || e[5] != life[1] as f64 {
        out.push(format!(
            "{name}: {tree} level range [{}, {}] differs from its lifetime [{}, {}]",
            e[4], e[5], life[0], life[1]
        ));
    }
}
