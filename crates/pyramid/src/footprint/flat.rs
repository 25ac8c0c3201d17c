//! Replace areas (flat water, `cdp build --replace`): inside a replace polygon the surface is
//! flat at the polygon's height.
//!
//! # The rule
//! * A replace polygon (exterior and holes: an island is a hole) must lie in the footprint
//!   (the rings after `--clip` and `--erase`, or the points' convex hull): one that misses the
//!   data, one that reaches beyond the surface and two that overlap are refused, as is a
//!   polygon that is not valid (`geo`'s validation, as for clip polygons).
//! * Its rings, at its height, are lines of L of their own: their vertices are vertices of
//!   every level and their segments real constraint edges of every level, so that no triangle
//!   of any level crosses them.
//! * Every data point inside or on a replace polygon — grid nodes, scattered points,
//!   breakline vertices, footprint ring vertices and the points where breaklines cross its
//!   rings — is *replaced*: it keeps its (x, y) and takes the polygon's height. These flat
//!   points are the data points there: E ≤ ε_i is measured over them (they lie on the flat
//!   surface, so their error is 0), the original heights are not kept.
//!
//! So every triangle inside a replace polygon has its three corners at its height: the
//! surface is flat there at every level, as the pyramid check tests.

use super::clip::{region_of, rings_of, validate, ClipError, Lattice, Polygon};
use i_overlay::core::overlay_rule::OverlayRule;

/// A replace polygon and its height (from the polygon's attributes or Z coordinates,
/// `cdp_io::Polygon::height`).
#[derive(Clone, Debug, PartialEq)]
pub struct Replace {
    pub polygon: Polygon,
    pub height: f64,
}

/// A replace polygon ready for the build: its rings, the exterior counter-clockwise and the
/// holes clockwise, every vertex `[x, y, height]`.
#[derive(Clone, Debug, PartialEq)]
pub struct FlatRings {
    /// Where its polygon comes from (its [`Polygon::place`]).
    pub place: String,
    pub height: f64,
    pub rings: Vec<Vec<[f64; 3]>>,
}

/// Checks the replace polygons against the footprint `base` (its rings; `None`: the convex
/// hull of `points`) and each other, and gives their rings (see the module docs).
///
/// # Errors
/// A polygon that is not valid, that misses the data or reaches beyond the surface, two
/// polygons that overlap; a non-finite height.
pub fn flat_rings(
    base: Option<&[Vec<[f64; 3]>]>,
    points: &[[f64; 3]],
    replace: &[Replace],
) -> Result<Vec<FlatRings>, ClipError> {
    for r in replace {
        validate(&r.polygon)?;
        if !r.height.is_finite() {
            return Err(ClipError::Invalid {
                place: r.polygon.place.clone(),
                reason: format!("the height {} is not finite", r.height),
            });
        }
    }
    let region = region_of(base, points)?;
    let rings: Vec<Vec<Vec<[f64; 2]>>> = replace.iter().map(|r| rings_of(&r.polygon)).collect();
    let lattice = Lattice::new(region.iter().chain(rings.iter().flatten()));
    for (r, own) in replace.iter().zip(&rings) {
        if !lattice
            .overlay(own, &region, OverlayRule::Difference)
            .is_empty()
        {
            let place = r.polygon.place.clone();
            return Err(
                if lattice
                    .overlay(own, &region, OverlayRule::Intersect)
                    .is_empty()
                {
                    ClipError::ReplaceMisses { place }
                } else {
                    ClipError::Beyond { place }
                },
            );
        }
    }
    for i in 0..replace.len() {
        for j in i + 1..replace.len() {
            if !lattice
                .overlay(&rings[i], &rings[j], OverlayRule::Intersect)
                .is_empty()
            {
                return Err(ClipError::Overlap {
                    first: replace[i].polygon.place.clone(),
                    second: replace[j].polygon.place.clone(),
                });
            }
        }
    }
    Ok(replace
        .iter()
        .zip(rings)
        .map(|(r, rings)| FlatRings {
            place: r.polygon.place.clone(),
            height: r.height,
            rings: rings
                .into_iter()
                .map(|ring| ring.into_iter().map(|[x, y]| [x, y, r.height]).collect())
                .collect(),
        })
        .collect())
}
