//! The logical queries of a stored pyramid, once for each backend: the SQLite file (here,
//! over its R*Trees) and PostgreSQL (`pg/read.rs`, over its GiST indexes). Both return the
//! same rows (the blobs as stored), which `read.rs` and `query.rs` decode and filter with
//! the same code.

use crate::pg::read::Reader;
use crate::StoreError;
use cdp_pyramid::{ConstraintEdge, EdgeKind, Point3};
use rusqlite::{params, Connection, OptionalExtension};
use std::cell::RefCell;
use std::collections::HashMap;

/// One index entry as read back: min_x, max_x, min_y, max_y, min_level, max_level.
pub(crate) type Box6 = [f64; 6];

/// An edge of a window query: id, end points, kind, and the end points' coordinates.
pub(crate) type WindowEdge = (u32, u32, u32, EdgeKind, [Point3; 2]);

/// A block of a window or level query: its first id, count and mesh blob.
pub(crate) struct RawBlock {
    pub first: u32,
    pub count: u32,
    pub mesh: Vec<u8>,
}

/// A block of [`Source::blocks_window_unless_inside`]: first id, count, and the mesh blob
/// unless the block lies inside the window.
pub(crate) type CountedBlock = (u32, u32, Option<Vec<u8>>);

/// What [`Source::point_chunks`] calls per chunk: first id, count, blob.
pub(crate) type ChunkFn<'f> = dyn FnMut(i64, i64, &[u8]) -> Result<(), StoreError> + 'f;

/// A whole block row, as the check reads it (signed, so that bad values can be named).
pub(crate) struct WholeBlock {
    pub first: i64,
    pub count: i64,
    pub life: [i64; 2],
    pub mesh: Vec<u8>,
    pub children: Option<Vec<u8>>,
}

/// An edge as the check reads it: id, end points, lifetime, end points' coordinates.
pub(crate) struct EdgeEnds {
    pub id: i64,
    pub ends: [i64; 2],
    pub life: [i64; 2],
    pub coords: [[f64; 3]; 2],
}

/// Which index [`Source::index_entries`] reads.
#[derive(Clone, Copy, PartialEq, Eq)]
pub(crate) enum Tree {
    Blocks,
    Edges,
}

impl Tree {
    /// The SQLite file's R*Tree.
    pub(crate) fn name(self) -> &'static str {
        match self {
            Tree::Blocks => "triangle_blocks_rtree",
            Tree::Edges => "edges_rtree",
        }
    }
}

/// Where a [`crate::Store`] reads from.
#[derive(Debug)]
pub(crate) enum Source {
    Sqlite(Connection),
    Pg(Box<RefCell<Reader>>),
}

pub(crate) fn parse_kind(s: &str) -> Result<EdgeKind, StoreError> {
    match s {
        "real" => Ok(EdgeKind::Real),
        "generalized" => Ok(EdgeKind::Generalized),
        _ => Err(StoreError::Corrupt(format!("unknown edge kind {s:?}"))),
    }
}

/// An edge from its columns (`line_ids` and `path` JSON arrays).
pub(crate) fn edge_from_parts(
    id: i64,
    a: u32,
    b: u32,
    kind: &str,
    life: [u32; 2],
    line_ids: &str,
    path: &str,
) -> Result<ConstraintEdge, StoreError> {
    let corrupt =
        |what: &str, e: serde_json::Error| StoreError::Corrupt(format!("edge {id}: {what}: {e}"));
    Ok(ConstraintEdge {
        a,
        b,
        kind: parse_kind(kind)?,
        first_level: life[0],
        last_level: life[1],
        line_ids: serde_json::from_str(line_ids).map_err(|e| corrupt("line_ids", e))?,
        path: serde_json::from_str(path).map_err(|e| corrupt("path", e))?,
    })
}

/// The blocks of level ?5 whose R*Tree box meets the box `[?1, ?2, ?3, ?4]`.
const BLOCK_RTREE_SQL: &str = "SELECT b.first_id, b.count, b.mesh
     FROM triangle_blocks_rtree AS r CROSS JOIN triangle_blocks AS b ON b.first_id = r.id
     WHERE r.max_x >= ?1 AND r.min_x <= ?3 AND r.max_y >= ?2 AND r.min_y <= ?4
       AND r.min_level <= ?5 AND r.max_level >= ?5
       AND b.first_level <= ?5 AND b.last_level >= ?5";
/// The first ids and counts of the blocks of [`BLOCK_RTREE_SQL`].
const BLOCK_RTREE_IDS_SQL: &str = "SELECT b.first_id, b.count
     FROM triangle_blocks_rtree AS r CROSS JOIN triangle_blocks AS b ON b.first_id = r.id
     WHERE r.max_x >= ?1 AND r.min_x <= ?3 AND r.max_y >= ?2 AND r.min_y <= ?4
       AND r.min_level <= ?5 AND r.max_level >= ?5
       AND b.first_level <= ?5 AND b.last_level >= ?5";
const BLOCK_RTREE_UNLESS_INSIDE_SQL: &str =
    "SELECT b.first_id, b.count, CASE WHEN r.min_x >= ?1 AND r.max_x <= ?3
            AND r.min_y >= ?2 AND r.max_y <= ?4 THEN NULL ELSE b.mesh END
     FROM triangle_blocks_rtree AS r CROSS JOIN triangle_blocks AS b ON b.first_id = r.id
     WHERE r.max_x >= ?1 AND r.min_x <= ?3 AND r.max_y >= ?2 AND r.min_y <= ?4
       AND r.min_level <= ?5 AND r.max_level >= ?5
       AND b.first_level <= ?5 AND b.last_level >= ?5";
const COUNT_WINDOW_BLOCKS_SQL: &str = "SELECT coalesce(sum(b.count), 0)
     FROM triangle_blocks_rtree AS r CROSS JOIN triangle_blocks AS b ON b.first_id = r.id
     WHERE r.max_x >= ?1 AND r.min_x <= ?3 AND r.max_y >= ?2 AND r.min_y <= ?4
       AND r.min_level <= ?5 AND r.max_level >= ?5
       AND b.first_level <= ?5 AND b.last_level >= ?5";
const BLOCK_BY_ID_SQL: &str =
    "SELECT first_id, count, mesh FROM triangle_blocks WHERE first_id = ?1";
const BLOCKS_IN_ORDER_SQL: &str = "SELECT first_id, count, first_level, last_level, mesh, children
     FROM triangle_blocks ORDER BY first_id";
const BLOCK_CONTAINING_SQL: &str =
    "SELECT first_id, count, first_level, last_level, mesh, children FROM triangle_blocks
     WHERE first_id <= ?1 ORDER BY first_id DESC LIMIT 1";
const BLOCK_LEVEL_SQL: &str = "SELECT first_id, count, mesh FROM triangle_blocks
     WHERE first_level <= ?1 AND last_level >= ?1 ORDER BY first_id";
const EDGE_RTREE_SQL: &str = "SELECT e.id, e.a, e.b, e.kind, e.ax, e.ay, e.az, e.bx, e.by, e.bz
     FROM edges_rtree AS r CROSS JOIN edges AS e ON e.id = r.id
     WHERE r.max_x >= ?1 AND r.min_x <= ?3 AND r.max_y >= ?2 AND r.min_y <= ?4
       AND r.min_level <= ?5 AND r.max_level >= ?5
       AND e.first_level <= ?5 AND e.last_level >= ?5";
const EDGE_LEVEL_SQL: &str = "SELECT id, a, b, kind, ax, ay, az, bx, by, bz FROM edges
     WHERE first_level <= ?1 AND last_level >= ?1 ORDER BY id";
const EDGES_SQL: &str = "SELECT id, a, b, kind, first_level, last_level, line_ids, path
     FROM edges WHERE first_level <= ?1 AND last_level >= ?2 ORDER BY id";
const EDGE_ENDS_SQL: &str =
    "SELECT id, a, b, first_level, last_level, ax, ay, az, bx, by, bz FROM edges ORDER BY id";

fn sqlite_raw(r: &rusqlite::Row) -> Result<RawBlock, StoreError> {
    Ok(RawBlock {
        first: r.get(0)?,
        count: r.get(1)?,
        mesh: blob(r, 2)?.to_vec(),
    })
}

fn sqlite_whole(r: &rusqlite::Row) -> Result<WholeBlock, StoreError> {
    Ok(WholeBlock {
        first: r.get(0)?,
        count: r.get(1)?,
        life: [r.get(2)?, r.get(3)?],
        mesh: blob(r, 4)?.to_vec(),
        children: r
            .get_ref(5)?
            .as_blob_or_null()
            .map_err(|e| StoreError::Corrupt(format!("column 5: {e}")))?
            .map(<[u8]>::to_vec),
    })
}

fn blob<'r>(r: &'r rusqlite::Row, i: usize) -> Result<&'r [u8], StoreError> {
    r.get_ref(i)?
        .as_blob()
        .map_err(|e| StoreError::Corrupt(format!("column {i}: {e}")))
}

fn sqlite_window_edge(r: &rusqlite::Row) -> Result<WindowEdge, StoreError> {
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

/// All rows of `sql` with `params`, each made by `f`.
fn sqlite_all<T>(
    conn: &Connection,
    sql: &str,
    params: impl rusqlite::Params,
    mut f: impl FnMut(&rusqlite::Row) -> Result<T, StoreError>,
) -> Result<Vec<T>, StoreError> {
    let mut st = conn.prepare_cached(sql)?;
    let mut rows = st.query(params)?;
    let mut out = Vec::new();
    while let Some(r) = rows.next()? {
        out.push(f(r)?);
    }
    Ok(out)
}

impl Source {
    /// The blocks of level `level` whose index box meets `b` (with their mesh blobs if
    /// `mesh`, else with empty ones), and if `edges` the level's edges whose index box
    /// meets `b` (as [`Source::window_edges`]). PostgreSQL answers both in one statement:
    /// one round trip per window.
    pub(crate) fn window(
        &self,
        level: u32,
        b: [f64; 4],
        mesh: bool,
        edges: bool,
    ) -> Result<(Vec<RawBlock>, Vec<WindowEdge>), StoreError> {
        match self {
            Source::Sqlite(c) => {
                let p = params![b[0], b[1], b[2], b[3], level as i64];
                let blocks = if mesh {
                    sqlite_all(c, BLOCK_RTREE_SQL, p, sqlite_raw)?
                } else {
                    sqlite_all(c, BLOCK_RTREE_IDS_SQL, p, |r| {
                        Ok(RawBlock {
                            first: r.get(0)?,
                            count: r.get(1)?,
                            mesh: Vec::new(),
                        })
                    })?
                };
                let edges = if edges {
                    self.window_edges(level, Some(b))?
                } else {
                    Vec::new()
                };
                Ok((blocks, edges))
            }
            Source::Pg(r) => r.borrow_mut().window(level, b, mesh, edges),
        }
    }

    /// The blocks of [`Source::blocks_window`], without the mesh of those whose index box
    /// lies inside the window.
    pub(crate) fn blocks_window_unless_inside(
        &self,
        level: u32,
        b: [f64; 4],
    ) -> Result<Vec<CountedBlock>, StoreError> {
        match self {
            Source::Sqlite(c) => sqlite_all(
                c,
                BLOCK_RTREE_UNLESS_INSIDE_SQL,
                params![b[0], b[1], b[2], b[3], level as i64],
                |r| {
                    let mesh = r
                        .get_ref(2)?
                        .as_blob_or_null()
                        .map_err(|e| StoreError::Corrupt(format!("column 2: {e}")))?;
                    Ok((r.get(0)?, r.get(1)?, mesh.map(<[u8]>::to_vec)))
                },
            ),
            Source::Pg(r) => r.borrow_mut().blocks_window_unless_inside(level, b),
        }
    }

    pub(crate) fn count_window_blocks(&self, level: u32, b: [f64; 4]) -> Result<u64, StoreError> {
        match self {
            Source::Sqlite(c) => Ok(c
                .prepare_cached(COUNT_WINDOW_BLOCKS_SQL)?
                .query_row(params![b[0], b[1], b[2], b[3], level as i64], |r| r.get(0))?),
            Source::Pg(r) => r.borrow_mut().count_window_blocks(level, b),
        }
    }

    /// The blocks whose first ids are `ids`, in any order (none for an id that is no
    /// block's): PostgreSQL in one statement.
    pub(crate) fn blocks_by_ids(&self, ids: &[u32]) -> Result<Vec<RawBlock>, StoreError> {
        match self {
            Source::Sqlite(c) => {
                let mut out = Vec::with_capacity(ids.len());
                for &first in ids {
                    out.extend(sqlite_all(c, BLOCK_BY_ID_SQL, params![first], sqlite_raw)?);
                }
                Ok(out)
            }
            Source::Pg(r) => r.borrow_mut().blocks_by_ids(ids),
        }
    }

    pub(crate) fn blocks_of_level(&self, level: u32) -> Result<Vec<RawBlock>, StoreError> {
        match self {
            Source::Sqlite(c) => sqlite_all(c, BLOCK_LEVEL_SQL, params![level as i64], sqlite_raw),
            Source::Pg(r) => r.borrow_mut().blocks_of_level(level),
        }
    }

    /// The block with the largest first id `<= id`.
    pub(crate) fn block_containing(&self, id: u32) -> Result<Option<WholeBlock>, StoreError> {
        match self {
            Source::Sqlite(c) => {
                Ok(sqlite_all(c, BLOCK_CONTAINING_SQL, params![id], sqlite_whole)?.pop())
            }
            Source::Pg(r) => r.borrow_mut().block_containing(id),
        }
    }

    /// `f` for every block, in id order.
    pub(crate) fn blocks_in_order(
        &self,
        f: &mut dyn FnMut(WholeBlock) -> Result<(), StoreError>,
    ) -> Result<(), StoreError> {
        match self {
            Source::Sqlite(c) => {
                let mut st = c.prepare(BLOCKS_IN_ORDER_SQL)?;
                let mut rows = st.query([])?;
                while let Some(r) = rows.next()? {
                    f(sqlite_whole(r)?)?;
                }
                Ok(())
            }
            Source::Pg(r) => r.borrow_mut().blocks_in_order(f),
        }
    }

    /// `f(first, count, data)` for every point chunk, in id order.
    pub(crate) fn point_chunks(&self, f: &mut ChunkFn) -> Result<(), StoreError> {
        match self {
            Source::Sqlite(c) => {
                let mut st =
                    c.prepare("SELECT first_id, count, data FROM point_chunks ORDER BY first_id")?;
                let mut rows = st.query([])?;
                while let Some(r) = rows.next()? {
                    f(r.get(0)?, r.get(1)?, blob(r, 2)?)?;
                }
                Ok(())
            }
            Source::Pg(r) => r.borrow_mut().point_chunks(f),
        }
    }

    /// The edges of level `level` whose index box meets `bbox` (all of the level's if
    /// `None`, in id order).
    pub(crate) fn window_edges(
        &self,
        level: u32,
        bbox: Option<[f64; 4]>,
    ) -> Result<Vec<WindowEdge>, StoreError> {
        let k = level as i64;
        match (self, bbox) {
            (Source::Sqlite(c), None) => {
                sqlite_all(c, EDGE_LEVEL_SQL, params![k], sqlite_window_edge)
            }
            (Source::Sqlite(c), Some(b)) => sqlite_all(
                c,
                EDGE_RTREE_SQL,
                params![b[0], b[1], b[2], b[3], k],
                sqlite_window_edge,
            ),
            (Source::Pg(r), _) => r.borrow_mut().window_edges(level, bbox),
        }
    }

    /// The whole edges alive at `level` (all of them if `None`), in id order.
    pub(crate) fn edges(
        &self,
        level: Option<u32>,
    ) -> Result<Vec<(i64, ConstraintEdge)>, StoreError> {
        let (lo, hi) = level.map_or((i64::MAX, i64::MIN), |k| (k as i64, k as i64));
        match self {
            Source::Sqlite(c) => sqlite_all(c, EDGES_SQL, params![lo, hi], |r| {
                let id: i64 = r.get(0)?;
                let (kind, line_ids, path): (String, String, String) =
                    (r.get(3)?, r.get(6)?, r.get(7)?);
                let e = edge_from_parts(
                    id,
                    r.get(1)?,
                    r.get(2)?,
                    &kind,
                    [r.get(4)?, r.get(5)?],
                    &line_ids,
                    &path,
                )?;
                Ok((id, e))
            }),
            Source::Pg(r) => r.borrow_mut().edges(level),
        }
    }

    pub(crate) fn edge_ends(&self) -> Result<Vec<EdgeEnds>, StoreError> {
        match self {
            Source::Sqlite(c) => sqlite_all(c, EDGE_ENDS_SQL, [], |r| {
                Ok(EdgeEnds {
                    id: r.get(0)?,
                    ends: [r.get(1)?, r.get(2)?],
                    life: [r.get(3)?, r.get(4)?],
                    coords: [
                        [r.get(5)?, r.get(6)?, r.get(7)?],
                        [r.get(8)?, r.get(9)?, r.get(10)?],
                    ],
                })
            }),
            Source::Pg(r) => r.borrow_mut().edge_ends(),
        }
    }

    /// `(id, [a, b, line_id])` of every segment, in id order.
    pub(crate) fn segments(&self) -> Result<Vec<(i64, [i64; 3])>, StoreError> {
        match self {
            Source::Sqlite(c) => sqlite_all(
                c,
                "SELECT id, a, b, line_id FROM segments ORDER BY id",
                [],
                |r| Ok((r.get(0)?, [r.get(1)?, r.get(2)?, r.get(3)?])),
            ),
            Source::Pg(r) => r.borrow_mut().segments(),
        }
    }

    /// `(line_id, seq, point)` of every footprint vertex, by ring and place.
    pub(crate) fn footprint(&self) -> Result<Vec<(i64, i64, i64)>, StoreError> {
        match self {
            Source::Sqlite(c) => sqlite_all(
                c,
                "SELECT line_id, seq, point FROM footprint ORDER BY line_id, seq",
                [],
                |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)),
            ),
            Source::Pg(r) => r.borrow_mut().footprint(),
        }
    }

    /// The index entries of `tree` by id (entries with the same id all kept). In
    /// PostgreSQL a block's or an edge's entry is its own row's box and lifetime.
    pub(crate) fn index_entries(&self, tree: Tree) -> Result<HashMap<i64, Vec<Box6>>, StoreError> {
        let mut map: HashMap<i64, Vec<Box6>> = HashMap::new();
        match (self, tree) {
            (Source::Sqlite(c), _) => {
                let sql = format!(
                    "SELECT id, min_x, max_x, min_y, max_y, min_level, max_level FROM \"{}\"",
                    tree.name()
                );
                for (id, b) in sqlite_all(c, &sql, [], |r| {
                    let b: Box6 = [
                        r.get(1)?,
                        r.get(2)?,
                        r.get(3)?,
                        r.get(4)?,
                        r.get(5)?,
                        r.get(6)?,
                    ];
                    Ok((r.get::<_, i64>(0)?, b))
                })? {
                    map.entry(id).or_default().push(b);
                }
            }
            (Source::Pg(r), Tree::Blocks) => map = r.borrow_mut().block_boxes()?,
            (Source::Pg(r), Tree::Edges) => {
                for e in r.borrow_mut().edge_ends()? {
                    let [a, b] = e.coords;
                    let bx: Box6 = [
                        a[0].min(b[0]),
                        a[0].max(b[0]),
                        a[1].min(b[1]),
                        a[1].max(b[1]),
                        e.life[0] as f64,
                        e.life[1] as f64,
                    ];
                    map.entry(e.id).or_default().push(bx);
                }
            }
        }
        Ok(map)
    }

    /// The name of `tree` in the check's messages: the file's R*Tree, or in PostgreSQL
    /// the GiST index over the rows' own boxes and lifetimes (`pg/indexes.sql`).
    pub(crate) fn index_name(&self, tree: Tree) -> &'static str {
        match (self, tree) {
            (Source::Sqlite(_), _) => tree.name(),
            (Source::Pg(_), Tree::Blocks) => "triangle_blocks_window (the rows' boxes)",
            (Source::Pg(_), Tree::Edges) => "edges_window (the rows' boxes)",
        }
    }

    /// The index structures' own checks: SQLite's `rtreecheck()` of both trees; nothing
    /// in PostgreSQL, whose GiST indexes are the server's.
    pub(crate) fn index_structure(&self) -> Result<Vec<String>, StoreError> {
        let mut out = Vec::new();
        if let Source::Sqlite(c) = self {
            for tree in [Tree::Blocks, Tree::Edges] {
                let name = tree.name();
                let verdict: String =
                    c.query_row(&format!("SELECT rtreecheck('{name}')"), [], |r| r.get(0))?;
                if verdict != "ok" {
                    out.extend(verdict.lines().map(|l| format!("{name}: rtreecheck: {l}")));
                }
            }
        }
        Ok(out)
    }

    /// The ends of the last point chunk, triangle block, edge and segment (0 for none).
    pub(crate) fn last_ends(&self) -> Result<[i64; 4], StoreError> {
        match self {
            Source::Sqlite(c) => {
                let mut out = [0; 4];
                for (i, (table, end, key)) in [
                    ("point_chunks", "first_id + count", "first_id"),
                    ("triangle_blocks", "first_id + count", "first_id"),
                    ("edges", "id + 1", "id"),
                    ("segments", "id + 1", "id"),
                ]
                .into_iter()
                .enumerate()
                {
                    out[i] = c
                        .query_row(
                            &format!("SELECT {end} FROM {table} ORDER BY {key} DESC LIMIT 1"),
                            [],
                            |r| r.get(0),
                        )
                        .optional()?
                        .unwrap_or(0);
                }
                Ok(out)
            }
            Source::Pg(r) => r.borrow_mut().last_ends(),
        }
    }

    /// The footprint's rings and vertices.
    pub(crate) fn footprint_counts(&self) -> Result<(u64, u64), StoreError> {
        match self {
            Source::Sqlite(c) => Ok(c.query_row(
                "SELECT count(DISTINCT line_id), count(*) FROM footprint",
                [],
                |r| Ok((r.get(0)?, r.get(1)?)),
            )?),
            Source::Pg(r) => r.borrow_mut().footprint_counts(),
        }
    }
}
