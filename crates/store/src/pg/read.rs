//! The queries of a pyramid in PostgreSQL: the same logical queries as the SQLite file's
//! (`source.rs`), over the live version schema, with bound parameters and statements
//! prepared once per connection.

use super::connect::{explain, PgLocation};
use crate::source::{Box6, ChunkFn, CountedBlock, RawBlock, WholeBlock, WindowEdge};
use crate::StoreError;
use cdp_pyramid::{ConstraintEdge, Point3};
use postgres::types::ToSql;
use postgres::{Client, Row, Statement};
use std::collections::HashMap;

/// One connection reading one version of a pyramid.
pub(crate) struct Reader {
    client: Client,
    at: PgLocation,
    /// The live version's schema when the reader was opened (`cdpdata_VERSION`).
    schema: String,
    statements: HashMap<&'static str, Statement>,
}

impl std::fmt::Debug for Reader {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Reader({}, {})", self.at, self.schema)
    }
}

/// The pyramids of the database the location names, with the version schema of each,
/// sorted by name; none if no pyramid was ever written there.
pub fn list_pyramids(at: &PgLocation) -> Result<Vec<(String, String)>, StoreError> {
    let mut client = at.connect()?;
    list(&mut client, at)
}

fn list(client: &mut Client, at: &PgLocation) -> Result<Vec<(String, String)>, StoreError> {
    let e = |err: postgres::Error| at.error(explain(&err));
    let exists: bool = client
        .query_one("SELECT to_regclass('cdp.pyramids') IS NOT NULL", &[])
        .map_err(e)?
        .get(0);
    if !exists {
        return Ok(Vec::new());
    }
    Ok(client
        .query("SELECT name, schema FROM cdp.pyramids ORDER BY name", &[])
        .map_err(e)?
        .into_iter()
        .map(|r| (r.get(0), r.get(1)))
        .collect())
}

const LIVE_SCHEMA: &str = "SELECT schema FROM cdp.pyramids WHERE name = $1";
/// The blocks of level $5 whose box meets the window [$1, $2, $3, $4], with their mesh if
/// $6, and if $7 the level's edges whose box meets it: both in one statement (one round
/// trip per window). A block's row has no kind (column 4), an edge's no mesh (column 2).
const WINDOW: &str = "SELECT first_id, count::int8, CASE WHEN $6 THEN mesh END, NULL::int8,
            NULL::text, NULL::float8, NULL::float8, NULL::float8,
            NULL::float8, NULL::float8, NULL::float8
     FROM {s}.triangle_blocks
     WHERE box(point(min_x, min_y), point(max_x, max_y)) && box(point($1, $2), point($3, $4))
       AND int4range(first_level, last_level, '[]') @> $5::int4
     UNION ALL
     SELECT id, a, NULL, b, kind, ax, ay, az, bx, by, bz FROM {s}.edges
     WHERE $7 AND box(point(ax, ay), point(bx, by)) && box(point($1, $2), point($3, $4))
       AND int4range(first_level, last_level, '[]') @> $5::int4";
const BLOCKS_WINDOW_UNLESS_INSIDE: &str = "SELECT first_id, count,
            CASE WHEN min_x >= $1 AND max_x <= $3 AND min_y >= $2 AND max_y <= $4
                 THEN NULL ELSE mesh END
     FROM {s}.triangle_blocks
     WHERE box(point(min_x, min_y), point(max_x, max_y)) && box(point($1, $2), point($3, $4))
       AND int4range(first_level, last_level, '[]') @> $5::int4";
const COUNT_WINDOW_BLOCKS: &str = "SELECT coalesce(sum(count), 0)::int8 FROM {s}.triangle_blocks
     WHERE box(point(min_x, min_y), point(max_x, max_y)) && box(point($1, $2), point($3, $4))
       AND int4range(first_level, last_level, '[]') @> $5::int4";
const BLOCKS_BY_IDS: &str =
    "SELECT first_id, count, mesh FROM {s}.triangle_blocks WHERE first_id = ANY($1::int8[])";
const BLOCKS_OF_LEVEL: &str = "SELECT first_id, count, mesh FROM {s}.triangle_blocks
     WHERE first_level <= $1 AND last_level >= $1 ORDER BY first_id";
const BLOCK_CONTAINING: &str =
    "SELECT first_id, count, first_level, last_level, mesh, children FROM {s}.triangle_blocks
     WHERE first_id <= $1 ORDER BY first_id DESC LIMIT 1";
const BLOCKS_IN_ORDER: &str =
    "SELECT first_id, count, first_level, last_level, mesh, children FROM {s}.triangle_blocks
     ORDER BY first_id";
const BLOCK_BOXES: &str =
    "SELECT first_id, min_x, max_x, min_y, max_y, first_level, last_level FROM {s}.triangle_blocks";
const POINT_CHUNKS: &str = "SELECT first_id, count, data FROM {s}.point_chunks ORDER BY first_id";
const EDGES_WINDOW: &str = "SELECT id, a, b, kind, ax, ay, az, bx, by, bz FROM {s}.edges
     WHERE box(point(ax, ay), point(bx, by)) && box(point($1, $2), point($3, $4))
       AND int4range(first_level, last_level, '[]') @> $5::int4";
const EDGES_OF_LEVEL_WINDOW: &str = "SELECT id, a, b, kind, ax, ay, az, bx, by, bz FROM {s}.edges
     WHERE first_level <= $1 AND last_level >= $1 ORDER BY id";
const EDGES: &str = "SELECT id, a, b, kind, first_level, last_level, line_ids, path FROM {s}.edges
     WHERE first_level <= $1 AND last_level >= $2 ORDER BY id";
const EDGE_ENDS: &str = "SELECT id, a, b, first_level, last_level, ax, ay, az, bx, by, bz
     FROM {s}.edges ORDER BY id";
const SEGMENTS: &str = "SELECT id, a, b, line_id FROM {s}.segments ORDER BY id";
const FOOTPRINT: &str = "SELECT line_id, seq, point FROM {s}.footprint ORDER BY line_id, seq";
const META: &str = "SELECT key, value FROM {s}.meta";
const FOOTPRINT_COUNTS: &str =
    "SELECT count(DISTINCT line_id)::int8, count(*)::int8 FROM {s}.footprint";
const LAST_ENDS: &str = "SELECT
     (SELECT first_id + count FROM {s}.point_chunks ORDER BY first_id DESC LIMIT 1),
     (SELECT first_id + count FROM {s}.triangle_blocks ORDER BY first_id DESC LIMIT 1),
     (SELECT id + 1 FROM {s}.edges ORDER BY id DESC LIMIT 1),
     (SELECT id + 1 FROM {s}.segments ORDER BY id DESC LIMIT 1)";
const SIZE: &str = "SELECT coalesce(sum(pg_total_relation_size(c.oid)), 0)::int8
     FROM pg_class c JOIN pg_namespace n ON n.oid = c.relnamespace
     WHERE n.nspname = $1 AND c.relkind = 'r'";

fn u32_of(r: &Row, i: usize) -> Result<u32, StoreError> {
    let v: i64 = match r.columns()[i].type_() {
        &postgres::types::Type::INT4 => r.get::<_, i32>(i) as i64,
        _ => r.get(i),
    };
    u32::try_from(v).map_err(|_| StoreError::Corrupt(format!("{v} is not an id")))
}

fn point3(r: &Row, i: usize) -> Point3 {
    Point3 {
        x: r.get(i),
        y: r.get(i + 1),
        z: r.get(i + 2),
    }
}

impl Reader {
    /// Connects and finds the live version of the URL's pyramid
    /// ([`StoreError::NoSuchPyramid`] if there is none).
    pub(crate) fn open(at: &PgLocation) -> Result<Reader, StoreError> {
        let name = at.required_pyramid()?.to_owned();
        let mut client = at.connect()?;
        let schema = list(&mut client, at)?
            .into_iter()
            .find(|(n, _)| *n == name)
            .map(|(_, s)| s)
            .ok_or_else(|| StoreError::NoSuchPyramid {
                url: at.to_string(),
                name: name.clone(),
            })?;
        Ok(Reader {
            client,
            at: at.clone(),
            schema,
            statements: HashMap::new(),
        })
    }

    pub(crate) fn location(&self) -> &PgLocation {
        &self.at
    }

    /// The error of a statement: [`StoreError::VersionGone`] if the version's tables are
    /// gone (a newer version was published meanwhile, dropping this one).
    fn error(&self, e: postgres::Error) -> StoreError {
        use postgres::error::SqlState;
        match e.code() {
            Some(c) if *c == SqlState::UNDEFINED_TABLE || *c == SqlState::INVALID_SCHEMA_NAME => {
                StoreError::VersionGone {
                    url: self.at.to_string(),
                    schema: self.schema.clone(),
                }
            }
            _ => self.at.error(explain(&e)),
        }
    }

    /// The version schema this reader reads (`cdpdata_VERSION`).
    pub(crate) fn schema(&self) -> &str {
        &self.schema
    }

    /// The schema of the live version of the reader's pyramid now (`None`: the pyramid is
    /// gone from the catalog): one query of the catalog.
    pub(crate) fn live_schema(&mut self) -> Result<Option<String>, StoreError> {
        let name = self.at.required_pyramid()?.to_owned();
        Ok(self.rows(LIVE_SCHEMA, &[&name])?.first().map(|r| r.get(0)))
    }

    /// The rows of one of this module's queries (`{s}` standing for the schema).
    fn rows(
        &mut self,
        sql: &'static str,
        params: &[&(dyn ToSql + Sync)],
    ) -> Result<Vec<Row>, StoreError> {
        if !self.statements.contains_key(sql) {
            let text = sql.replace("{s}", &self.schema);
            let st = self.client.prepare(&text).map_err(|e| self.error(e))?;
            self.statements.insert(sql, st);
        }
        let st = &self.statements[sql];
        let r = self.client.query(st, params);
        r.map_err(|e| self.error(e))
    }

    /// `f` for each row of one of this module's queries without parameters, as the rows
    /// arrive (they are not all held at once: the point chunks and the blocks of a pyramid
    /// larger than memory stream through).
    fn each_row(
        &mut self,
        sql: &'static str,
        f: &mut dyn FnMut(&Row) -> Result<(), StoreError>,
    ) -> Result<(), StoreError> {
        use postgres::fallible_iterator::FallibleIterator;
        if !self.statements.contains_key(sql) {
            let text = sql.replace("{s}", &self.schema);
            let st = self.client.prepare(&text).map_err(|e| self.error(e))?;
            self.statements.insert(sql, st);
        }
        let st = self.statements[sql].clone();
        let no_params = std::iter::empty::<&(dyn ToSql + Sync)>();
        let failed = match self.client.query_raw(&st, no_params) {
            Err(e) => Some(e),
            Ok(mut rows) => loop {
                match rows.next() {
                    Ok(Some(r)) => f(&r)?,
                    Ok(None) => break None,
                    Err(e) => break Some(e),
                }
            },
        };
        match failed {
            Some(e) => Err(self.error(e)),
            None => Ok(()),
        }
    }

    pub(crate) fn meta(&mut self) -> Result<HashMap<String, Option<String>>, StoreError> {
        Ok(self
            .rows(META, &[])?
            .into_iter()
            .map(|r| (r.get(0), r.get(1)))
            .collect())
    }

    pub(crate) fn footprint_counts(&mut self) -> Result<(u64, u64), StoreError> {
        let r = &self.rows(FOOTPRINT_COUNTS, &[])?[0];
        Ok((r.get::<_, i64>(0) as u64, r.get::<_, i64>(1) as u64))
    }

    pub(crate) fn last_ends(&mut self) -> Result<[i64; 4], StoreError> {
        let r = &self.rows(LAST_ENDS, &[])?[0];
        Ok([0, 1, 2, 3].map(|i| r.get::<_, Option<i64>>(i).unwrap_or(0)))
    }

    /// The bytes of the version's tables and their indexes.
    pub(crate) fn size(&mut self) -> Result<u64, StoreError> {
        let schema = self.schema.clone();
        let r = &self.rows(SIZE, &[&schema])?[0];
        Ok(r.get::<_, i64>(0) as u64)
    }

    fn raw_blocks(rows: Vec<Row>) -> Result<Vec<RawBlock>, StoreError> {
        rows.into_iter()
            .map(|r| {
                Ok(RawBlock {
                    first: u32_of(&r, 0)?,
                    count: u32_of(&r, 1)?,
                    mesh: r.get(2),
                })
            })
            .collect()
    }

    fn params(level: u32, b: [f64; 4]) -> ([f64; 4], i32) {
        (b, level as i32)
    }

    /// [`crate::source::Source::window`]: one statement.
    pub(crate) fn window(
        &mut self,
        level: u32,
        b: [f64; 4],
        mesh: bool,
        edges: bool,
    ) -> Result<(Vec<RawBlock>, Vec<WindowEdge>), StoreError> {
        let (b, k) = Self::params(level, b);
        let rows = self.rows(WINDOW, &[&b[0], &b[1], &b[2], &b[3], &k, &mesh, &edges])?;
        let (mut blocks, mut found) = (Vec::new(), Vec::new());
        for r in &rows {
            match r.get::<_, Option<&str>>(4) {
                None => blocks.push(RawBlock {
                    first: u32_of(r, 0)?,
                    count: u32_of(r, 1)?,
                    mesh: r.get::<_, Option<Vec<u8>>>(2).unwrap_or_default(),
                }),
                Some(kind) => found.push((
                    u32_of(r, 0)?,
                    u32_of(r, 1)?,
                    u32_of(r, 3)?,
                    crate::source::parse_kind(kind)?,
                    [point3(r, 5), point3(r, 8)],
                )),
            }
        }
        Ok((blocks, found))
    }

    pub(crate) fn blocks_window_unless_inside(
        &mut self,
        level: u32,
        b: [f64; 4],
    ) -> Result<Vec<CountedBlock>, StoreError> {
        let (b, k) = Self::params(level, b);
        self.rows(
            BLOCKS_WINDOW_UNLESS_INSIDE,
            &[&b[0], &b[1], &b[2], &b[3], &k],
        )?
        .iter()
        .map(|r| Ok((u32_of(r, 0)?, u32_of(r, 1)?, r.get(2))))
        .collect()
    }

    pub(crate) fn count_window_blocks(
        &mut self,
        level: u32,
        b: [f64; 4],
    ) -> Result<u64, StoreError> {
        let (b, k) = Self::params(level, b);
        let r = &self.rows(COUNT_WINDOW_BLOCKS, &[&b[0], &b[1], &b[2], &b[3], &k])?[0];
        Ok(r.get::<_, i64>(0) as u64)
    }

    pub(crate) fn blocks_by_ids(&mut self, ids: &[u32]) -> Result<Vec<RawBlock>, StoreError> {
        if ids.is_empty() {
            return Ok(Vec::new());
        }
        let ids: Vec<i64> = ids.iter().map(|&i| i as i64).collect();
        Self::raw_blocks(self.rows(BLOCKS_BY_IDS, &[&ids])?)
    }

    pub(crate) fn blocks_of_level(&mut self, level: u32) -> Result<Vec<RawBlock>, StoreError> {
        Self::raw_blocks(self.rows(BLOCKS_OF_LEVEL, &[&(level as i32)])?)
    }

    fn whole(r: &Row) -> WholeBlock {
        WholeBlock {
            first: r.get(0),
            count: r.get::<_, i32>(1) as i64,
            life: [r.get::<_, i32>(2) as i64, r.get::<_, i32>(3) as i64],
            mesh: r.get(4),
            children: r.get(5),
        }
    }

    pub(crate) fn block_containing(&mut self, id: u32) -> Result<Option<WholeBlock>, StoreError> {
        Ok(self
            .rows(BLOCK_CONTAINING, &[&(id as i64)])?
            .first()
            .map(Self::whole))
    }

    pub(crate) fn blocks_in_order(
        &mut self,
        f: &mut dyn FnMut(WholeBlock) -> Result<(), StoreError>,
    ) -> Result<(), StoreError> {
        self.each_row(BLOCKS_IN_ORDER, &mut |r| f(Self::whole(r)))
    }

    /// The index entries of the blocks: their boxes and lifetimes, as the GiST index
    /// reads them (from the rows themselves).
    pub(crate) fn block_boxes(&mut self) -> Result<HashMap<i64, Vec<Box6>>, StoreError> {
        let mut map: HashMap<i64, Vec<Box6>> = HashMap::new();
        for r in self.rows(BLOCK_BOXES, &[])? {
            let b: Box6 = [
                r.get(1),
                r.get(2),
                r.get(3),
                r.get(4),
                r.get::<_, i32>(5) as f64,
                r.get::<_, i32>(6) as f64,
            ];
            map.entry(r.get(0)).or_default().push(b);
        }
        Ok(map)
    }

    pub(crate) fn point_chunks(&mut self, f: &mut ChunkFn) -> Result<(), StoreError> {
        self.each_row(POINT_CHUNKS, &mut |r| {
            let data: &[u8] = r.get(2);
            f(r.get(0), r.get::<_, i32>(1) as i64, data)
        })
    }

    fn window_edge(r: &Row) -> Result<WindowEdge, StoreError> {
        Ok((
            u32_of(r, 0)?,
            u32_of(r, 1)?,
            u32_of(r, 2)?,
            crate::source::parse_kind(r.get(3))?,
            [point3(r, 4), point3(r, 7)],
        ))
    }

    pub(crate) fn window_edges(
        &mut self,
        level: u32,
        bbox: Option<[f64; 4]>,
    ) -> Result<Vec<WindowEdge>, StoreError> {
        let k = level as i32;
        let rows = match bbox {
            None => self.rows(EDGES_OF_LEVEL_WINDOW, &[&k])?,
            Some(b) => self.rows(EDGES_WINDOW, &[&b[0], &b[1], &b[2], &b[3], &k])?,
        };
        rows.iter().map(Self::window_edge).collect()
    }

    /// The edges alive at `level` (all of them if `None`), whole, in id order.
    pub(crate) fn edges(
        &mut self,
        level: Option<u32>,
    ) -> Result<Vec<(i64, ConstraintEdge)>, StoreError> {
        let (lo, hi) = match level {
            Some(k) => (k as i32, k as i32),
            None => (i32::MAX, i32::MIN),
        };
        self.rows(EDGES, &[&lo, &hi])?
            .iter()
            .map(|r| {
                let id: i64 = r.get(0);
                let e = crate::source::edge_from_parts(
                    id,
                    u32_of(r, 1)?,
                    u32_of(r, 2)?,
                    r.get(3),
                    [u32_of(r, 4)?, u32_of(r, 5)?],
                    r.get(6),
                    r.get(7),
                )?;
                Ok((id, e))
            })
            .collect()
    }

    /// Per edge in id order: id, end points, lifetime and the end points' coordinates.
    pub(crate) fn edge_ends(&mut self) -> Result<Vec<crate::source::EdgeEnds>, StoreError> {
        Ok(self
            .rows(EDGE_ENDS, &[])?
            .iter()
            .map(|r| crate::source::EdgeEnds {
                id: r.get(0),
                ends: [r.get(1), r.get(2)],
                life: [r.get::<_, i32>(3) as i64, r.get::<_, i32>(4) as i64],
                coords: [
                    [r.get(5), r.get(6), r.get(7)],
                    [r.get(8), r.get(9), r.get(10)],
                ],
            })
            .collect())
    }

    pub(crate) fn segments(&mut self) -> Result<Vec<(i64, [i64; 3])>, StoreError> {
        Ok(self
            .rows(SEGMENTS, &[])?
            .iter()
            .map(|r| (r.get(0), [r.get(1), r.get(2), r.get(3)]))
            .collect())
    }

    pub(crate) fn footprint(&mut self) -> Result<Vec<(i64, i64, i64)>, StoreError> {
        Ok(self
            .rows(FOOTPRINT, &[])?
            .iter()
            .map(|r| (r.get(0), r.get::<_, i32>(1) as i64, r.get(2)))
            .collect())
    }
}
