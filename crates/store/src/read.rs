//! Reading a pyramid file: opening it, and the queries that decode its triangle blocks.

use crate::block::{self, Mesh};
use crate::cache::BlockCache;
use crate::json::{bounds_from_json, levels_from_json};
use crate::source::{Source, WindowEdge};
use crate::{StoreError, APPLICATION_ID, FORMAT_VERSION};
use cdp_pyramid::geom::{segment_meets_box, triangle_meets_box, Point};
use cdp_pyramid::{
    Bounds, ConstraintEdge, EdgeKind, LevelInfo, Link, Meta, Point3, Pyramid, Segment, Triangle,
};
use rusqlite::{Connection, OpenFlags};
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
    /// The replace areas (flat water; meta key `flat_areas`, empty when absent).
    pub flat: Vec<cdp_pyramid::FlatArea>,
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
    pub(crate) source: Source,
    info: StoredInfo,
    /// Where window queries find their decoded blocks, if shared ([`Store::use_block_cache`]).
    pub(crate) block_cache: Option<Arc<BlockCache>>,
}

/// A decoded block of a window or a level: its first id and mesh.
pub(crate) type Decoded = (u32, Arc<Mesh>);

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

/// A block's mesh blob decoded.
pub(crate) fn decode_block(first: u32, count: u32, data: &[u8]) -> Result<Mesh, StoreError> {
    block::decode_mesh(data, count)
        .map_err(|e| corrupt(format!("triangle block {first}: mesh: {e}")))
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

/// The [`StoredInfo`] of a pyramid from its meta rows (refused if a required key is
/// missing, of another version, or malformed) and the row ends of its tables.
fn stored_info(
    path: PathBuf,
    meta: &HashMap<String, Option<String>>,
    source: &Source,
    size: u64,
) -> Result<StoredInfo, StoreError> {
    let not = |reason: String| StoreError::NotAPyramid {
        path: path.clone(),
        reason,
    };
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
            path: path.clone(),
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
    let flat: Vec<cdp_pyramid::FlatArea> = match meta.get("flat_areas").cloned().flatten() {
        Some(v) => serde_json::from_str(&v).map_err(|e| bad("flat_areas", e.to_string()))?,
        None => Vec::new(),
    };
    let (footprint_rings, footprint_vertices) = source.footprint_counts()?;
    let counts = Counts {
        points: count("points")?,
        triangles: count("triangles")?,
        edges: count("edges")?,
        links: count("links")?,
        segments: count("segments")?,
        footprint_rings,
        footprint_vertices,
    };
    // Ids are dense from 0: the end of the last block (chunk) or the largest id tells
    // the row count (cheaply, no scan).
    let ends = source.last_ends()?;
    for (i, (table, n)) in [
        ("point_chunks", counts.points),
        ("triangle_blocks", counts.triangles),
        ("edges", counts.edges),
        ("segments", counts.segments),
    ]
    .into_iter()
    .enumerate()
    {
        if ends[i] != n as i64 {
            return Err(corrupt(format!(
                "meta counts {n} rows of {table} but its last row ends at id {}",
                ends[i]
            )));
        }
    }
    Ok(StoredInfo {
        path,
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
        flat,
        file_size: size,
    })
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
        let source = Source::Sqlite(conn);
        let info = stored_info(path.to_owned(), &meta, &source, md.len())?;
        Ok(Store {
            source,
            info,
            block_cache: None,
        })
    }

    /// Opens the pyramid a `postgresql://USER@HOST:PORT/DB?pyramid=NAME` URL names: its live
    /// version, read with the same queries and checks as a file ([`Store::open`]). Fails
    /// with [`StoreError::Pg`] if the server cannot be reached or refuses the login, with
    /// [`StoreError::NoSuchPyramid`] if the database has no such pyramid.
    pub fn open_pg(at: &crate::PgLocation) -> Result<Store, StoreError> {
        let mut reader = crate::pg::read::Reader::open(at)?;
        let meta = reader.meta()?;
        let size = reader.size()?;
        let shown = PathBuf::from(reader.location().to_string());
        let source = Source::Pg(Box::new(std::cell::RefCell::new(reader)));
        let info = stored_info(shown, &meta, &source, size)?;
        Ok(Store {
            source,
            info,
            block_cache: None,
        })
    }

    /// The version a PostgreSQL store reads: the number of its version schema
    /// (`cdpdata_VERSION`, the `cdp.versions` number its build took); `None` for a file.
    pub fn pg_version(&self) -> Option<i64> {
        match &self.source {
            Source::Pg(r) => crate::pg::version_of_schema(r.borrow().schema()),
            Source::Sqlite(_) => None,
        }
    }

    /// The live version of a PostgreSQL store's pyramid now, read from the database's
    /// catalog (one query): `Ok(None)` if the pyramid is gone, and for a file. A store
    /// goes on reading its own version ([`Store::pg_version`]) until that is dropped;
    /// then its queries fail with [`StoreError::VersionGone`].
    pub fn pg_live_version(&self) -> Result<Option<i64>, StoreError> {
        match &self.source {
            Source::Pg(r) => Ok(r
                .borrow_mut()
                .live_schema()?
                .as_deref()
                .and_then(crate::pg::version_of_schema)),
            Source::Sqlite(_) => Ok(None),
        }
    }

    /// Opens a file, or the pyramid of a `postgresql://` URL ([`crate::Location`]).
    pub fn open_location(at: &crate::Location) -> Result<Store, StoreError> {
        match at {
            crate::Location::File(path) => Store::open(path),
            crate::Location::Pg(pg) => Store::open_pg(pg),
        }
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
    ) -> Result<Vec<Decoded>, StoreError> {
        Ok(self.blocks_and_edges(level, bbox, false)?.0)
    }

    /// [`Store::blocks`], and if `edges` the level's edges whose R*Tree box meets `bbox`
    /// (all of the level's if `None`), unfiltered. A window of a PostgreSQL store is one
    /// statement (one round trip), and one more for the blocks missing from the block
    /// cache if the store has one.
    fn blocks_and_edges(
        &self,
        level: u32,
        bbox: Option<[f64; 4]>,
        edges: bool,
    ) -> Result<(Vec<Decoded>, Vec<WindowEdge>), StoreError> {
        let decode = |b: &crate::source::RawBlock| decode_block(b.first, b.count, &b.mesh);
        let Some(bb) = bbox else {
            let blocks = self.source.blocks_of_level(level)?;
            let blocks = blocks
                .iter()
                .map(|b| Ok((b.first, Arc::new(decode(b)?))))
                .collect::<Result<Vec<_>, StoreError>>()?;
            let edges = match edges {
                true => self.source.window_edges(level, None)?,
                false => Vec::new(),
            };
            return Ok((blocks, edges));
        };
        let cache = self.block_cache.as_ref();
        let (rows, edges) = self.source.window(level, bb, cache.is_none(), edges)?;
        let mut out = Vec::with_capacity(rows.len());
        match cache {
            None => {
                for b in &rows {
                    out.push((b.first, Arc::new(decode(b)?)));
                }
            }
            Some(cache) => {
                let mut missing = Vec::new();
                for b in &rows {
                    match cache.get(b.first) {
                        Some(mesh) => out.push((b.first, mesh)),
                        None => missing.push(b.first),
                    }
                }
                for b in self.source.blocks_by_ids(&missing)? {
                    out.push((b.first, cache.keep(b.first, decode(&b)?)));
                }
                if out.len() != rows.len() {
                    let read: std::collections::HashSet<u32> = out.iter().map(|b| b.0).collect();
                    let gone = missing.iter().find(|f| !read.contains(f)).unwrap_or(&0);
                    return Err(corrupt(format!("triangle block {gone} is missing")));
                }
            }
        }
        out.sort_unstable_by_key(|b| b.0);
        Ok((out, edges))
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
        let mut triangles: Vec<(u32, [u32; 3])> = Vec::new();
        // The vertices as the blocks (then the edges) hold them, a point of several blocks
        // once per block, and the triangles' corners as indices into them; sorted and made
        // unique below, with each entry's index in the result kept for the corners.
        let (blocks, mut edges) = self.blocks_and_edges(level, bbox, true)?;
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

        if let Some(b) = bbox {
            edges.retain(|e| segment_meets_box(xy(e.4[0]), xy(e.4[1]), b));
            edges.sort_unstable_by_key(|e| e.0);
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
        let n = self.source.count_window_blocks(level, bbox)?;
        Ok(n)
    }

    /// An upper bound of the number of triangles [`Store::level_window`] returns for
    /// level `level` and the window `bbox`: the triangles of the level's blocks in the
    /// window whose exact bounding box meets it. A block inside the window counts whole
    /// without being decoded; only the blocks on the window's boundary are.
    pub fn count_window(&self, level: u32, bbox: [f64; 4]) -> Result<u64, StoreError> {
        self.level_info(level)?;
        check_window(bbox)?;
        let mut n = 0u64;
        for (first, count, mesh) in self.source.blocks_window_unless_inside(level, bbox)? {
            let Some(data) = mesh else {
                n += count as u64;
                continue;
            };
            let mesh = decode_block(first, count, &data)?;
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
        let Some(b) = self.source.block_containing(id)? else {
            return Err(corrupt(format!("no triangle block holds triangle {id}")));
        };
        let id32 = |v: i64| {
            u32::try_from(v)
                .map_err(|_| corrupt(format!("triangle block {}: {v} out of range", b.first)))
        };
        let (first, count) = (id32(b.first)?, id32(b.count)?);
        if id - first >= count {
            return Err(corrupt(format!(
                "no triangle block holds triangle {id} (the one before ends at {})",
                first as u64 + count as u64
            )));
        }
        let life = [id32(b.life[0])?, id32(b.life[1])?];
        read(first, count, life, &b.mesh, b.children.as_deref()).map(Some)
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
        self.each_point_chunk(&mut |_, p, l| {
            points.extend_from_slice(p);
            first_levels.extend_from_slice(l);
        })?;
        Ok((points, first_levels))
    }

    /// `f(first id, points, first levels)` for each point chunk, in id order; fails if the
    /// chunks do not follow each other from 0 or one does not decode.
    pub(crate) fn each_point_chunk(
        &self,
        f: &mut cdp_pyramid::check::PointsFn,
    ) -> Result<(), StoreError> {
        let mut next = 0usize;
        self.source.point_chunks(&mut |first, count, data| {
            dense("point_chunks", next, first)?;
            let (p, l) = block::decode_points(data, count as usize)
                .map_err(|e| corrupt(format!("point chunk {first}: {e}")))?;
            f(next as u32, &p, &l);
            next += p.len();
            Ok(())
        })
    }

    /// `f(id, triangle, children)` for each triangle, in id order: all of them (then
    /// failing if the blocks do not follow each other from 0, or hold another number of
    /// links than the meta counts), or those of `level` only. Decodes only the blocks it
    /// hands out.
    pub(crate) fn each_triangle(
        &self,
        level: Option<u32>,
        f: &mut cdp_pyramid::check::TrianglesFn,
    ) -> Result<(), StoreError> {
        let (mut next, mut links) = (0i64, 0u64);
        self.source.blocks_in_order(&mut |b| {
            let first = u32::try_from(b.first)
                .map_err(|_| corrupt(format!("triangle block {}: bad first id", b.first)))?;
            let count = b.count as u32;
            let (first_level, last_level) = (b.life[0] as u32, b.life[1] as u32);
            if level.is_none() {
                dense("triangle_blocks", next as usize, b.first)?;
                next += b.count;
            } else if level.is_some_and(|k| !(first_level <= k && k <= last_level)) {
                return Ok(());
            }
            let bad =
                |what: &str, e: String| corrupt(format!("triangle block {first}: {what}: {e}"));
            let mesh = block::decode_mesh(&b.mesh, count).map_err(|e| bad("mesh", e))?;
            let children = block::decode_children(b.children.as_deref(), count)
                .map_err(|e| bad("children", e))?;
            for i in 0..count as usize {
                let t = Triangle {
                    v: mesh.triangle(i),
                    first_level,
                    last_level,
                };
                links += children.of(i).len() as u64;
                f(first + i as u32, &t, children.of(i));
            }
            Ok(())
        })?;
        let c = self.info.counts;
        if level.is_none() && links != c.links {
            return Err(corrupt(format!(
                "meta counts {} links, the blocks hold {links}",
                c.links
            )));
        }
        Ok(())
    }

    /// The whole pyramid, equal to the one written.
    pub fn read_pyramid(&self) -> Result<Pyramid, StoreError> {
        let c = self.info.counts;
        let (points, point_first_level) = self.points()?;
        let mut triangles = Vec::with_capacity(c.triangles as usize);
        let mut links = Vec::with_capacity(c.links as usize);
        self.each_triangle(None, &mut |id, t, children| {
            triangles.push(*t);
            let link = |&child: &u32| Link { parent: id, child };
            links.extend(children.iter().map(link));
        })?;
        let edges = self.all_edges()?;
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
            flat: self.info.flat.clone(),
        })
    }

    /// All the constraint edges, in id order.
    pub(crate) fn all_edges(&self) -> Result<Vec<ConstraintEdge>, StoreError> {
        let mut edges = Vec::with_capacity(self.info.counts.edges as usize);
        for (id, e) in self.source.edges(None)? {
            dense("edges", edges.len(), id)?;
            edges.push(e);
        }
        Ok(edges)
    }

    /// The footprint rings (empty when the surface is the convex hull of the points).
    pub fn footprint(&self) -> Result<Vec<cdp_pyramid::Ring>, StoreError> {
        crate::footprint::rings(self.source.footprint()?)
    }

    /// The breakline segments L, in id order (all of them, whether or not their end points
    /// are vertices of some level).
    pub fn segments(&self) -> Result<Vec<Segment>, StoreError> {
        let mut out = Vec::with_capacity(self.info.counts.segments as usize);
        for (id, [a, b, line_id]) in self.source.segments()? {
            dense("segments", out.len(), id)?;
            let id32 =
                |v: i64| u32::try_from(v).map_err(|_| corrupt(format!("segment {id}: point {v}")));
            out.push(Segment {
                a: id32(a)?,
                b: id32(b)?,
                line_id,
            });
        }
        Ok(out)
    }

    /// All the constraint edges alive at level `level` (`first_level <= level <=
    /// last_level`), with their kind and line ids, sorted by edge id. Fails with
    /// [`StoreError::NoSuchLevel`] for a level that is not in the file.
    pub fn edges_of_level(&self, level: u32) -> Result<Vec<ConstraintEdge>, StoreError> {
        self.level_info(level)?;
        let out = self
            .source
            .edges(Some(level))?
            .into_iter()
            .map(|e| e.1)
            .collect();
        Ok(out)
    }
}
