//! The tile cutter: a level's triangles, reprojected to longitude/latitude, clipped exactly
//! to a tile's rectangle.
//!
//! A triangle's corners are reprojected and the triangle is taken as straight-sided in
//! degrees (its heights linear on it: the triangle's plane in longitude, latitude, height).
//! A triangle inside the tile is kept whole; one that crosses the tile's boundary becomes
//! the convex polygon `triangle ∩ rectangle`, whose points are
//!
//! 1. the triangle's corners inside the closed rectangle;
//! 2. the crossings of its edges with the rectangle's four lines, inside the closed
//!    rectangle: on the line `lon = X`, latitude and height are interpolated along the edge
//!    from its two corners taken in one fixed order (the smaller (lon, lat) first), and the
//!    longitude is `X` itself;
//! 3. the rectangle's corners inside the closed triangle (exact `orient2d`), with the height
//!    of the triangle's plane.
//!
//! Each point is computed from the triangle's corners and the grid line alone, never from
//! an earlier clip, so the tiles on both sides of a grid line compute the same points bit
//! for bit for every triangle crossing it: neighbouring tiles of a zoom share every vertex
//! of their common edge, and no crack opens between them. The polygon is triangulated as a
//! fan around its centroid (a vertex of its own, inside the tile), which keeps every point
//! on its sides a vertex, also where several lie on one line.
//!
//! The cut covers only the part of the tile over the data; [`crate::fill`] completes it to
//! the whole rectangle.

use crate::reproject::Reprojector;
use crate::tiling::Rect;
use cdp_store::LevelMesh;
use robust::{orient2d, Coord};
use std::collections::HashMap;

/// A tile's mesh in geographic coordinates: vertices `[lon, lat, height]` (degrees,
/// degrees, the pyramid's height unit) and counter-clockwise triangles (seen from above) as
/// indices into them. Every vertex is inside the closed tile rectangle; a few may be in no
/// triangle (the points of a polygon of no area, kept so that both tiles of an edge have
/// them). The first `data_triangles` triangles are the level's, cut ([`cut`]); the others,
/// if any, the fill of the rest of the rectangle ([`crate::fill`]).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TileMesh {
    pub vertices: Vec<[f64; 3]>,
    pub triangles: Vec<[u32; 3]>,
    pub data_triangles: usize,
}

impl TileMesh {
    /// The index of the vertex at `p`'s place, added (with `p`'s height) if it is new: one
    /// vertex per longitude/latitude, bit for bit. (A tile corner at a level vertex, found
    /// both as the vertex and inside the triangle, has the vertex's height or the plane's,
    /// the same up to rounding: one of them is kept, not two vertices at one place.)
    fn vertex(&mut self, index: &mut HashMap<[u64; 2], u32>, p: [f64; 3]) -> u32 {
        *index
            .entry([p[0].to_bits(), p[1].to_bits()])
            .or_insert_with(|| {
                self.vertices.push(p);
                self.vertices.len() as u32 - 1
            })
    }
}

/// The triangles of `mesh` (a window of one level, in the pyramid's CRS) reprojected with
/// `proj` and clipped to `rect`. A vertex that does not reproject drops its triangles.
pub fn cut(mesh: &LevelMesh, proj: &Reprojector, rect: &Rect) -> TileMesh {
    let geo: Vec<Option<[f64; 3]>> = mesh
        .vertices
        .iter()
        .map(|(_, p)| {
            proj.to_geographic(p.x, p.y)
                .map(|(lon, lat)| [lon, lat, p.z])
        })
        .collect();
    let mut out = TileMesh::default();
    let mut index = HashMap::new();
    for c in &mesh.triangle_corners {
        let Some(mut t) = c
            .iter()
            .map(|&i| geo[i as usize])
            .collect::<Option<Vec<[f64; 3]>>>()
        else {
            continue;
        };
        match orient2d(coord(t[0]), coord(t[1]), coord(t[2])) {
            o if o > 0.0 => {}
            o if o < 0.0 => t.swap(1, 2),
            _ => continue,
        }
        let t = [t[0], t[1], t[2]];
        clip_triangle(&t, rect, &mut out, &mut index);
    }
    out.data_triangles = out.triangles.len();
    out
}

fn coord(p: [f64; 3]) -> Coord<f64> {
    Coord { x: p[0], y: p[1] }
}

fn inside(p: [f64; 3], r: &Rect) -> bool {
    r.west <= p[0] && p[0] <= r.east && r.south <= p[1] && p[1] <= r.north
}

/// The height of the plane of the counter-clockwise triangle `t` at `(lon, lat)`.
fn plane_height(t: &[[f64; 3]; 3], lon: f64, lat: f64) -> f64 {
    let [a, b, c] = *t;
    let (ux, uy, uz) = (b[0] - a[0], b[1] - a[1], b[2] - a[2]);
    let (vx, vy, vz) = (c[0] - a[0], c[1] - a[1], c[2] - a[2]);
    let nx = uy * vz - uz * vy;
    let ny = uz * vx - ux * vz;
    let nz = ux * vy - uy * vx;
    a[2] - (nx * (lon - a[0]) + ny * (lat - a[1])) / nz
}

/// Where the edge `p q` crosses the line of axis `axis` (0: `lon = at`, 1: `lat = at`), if
/// it crosses it strictly between its ends; interpolated from the ends in their fixed order.
fn crossing(p: [f64; 3], q: [f64; 3], axis: usize, at: f64) -> Option<[f64; 3]> {
    let (p, q) = if (p[0], p[1]) <= (q[0], q[1]) {
        (p, q)
    } else {
        (q, p)
    };
    if !((p[axis] < at && at < q[axis]) || (q[axis] < at && at < p[axis])) {
        return None;
    }
    let s = (at - p[axis]) / (q[axis] - p[axis]);
    let other = 1 - axis;
    let mut x = [0.0; 3];
    x[axis] = at;
    x[other] = p[other] + s * (q[other] - p[other]);
    x[2] = p[2] + s * (q[2] - p[2]);
    Some(x)
}

/// Adds `t ∩ r` (the counter-clockwise triangle `t` clipped to `r`) to `out`.
fn clip_triangle(
    t: &[[f64; 3]; 3],
    r: &Rect,
    out: &mut TileMesh,
    index: &mut HashMap<[u64; 2], u32>,
) {
    let min = |k: usize| t[0][k].min(t[1][k]).min(t[2][k]);
    let max = |k: usize| t[0][k].max(t[1][k]).max(t[2][k]);
    if max(0) < r.west || min(0) > r.east || max(1) < r.south || min(1) > r.north {
        return;
    }
    if t.iter().all(|&p| inside(p, r)) {
        let v = t.map(|p| out.vertex(index, p));
        out.triangles.push(v);
        return;
    }
    let mut pts: Vec<[f64; 3]> = t.iter().copied().filter(|&p| inside(p, r)).collect();
    for k in 0..3 {
        let (p, q) = (t[k], t[(k + 1) % 3]);
        for (axis, at) in [(0, r.west), (0, r.east), (1, r.south), (1, r.north)] {
            if let Some(x) = crossing(p, q, axis, at) {
                if inside(x, r) {
                    pts.push(x);
                }
            }
        }
    }
    for (lon, lat) in [
        (r.west, r.south),
        (r.east, r.south),
        (r.east, r.north),
        (r.west, r.north),
    ] {
        let c = Coord { x: lon, y: lat };
        let (a, b, d) = (coord(t[0]), coord(t[1]), coord(t[2]));
        if orient2d(a, b, c) >= 0.0 && orient2d(b, d, c) >= 0.0 && orient2d(d, a, c) >= 0.0 {
            pts.push([lon, lat, plane_height(t, lon, lat)]);
        }
    }
    // One point per place: the first found (a corner of the triangle before a crossing
    // before a corner of the rectangle) is kept.
    let place = |p: &[f64; 3]| [p[0].to_bits(), p[1].to_bits()];
    let mut seen = std::collections::HashSet::new();
    pts.retain(|p| seen.insert(place(p)));
    // Every point is a vertex of the tile, also of a polygon too thin to keep (a sliver of
    // rounding width along a grid line): the tile on the other side of the line has it too.
    for &p in &pts {
        out.vertex(index, p);
    }
    if pts.len() < 3 {
        return;
    }
    let n = pts.len() as f64;
    let (cx, cy) = pts
        .iter()
        .fold((0.0, 0.0), |(x, y), p| (x + p[0] / n, y + p[1] / n));
    pts.sort_by(|a, b| {
        let fa = (a[1] - cy).atan2(a[0] - cx);
        let fb = (b[1] - cy).atan2(b[0] - cx);
        fa.total_cmp(&fb)
    });
    // A polygon of no area (the triangle only touches the rectangle) adds nothing.
    let area: f64 = (0..pts.len())
        .map(|i| {
            let (p, q) = (pts[i], pts[(i + 1) % pts.len()]);
            p[0] * q[1] - q[0] * p[1]
        })
        .sum();
    if area <= 0.0 {
        return;
    }
    let ids: Vec<u32> = pts.iter().map(|p| index[&place(p)]).collect();
    if ids.len() == 3 {
        out.triangles.push([ids[0], ids[1], ids[2]]);
        return;
    }
    let centre = [cx, cy, plane_height(t, cx, cy)];
    let c = out.vertex(index, centre);
    for i in 0..ids.len() {
        let (p, q) = (pts[i], pts[(i + 1) % pts.len()]);
        // Two points of one line through the centre (not reached for a convex polygon with
        // its centroid inside) would make a triangle of no area.
        if orient2d(coord(centre), coord(p), coord(q)) > 0.0 {
            out.triangles.push([c, ids[i], ids[(i + 1) % ids.len()]]);
        }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// The rectangle from its west, south, east and north sides (also fill.rs's tests').
    pub(crate) fn rect(w: f64, s: f64, e: f64, n: f64) -> Rect {
        Rect {
            west: w,
            south: s,
            east: e,
            north: n,
        }
    }

    fn clip(t: [[f64; 3]; 3], r: &Rect) -> TileMesh {
        let mut out = TileMesh::default();
        clip_triangle(&t, r, &mut out, &mut HashMap::new());
        out
    }

    fn area(m: &TileMesh) -> f64 {
        m.triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| m.vertices[i as usize]);
                0.5 * ((b[0] - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (b[1] - a[1]))
            })
            .sum()
    }

    #[test]
    fn a_triangle_inside_is_kept_whole() {
        let t = [[0.1, 0.1, 1.0], [0.9, 0.1, 2.0], [0.1, 0.9, 3.0]];
        let m = clip(t, &rect(0.0, 0.0, 1.0, 1.0));
        assert_eq!(m.vertices, t.to_vec());
        assert_eq!(m.triangles, vec![[0, 1, 2]]);
    }

    #[test]
    fn a_clipped_triangle_covers_exactly_its_part_and_stays_on_its_plane() {
        // z = 1 + 2 lon + 3 lat; the triangle covers the unit square's lower-left half and
        // reaches beyond it.
        let z = |x: f64, y: f64| 1.0 + 2.0 * x + 3.0 * y;
        let t = [[-1.0, -1.0], [3.0, -1.0], [-1.0, 3.0]].map(|[x, y]| [x, y, z(x, y)]);
        let r = rect(0.0, 0.0, 1.0, 1.0);
        let m = clip(t, &r);
        // The line x + y = 2 passes through (1, 1): the whole square is inside.
        assert!((area(&m) - 1.0).abs() < 1e-12, "{}", area(&m));
        for v in &m.vertices {
            assert!(inside(*v, &r), "{v:?}");
            assert!((v[2] - z(v[0], v[1])).abs() < 1e-12, "{v:?}");
        }
        for t in &m.triangles {
            let [a, b, c] = t.map(|i| m.vertices[i as usize]);
            assert!(orient2d(coord(a), coord(b), coord(c)) > 0.0, "{t:?}");
        }
    }

    #[test]
    fn both_sides_of_a_grid_line_get_the_same_points_on_it() {
        let t = [[0.3, 0.2, 5.0], [1.7, 0.5, 9.0], [0.9, 1.4, 2.0]];
        let left = clip(t, &rect(0.0, 0.0, 1.0, 1.0));
        let right = clip(t, &rect(1.0, 0.0, 2.0, 1.0));
        let on = |m: &TileMesh| {
            let mut v: Vec<[u64; 3]> = m
                .vertices
                .iter()
                .filter(|p| p[0] == 1.0)
                .map(|p| p.map(f64::to_bits))
                .collect();
            v.sort();
            v
        };
        // The crossing of the lower edge, and the corner (1, 1) inside the triangle.
        assert_eq!(on(&left).len(), 2, "{left:?}");
        assert_eq!(on(&left), on(&right));
        assert!(area(&left) > 0.0 && area(&right) > 0.0);
    }

    #[test]
    fn a_triangle_touching_the_tile_adds_nothing() {
        let t = [[1.0, 0.0, 0.0], [2.0, 0.0, 0.0], [1.0, 1.0, 0.0]];
        let m = clip(t, &rect(0.0, 0.0, 1.0, 1.0));
        assert!(m.triangles.is_empty(), "{m:?}");
    }
}
