//! Reading a pyramid file: opening it, and the queries that decode its triangle blocks.

use crate::block::{self, Mesh};
use crate::cache::BlockCache;
use crate::json::{bounds_from_json, levels_from_json};
use crate::{StoreError, APPLICATION_ID, FORMAT_VERSION};
use cdp_pyramid::geom::{segment_meets_box, triangle_meets_box, Point};
use cdp_pyramid::{
    Bounds, ConstraintEdge, EdgeKind, LevelInfo, Link, Meta, Point3, Pyramid, Segment, Triangle,
};
use rusqlite::{params, Connection, OpenFlags, OptionalExtension};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Row counts of the tables of a pyramid file.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Counts {
    pub points: u64,
    pub triangles: u64,
    pub edges: u64,
    pub links: u64,
    pub segments: u64,
    /// The footprint's rings and their vertices (rows of `footprint`; 0 when the surface is
    /// the convex hull of the points).
    pub footprint_rings: u64,
    pub footprint_vertices: u64,
}

/// What [`Store::open`] read from the meta table, plus the file's size.
#[derive(Clone, Debug, PartialEq)]
pub struct StoredInfo {
    pub path: PathBuf,
    pub format_version: u32,
    /// The writer, e.g. "cdp-store 0.1.0", if recorded.
    pub generator: Option<String>,
    /// When the file was written, UTC, `YYYY-MM-DDTHH:MM:SSZ`.
    pub created_at: String,
    pub levels: Vec<LevelInfo>,
    pub bounds: Bounds,
    pub meta: Meta,
    pub counts: Counts,
    /// Size of the file in bytes.
    pub file_size: u64,
}

/// The triangles of one level in a window, with their vertices and the level's constraint
/// edges in the window.
#[derive(Clone, Debug, PartialEq)]
pub struct LevelMesh {
    pub level: u32,
    /// ε of the level.
    pub epsilon: f64,
    /// E(CDT_level), the largest vertical error of the level.
    pub max_error: f64,
    /// The vertices of the triangles and constraint edges below, sorted by point id.
    pub vertices: Vec<(u32, Point3)>,
    /// `(triangle id, vertex ids)`, sorted by triangle id.
    pub triangles: Vec<(u32, [u32; 3])>,
    /// `(a, b, kind)` of the constraint edges of the level meeting the window, sorted by
    /// edge id.
    pub constraints: Vec<(u32, u32, EdgeKind)>,
    /// Per triangle (parallel to `triangles`), the indices of its corners in `vertices`.
    pub triangle_corners: Vec<[u32; 3]>,
    /// Per constraint edge (parallel to `constraints`), the indices of its end points in
    /// `vertices`.
    pub constraint_ends: Vec<[u32; 2]>,
}

impl LevelMesh {
    /// The index of point `id` in `vertices` (sorted by id): how the mesh encodings refer to
    /// a vertex (`triangle_corners` and `constraint_ends` hold those of the triangles and
    /// edges). Panics if the mesh does not hold that point.
    pub fn index_of(&self, id: u32) -> usize {
        self.vertices
            .binary_search_by_key(&id, |v| v.0)
            .expect("level_window returns every vertex it refers to")
    }
}

/// A pyramid file opened read-only. `Send`: each thread may open (or be handed) its own.
#[derive(Debug)]
pub struct Store {
    pub(crate) conn: Connection,
    info: StoredInfo,
    /// Where window queries find their decoded blocks, if shared ([`Store::use_block_cache`]).
    pub(crate) block_cache: Option<Arc<BlockCache>>,
}

const TABLES: [&str; 8] = [
    "meta",
    "point_chunks",
    "triangle_blocks",
    "triangle_blocks_rtree",
    "edges",
    "edges_rtree",
    "segments",
    "footprint",
];

const REQUIRED_META: [&str; 8] = [
    "format_version",
    "application_id",
    "levels",
    "bounds",
    "sources",
    "build_params",
    "created_at",
    "counts",
];

pub(crate) fn corrupt(msg: impl Into<String>) -> StoreError {
    StoreError::Corrupt(msg.into())
}

fn check_window(b: [f64; 4]) -> Result<(), StoreError> {
    if b.iter().all(|v| v.is_finite()) && b[0] <= b[2] && b[1] <= b[3] {
        Ok(())
    } else {
        Err(StoreError::InvalidWindow(b))
    }
}

fn parse_kind(s: &str) -> Result<EdgeKind, StoreError> {
    match s {
        "real" => Ok(EdgeKind::Real),
        "generalized" => Ok(EdgeKind::Generalized),
        _ => Err(corrupt(format!("unknown edge kind {s:?}"))),
    }
}

/// The blocks of level ?5 whose R*Tree box meets the box `[?1, ?2, ?3, ?4]`.
pub(crate) const BLOCK_RTREE_SQL: &str = "SELECT b.first_id, b.count, b.mesh
     FROM triangle_blocks_rtree AS r CROSS JOIN triangle_blocks AS b ON b.first_id = r.id
     WHERE r.max_x >= ?1 AND r.min_x <= ?3 AND r.max_y >= ?2 AND r.min_y <= ?4
       AND r.min_level <= ?5 AND r.max_level >= ?5
       AND b.first_level <= ?5 AND b.last_level >= ?5";
/// The first ids of the blocks of [`BLOCK_RTREE_SQL`].
const BLOCK_RTREE_IDS_SQL: &str = "SELECT b.first_id
     FROM triangle_blocks_rtree AS r CROSS JOIN triangle_blocks AS b ON b.first_id = r.id
     WHERE r.max_x >= ?1 AND r.min_x <= ?3 AND r.max_y >= ?2 AND r.min_y <= ?4
       AND r.min_level <= ?5 AND r.max_level >= ?5
       AND b.first_level <= ?5 AND b.last_level >= ?5";
/// One block, as [`block_from_row`] reads it.
const BLOCK_BY_ID_SQL: &str =
    "SELECT first_id, count, mesh FROM triangle_blocks WHERE first_id = ?1";
/// Every block, whole, in id order.
pub(crate) const BLOCKS_IN_ORDER_SQL: &str =
    "SELECT first_id, count, first_level, last_level, mesh, children
     FROM triangle_blocks ORDER BY first_id";
const BLOCK_LEVEL_SQL: &str = "SELECT first_id, count, mesh FROM triangle_blocks
     WHERE first_level <= ?1 AND last_level >= ?1 ORDER BY first_id";
const EDGE_RTREE_SQL: &str = "SELECT e.id, e.a, e.b, e.kind, e.ax, e.ay, e.az, e.bx, e.by, e.bz
     FROM edges_rtree AS r CROSS JOIN edges AS e ON e.id = r.id
     WHERE r.max_x >= ?1 AND r.min_x <= ?3 AND r.max_y >= ?2 AND r.min_y <= ?4
       AND r.min_level <= ?5 AND r.max_level >= ?5
       AND e.first_level <= ?5 AND e.last_level >= ?5";
const EDGE_LEVEL_SQL: &str = "SELECT id, a, b, kind, ax, ay, az, bx, by, bz FROM edges
     WHERE first_level <= ?1 AND last_level >= ?1 ORDER BY id";
/// The columns of a whole edge row, as [`edge_from_row`] reads them.
const EDGE_COLUMNS: &str = "id, a, b, kind, first_level, last_level, line_ids, path";

/// An edge row selected with [`EDGE_COLUMNS`]: its id and the edge.
fn edge_from_row(r: &rusqlite::Row) -> Result<(i64, ConstraintEdge), StoreError> {
    let id: i64 = r.get(0)?;
    let kind: String = r.get(3)?;
    let line_ids: String = r.get(6)?;
    let path: String = r.get(7)?;
    Ok((
        id,
        ConstraintEdge {
            a: r.get(1)?,
            b: r.get(2)?,
            kind: parse_kind(&kind)?,
            first_level: r.get(4)?,
            last_level: r.get(5)?,
            line_ids: serde_json::from_str(&line_ids)
                .map_err(|e| corrupt(format!("edge {id}: line_ids: {e}")))?,
            path: serde_json::from_str(&path)
                .map_err(|e| corrupt(format!("edge {id}: path: {e}")))?,
        },
    ))
}

/// An edge of a window query: id, end points, kind, and the end points' coordinates.
type WindowEdge = (u32, u32, u32, EdgeKind, [Point3; 2]);

/// A row of [`EDGE_RTREE_SQL`] or [`EDGE_LEVEL_SQL`].
fn window_edge(r: &rusqlite::Row) -> Result<WindowEdge, StoreError> {
    let kind: String = r.get(3)?;
    let at = |i: usize| -> rusqlite::Result<Point3> {
        Ok(Point3 {
            x: r.get(i)?,
            y: r.get(i + 1)?,
            z: r.get(i + 2)?,
        })
    };
    Ok((
        r.get(0)?,
        r.get(1)?,
        r.get(2)?,
        parse_kind(&kind)?,
        [at(4)?, at(7)?],
    ))
}

/// A block as selected by [`BLOCK_RTREE_SQL`] or [`BLOCK_LEVEL_SQL`], decoded.
pub(crate) fn block_from_row(r: &rusqlite::Row) -> Result<(u32, Mesh), StoreError> {
    let first: u32 = r.get(0)?;
    let count: u32 = r.get(1)?;
    let data = blob(r, 2)?;
    let mesh = block::decode_mesh(data, count)
        .map_err(|e| corrupt(format!("triangle block {first}: mesh: {e}")))?;
    Ok((first, mesh))
}

/// Column `i` of `r`, a BLOB.
pub(crate) fn blob<'r>(r: &'r rusqlite::Row, i: usize) -> Result<&'r [u8], StoreError> {
    r.get_ref(i)?
        .as_blob()
        .map_err(|e| corrupt(format!("column {i}: {e}")))
}

/// Column `i` of `r`, a BLOB or NULL.
pub(crate) fn opt_blob<'r>(r: &'r rusqlite::Row, i: usize) -> Result<Option<&'r [u8]>, StoreError> {
    r.get_ref(i)?
        .as_blob_or_null()
        .map_err(|e| corrupt(format!("column {i}: {e}")))
}

pub(crate) fn xy(q: Point3) -> Point {
    Point::new(q.x, q.y)
}

/// Checks that the `i`-th row of `table` read in id order has id `i`.
fn dense(table: &str, i: usize, id: i64) -> Result<(), StoreError> {
    if id == i as i64 {
        Ok(())
    } else {
        Err(corrupt(format!("{table}: id {id} where {i} was expected")))
    }
}

impl Store {
    /// Opens a pyramid file read-only (a file without write permission is fine).
    ///
    /// Refuses, with [`StoreError::NotAPyramid`], a file that is not SQLite, an SQLite
    /// file without the cdp `application_id`, and a file whose tables or meta keys are
    /// missing (such as the temporary file of an interrupted write); with
    /// [`StoreError::UnsupportedVersion`] a pyramid of another format version.
    pub fn open(path: &Path) -> Result<Store, StoreError> {
        let md = std::fs::metadata(path).map_err(|e| StoreError::io(path, e))?;
        let not = |reason: String| StoreError::NotAPyramid {
            path: path.to_owned(),
            reason,
        };
        if !md.is_file() {
            return Err(not("not a regular file".into()));
        }
        let conn = Connection::open_with_flags(
            path,
            OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX,
        )?;
        // Map the file and keep a larger page cache: the blocks of a window are read from
        // memory once the file is in the OS cache.
        let _ = conn.execute_batch("PRAGMA mmap_size = 1073741824; PRAGMA cache_size = -65536;");
        let app: i64 = conn
            .query_row("PRAGMA application_id", [], |r| r.get(0))
            .map_err(|e| not(format!("not an SQLite database ({e})")))?;
        if app != APPLICATION_ID as i64 {
            return Err(not(format!(
                "application_id is {app:#x}, expected {APPLICATION_ID:#x}"
            )));
        }
        let version: i64 = conn.query_row("PRAGMA user_version", [], |r| r.get(0))?;
        if version != FORMAT_VERSION as i64 {
            return Err(StoreError::UnsupportedVersion {
                path: path.to_owned(),
                found: version,
                supported: FORMAT_VERSION,
            });
        }
        let tables: Vec<String> = conn
            .prepare("SELECT name FROM sqlite_master WHERE type = 'table'")?
            .query_map([], |r| r.get(0))?
            .collect::<Result<_, _>>()?;
        if let Some(t) = TABLES.iter().find(|t| !tables.iter().any(|n| n == *t)) {
            return Err(not(format!(
                "incomplete: table {t} is missing (an interrupted write?)"
            )));
        }
        let meta: HashMap<String, Option<String>> = conn
            .prepare("SELECT key, value FROM meta")?
            .query_map([], |r| Ok((r.get(0)?, r.get(1)?)))?
            .collect::<Result<_, _>>()?;
        if let Some(k) = REQUIRED_META
            .iter()
            .find(|k| !matches!(meta.get(**k), Some(Some(_))))
        {
            return Err(not(format!(
                "incomplete: meta key {k} is missing (an interrupted write?)"
            )));
        }
        let get = |k: &str| meta[k].as_deref().expect("checked above");
        let fv = get("format_version");
        if fv != FORMAT_VERSION.to_string() {
            return Err(StoreError::UnsupportedVersion {
                path: path.to_owned(),
                found: fv.parse().unwrap_or(-1),
                supported: FORMAT_VERSION,
            });
        }
        if get("application_id") != APPLICATION_ID.to_string() {
            return Err(not(format!(
                "meta application_id is {:?}, expected {APPLICATION_ID}",
                get("application_id")
            )));
        }
        let bad = |k: &str, e: String| corrupt(format!("meta {k}: {e}"));
        let levels = levels_from_json(get("levels")).map_err(|e| bad("levels", e))?;
        let bounds = bounds_from_json(get("bounds")).map_err(|e| bad("bounds", e))?;
        let sources: Vec<String> =
            serde_json::from_str(get("sources")).map_err(|e| bad("sources", e.to_string()))?;
        let build_params: serde_json::Value = serde_json::from_str(get("build_params"))
            .map_err(|e| bad("build_params", e.to_string()))?;
        let cv: serde_json::Value =
            serde_json::from_str(get("counts")).map_err(|e| bad("counts", e.to_string()))?;
        let count = |k: &str| {
            cv.get(k)
                .and_then(serde_json::Value::as_u64)
                .ok_or_else(|| bad("counts", format!("no integer {k:?}")))
        };
        let counts = Counts {
            points: count("points")?,
            triangles: count("triangles")?,
            edges: count("edges")?,
            links: count("links")?,
            segments: count("segments")?,
            footprint_rings: conn.query_row(
                "SELECT count(DISTINCT line_id) FROM footprint",
                [],
                |r| r.get(0),
            )?,
            footprint_vertices: conn
                .query_row("SELECT count(*) FROM footprint", [], |r| r.get(0))?,
        };
        // Ids are dense from 0: the end of the last block (chunk) or the largest id tells
        // the row count (cheaply, no scan).
        for (table, end, n) in [
            ("point_chunks", "first_id + count", counts.points),
            ("triangle_blocks", "first_id + count", counts.triangles),
            ("edges", "id + 1", counts.edges),
            ("segments", "id + 1", counts.segments),
        ] {
            let key = if table == "edges" || table == "segments" {
                "id"
            } else {
                "first_id"
            };
            let next: i64 = conn
                .query_row(
                    &format!("SELECT {end} FROM {table} ORDER BY {key} DESC LIMIT 1"),
                    [],
                    |r| r.get(0),
                )
                .optional()?
                .unwrap_or(0);
            if next != n as i64 {
                return Err(corrupt(format!(
                    "meta counts {n} rows of {table} but its last row ends at id {next}"
                )));
            }
        }
        let info = StoredInfo {
            path: path.to_owned(),
            format_version: FORMAT_VERSION,
            generator: meta.get("generator").cloned().flatten(),
            created_at: get("created_at").to_owned(),
            levels,
            bounds,
            meta: Meta {
                crs: meta.get("crs").cloned().flatten(),
                sources,
                build_params,
            },
            counts,
            file_size: md.len(),
        };
        Ok(Store {
            conn,
            info,
            block_cache: None,
        })
    }

    pub fn info(&self) -> &StoredInfo {
        &self.info
    }

    pub(crate) fn level_info(&self, level: u32) -> Result<&LevelInfo, StoreError> {
        self.info
            .levels
            .get(level as usize)
            .ok_or(StoreError::NoSuchLevel {
                level,
                levels: self.info.levels.len(),
            })
    }

    /// The decoded blocks of level `level` whose R*Tree box meets `bbox` (all of the
    /// level's if `None`), sorted by first id; those of a window from the block cache if
    /// the store has one.
    pub(crate) fn blocks(
        &self,
        level: u32,
        bbox: Option<[f64; 4]>,
    ) -> Result<Vec<(u32, Arc<Mesh>)>, StoreError> {
        let k = level as i64;
        let mut out = Vec::new();
        match (bbox, &self.block_cache) {
            (None, _) => {
                let mut st = self.conn.prepare_cached(BLOCK_LEVEL_SQL)?;
                let mut rows = st.query(params![k])?;
                while let Some(r) = rows.next()? {
                    let (first, mesh) = block_from_row(r)?;
                    out.push((first, Arc::new(mesh)));
                }
            }
            (Some(b), None) => {
                let mut st = self.conn.prepare_cached(BLOCK_RTREE_SQL)?;
                let mut rows = st.query(params![b[0], b[1], b[2], b[3], k])?;
                while let Some(r) = rows.next()? {
                    let (first, mesh) = block_from_row(r)?;
                    out.push((first, Arc::new(mesh)));
                }
            }
            (Some(b), Some(cache)) => {
                let ids: Vec<u32> = self
                    .conn
                    .prepare_cached(BLOCK_RTREE_IDS_SQL)?
                    .query_map(params![b[0], b[1], b[2], b[3], k], |r| r.get(0))?
                    .collect::<Result<_, _>>()?;
                let mut st = self.conn.prepare_cached(BLOCK_BY_ID_SQL)?;
                for first in ids {
                    let mesh = cache.get_or_decode(first, || {
                        let mut rows = st.query(params![first])?;
                        let r = rows
                            .next()?
                            .ok_or_else(|| corrupt(format!("triangle block {first} is missing")))?;
                        Ok(block_from_row(r)?.1)
                    })?;
                    out.push((first, mesh));
                }
            }
        }
        out.sort_unstable_by_key(|b| b.0);
        Ok(out)
    }

    /// The triangles of level `level` meeting the closed window `bbox`
    /// (`[min_x, min_y, max_x, max_y]`; all of the level if `None`), their vertices, and
    /// the constraint edges of the level meeting the window.
    ///
    /// Candidates come from the R*Trees (the triangle blocks' and the edges', whose float32
    /// boxes are rounded outward) and are then filtered exactly: a triangle is returned iff
    /// the closed triangle and the closed window share a point, an edge iff the closed
    /// segment and the window do.
    pub fn level_window(
        &self,
        level: u32,
        bbox: Option<[f64; 4]>,
    ) -> Result<LevelMesh, StoreError> {
        let li = self.level_info(level)?;
        if let Some(b) = bbox {
            check_window(b)?;
        }
        let k = level as i64;
        let mut triangles: Vec<(u32, [u32; 3])> = Vec::new();
        // The vertices as the blocks (then the edges) hold them, a point of several blocks
        // once per block, and the triangles' corners as indices into them; sorted and made
        // unique below, with each entry's index in the result kept for the corners.
        let blocks = self.blocks(level, bbox)?;
        let (nt, nv) = blocks.iter().fold((0, 0), |(t, v), (_, m)| {
            (t + m.corners.len(), v + m.vertices.len())
        });
        triangles.reserve(nt);
        let mut corners: Vec<[u32; 3]> = Vec::with_capacity(nt);
        let mut found: Vec<(u32, Point3)> = Vec::with_capacity(nv);
        const UNUSED: u32 = u32::MAX;
        let mut local: Vec<u32> = Vec::new();
        for (first, mesh) in blocks {
            // A block inside the window is kept whole, unfiltered.
            let filter = bbox.filter(|b| {
                let m = mesh.bbox();
                !(b[0] <= m[0] && m[2] <= b[2] && b[1] <= m[1] && m[3] <= b[3])
            });
            local.clear();
            local.resize(mesh.vertices.len(), UNUSED);
            let from = corners.len();
            for (i, c) in mesh.corners.iter().enumerate() {
                let keep = match filter {
                    None => true,
                    Some(b) => triangle_meets_box(c.map(|c| xy(mesh.coords[c as usize])), b),
                };
                if keep {
                    triangles.push((first + i as u32, mesh.triangle(i)));
                    corners.push(c.map(|c| c as u32));
                    for &c in c {
                        local[c as usize] = 0;
                    }
                }
            }
            // The block's vertices in use, in their (ascending id) order.
            for (i, l) in local.iter_mut().enumerate() {
                if *l != UNUSED {
                    *l = found.len() as u32;
                    found.push((mesh.vertices[i], mesh.coords[i]));
                }
            }
            for c in &mut corners[from..] {
                *c = c.map(|c| local[c as usize]);
            }
        }

        let mut edges: Vec<WindowEdge> = Vec::new();
        match bbox {
            None => {
                let mut st = self.conn.prepare_cached(EDGE_LEVEL_SQL)?;
                let mut rows = st.query(params![k])?;
                while let Some(r) = rows.next()? {
                    edges.push(window_edge(r)?);
                }
            }
            Some(b) => {
                let mut st = self.conn.prepare_cached(EDGE_RTREE_SQL)?;
                let mut rows = st.query(params![b[0], b[1], b[2], b[3], k])?;
                while let Some(r) = rows.next()? {
                    let e = window_edge(r)?;
                    if segment_meets_box(xy(e.4[0]), xy(e.4[1]), b) {
                        edges.push(e);
                    }
                }
                edges.sort_unstable_by_key(|e| e.0);
            }
        }
        // The edges' end points after the blocks' vertices: where both have a point, the
        // blocks' coordinates are kept (bit for bit; an edge row's REAL reads -0.0 as 0.0).
        let mut ends: Vec<[u32; 2]> = Vec::with_capacity(edges.len());
        for e in &edges {
            let n = found.len() as u32;
            found.extend([(e.1, e.4[0]), (e.2, e.4[1])]);
            ends.push([n, n + 1]);
        }
        // By point id, then by place in `found` (a block's entry before an edge's): a
        // vertex in several blocks has the same coordinates in each. The keys are runs
        // already sorted (each block's vertices), which the stable sort merges.
        let mut order: Vec<u64> = found
            .iter()
            .enumerate()
            .map(|(i, v)| (v.0 as u64) << 32 | i as u64)
            .collect();
        order.sort();
        let mut index = vec![0u32; found.len()];
        let mut vertices: Vec<(u32, Point3)> = Vec::with_capacity(found.len());
        for key in order {
            let (id, i) = ((key >> 32) as u32, key as u32 as usize);
            if vertices.last().map(|v| v.0) != Some(id) {
                vertices.push(found[i]);
            }
            index[i] = vertices.len() as u32 - 1;
        }
        let at = |i: &u32| index[*i as usize];
        Ok(LevelMesh {
            level,
            epsilon: li.epsilon,
            max_error: li.max_error,
            vertices,
            triangles,
            constraints: edges.iter().map(|e| (e.1, e.2, e.3)).collect(),
            triangle_corners: corners.iter().map(|c| c.each_ref().map(at)).collect(),
            constraint_ends: ends.iter().map(|e| e.each_ref().map(at)).collect(),
        })
    }

    /// The triangles of the level's blocks whose R*Tree box meets `bbox`: an upper bound
    /// of [`Store::count_window`]'s (and so of the triangles [`Store::level_window`]
    /// returns), read from the R*Tree and the blocks' rows without decoding any block.
    pub fn count_window_blocks(&self, level: u32, bbox: [f64; 4]) -> Result<u64, StoreError> {
        self.level_info(level)?;
        check_window(bbox)?;
        let mut st = self.conn.prepare_cached(
            "SELECT coalesce(sum(b.count), 0)
             FROM triangle_blocks_rtree AS r CROSS JOIN triangle_blocks AS b ON b.first_id = r.id
             WHERE r.max_x >= ?1 AND r.min_x <= ?3 AND r.max_y >= ?2 AND r.min_y <= ?4
               AND r.min_level <= ?5 AND r.max_level >= ?5
               AND b.first_level <= ?5 AND b.last_level >= ?5",
        )?;
        let n = st.query_row(
            params![bbox[0], bbox[1], bbox[2], bbox[3], level as i64],
            |r| r.get(0),
        )?;
        Ok(n)
    }

    /// An upper bound of the number of triangles [`Store::level_window`] returns for
    /// level `level` and the window `bbox`: the triangles of the level's blocks in the
    /// window whose exact bounding box meets it. A block inside the window counts whole
    /// without being decoded; only the blocks on the window's boundary are.
    pub fn count_window(&self, level: u32, bbox: [f64; 4]) -> Result<u64, StoreError> {
        self.level_info(level)?;
        check_window(bbox)?;
        let mut st = self.conn.prepare_cached(
            "SELECT b.first_id, b.count, CASE WHEN r.min_x >= ?1 AND r.max_x <= ?3
                    AND r.min_y >= ?2 AND r.max_y <= ?4 THEN NULL ELSE b.mesh END
             FROM triangle_blocks_rtree AS r CROSS JOIN triangle_blocks AS b ON b.first_id = r.id
             WHERE r.max_x >= ?1 AND r.min_x <= ?3 AND r.max_y >= ?2 AND r.min_y <= ?4
               AND r.min_level <= ?5 AND r.max_level >= ?5
               AND b.first_level <= ?5 AND b.last_level >= ?5",
        )?;
        let mut rows = st.query(params![bbox[0], bbox[1], bbox[2], bbox[3], level as i64])?;
        let mut n = 0u64;
        while let Some(r) = rows.next()? {
            let count: u64 = r.get(1)?;
            if opt_blob(r, 2)?.is_none() {
                n += count;
                continue;
            }
            let (_, mesh) = block_from_row(r)?;
            let apart = |t: [Point3; 3]| {
                let b = cdp_pyramid::geom::bbox(t.map(xy));
                b[2] < bbox[0] || b[0] > bbox[2] || b[3] < bbox[1] || b[1] > bbox[3]
            };
            n += (0..mesh.corners.len())
                .filter(|&i| !apart(mesh.corner_coords(i)))
                .count() as u64;
        }
        Ok(n)
    }

    /// The block holding triangle `id`: its first id, count, lifetime, mesh and children
    /// blobs; `None` if there is no such triangle.
    fn block_of<T>(
        &self,
        id: u32,
        read: impl FnOnce(u32, u32, [u32; 2], &[u8], Option<&[u8]>) -> Result<T, StoreError>,
    ) -> Result<Option<T>, StoreError> {
        if id as u64 >= self.info.counts.triangles {
            return Ok(None);
        }
        let mut st = self.conn.prepare_cached(
            "SELECT first_id, count, first_level, last_level, mesh, children FROM triangle_blocks
             WHERE first_id <= ?1 ORDER BY first_id DESC LIMIT 1",
        )?;
        let mut rows = st.query(params![id])?;
        let Some(r) = rows.next()? else {
            return Err(corrupt(format!("no triangle block holds triangle {id}")));
        };
        let (first, count): (u32, u32) = (r.get(0)?, r.get(1)?);
        if id - first >= count {
            return Err(corrupt(format!(
                "no triangle block holds triangle {id} (the one before ends at {})",
                first as u64 + count as u64
            )));
        }
        let life = [r.get(2)?, r.get(3)?];
        read(first, count, life, blob(r, 4)?, opt_blob(r, 5)?).map(Some)
    }

    /// The children of a triangle (the triangles of the next level it overlaps, if it is
    /// replaced after its last level), sorted by id. Fails with
    /// [`StoreError::NoSuchTriangle`] for an id that is not in the file.
    pub fn children(&self, triangle: u32) -> Result<Vec<u32>, StoreError> {
        self.block_of(triangle, |first, count, _, _, children| {
            let c = block::decode_children(children, count)
                .map_err(|e| corrupt(format!("triangle block {first}: children: {e}")))?;
            Ok(c.of((triangle - first) as usize).to_vec())
        })?
        .ok_or(StoreError::NoSuchTriangle {
            id: triangle,
            count: self.info.counts.triangles,
        })
    }

    /// A triangle and the coordinates of its three vertices, `None` if there is no such id.
    pub fn triangle(&self, id: u32) -> Result<Option<(Triangle, [Point3; 3])>, StoreError> {
        self.block_of(id, |first, count, life, mesh, _| {
            let m = block::decode_mesh(mesh, count)
                .map_err(|e| corrupt(format!("triangle block {first}: mesh: {e}")))?;
            let i = (id - first) as usize;
            let t = Triangle {
                v: m.triangle(i),
                first_level: life[0],
                last_level: life[1],
            };
            Ok((t, m.corner_coords(i)))
        })
    }

    /// All the points with their first levels, in id order, from the point chunks.
    pub(crate) fn points(&self) -> Result<(Vec<Point3>, Vec<Option<u32>>), StoreError> {
        let n = self.info.counts.points as usize;
        let (mut points, mut first_levels) = (Vec::with_capacity(n), Vec::with_capacity(n));
        let mut st = self
            .conn
            .prepare("SELECT first_id, count, data FROM point_chunks ORDER BY first_id")?;
        let mut rows = st.query([])?;
        while let Some(r) = rows.next()? {
            let (first, count): (i64, usize) = (r.get(0)?, r.get(1)?);
            dense("point_chunks", points.len(), first)?;
            let (p, l) = block::decode_points(blob(r, 2)?, count)
                .map_err(|e| corrupt(format!("point chunk {first}: {e}")))?;
            points.extend(p);
            first_levels.extend(l);
        }
        Ok((points, first_levels))
    }

    /// The whole pyramid, equal to the one written.
    pub fn read_pyramid(&self) -> Result<Pyramid, StoreError> {
        let c = self.info.counts;
        let (points, point_first_level) = self.points()?;
        let mut triangles = Vec::with_capacity(c.triangles as usize);
        let mut links = Vec::with_capacity(c.links as usize);
        {
            let mut st = self.conn.prepare(BLOCKS_IN_ORDER_SQL)?;
            let mut rows = st.query([])?;
            while let Some(r) = rows.next()? {
                let (first, count): (u32, u32) = (r.get(0)?, r.get(1)?);
                dense("triangle_blocks", triangles.len(), first as i64)?;
                let bad =
                    |what: &str, e: String| corrupt(format!("triangle block {first}: {what}: {e}"));
                let mesh = block::decode_mesh(blob(r, 4)?, count).map_err(|e| bad("mesh", e))?;
                let children = block::decode_children(opt_blob(r, 5)?, count)
                    .map_err(|e| bad("children", e))?;
                let (first_level, last_level) = (r.get(2)?, r.get(3)?);
                for i in 0..count as usize {
                    triangles.push(Triangle {
                        v: mesh.triangle(i),
                        first_level,
                        last_level,
                    });
                    links.extend(children.of(i).iter().map(|&child| Link {
                        parent: first + i as u32,
                        child,
                    }));
                }
            }
        }
        let mut edges = Vec::with_capacity(c.edges as usize);
        {
            let mut st = self
                .conn
                .prepare(&format!("SELECT {EDGE_COLUMNS} FROM edges ORDER BY id"))?;
            let mut rows = st.query([])?;
            while let Some(r) = rows.next()? {
                let (id, e) = edge_from_row(r)?;
                dense("edges", edges.len(), id)?;
                edges.push(e);
            }
        }
        if links.len() as u64 != c.links {
            return Err(corrupt(format!(
                "meta counts {} links, the blocks hold {}",
                c.links,
                links.len()
            )));
        }
        Ok(Pyramid {
            levels: self.info.levels.clone(),
            bounds: self.info.bounds,
            meta: self.info.meta.clone(),
            points,
            point_first_level,
            triangles,
            edges,
            links,
            segments: self.segments()?,
            footprint: self.footprint()?,
        })
    }

    /// The footprint rings (empty when the surface is the convex hull of the points).
    pub fn footprint(&self) -> Result<Vec<cdp_pyramid::Ring>, StoreError> {
        crate::footprint::read(&self.conn)
    }

    /// The breakline segments L, in id order (all of them, whether or not their end points
    /// are vertices of some level).
    pub fn segments(&self) -> Result<Vec<Segment>, StoreError> {
        let mut out = Vec::with_capacity(self.info.counts.segments as usize);
        let mut st = self
            .conn
            .prepare_cached("SELECT id, a, b, line_id FROM segments ORDER BY id")?;
        let mut rows = st.query([])?;
        while let Some(r) = rows.next()? {
            dense("segments", out.len(), r.get(0)?)?;
            out.push(Segment {
                a: r.get(1)?,
                b: r.get(2)?,
                line_id: r.get(3)?,
            });
        }
        Ok(out)
    }

    /// All the constraint edges alive at level `level` (`first_level <= level <=
    /// last_level`), with their kind and line ids, sorted by edge id. Fails with
    /// [`StoreError::NoSuchLevel`] for a level that is not in the file.
    pub fn edges_of_level(&self, level: u32) -> Result<Vec<ConstraintEdge>, StoreError> {
        self.level_info(level)?;
        let mut st = self.conn.prepare_cached(&format!(
            "SELECT {EDGE_COLUMNS} FROM edges
             WHERE first_level <= ?1 AND last_level >= ?1 ORDER BY id"
        ))?;
        let mut rows = st.query(params![level as i64])?;
        let mut out = Vec::new();
        while let Some(r) = rows.next()? {
            out.push(edge_from_row(r)?.1);
        }
        Ok(out)
    }
}
