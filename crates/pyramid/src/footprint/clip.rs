//! User footprint polygons: `--clip` keeps only the surface inside them, `--erase` makes holes.
//!
//! # The rule
//! The footprint is `base ∩ (∪ clip) − (∪ erase)`, where `base` is the grid's outline (the
//! rings of [`super::grid_outline`]) or, for scattered points or `--footprint hull`, the convex
//! hull of the points. Its rings are the boundary of that region, outer rings
//! counter-clockwise and holes clockwise, as every footprint's:
//! * a ring vertex is a vertex of `base`, of a clip or of an erase polygon (with its exact
//!   coordinates), or a crossing of their edges (rounded to the overlay's lattice, see
//!   below); straight runs keep their vertices (every cell centre along a grid's outline);
//! * a ring vertex's height is the full-data surface's there: the linear interpolation in
//!   the Delaunay triangulation of all the points before any is dropped (a data point's own
//!   z on one; a crossing that the lattice rounding puts off the points' hull takes the
//!   plane of the hull triangle next to it);
//! * the data points outside the rings (tested exactly: located in the constrained
//!   triangulation of the rings) are dropped, and counted; those on a ring are kept (the
//!   ring passes through them). So every kept point lies in the surface of every level,
//!   whose boundary is the rings, and E ≤ ε_i holds over all of them.
//!
//! The overlay is `i_overlay`'s (non-zero fill rule, so that overlapping clip polygons make
//! their union), computed on an integer lattice of about 2³⁰ steps across the inputs' box:
//! every input vertex maps to a lattice point and back to its own exact coordinates, the
//! crossings stay on the lattice.
//!
//! # Errors
//! A polygon that is not valid (a self-intersecting ring, a hole outside its exterior, ...;
//! `geo`'s validation), a clip polygon that misses the data, a footprint with no area left.

use std::collections::HashMap;

use cdp_cdt::{Cdt, Location, Point, VertexId};
use geo::algorithm::Validation;
use i_overlay::core::fill_rule::FillRule;
use i_overlay::core::overlay_rule::OverlayRule;
use i_overlay::float::overlay::{FloatOverlay, OverlayOptions};
use i_overlay::i_float::adapter::FloatPointAdapter;
use i_overlay::i_float::float::rect::FloatRect;
use i_overlay::i_shape::base::data::Shapes;

use crate::build::footprint::Footprint;
use crate::geom::{convex_hull, Tin};
use crate::model::Ring;

/// A user polygon: its exterior ring and holes as `[x, y]` (the first vertex not repeated),
/// either orientation, and where it comes from, for messages.
#[derive(Clone, Debug, PartialEq)]
pub struct Polygon {
    /// Where the polygon is, e.g. `clip.geojson, feature 3, part 0`.
    pub place: String,
    pub exterior: Vec<[f64; 2]>,
    pub holes: Vec<Vec<[f64; 2]>>,
}

/// The footprint after clipping: its rings (`[x, y, z]`, the surface on their left), the
/// points inside or on them, and how many points were dropped.
#[derive(Clone, Debug, PartialEq)]
pub struct Clipped {
    pub rings: Vec<Vec<[f64; 3]>>,
    pub points: Vec<[f64; 3]>,
    pub dropped: usize,
}

/// Why a footprint cannot be made of the polygons.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ClipError {
    #[error("{place}: not a valid polygon: {reason}")]
    Invalid { place: String, reason: String },
    #[error("{place}: the clip polygon misses the data (no part of it lies over the surface)")]
    Misses { place: String },
    #[error("{place}: the replace polygon misses the data (no part of it lies over the surface)")]
    ReplaceMisses { place: String },
    #[error("{place}: the replace polygon reaches beyond the surface (outside the data's outline or hull, or the clip and erase polygons): cut it to the surface first")]
    Beyond { place: String },
    #[error("{first} and {second}: the replace polygons overlap (which height would hold where both do?)")]
    Overlap { first: String, second: String },
    #[error("no surface is left: {0}")]
    Empty(String),
    #[error("the points do not span an area")]
    Degenerate,
    #[error("the footprint ring vertex ({x}, {y}) has no height: it is outside the data")]
    NoHeight { x: f64, y: f64 },
}

/// The footprint `base ∩ (∪ clip) − (∪ erase)` of `points` (see the module docs). `base`
/// is the grid outline's rings, or `None` for the convex hull of the points.
///
/// # Errors
/// See the module docs.
pub fn clip(
    base: Option<&[Vec<[f64; 3]>]>,
    points: Vec<[f64; 3]>,
    clip: &[Polygon],
    erase: &[Polygon],
) -> Result<Clipped, ClipError> {
    for p in clip.iter().chain(erase) {
        validate(p)?;
    }
    let base = region_of(base, &points)?;
    let oriented =
        |ps: &[Polygon]| -> Vec<Vec<[f64; 2]>> { ps.iter().flat_map(rings_of).collect() };
    let (clip_rings, erase_rings) = (oriented(clip), oriented(erase));
    let lattice = Lattice::new(base.iter().chain(&clip_rings).chain(&erase_rings));

    let mut region: Vec<Vec<[f64; 2]>> = base;
    if !clip.is_empty() {
        for p in clip {
            if lattice
                .overlay(&region, &rings_of(p), OverlayRule::Intersect)
                .is_empty()
            {
                return Err(ClipError::Misses {
                    place: p.place.clone(),
                });
            }
        }
        region = flatten(lattice.overlay(&region, &clip_rings, OverlayRule::Intersect));
    }
    if !erase.is_empty() {
        region = flatten(lattice.overlay(&region, &erase_rings, OverlayRule::Difference));
        if region.is_empty() {
            return Err(ClipError::Empty(
                "the erase polygons cover the whole surface".into(),
            ));
        }
    }
    let tin = Tin::new(&points).ok_or(ClipError::Degenerate)?;
    let mut rings = Vec::with_capacity(region.len());
    for r in &region {
        let mut ring = Vec::with_capacity(r.len());
        for &[x, y] in r {
            // A crossing rounded to the lattice may lie off the hull by the rounding.
            let z = tin.height_extended(Point::new(x, y));
            if z.is_nan() {
                return Err(ClipError::NoHeight { x, y });
            }
            ring.push([x, y, z]);
        }
        rings.push(ring);
    }
    drop(tin);
    let n = points.len();
    let points = inside(&rings, points)?;
    if points.is_empty() {
        return Err(ClipError::Empty(
            "no data point lies in the footprint".into(),
        ));
    }
    Ok(Clipped {
        dropped: n - points.len(),
        rings,
        points,
    })
}

/// The rings `base` in the plane, or for `None` the convex hull of `points`.
pub(super) fn region_of(
    base: Option<&[Vec<[f64; 3]>]>,
    points: &[[f64; 3]],
) -> Result<Vec<Vec<[f64; 2]>>, ClipError> {
    Ok(match base {
        Some(rings) => rings
            .iter()
            .map(|r| r.iter().map(|v| [v[0], v[1]]).collect())
            .collect(),
        None => {
            let xy: Vec<Point> = points.iter().map(|p| Point::new(p[0], p[1])).collect();
            let hull = convex_hull(&xy);
            if hull.len() < 3 {
                return Err(ClipError::Degenerate);
            }
            vec![hull
                .iter()
                .map(|&i| [xy[i as usize].x, xy[i as usize].y])
                .collect()]
        }
    })
}

/// Checks a polygon with `geo`'s validation (simple rings that do not cross, holes inside
/// the exterior, at least three distinct vertices, finite coordinates).
pub(super) fn validate(p: &Polygon) -> Result<(), ClipError> {
    let ring = |r: &[[f64; 2]]| {
        let mut c: Vec<geo::Coord<f64>> =
            r.iter().map(|v| geo::coord! {x: v[0], y: v[1]}).collect();
        if let Some(&first) = c.first() {
            c.push(first);
        }
        geo::LineString::new(c)
    };
    let g = geo::Polygon::new(ring(&p.exterior), p.holes.iter().map(|h| ring(h)).collect());
    g.check_validation().map_err(|e| ClipError::Invalid {
        place: p.place.clone(),
        reason: e.to_string(),
    })
}

/// The rings of a polygon, the exterior counter-clockwise and the holes clockwise, so that
/// the non-zero rule fills exactly its inside (and the union of several).
pub(super) fn rings_of(p: &Polygon) -> Vec<Vec<[f64; 2]>> {
    let oriented = |r: &[[f64; 2]], ccw: bool| {
        let mut r = r.to_vec();
        if (super::signed_area(&r) > 0.0) != ccw {
            r.reverse();
        }
        r
    };
    std::iter::once(oriented(&p.exterior, true))
        .chain(p.holes.iter().map(|h| oriented(h, false)))
        .collect()
}

/// The shapes' contours (each shape's outer contour and holes) as one list of rings.
fn flatten(shapes: Shapes<[f64; 2]>) -> Vec<Vec<[f64; 2]>> {
    shapes.into_iter().flatten().collect()
}

/// The overlay's integer lattice over the inputs' box, and the inputs' vertices by lattice
/// point, so that every input vertex comes out with its own exact coordinates.
pub(super) struct Lattice {
    rect: FloatRect<f64>,
    exact: HashMap<(i32, i32), [f64; 2]>,
}

impl Lattice {
    pub(super) fn new<'a>(rings: impl Iterator<Item = &'a Vec<[f64; 2]>> + Clone) -> Self {
        let rect = FloatRect::with_iter(rings.clone().flatten()).unwrap_or(FloatRect::zero());
        let adapter = FloatPointAdapter::<[f64; 2], f64>::new(rect.clone());
        let mut exact = HashMap::new();
        for v in rings.flatten() {
            let p = adapter.float_to_int(v);
            exact.entry((p.x, p.y)).or_insert(*v);
        }
        Lattice { rect, exact }
    }

    /// `subject RULE clip` (both sets of rings, non-zero fill), outer contours
    /// counter-clockwise and holes clockwise, every vertex on a straight run kept, input
    /// vertices with their exact coordinates.
    pub(super) fn overlay(
        &self,
        subject: &[Vec<[f64; 2]>],
        clip: &[Vec<[f64; 2]>],
        rule: OverlayRule,
    ) -> Shapes<[f64; 2]> {
        let adapter = FloatPointAdapter::<[f64; 2], f64>::new(self.rect.clone());
        let options = OverlayOptions {
            preserve_input_collinear: true,
            preserve_output_collinear: true,
            ..OverlayOptions::default()
        };
        let segments: usize = subject.iter().chain(clip).map(Vec::len).sum();
        let mut overlay = FloatOverlay::new_custom(adapter, options, Default::default(), segments)
            .unsafe_add_source(subject, i_overlay::core::overlay::ShapeType::Subject)
            .unsafe_add_source(clip, i_overlay::core::overlay::ShapeType::Clip);
        let mut shapes = overlay.overlay(rule, FillRule::NonZero);
        let adapter = FloatPointAdapter::<[f64; 2], f64>::new(self.rect.clone());
        for v in shapes.iter_mut().flatten().flatten() {
            let p = adapter.float_to_int(v);
            if let Some(e) = self.exact.get(&(p.x, p.y)) {
                *v = *e;
            }
        }
        shapes
    }
}

/// The points inside or on the rings, in their order.
fn inside(rings: &[Vec<[f64; 3]>], points: Vec<[f64; 3]>) -> Result<Vec<[f64; 3]>, ClipError> {
    let bad =
        |e: String| ClipError::Empty(format!("the footprint rings cannot be triangulated: {e}"));
    let mask = in_rings(rings, &points).map_err(bad)?;
    Ok(points
        .into_iter()
        .zip(mask)
        .filter_map(|(p, m)| m.then_some(p))
        .collect())
}

/// Per point of `points`, whether it lies inside or on the rings (`[x, y, ..]`, the region
/// on their left: outer rings counter-clockwise, holes clockwise): each point located in the
/// constrained Delaunay triangulation of the rings (exact predicates), whose triangles
/// inside them are found by the footprint's flood fill.
///
/// # Errors
/// Rings that cannot be triangulated (they cross), or that do not bound an area.
pub(crate) fn in_rings<const D: usize>(
    rings: &[Vec<[f64; D]>],
    points: &[[f64; 3]],
) -> Result<Vec<bool>, String> {
    let mut id: HashMap<(u64, u64), u32> = HashMap::new();
    let mut xy: Vec<Point> = Vec::new();
    let key = |v: &[f64; D]| ((v[0] + 0.0).to_bits(), (v[1] + 0.0).to_bits());
    let rings: Vec<Ring> = rings
        .iter()
        .enumerate()
        .map(|(k, r)| Ring {
            line_id: k as i64,
            points: r
                .iter()
                .map(|v| {
                    *id.entry(key(v)).or_insert_with(|| {
                        xy.push(Point::new(v[0], v[1]));
                        xy.len() as u32 - 1
                    })
                })
                .collect(),
        })
        .collect();
    let segments: Vec<(u32, u32)> = rings
        .iter()
        .flat_map(|r| {
            (0..r.points.len()).map(|i| (r.points[i], r.points[(i + 1) % r.points.len()]))
        })
        .collect();
    let (cdt, _) = Cdt::bulk_with_constraints(xy, &segments).map_err(|e| e.to_string())?;
    let f = Footprint::new(rings);
    let live = cdt.triangles().map(|(t, _)| t).collect();
    let mut is_in = vec![false; cdt.triangle_slots()];
    for t in f.inside(&cdt, live).map_err(|e| e.to_string())? {
        is_in[t.index()] = true;
    }
    let mut hint = None;
    Ok(points
        .iter()
        .map(|p| match cdt.locate(Point::new(p[0], p[1]), hint) {
            Location::InTriangle(t) => {
                hint = Some(t);
                is_in[t.index()]
            }
            Location::OnEdge(e) => {
                let t = e.triangle();
                let (k, v) = (e.index() % 3, cdt.triangle(t));
                let (a, b): (VertexId, VertexId) = (v[k], v[(k + 1) % 3]);
                hint = Some(t);
                is_in[t.index()] || f.is_ring_edge(a.0, b.0)
            }
            Location::OnVertex(_) => true,
            Location::Outside(_) | Location::NoTriangle => false,
        })
        .collect())
}
