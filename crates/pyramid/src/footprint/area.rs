//! How well a level keeps its footprint, measured from its triangles and the rings: the area
//! it covers outside the footprint and the area of the footprint it leaves uncovered.
//!
//! # Method
//! The boundary of a level (the union of its triangles) is the set of its triangles' directed
//! edges whose reverse is no edge of another of its triangles. When that set is exactly the
//! rings' directed edges, the level covers the footprint exactly: both areas are 0 (an exact
//! comparison of point ids). Otherwise the boundary is linked into closed contours and
//! overlaid with the rings (`i_overlay`, non-zero rule: `level − footprint` and `footprint −
//! level`), and the areas are those of the results, to the overlay's lattice (about 2⁻³⁰ of
//! the box's size).
//!
//! # Replace areas ([`flat_cover`])
//! How much of a replace area (flat water) a level covers flat: the area of its triangles
//! that lie in the area (their centroid inside its rings, an exact point location; the rings
//! are real constraint edges of every level, so no triangle crosses them) and have their
//! three corners at the area's height exactly. The whole area's when the level is flat there.

use std::collections::{HashMap, HashSet};

use i_overlay::core::fill_rule::FillRule;
use i_overlay::core::overlay_rule::OverlayRule;
use i_overlay::float::single::SingleFloatOverlay;

use serde::Serialize;

use crate::model::{Point3, Pyramid, Ring};

/// The footprint figures of one level, in square x/y units.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct LevelArea {
    /// The area the level's triangles cover outside the footprint.
    pub outside: f64,
    /// The area of the footprint that no triangle of the level covers.
    pub uncovered: f64,
}

/// The [`LevelArea`] of every level of `p`, or `None` when it has no footprint (its
/// surface is then the convex hull of its points by definition).
pub fn level_areas(p: &Pyramid) -> Option<Vec<LevelArea>> {
    (!p.footprint.is_empty()).then(|| level_areas_against(p, &p.footprint))
}

/// The [`LevelArea`] of every level of `p` against the rings `rings` (point ids of `p`),
/// whether or not they are its footprint.
pub fn level_areas_against(p: &Pyramid, rings: &[Ring]) -> Vec<LevelArea> {
    (0..p.levels.len() as u32)
        .map(|k| {
            let tris: Vec<[u32; 3]> = p
                .level_triangles(k)
                .map(|t| p.triangles[t as usize].v)
                .collect();
            level_area(&p.points, &tris, rings)
        })
        .collect()
}

/// The [`LevelArea`] of the triangles `tris` (counter-clockwise point ids into `points`)
/// against the footprint `rings`.
pub fn level_area(points: &[Point3], tris: &[[u32; 3]], rings: &[Ring]) -> LevelArea {
    let mut edges: HashSet<(u32, u32)> = HashSet::with_capacity(3 * tris.len());
    for t in tris {
        for k in 0..3 {
            edges.insert((t[k], t[(k + 1) % 3]));
        }
    }
    let boundary: Vec<(u32, u32)> = edges
        .iter()
        .copied()
        .filter(|&(a, b)| !edges.contains(&(b, a)))
        .collect();
    let ring_edges: HashSet<(u32, u32)> = rings
        .iter()
        .flat_map(|r| {
            (0..r.points.len()).map(|i| (r.points[i], r.points[(i + 1) % r.points.len()]))
        })
        .collect();
    if boundary.len() == ring_edges.len() && boundary.iter().all(|e| ring_edges.contains(e)) {
        return LevelArea {
            outside: 0.0,
            uncovered: 0.0,
        };
    }
    let xy = |v: u32| {
        let q = points[v as usize];
        [q.x, q.y]
    };
    let level = contours(&boundary, xy);
    let footprint: Vec<Vec<[f64; 2]>> = rings
        .iter()
        .map(|r| r.points.iter().map(|&v| xy(v)).collect())
        .collect();
    let area = |subject: &Vec<Vec<[f64; 2]>>, clip: &Vec<Vec<[f64; 2]>>| -> f64 {
        subject
            .overlay(clip, OverlayRule::Difference, FillRule::NonZero)
            .iter()
            .flatten()
            .map(|c| super::signed_area(c))
            .sum()
    };
    LevelArea {
        outside: area(&level, &footprint),
        uncovered: area(&footprint, &level),
    }
}

/// The area of the triangles `tris` (corners `[x, y, z]`, either orientation) that lie in
/// the replace area of `rings` (`[x, y]`, the exterior counter-clockwise, holes clockwise)
/// and are flat at `height` (see the module docs), and how many they are.
///
/// # Errors
/// Rings that cannot be triangulated or do not bound an area.
pub fn flat_cover(
    rings: &[Vec<[f64; 2]>],
    height: f64,
    tris: &[[[f64; 3]; 3]],
) -> Result<(f64, usize), String> {
    let centroids: Vec<[f64; 3]> = tris
        .iter()
        .map(|t| {
            let c = |i: usize| (t[0][i] + t[1][i] + t[2][i]) / 3.0;
            [c(0), c(1), 0.0]
        })
        .collect();
    let inside = super::clip::in_rings(rings, &centroids)?;
    let (mut area, mut count) = (0.0, 0);
    for (t, _) in tris
        .iter()
        .zip(inside)
        .filter(|(t, m)| *m && t.iter().all(|c| c[2] == height))
    {
        let ring = t.map(|c| [c[0], c[1]]);
        area += super::signed_area(&ring).abs();
        count += 1;
    }
    Ok((area, count))
}

/// The directed edges `boundary` linked into closed walks (at a vertex with several ways
/// out, any: the walks' winding numbers add up to the same region).
fn contours(boundary: &[(u32, u32)], xy: impl Fn(u32) -> [f64; 2]) -> Vec<Vec<[f64; 2]>> {
    let mut out: HashMap<u32, Vec<u32>> = HashMap::new();
    for &(a, b) in boundary {
        out.entry(a).or_default().push(b);
    }
    let mut starts: Vec<u32> = out.keys().copied().collect();
    starts.sort_unstable();
    let mut walks = Vec::new();
    for s in starts {
        while let Some(next) = out.get_mut(&s).and_then(Vec::pop) {
            let mut walk = vec![xy(s)];
            let mut at = next;
            while at != s {
                walk.push(xy(at));
                match out.get_mut(&at).and_then(Vec::pop) {
                    Some(n) => at = n,
                    None => break, // not closed (not a level's boundary): ends here
                }
            }
            walks.push(walk);
        }
    }
    walks
}
