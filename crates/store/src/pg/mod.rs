//! The PostgreSQL + PostGIS backend (docs/POSTGIS.md): the layout of the SQLite file, the
//! same blobs in `bytea` columns and a GiST index where the file has its R*Trees, one schema
//! per version of a pyramid and a catalog of the live ones; plus, for GIS clients, every
//! triangle and constraint edge as a PostGIS geometry and a view of each per level.

pub(crate) mod connect;
mod ewkb;
pub(crate) mod read;
mod write;

pub use connect::{check_name, is_pg_url, PgLocation, MAX_NAME};
pub use read::list_pyramids;
pub use write::{srid_of, write_pyramid_pg};

/// The version number of a version schema's name `cdpdata_VERSION`.
pub fn version_of_schema(schema: &str) -> Option<i64> {
    schema
        .strip_prefix("cdpdata_")
        .filter(|v| !v.is_empty() && v.bytes().all(|c| c.is_ascii_digit()))
        .and_then(|v| v.parse().ok())
}
