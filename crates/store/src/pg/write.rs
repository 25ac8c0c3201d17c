//! Writing a pyramid into PostgreSQL: one transaction makes a new version schema
//! (`cdpdata_VERSION`), fills it by binary COPY, indexes it, and publishes it (the catalog
//! row, the level views in `cdp_NAME`, the read grants), dropping the previous version.
//! Nothing of it is seen before the commit, and a failed or killed write leaves the old
//! version live and nothing else.

use super::connect::{explain, PgLocation};
use super::ewkb;
use crate::write::{meta_rows, validate};
use crate::{encode, StoreError, WriteOptions, WriteStage};
use cdp_pyramid::PyramidSource;
use postgres::binary_copy::BinaryCopyInWriter;
use postgres::types::{ToSql, Type};
use postgres::Transaction;

/// The catalog of the pyramids of a database, made by the first write.
pub(crate) const CATALOG_SQL: &str = include_str!("catalog.sql");
const SCHEMA_SQL: &str = include_str!("schema.sql");
const INDEXES_SQL: &str = include_str!("indexes.sql");
/// The table of the triangle views (`WriteOptions::triangle_views`), and its index.
const TRIANGLES_SQL: &str = include_str!("triangles.sql");
const TRIANGLES_INDEX_SQL: &str = "CREATE INDEX triangles_geom ON {s}.triangles USING gist (geom);
     ANALYZE {s}.triangles;";

/// How many rows between two progress reports at least.
const PROGRESS_EVERY: u64 = 1 << 16;

/// The SRID of a CRS as the pyramid's meta holds it: the EPSG code of `EPSG:N`, of an OGC
/// URN `urn:ogc:def:crs:EPSG:[VERSION]:N`, or of a WKT's last `AUTHORITY["EPSG","N"]` /
/// `ID["EPSG",N]` (the top-level CRS's); 0 (PostGIS's unknown) for anything else.
pub fn srid_of(crs: Option<&str>) -> i32 {
    let Some(crs) = crs.map(str::trim) else {
        return 0;
    };
    let lower = crs.to_ascii_lowercase();
    let code = |s: &str| s.trim().parse::<i32>().ok().filter(|&n| n > 0);
    if let Some(n) = lower.strip_prefix("epsg:").and_then(code) {
        return n;
    }
    if let Some(rest) = lower.strip_prefix("urn:ogc:def:crs:epsg:") {
        return rest.rsplit(':').next().and_then(code).unwrap_or(0);
    }
    // The top-level CRS's identifier: an AUTHORITY or ID element directly inside it.
    let mut depth = 0usize;
    for (i, c) in lower.char_indices() {
        match c {
            '[' | '(' => depth += 1,
            ']' | ')' => depth = depth.saturating_sub(1),
            _ => {}
        }
        if depth != 1 {
            continue;
        }
        let rest = &lower[i..];
        let Some(args) = ["authority[", "id["]
            .iter()
            .find_map(|k| rest.strip_prefix(k))
            .filter(|_| i == 0 || !lower.as_bytes()[i - 1].is_ascii_alphanumeric())
        else {
            continue;
        };
        let args = args.split(']').next().unwrap_or("");
        let mut parts = args.split(',').map(|a| a.trim().trim_matches('"').trim());
        if parts.next() == Some("epsg") {
            if let Some(n) = parts.next().and_then(code) {
                return n;
            }
        }
    }
    0
}

/// Writes `p` as the pyramid the URL names, replacing the live version only if
/// `opts.force` (else [`StoreError::Exists`], before any work). Progress as
/// [`crate::write_pyramid`]'s.
pub fn write_pyramid_pg(
    at: &PgLocation,
    p: &dyn PyramidSource,
    opts: &WriteOptions,
    progress: &mut dyn FnMut(WriteStage, u64, u64),
) -> Result<(), StoreError> {
    let name = at.required_pyramid()?.to_owned();
    let mut client = at.connect()?;
    let e = |err: postgres::Error| at.error(explain(&err));
    let postgis: Option<String> = client
        .query_opt(
            "SELECT extversion FROM pg_extension WHERE extname = 'postgis'",
            &[],
        )
        .map_err(e)?
        .map(|r| r.get(0));
    if postgis.is_none() {
        return Err(StoreError::NoPostgis {
            url: at.to_string(),
        });
    }
    client.batch_execute(CATALOG_SQL).map_err(e)?;
    let live = |c: &mut postgres::Client| -> Result<bool, StoreError> {
        Ok(
            c.query_opt("SELECT 1 FROM cdp.pyramids WHERE name = $1", &[&name])
                .map_err(e)?
                .is_some(),
        )
    };
    if !opts.force && live(&mut client)? {
        return Err(StoreError::Exists(at.to_string().into()));
    }
    validate(p)?;
    let srid = srid_of(p.meta().crs.as_deref());
    let mut tx = client.transaction().map_err(e)?;
    let version: i64 = tx
        .query_one("SELECT nextval('cdp.versions')", &[])
        .map_err(e)?
        .get(0);
    let schema = format!("cdpdata_{version}");
    let fill = |sql: &str| {
        sql.replace("{s}", &schema)
            .replace("{srid}", &srid.to_string())
    };
    tx.batch_execute(&fill(SCHEMA_SQL)).map_err(e)?;
    let geometry = tx.prepare("SELECT NULL::geometry").map_err(e)?.columns()[0]
        .type_()
        .clone();
    copy_points(at, &mut tx, &schema, p, progress)?;
    copy_blocks(at, &mut tx, &schema, p, progress)?;
    if opts.triangle_views {
        tx.batch_execute(&fill(TRIANGLES_SQL)).map_err(e)?;
        copy_triangles(at, &mut tx, &schema, p, srid, &geometry)?;
    }
    progress(WriteStage::Edges, 0, p.edges().len() as u64);
    copy_edges(at, &mut tx, &schema, p, srid, &geometry)?;
    copy_small(at, &mut tx, &schema, p)?;
    progress(
        WriteStage::Edges,
        p.edges().len() as u64,
        p.edges().len() as u64,
    );
    progress(WriteStage::Finish, 0, 1);
    for (k, v) in meta_rows(p) {
        tx.execute(
            &format!("INSERT INTO {schema}.meta(key, value) VALUES ($1, $2)"),
            &[&k, &v],
        )
        .map_err(e)?;
    }
    tx.execute(
        &format!(
            "INSERT INTO {schema}.meta(key, value)
             VALUES ('created_at', to_char(now() AT TIME ZONE 'UTC', 'YYYY-MM-DD\"T\"HH24:MI:SS\"Z\"'))"
        ),
        &[],
    )
    .map_err(e)?;
    tx.batch_execute(&fill(INDEXES_SQL)).map_err(e)?;
    if opts.triangle_views {
        tx.batch_execute(&fill(TRIANGLES_INDEX_SQL)).map_err(e)?;
    }
    publish(at, &mut tx, &name, &schema, p.levels().len(), opts)?;
    tx.commit().map_err(e)?;
    progress(WriteStage::Finish, 1, 1);
    Ok(())
}

/// A binary COPY into `schema.table(columns)`, one `row` call per row.
fn copy(
    at: &PgLocation,
    tx: &mut Transaction,
    schema: &str,
    table: &str,
    columns: &str,
    types: &[Type],
    fill: &mut dyn FnMut(&mut BinaryCopyInWriter) -> Result<(), StoreError>,
) -> Result<(), StoreError> {
    let pe = |e: postgres::Error| at.error(explain(&e));
    let sink = tx
        .copy_in(&format!(
            "COPY {schema}.{table}({columns}) FROM STDIN (FORMAT binary)"
        ))
        .map_err(pe)?;
    let mut w = BinaryCopyInWriter::new(sink, types);
    fill(&mut w)?;
    w.finish().map_err(pe)?;
    Ok(())
}

fn copy_points(
    at: &PgLocation,
    tx: &mut Transaction,
    schema: &str,
    p: &dyn PyramidSource,
    progress: &mut dyn FnMut(WriteStage, u64, u64),
) -> Result<(), StoreError> {
    let total = p.point_count() as u64;
    progress(WriteStage::Points, 0, total);
    copy(
        at,
        tx,
        schema,
        "point_chunks",
        "first_id, count, data",
        &[Type::INT8, Type::INT4, Type::BYTEA],
        &mut |w| {
            encode::point_chunks(p, &mut |first, count, data| {
                let row: [&(dyn ToSql + Sync); 3] = [&(first as i64), &(count as i32), &data];
                w.write(&row).map_err(|e| at.error(explain(&e)))
            })
        },
    )?;
    progress(WriteStage::Points, total, total);
    Ok(())
}

fn copy_blocks(
    at: &PgLocation,
    tx: &mut Transaction,
    schema: &str,
    p: &dyn PyramidSource,
    progress: &mut dyn FnMut(WriteStage, u64, u64),
) -> Result<(), StoreError> {
    let total = p.triangles().len() as u64;
    progress(WriteStage::Triangles, 0, total);
    let mut last = 0u64;
    copy(
        at,
        tx,
        schema,
        "triangle_blocks",
        "first_id, count, first_level, last_level, min_x, min_y, max_x, max_y, mesh, children",
        &[
            Type::INT8,
            Type::INT4,
            Type::INT4,
            Type::INT4,
            Type::FLOAT8,
            Type::FLOAT8,
            Type::FLOAT8,
            Type::FLOAT8,
            Type::BYTEA,
            Type::BYTEA,
        ],
        &mut |w| {
            encode::triangle_blocks(p, &mut |b| {
                let s = b.span;
                let row: [&(dyn ToSql + Sync); 10] = [
                    &(s.first_id as i64),
                    &(s.count as i32),
                    &(s.first_level as i32),
                    &(s.last_level as i32),
                    &b.bbox[0],
                    &b.bbox[1],
                    &b.bbox[2],
                    &b.bbox[3],
                    &b.mesh,
                    &b.children,
                ];
                w.write(&row).map_err(|e| at.error(explain(&e)))?;
                let done = (s.first_id + s.count) as u64;
                if done / PROGRESS_EVERY > last / PROGRESS_EVERY && done != total {
                    progress(WriteStage::Triangles, done, total);
                }
                last = done;
                Ok(())
            })
        },
    )?;
    progress(WriteStage::Triangles, total, total);
    Ok(())
}

/// Every triangle as a POLYGON Z, for the level views.
fn copy_triangles(
    at: &PgLocation,
    tx: &mut Transaction,
    schema: &str,
    p: &dyn PyramidSource,
    srid: i32,
    geometry: &Type,
) -> Result<(), StoreError> {
    copy(
        at,
        tx,
        schema,
        "triangles",
        "id, first_level, last_level, geom",
        &[Type::INT8, Type::INT4, Type::INT4, geometry.clone()],
        &mut |w| {
            for (i, t) in p.triangles().iter().enumerate() {
                let g = ewkb::triangle(t.v.map(|v| p.point(v)), srid);
                let row: [&(dyn ToSql + Sync); 4] = [
                    &(i as i64),
                    &(t.first_level as i32),
                    &(t.last_level as i32),
                    &g,
                ];
                w.write(&row).map_err(|e| at.error(explain(&e)))?;
            }
            Ok(())
        },
    )
}

fn copy_edges(
    at: &PgLocation,
    tx: &mut Transaction,
    schema: &str,
    p: &dyn PyramidSource,
    srid: i32,
    geometry: &Type,
) -> Result<(), StoreError> {
    copy(
        at,
        tx,
        schema,
        "edges",
        "id, a, b, kind, first_level, last_level, line_ids, path, ax, ay, az, bx, by, bz, geom",
        &[
            Type::INT8,
            Type::INT8,
            Type::INT8,
            Type::TEXT,
            Type::INT4,
            Type::INT4,
            Type::TEXT,
            Type::TEXT,
            Type::FLOAT8,
            Type::FLOAT8,
            Type::FLOAT8,
            Type::FLOAT8,
            Type::FLOAT8,
            Type::FLOAT8,
            geometry.clone(),
        ],
        &mut |w| {
            for (i, e) in p.edges().iter().enumerate() {
                let (a, b) = (p.point(e.a), p.point(e.b));
                let line_ids = serde_json::to_string(&e.line_ids).expect("a list of integers");
                let path = serde_json::to_string(&e.path).expect("a list of integers");
                let g = ewkb::line(a, b, srid);
                let row: [&(dyn ToSql + Sync); 15] = [
                    &(i as i64),
                    &(e.a as i64),
                    &(e.b as i64),
                    &e.kind.as_str(),
                    &(e.first_level as i32),
                    &(e.last_level as i32),
                    &line_ids,
                    &path,
                    &a.x,
                    &a.y,
                    &a.z,
                    &b.x,
                    &b.y,
                    &b.z,
                    &g,
                ];
                w.write(&row).map_err(|e| at.error(explain(&e)))?;
            }
            Ok(())
        },
    )
}

/// The segments and the footprint rings.
fn copy_small(
    at: &PgLocation,
    tx: &mut Transaction,
    schema: &str,
    p: &dyn PyramidSource,
) -> Result<(), StoreError> {
    copy(
        at,
        tx,
        schema,
        "segments",
        "id, a, b, line_id",
        &[Type::INT8, Type::INT8, Type::INT8, Type::INT8],
        &mut |w| {
            for (i, s) in p.segments().iter().enumerate() {
                let row: [&(dyn ToSql + Sync); 4] =
                    [&(i as i64), &(s.a as i64), &(s.b as i64), &s.line_id];
                w.write(&row).map_err(|e| at.error(explain(&e)))?;
            }
            Ok(())
        },
    )?;
    copy(
        at,
        tx,
        schema,
        "footprint",
        "line_id, seq, point",
        &[Type::INT8, Type::INT4, Type::INT8],
        &mut |w| {
            for r in p.footprint() {
                for (i, &pt) in r.points.iter().enumerate() {
                    let row: [&(dyn ToSql + Sync); 3] = [&r.line_id, &(i as i32), &(pt as i64)];
                    w.write(&row).map_err(|e| at.error(explain(&e)))?;
                }
            }
            Ok(())
        },
    )
}

/// Makes `schema` the live version of pyramid `name`: the catalog row (locked, so that
/// two writers of one name publish one after the other), the level views in `cdp_NAME`
/// (of the triangles only if `opts.triangle_views`), read access for the roles that read
/// the catalog, and the previous version dropped.
fn publish(
    at: &PgLocation,
    tx: &mut Transaction,
    name: &str,
    schema: &str,
    levels: usize,
    opts: &WriteOptions,
) -> Result<(), StoreError> {
    let force = opts.force;
    let pe = |e: postgres::Error| at.error(explain(&e));
    let old: Option<String> = tx
        .query_opt(
            "SELECT schema FROM cdp.pyramids WHERE name = $1 FOR UPDATE",
            &[&name],
        )
        .map_err(pe)?
        .map(|r| r.get(0));
    if old.is_some() && !force {
        return Err(StoreError::Exists(at.to_string().into()));
    }
    tx.execute(
        "INSERT INTO cdp.pyramids(name, schema, created_at) VALUES ($1, $2, now())
         ON CONFLICT (name) DO UPDATE SET schema = excluded.schema, created_at = excluded.created_at",
        &[&name, &schema],
    )
    .map_err(pe)?;
    let views = format!("cdp_{name}");
    let mut ddl = format!("DROP SCHEMA IF EXISTS {views} CASCADE; CREATE SCHEMA {views};");
    for k in 0..levels {
        if opts.triangle_views {
            ddl.push_str(&format!(
                "CREATE VIEW {views}.level_{k}_triangles AS
                   SELECT id, geom FROM {schema}.triangles
                   WHERE first_level <= {k} AND last_level >= {k};"
            ));
        }
        ddl.push_str(&format!(
            "CREATE VIEW {views}.level_{k}_edges AS
               SELECT id, kind, line_ids, geom FROM {schema}.edges
               WHERE first_level <= {k} AND last_level >= {k};"
        ));
    }
    if let Some(old) = &old {
        // A name from the catalog, written by `write_pyramid_pg` only: cdpdata_DIGITS.
        if super::version_of_schema(old).is_none() {
            return Err(StoreError::Corrupt(format!(
                "cdp.pyramids: pyramid {name} has the schema {old:?}, not one of cdp's"
            )));
        }
        ddl.push_str(&format!("DROP SCHEMA {old} CASCADE;"));
    }
    tx.batch_execute(&ddl).map_err(pe)?;
    grant(tx, schema, &views).map_err(pe)?;
    Ok(())
}

/// Read access to the version `schema` and the views for the roles that may read the
/// catalog (`format()` quotes their names). A `DO` block takes no parameters: the two
/// schema names are spliced in, identifiers this module made (`cdpdata_DIGITS`, and
/// `cdp_NAME` of a checked name).
fn grant(tx: &mut Transaction, schema: &str, views: &str) -> Result<(), postgres::Error> {
    tx.batch_execute(&format!(
        "DO $$
         DECLARE r text;
         BEGIN
           FOR r IN SELECT DISTINCT grantee FROM information_schema.role_table_grants
                    WHERE table_schema = 'cdp' AND table_name = 'pyramids'
                      AND privilege_type = 'SELECT' AND grantee <> current_user LOOP
             EXECUTE format('GRANT USAGE ON SCHEMA %I, %I TO %I', '{schema}', '{views}', r);
             EXECUTE format('GRANT SELECT ON ALL TABLES IN SCHEMA %I TO %I', '{schema}', r);
             EXECUTE format('GRANT SELECT ON ALL TABLES IN SCHEMA %I TO %I', '{views}', r);
           END LOOP;
         END $$"
    ))
}

#[cfg(test)]
mod tests {
    use super::srid_of;

    #[test]
    fn srids_come_from_epsg_codes_urns_and_wkt_authorities() {
        assert_eq!(srid_of(Some("EPSG:32633")), 32633);
        assert_eq!(srid_of(Some("urn:ogc:def:crs:EPSG::2056")), 2056);
        assert_eq!(srid_of(Some("urn:ogc:def:crs:EPSG:6.6:32633")), 32633);
        let wkt = r#"PROJCS["CH1903+ / LV95",GEOGCS["CH1903+",AUTHORITY["EPSG","4150"]],AUTHORITY["EPSG","2056"]]"#;
        assert_eq!(srid_of(Some(wkt)), 2056);
        assert_eq!(srid_of(Some(r#"PROJCRS["x",ID["EPSG",32618]]"#)), 32618);
        assert_eq!(srid_of(Some("GEOGCS[\"GCS_WGS_1984\"]")), 0);
        // A unit's authority is not the CRS's.
        let unit = r#"PROJCS["x",UNIT["metre",1,AUTHORITY["EPSG","9001"]]]"#;
        assert_eq!(srid_of(Some(unit)), 0);
        assert_eq!(srid_of(None), 0);
    }
}
