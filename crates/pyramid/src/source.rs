//! A pyramid as the store reads it to write it: the few reads its writers make (points by
//! id range, a point's first level, the triangles and constraint edges in storage order,
//! the links by parent range, the segments, the footprint and the figures), behind one
//! trait. A whole [`Pyramid`] is one; the output of a tiled build
//! ([`crate::tiled::MergedPyramid`]) is another that never makes a list of its points (a
//! grid's nodes stay implicit, the first levels a byte a point).

use std::borrow::Cow;
use std::ops::Range;

use crate::model::{
    Bounds, ConstraintEdge, FlatArea, LevelInfo, Link, Meta, Point3, Pyramid, Ring, Segment,
    Triangle,
};

/// A pyramid read by id: what the store's writers take (see the module docs). Ids and
/// meanings are those of [`Pyramid`]'s fields.
pub trait PyramidSource: Sync {
    fn levels(&self) -> &[LevelInfo];
    fn bounds(&self) -> Bounds;
    fn meta(&self) -> &Meta;
    /// The number of data points.
    fn point_count(&self) -> usize;
    /// Data point `p`.
    fn point(&self, p: u32) -> Point3;
    /// The data points `first .. first + count`.
    fn points(&self, first: usize, count: usize) -> Cow<'_, [Point3]>;
    /// The first level point `p` is a vertex of, `None` if it never is.
    fn first_level(&self, p: u32) -> Option<u32>;
    /// The triangles, in storage order.
    fn triangles(&self) -> &[Triangle];
    fn edges(&self) -> &[ConstraintEdge];
    /// Sorted by (parent, child).
    fn links(&self) -> &[Link];
    fn segments(&self) -> &[Segment];
    fn footprint(&self) -> &[Ring];
    fn flat(&self) -> &[FlatArea];
    /// The whole pyramid, when that is what it is.
    fn as_pyramid(&self) -> Option<&Pyramid> {
        None
    }

    /// The links from the triangles `parents`.
    fn links_of(&self, parents: Range<u32>) -> &[Link] {
        let links = self.links();
        let a = links.partition_point(|l| l.parent < parents.start);
        let b = links.partition_point(|l| l.parent < parents.end);
        &links[a..b]
    }
}

impl PyramidSource for Pyramid {
    fn levels(&self) -> &[LevelInfo] {
        &self.levels
    }
    fn bounds(&self) -> Bounds {
        self.bounds
    }
    fn meta(&self) -> &Meta {
        &self.meta
    }
    fn point_count(&self) -> usize {
        self.points.len()
    }
    fn point(&self, p: u32) -> Point3 {
        self.points[p as usize]
    }
    fn points(&self, first: usize, count: usize) -> Cow<'_, [Point3]> {
        Cow::Borrowed(&self.points[first..first + count])
    }
    fn first_level(&self, p: u32) -> Option<u32> {
        self.point_first_level[p as usize]
    }
    fn triangles(&self) -> &[Triangle] {
        &self.triangles
    }
    fn edges(&self) -> &[ConstraintEdge] {
        &self.edges
    }
    fn links(&self) -> &[Link] {
        &self.links
    }
    fn segments(&self) -> &[Segment] {
        &self.segments
    }
    fn footprint(&self) -> &[Ring] {
        &self.footprint
    }
    fn flat(&self) -> &[FlatArea] {
        &self.flat
    }
    fn as_pyramid(&self) -> Option<&Pyramid> {
        Some(self)
    }
}
