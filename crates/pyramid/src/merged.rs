//! The output of a tiled build as the store writes it ([`MergedPyramid`]): the merged
//! triangles, edges and links with the data points as the build holds them (a grid's nodes
//! implicit, `points.rs`) and the first levels of their vertices (`compact.rs`'s
//! `LevelIndex`: a byte a vertex and a bit and a half a point), so that the end of a build
//! makes no list of its points (24 bytes a point) nor a level a point next to its
//! triangles. A whole [`Pyramid`] is made from it on demand.

use std::borrow::Cow;

use crate::compact::LevelIndex;
use crate::model::{
    Bounds, ConstraintEdge, FlatArea, LevelInfo, Link, Meta, Point3, Pyramid, Ring, Segment,
    Triangle,
};
use crate::order::in_storage_order;
use crate::points::Points;
use crate::source::PyramidSource;

/// The pyramid of a tiled build (without footprint or replace areas, which a tiled build
/// refuses), read through [`PyramidSource`]; [`MergedPyramid::into_pyramid`] makes the whole
/// [`Pyramid`].
pub struct MergedPyramid {
    levels: Vec<LevelInfo>,
    bounds: Bounds,
    meta: Meta,
    points: Points,
    /// Per point, the first level it is a vertex of (over the vertices).
    first: LevelIndex,
    triangles: Vec<Triangle>,
    edges: Vec<ConstraintEdge>,
    /// Sorted by (parent, child).
    links: Vec<Link>,
    segments: Vec<Segment>,
}

/// What a [`MergedPyramid`] is made of: the fields of a [`Pyramid`] but its points, first
/// levels, footprint and replace areas.
pub(crate) struct Parts {
    pub levels: Vec<LevelInfo>,
    pub bounds: Bounds,
    pub meta: Meta,
    pub triangles: Vec<Triangle>,
    pub edges: Vec<ConstraintEdge>,
    pub links: Vec<Link>,
    pub segments: Vec<Segment>,
}

impl MergedPyramid {
    /// The pyramid of `parts` over `points`, whose first levels are `first`.
    pub(crate) fn new(points: Points, first: LevelIndex, parts: Parts) -> Self {
        let Parts {
            levels,
            bounds,
            meta,
            triangles,
            edges,
            links,
            segments,
        } = parts;
        MergedPyramid {
            levels,
            bounds,
            meta,
            points,
            first,
            triangles,
            edges,
            links,
            segments,
        }
    }

    /// A whole pyramid's (without footprint or replace areas) as a merged one.
    pub(crate) fn from_pyramid(p: Pyramid) -> Self {
        debug_assert!(p.footprint.is_empty() && p.flat.is_empty());
        let of = (0u32..)
            .zip(&p.point_first_level)
            .filter_map(|(i, l)| l.map(|l| (i, l)))
            .collect();
        let first = LevelIndex::new(p.points.len(), p.levels.len(), of);
        let points = Points::List(p.points.into_iter().map(|q| [q.x, q.y, q.z]).collect());
        let parts = Parts {
            levels: p.levels,
            bounds: p.bounds,
            meta: p.meta,
            triangles: p.triangles,
            edges: p.edges,
            links: p.links,
            segments: p.segments,
        };
        MergedPyramid::new(points, first, parts)
    }

    /// The same pyramid in storage order ([`crate::order`]), renumbered in place.
    pub(crate) fn into_storage_order(mut self) -> Self {
        let points = &self.points;
        in_storage_order(
            &|p| {
                let q = points.xy(p);
                [q.x, q.y]
            },
            points.len(),
            &mut self.triangles,
            &mut self.edges,
            &mut self.links,
        );
        self
    }

    /// The first failed read of heights read on demand ([`Points::read_failure`]).
    pub fn read_failure(&self) -> Option<String> {
        self.points.read_failure()
    }

    /// The whole pyramid: its points as a list, its first levels as options.
    pub fn into_pyramid(self) -> Pyramid {
        let point_first_level = self.first.to_options();
        drop(self.first);
        Pyramid {
            levels: self.levels,
            bounds: self.bounds,
            meta: self.meta,
            points: self.points.into_point3s(),
            point_first_level,
            triangles: self.triangles,
            edges: self.edges,
            links: self.links,
            segments: self.segments,
            footprint: Vec::new(),
            flat: Vec::new(),
        }
    }
}

impl PyramidSource for MergedPyramid {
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
        let [x, y, z] = self.points.get(p);
        Point3 { x, y, z }
    }
    fn points(&self, first: usize, count: usize) -> Cow<'_, [Point3]> {
        Cow::Owned(self.points.point3s(first, count))
    }
    fn first_level(&self, p: u32) -> Option<u32> {
        self.first.level(p)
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
        &[]
    }
    fn flat(&self) -> &[FlatArea] {
        &[]
    }
}
