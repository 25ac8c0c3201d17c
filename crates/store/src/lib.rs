#![forbid(unsafe_code)]
//! The SQLite storage of a constrained Delaunay pyramid: [`write_pyramid`] writes a
//! [`Pyramid`] atomically, [`Store`] opens a written file read-only and answers level and
//! window queries through the R*Tree of its triangle blocks. The file format is described
//! in `docs/FORMAT.md`: `block.rs` makes and reads its blobs, `codec.rs` their columns.
//! The same layout and queries in PostgreSQL + PostGIS are in `pg/` (`docs/POSTGIS.md`):
//! [`write_pyramid_to`] and [`Store::open_location`] take either place ([`Location`]), and
//! `source.rs` holds the queries of both backends.

mod block;
mod bulk;
mod cache;
mod codec;
mod encode;
mod error;
mod footprint;
mod json;
mod location;
pub mod part;
mod parts;
pub mod pg;
mod query;
mod read;
mod source;
mod write;

pub use cache::{BlockCache, BlockCacheStats};
pub use cdp_pyramid::{
    Bounds, ConstraintEdge, EdgeKind, LevelInfo, Link, Meta, Point3, Pyramid, Ring, Segment,
    Triangle,
};
pub use error::StoreError;
pub use location::Location;
pub use pg::PgLocation;
pub use read::{Counts, LevelMesh, Store, StoredInfo};
pub use write::{temp_path, write_pyramid, write_pyramid_to, WriteOptions, WriteStage};

/// The file format version this crate writes and reads (`PRAGMA user_version` and the
/// `format_version` meta key).
pub const FORMAT_VERSION: u32 = 3;

/// `PRAGMA application_id` of a cdp pyramid file: "CDPY" in ASCII.
pub const APPLICATION_ID: i32 = 0x4344_5059;

/// The SQL that creates the tables of a pyramid file.
pub const SCHEMA_SQL: &str = include_str!("schema.sql");
