// No unsafe code but the one call into the system allocator (allocator.rs).
#![deny(unsafe_code)]
//! The constrained Delaunay pyramid: levels, lifetimes, links, queries.

#[allow(unsafe_code)]
mod allocator;
pub mod breaklines;
pub mod budget;
pub mod build;
pub mod check;
mod compact;
pub mod fidelity;
pub mod footprint;
pub mod generalize;
pub mod geom;
mod grid;
pub mod levels;
mod merge;
mod merged;
pub mod model;
pub mod order;
mod points;
pub mod query;
pub mod source;
mod tile_points;
pub mod tiled;

pub use build::{build, build_owned, BuildError, BuildOptions, GridLayout, Progress};
pub use cdp_cdt::{HeightReader, NodeHeights};
pub use check::{check, check_parts, Parts, Violation};
pub use levels::{LevelError, LevelSpec, Tolerance};
pub use model::*;
pub use order::into_storage_order;
pub use points::{GridPoints, Points};
pub use query::Index;
pub use source::PyramidSource;
pub use tiled::{build_tiled, build_tiled_merged, MergedPyramid, Tiling};
