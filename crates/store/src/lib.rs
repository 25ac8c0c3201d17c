#![forbid(unsafe_code)]
//! The SQLite storage of a constrained Delaunay pyramid: [`write_pyramid`] writes a
//! [`Pyramid`] atomically, [`Store`] opens a written file read-only and answers level and
//! window queries through the R*Tree of its triangle blocks. The file format is described
//! in `docs/FORMAT.md`: `block.rs` makes and reads its blobs, `codec.rs` their columns.

mod block;
mod bulk;
mod cache;
mod codec;
mod error;
mod footprint;
mod json;
pub mod part;
mod query;
mod read;
mod write;

pub use cache::{BlockCache, BlockCacheStats};
pub use cdp_pyramid::{
    Bounds, ConstraintEdge, EdgeKind, LevelInfo, Link, Meta, Point3, Pyramid, Ring, Segment,
    Triangle,
};
pub use error::StoreError;
pub use read::{Counts, LevelMesh, Store, StoredInfo};
pub use write::{temp_path, write_pyramid, WriteOptions, WriteStage};

/// The file format version this crate writes and reads (`PRAGMA user_version` and the
/// `format_version` meta key).
pub const FORMAT_VERSION: u32 = 3;

/// `PRAGMA application_id` of a cdp pyramid file: "CDPY" in ASCII.
pub const APPLICATION_ID: i32 = 0x4344_5059;

/// The SQL that creates the tables of a pyramid file.
pub const SCHEMA_SQL: &str = include_str!("schema.sql");
