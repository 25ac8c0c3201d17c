//! Reading a pyramid file.

use crate::json::{bounds_from_json, levels_from_json};
use crate::{StoreError, APPLICATION_ID, FORMAT_VERSION};
use cdp_pyramid::geom::{segment_meets_box, triangle_meets_box, Point};
use cdp_pyramid::{
    Bounds, ConstraintEdge, EdgeKind, LevelInfo, Link, Meta, Point3, Pyramid, Segment, Triangle,
};
use rusqlite::{params, Connection, OpenFlags, OptionalExtension};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// Row counts of the tables of a pyramid file.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Counts {
    pub points: u64,
    pub triangles: u64,
    pub edges: u64,
    pub links: u64,
    pub segments: u64,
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
}

impl LevelMesh {
    /// The index of point `id` in `vertices` (sorted by id): how the mesh encodings refer to
    /// a vertex. Panics if the mesh does not hold that point.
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
}

const TABLES: [&str; 8] = [
    "meta",
    "points",
    "triangles",
    "triangles_rtree",
    "edges",
    "edges_rtree",
    "links",
    "segments",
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

fn corrupt(msg: impl Into<String>) -> StoreError {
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

pub(crate) const TRI_RTREE_SQL: &str = "SELECT t.id, t.a, t.b, t.c
     FROM triangles_rtree AS r CROSS JOIN triangles AS t ON t.id = r.id
     WHERE r.max_x >= ?1 AND r.min_x <= ?3 AND r.max_y >= ?2 AND r.min_y <= ?4
       AND r.min_level <= ?5 AND r.max_level >= ?5
       AND t.first_level <= ?5 AND t.last_level >= ?5";
const TRI_LEVEL_SQL: &str = "SELECT id, a, b, c FROM triangles
     WHERE first_level <= ?1 AND last_level >= ?1 ORDER BY id";
const EDGE_RTREE_SQL: &str = "SELECT e.id, e.a, e.b, e.kind
     FROM edges_rtree AS r CROSS JOIN edges AS e ON e.id = r.id
     WHERE r.max_x >= ?1 AND r.min_x <= ?3 AND r.max_y >= ?2 AND r.min_y <= ?4
       AND r.min_level <= ?5 AND r.max_level >= ?5
       AND e.first_level <= ?5 AND e.last_level >= ?5";
const EDGE_LEVEL_SQL: &str = "SELECT id, a, b, kind FROM edges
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
        // Window queries touch many pages: map the file and keep a larger page cache
        // (measured by cdp-bench serve: 28 -> 23 ms per 10k-triangle window, 3x the
        // throughput at 64 clients).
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
        };
        // Ids are dense from 0: the largest id tells the row count (cheaply, no scan).
        for (table, n) in [
            ("points", counts.points),
            ("triangles", counts.triangles),
            ("edges", counts.edges),
            ("segments", counts.segments),
        ] {
            let next: i64 = conn.query_row(
                &format!("SELECT coalesce(max(id) + 1, 0) FROM {table}"),
                [],
                |r| r.get(0),
            )?;
            if next != n as i64 {
                return Err(corrupt(format!(
                    "meta counts {n} {table} but the largest id is {}",
                    next - 1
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
        Ok(Store { conn, info })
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

    /// The triangles of level `level` meeting the closed window `bbox`
    /// (`[min_x, min_y, max_x, max_y]`; all of the level if `None`), their vertices, and
    /// the constraint edges of the level meeting the window.
    ///
    /// Candidates come from the R*Trees (whose float32 boxes are rounded outward) and are
    /// then filtered exactly: a triangle is returned iff the closed triangle and the closed
    /// window share a point, an edge iff the closed segment and the window do.
    pub fn level_window(
        &self,
        level: u32,
        bbox: Option<[f64; 4]>,
    ) -> Result<LevelMesh, StoreError> {
        let li = self.level_info(level)?;
        let k = level as i64;
        let mut tris: Vec<(u32, [u32; 3])> = Vec::new();
        let mut edges: Vec<(u32, u32, u32, EdgeKind)> = Vec::new();
        let tri_row = |r: &rusqlite::Row| Ok((r.get(0)?, [r.get(1)?, r.get(2)?, r.get(3)?]));
        let edge_row =
            |r: &rusqlite::Row| Ok((r.get(0)?, r.get(1)?, r.get(2)?, r.get::<_, String>(3)?));
        let mut raw_edges: Vec<(u32, u32, u32, String)> = Vec::new();
        match bbox {
            None => {
                let mut st = self.conn.prepare_cached(TRI_LEVEL_SQL)?;
                for t in st.query_map(params![k], tri_row)? {
                    tris.push(t?);
                }
                let mut st = self.conn.prepare_cached(EDGE_LEVEL_SQL)?;
                for e in st.query_map(params![k], edge_row)? {
                    raw_edges.push(e?);
                }
            }
            Some(b) => {
                check_window(b)?;
                let p = params![b[0], b[1], b[2], b[3], k];
                let mut st = self.conn.prepare_cached(TRI_RTREE_SQL)?;
                for t in st.query_map(p, tri_row)? {
                    tris.push(t?);
                }
                let mut st = self.conn.prepare_cached(EDGE_RTREE_SQL)?;
                for e in st.query_map(p, edge_row)? {
                    raw_edges.push(e?);
                }
                tris.sort_unstable_by_key(|t| t.0);
                raw_edges.sort_unstable_by_key(|e| e.0);
            }
        }
        for (id, a, b, kind) in raw_edges {
            edges.push((id, a, b, parse_kind(&kind)?));
        }

        let mut ids: Vec<u32> = tris
            .iter()
            .flat_map(|t| t.1)
            .chain(edges.iter().flat_map(|e| [e.1, e.2]))
            .collect();
        ids.sort_unstable();
        ids.dedup();
        let coords = self.fetch_points(&ids)?;
        let at = |v: u32| coords[ids.binary_search(&v).expect("fetched")];

        let vertices: Vec<(u32, Point3)> = if let Some(b) = bbox {
            let xy = |v: u32| {
                let p = at(v);
                Point::new(p.x, p.y)
            };
            tris.retain(|t| triangle_meets_box(t.1.map(xy), b));
            edges.retain(|e| segment_meets_box(xy(e.1), xy(e.2), b));
            let mut used: Vec<u32> = tris
                .iter()
                .flat_map(|t| t.1)
                .chain(edges.iter().flat_map(|e| [e.1, e.2]))
                .collect();
            used.sort_unstable();
            used.dedup();
            used.into_iter().map(|v| (v, at(v))).collect()
        } else {
            ids.iter().copied().zip(coords.iter().copied()).collect()
        };
        Ok(LevelMesh {
            level,
            epsilon: li.epsilon,
            max_error: li.max_error,
            vertices,
            triangles: tris,
            constraints: edges.into_iter().map(|e| (e.1, e.2, e.3)).collect(),
        })
    }

    /// The coordinates of the points `ids` (sorted, without duplicates), in that order.
    fn fetch_points(&self, ids: &[u32]) -> Result<Vec<Point3>, StoreError> {
        let (Some(&lo), Some(&hi)) = (ids.first(), ids.last()) else {
            return Ok(Vec::new());
        };
        let mut out = Vec::with_capacity(ids.len());
        if ((hi - lo) as u64) < 4 * ids.len() as u64 {
            // Dense: one range scan in id order.
            let mut st = self
                .conn
                .prepare_cached("SELECT id, x, y, z FROM points WHERE id BETWEEN ?1 AND ?2")?;
            let mut rows = st.query(params![lo, hi])?;
            let mut want = ids.iter().peekable();
            while let Some(r) = rows.next()? {
                let id: u32 = r.get(0)?;
                if want.peek() == Some(&&id) {
                    want.next();
                    out.push(Point3 {
                        x: r.get(1)?,
                        y: r.get(2)?,
                        z: r.get(3)?,
                    });
                }
            }
            if let Some(v) = want.next() {
                return Err(corrupt(format!("point {v} is missing")));
            }
        } else {
            for &v in ids {
                out.push(self.point(v)?);
            }
        }
        Ok(out)
    }

    pub(crate) fn point(&self, id: u32) -> Result<Point3, StoreError> {
        let mut st = self
            .conn
            .prepare_cached("SELECT x, y, z FROM points WHERE id = ?1")?;
        st.query_row(params![id], |r| {
            Ok(Point3 {
                x: r.get(0)?,
                y: r.get(1)?,
                z: r.get(2)?,
            })
        })
        .optional()?
        .ok_or_else(|| corrupt(format!("point {id} is missing")))
    }

    /// The number of R*Tree entries of level `level` whose boxes meet the window: an
    /// upper bound of the number of triangles [`Store::level_window`] returns (the boxes
    /// are float32 rounded outward, and a triangle's box may meet the window when the
    /// triangle does not). Cheap: no triangle or point is read.
    pub fn count_window(&self, level: u32, bbox: [f64; 4]) -> Result<u64, StoreError> {
        self.level_info(level)?;
        check_window(bbox)?;
        let mut st = self.conn.prepare_cached(
            "SELECT count(*) FROM triangles_rtree
             WHERE max_x >= ?1 AND min_x <= ?3 AND max_y >= ?2 AND min_y <= ?4
               AND min_level <= ?5 AND max_level >= ?5",
        )?;
        let n: i64 = st.query_row(
            params![bbox[0], bbox[1], bbox[2], bbox[3], level as i64],
            |r| r.get(0),
        )?;
        Ok(n as u64)
    }

    /// The children of a triangle (the triangles of the next level it overlaps, if it is
    /// replaced after its last level), sorted by id. Fails with
    /// [`StoreError::NoSuchTriangle`] for an id that is not in the file.
    pub fn children(&self, triangle: u32) -> Result<Vec<u32>, StoreError> {
        if triangle as u64 >= self.info.counts.triangles {
            return Err(StoreError::NoSuchTriangle {
                id: triangle,
                count: self.info.counts.triangles,
            });
        }
        let mut st = self
            .conn
            .prepare_cached("SELECT child FROM links WHERE parent = ?1 ORDER BY child")?;
        let out = st
            .query_map(params![triangle], |r| r.get(0))?
            .collect::<Result<_, _>>()?;
        Ok(out)
    }

    /// A triangle and the coordinates of its three vertices, `None` if there is no such id.
    pub fn triangle(&self, id: u32) -> Result<Option<(Triangle, [Point3; 3])>, StoreError> {
        let mut st = self.conn.prepare_cached(
            "SELECT a, b, c, first_level, last_level FROM triangles WHERE id = ?1",
        )?;
        let t = st
            .query_row(params![id], |r| {
                Ok(Triangle {
                    v: [r.get(0)?, r.get(1)?, r.get(2)?],
                    first_level: r.get(3)?,
                    last_level: r.get(4)?,
                })
            })
            .optional()?;
        let Some(t) = t else { return Ok(None) };
        let pts = [
            self.point(t.v[0])?,
            self.point(t.v[1])?,
            self.point(t.v[2])?,
        ];
        Ok(Some((t, pts)))
    }

    /// The whole pyramid, equal to the one written.
    pub fn read_pyramid(&self) -> Result<Pyramid, StoreError> {
        let c = self.info.counts;
        let mut points = Vec::with_capacity(c.points as usize);
        let mut point_first_level = Vec::with_capacity(c.points as usize);
        {
            let mut st = self
                .conn
                .prepare("SELECT id, x, y, z, first_level FROM points ORDER BY id")?;
            let mut rows = st.query([])?;
            while let Some(r) = rows.next()? {
                dense("points", points.len(), r.get(0)?)?;
                points.push(Point3 {
                    x: r.get(1)?,
                    y: r.get(2)?,
                    z: r.get(3)?,
                });
                point_first_level.push(r.get(4)?);
            }
        }
        let mut triangles = Vec::with_capacity(c.triangles as usize);
        {
            let mut st = self.conn.prepare(
                "SELECT id, a, b, c, first_level, last_level FROM triangles ORDER BY id",
            )?;
            let mut rows = st.query([])?;
            while let Some(r) = rows.next()? {
                dense("triangles", triangles.len(), r.get(0)?)?;
                triangles.push(Triangle {
                    v: [r.get(1)?, r.get(2)?, r.get(3)?],
                    first_level: r.get(4)?,
                    last_level: r.get(5)?,
                });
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
        let mut links = Vec::with_capacity(c.links as usize);
        {
            let mut st = self
                .conn
                .prepare("SELECT parent, child FROM links ORDER BY parent, child")?;
            let mut rows = st.query([])?;
            while let Some(r) = rows.next()? {
                links.push(Link {
                    parent: r.get(0)?,
                    child: r.get(1)?,
                });
            }
        }
        if links.len() as u64 != c.links {
            return Err(corrupt(format!(
                "meta counts {} links, the table has {}",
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
        })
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
