#![forbid(unsafe_code)]
//! The constrained Delaunay pyramid: levels, lifetimes, links, queries.

pub mod model;

pub use model::*;
