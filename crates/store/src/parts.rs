//! A stored pyramid as the pyramid check reads it ([`cdp_pyramid::Parts`]): part by part,
//! the points chunk by chunk and the triangles of one level at a time, so that
//! [`cdp_pyramid::check_parts`] validates a file (or a PostgreSQL pyramid) without holding
//! it whole.

use crate::{Store, StoreError};
use cdp_pyramid::check::{PointsFn, TrianglesFn};
use cdp_pyramid::{ConstraintEdge, FlatArea, LevelInfo, Link, Parts, Ring, Segment};

impl Parts for Store {
    type Error = StoreError;

    fn levels(&self) -> &[LevelInfo] {
        &self.info().levels
    }

    fn point_counts(&self) -> (u64, u64) {
        // A chunk holds each point with its first level.
        (self.info().counts.points, self.info().counts.points)
    }

    fn triangle_count(&self) -> u64 {
        self.info().counts.triangles
    }

    fn edges(&self) -> Result<Vec<ConstraintEdge>, StoreError> {
        self.all_edges()
    }

    fn segments(&self) -> Result<Vec<Segment>, StoreError> {
        Store::segments(self)
    }

    fn footprint(&self) -> Result<Vec<Ring>, StoreError> {
        Store::footprint(self)
    }

    fn flat(&self) -> Result<Vec<FlatArea>, StoreError> {
        Ok(self.info().flat.clone())
    }

    /// None: a store keeps a triangle's links with it.
    fn links_without_parent(&self) -> Vec<Link> {
        Vec::new()
    }

    fn points(&self, f: &mut PointsFn) -> Result<(), StoreError> {
        self.each_point_chunk(f)
    }

    fn triangles(&self, level: Option<u32>, f: &mut TrianglesFn) -> Result<(), StoreError> {
        self.each_triangle(level, f)
    }
}
