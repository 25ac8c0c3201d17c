//! The fill: the part of a tile's rectangle outside the data, triangulated, so that every
//! tile covers its whole rectangle.
//!
//! A client draws a tile as a whole surface over its rectangle: CesiumJS refines a tile
//! that is not available by upsampling its parent, and a child upsampled from a parent that
//! covers only part of the rectangle can get no triangles at all (its height range is then
//! ±`Number.MAX_VALUE`, its bounds NaN, and Cesium stops rendering). So the cut mesh
//! ([`crate::cut`]) is completed to the rectangle:
//!
//! 1. the **outline** of the data in the tile: the edges of the cut triangles that no other
//!    cut triangle has (reversed), each with the data on its left;
//! 2. the constrained Delaunay triangulation (the `cdp-cdt` kernel, exact predicates) of the
//!    outline's vertices, the cut's vertices of no triangle and the rectangle's four
//!    corners, with the outline's edges as constraints: its hull is the rectangle;
//! 3. its triangles fall in regions bounded by the constraints, each wholly inside the data
//!    or wholly outside: a region is data if the constraint edges around it have the data on
//!    its side (a triangle on the left of a constraint edge running the way the outline edge
//!    runs is on the data's side), fill otherwise, and a region with no constraint edge (a
//!    tile without data) is fill;
//! 4. the fill regions' triangles are added to the tile; the data regions' are dropped (the
//!    cut's own triangles stay as they are).
//!
//! The fill's only new vertices are the rectangle's corners outside the data, at the
//! **fill height** (one height per pyramid, its lowest: [`crate::Terrain`]); every other
//! vertex of a fill triangle is a vertex of the cut. A tile edge therefore has the same
//! vertices with the same heights in both tiles of a zoom that share it: the cut's points
//! on it (computed from the triangle and the grid line alone) and its two ends, which are
//! either cut vertices in both tiles or corners at the fill height in both. (Should two
//! outline edges cross after rounding, the kernel splits them at the crossing, a vertex
//! with the height interpolated along the edge; the crossing is inside the tile.)

use crate::cut::TileMesh;
use crate::tiling::Rect;
use cdp_cdt::{Cdt, Point, TriangleId, VertexId};
use std::collections::{HashMap, HashSet};

/// Adds to `mesh` (the cut of the tile `rect`, every triangle counter-clockwise) the
/// triangles of the part of `rect` outside its triangles, the new corners at `height`.
pub fn fill(mesh: &mut TileMesh, rect: &Rect, height: f64) {
    let directed: HashSet<(u32, u32)> = mesh
        .triangles
        .iter()
        .flat_map(|t| (0..3).map(move |k| (t[k], t[(k + 1) % 3])))
        .collect();
    let mut outline: Vec<(u32, u32)> = directed
        .iter()
        .copied()
        .filter(|&(a, b)| !directed.contains(&(b, a)))
        .collect();
    outline.sort_unstable();

    // The triangulation's points: the outline's vertices, the vertices of no triangle and
    // the rectangle's corners (a cut vertex if one is there).
    let mut in_triangle = vec![false; mesh.vertices.len()];
    for t in &mesh.triangles {
        for &v in t {
            in_triangle[v as usize] = true;
        }
    }
    let mut chosen = vec![false; mesh.vertices.len()];
    for &(a, b) in &outline {
        chosen[a as usize] = true;
        chosen[b as usize] = true;
    }
    let place = |p: &[f64; 3]| [p[0].to_bits(), p[1].to_bits()];
    let at: HashMap<[u64; 2], u32> = mesh
        .vertices
        .iter()
        .enumerate()
        .map(|(i, p)| (place(p), i as u32))
        .collect();
    for (lon, lat) in [
        (rect.west, rect.south),
        (rect.east, rect.south),
        (rect.east, rect.north),
        (rect.west, rect.north),
    ] {
        let i = match at.get(&place(&[lon, lat, 0.0])) {
            Some(&i) => i,
            None => {
                mesh.vertices.push([lon, lat, height]);
                chosen.push(true);
                in_triangle.push(false);
                mesh.vertices.len() as u32 - 1
            }
        };
        chosen[i as usize] = true;
    }
    // Mesh index of each point of the triangulation, and back.
    let of_point: Vec<u32> = (0..mesh.vertices.len() as u32)
        .filter(|&i| chosen[i as usize] || !in_triangle[i as usize])
        .collect();
    let mut point_of = vec![u32::MAX; mesh.vertices.len()];
    for (k, &i) in of_point.iter().enumerate() {
        point_of[i as usize] = k as u32;
    }
    let points: Vec<Point> = of_point
        .iter()
        .map(|&i| {
            let p = mesh.vertices[i as usize];
            Point::new(p[0], p[1])
        })
        .collect();
    let heights: Vec<f64> = of_point
        .iter()
        .map(|&i| mesh.vertices[i as usize][2])
        .collect();
    let ids: Vec<u32> = (0..points.len() as u32).collect();
    let mut cdt = Cdt::with_points(points, heights).expect("the cut's points are finite");
    // Four distinct corners of a rectangle of some area: never all collinear.
    cdt.insert_bulk(&ids)
        .expect("the rectangle's corners span a triangle");
    for &(a, b) in &outline {
        let (a, b) = (
            VertexId(point_of[a as usize]),
            VertexId(point_of[b as usize]),
        );
        // An edge along one already there (overlapping cut triangles, from rounding) is
        // already a constraint: left as it is.
        let _ = cdt.insert_constraint_splitting(a, b);
    }

    // The regions between the constraints, and on which side of the outline each is.
    let slots = cdt.triangle_slots();
    let mut region = vec![u32::MAX; slots];
    let mut votes: Vec<(u32, u32)> = Vec::new();
    for (start, _) in cdt.triangles() {
        if region[start.index()] != u32::MAX {
            continue;
        }
        let r = votes.len() as u32;
        votes.push((0, 0));
        region[start.index()] = r;
        let mut stack = vec![start];
        while let Some(t) = stack.pop() {
            let corners = cdt.triangle(t);
            for k in 0..3 {
                if let Some(c) = cdt.edge_constraint(t, k) {
                    let (a, b) = cdt.constraint_ends(c).expect("a live constraint");
                    let (u, v) = (cdt.point(corners[k]), cdt.point(corners[(k + 1) % 3]));
                    let (pa, pb) = (cdt.point(a), cdt.point(b));
                    let along = (v.x - u.x) * (pb.x - pa.x) + (v.y - u.y) * (pb.y - pa.y);
                    let vote = &mut votes[r as usize];
                    if along > 0.0 {
                        vote.0 += 1;
                    } else {
                        vote.1 += 1;
                    }
                } else if let Some(n) = cdt.neighbor(t, k) {
                    if region[n.index()] == u32::MAX {
                        region[n.index()] = r;
                        stack.push(n);
                    }
                }
            }
        }
    }
    let is_fill = |t: TriangleId| {
        let (data, outside) = votes[region[t.index()] as usize];
        data <= outside
    };

    // The fill's triangles; a vertex the kernel made (a crossing) joins the mesh.
    let mut of_point = of_point;
    let fill: Vec<[VertexId; 3]> = cdt
        .triangles()
        .filter(|&(t, _)| is_fill(t))
        .map(|(_, v)| v)
        .collect();
    for v in fill {
        let t = v.map(|v| {
            while of_point.len() <= v.index() {
                let k = VertexId(of_point.len() as u32);
                let p = cdt.point(k);
                mesh.vertices.push([p.x, p.y, cdt.height(k)]);
                of_point.push(mesh.vertices.len() as u32 - 1);
            }
            of_point[v.index()]
        });
        mesh.triangles.push(t);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cut::tests::rect;
    use robust::{orient2d, Coord};

    fn twice_area(m: &TileMesh, t: &[u32; 3]) -> f64 {
        let [a, b, c] = t.map(|i| m.vertices[i as usize]);
        (b[0] - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (b[1] - a[1])
    }

    fn coord(p: [f64; 3]) -> Coord<f64> {
        Coord { x: p[0], y: p[1] }
    }

    /// Whether the open triangles `s` and `t` share a point (separating axis over their
    /// edges, exact).
    fn overlap(m: &TileMesh, s: &[u32; 3], t: &[u32; 3]) -> bool {
        let s = s.map(|i| coord(m.vertices[i as usize]));
        let t = t.map(|i| coord(m.vertices[i as usize]));
        for (p, q) in [(&s, &t), (&t, &s)] {
            for k in 0..3 {
                let (a, b) = (p[k], p[(k + 1) % 3]);
                // Every corner of the other on or right of a counter-clockwise edge: apart.
                if q.iter().all(|&c| orient2d(a, b, c) <= 0.0) {
                    return false;
                }
            }
        }
        true
    }

    /// Checks that `m` (its first `data` triangles the cut's) covers `r` once: every
    /// triangle counter-clockwise, no two overlapping, the areas summing to the rectangle's.
    fn covers_once(m: &TileMesh, r: &Rect, data: usize) {
        let total: f64 = m.triangles.iter().map(|t| twice_area(m, t)).sum();
        let want = 2.0 * (r.east - r.west) * (r.north - r.south);
        assert!((total - want).abs() <= 1e-12 * want, "{total} of {want}");
        for t in &m.triangles {
            assert!(twice_area(m, t) > 0.0, "{t:?}");
        }
        for (i, s) in m.triangles.iter().enumerate() {
            for t in &m.triangles[i + 1..] {
                assert!(!overlap(m, s, t), "{s:?} and {t:?} overlap");
            }
        }
        assert!(m.triangles.len() > data);
    }

    #[test]
    fn a_tile_without_data_is_the_rectangle_at_the_fill_height() {
        let r = rect(0.0, 0.0, 1.0, 1.0);
        let mut m = TileMesh::default();
        fill(&mut m, &r, -7.0);
        assert_eq!(m.vertices.len(), 4);
        assert_eq!(m.triangles.len(), 2);
        assert!(m.vertices.iter().all(|p| p[2] == -7.0));
        covers_once(&m, &r, 0);
    }

    #[test]
    fn the_fill_completes_a_cut_with_a_notch_and_keeps_it() {
        // Data: a concave L of three triangles touching the west side, and a triangle of
        // its own in the middle of the east half; a point of no triangle on the south side.
        let r = rect(0.0, 0.0, 1.0, 1.0);
        let mut m = TileMesh {
            vertices: vec![
                [0.0, 0.2, 5.0],
                [0.4, 0.2, 6.0],
                [0.4, 0.4, 7.0],
                [0.0, 0.8, 8.0],
                [0.2, 0.8, 9.0],
                [0.2, 0.4, 1.0],
                [0.6, 0.5, 2.0],
                [0.9, 0.5, 3.0],
                [0.7, 0.7, 4.0],
                [0.5, 0.0, 4.5],
            ],
            triangles: vec![[0, 1, 2], [0, 2, 5], [0, 5, 4], [0, 4, 3], [6, 7, 8]],
            data_triangles: 5,
        };
        let cut = m.clone();
        fill(&mut m, &r, -1.0);
        assert_eq!(m.vertices[..cut.vertices.len()], cut.vertices[..]);
        assert_eq!(m.triangles[..5], cut.triangles[..]);
        // Four new corners (none is a cut vertex), all at the fill height.
        assert_eq!(m.vertices.len(), cut.vertices.len() + 4);
        assert!(m.vertices[cut.vertices.len()..]
            .iter()
            .all(|p| p[2] == -1.0));
        // The point on the south side is a vertex of the fill.
        assert!(m.triangles[5..].iter().any(|t| t.contains(&9)));
        covers_once(&m, &r, 5);
    }

    #[test]
    fn a_cut_covering_the_tile_gets_no_fill() {
        let r = rect(0.0, 0.0, 1.0, 1.0);
        let mut m = TileMesh {
            vertices: vec![
                [0.0, 0.0, 1.0],
                [1.0, 0.0, 2.0],
                [1.0, 1.0, 3.0],
                [0.0, 1.0, 4.0],
                [0.5, 0.0, 5.0],
            ],
            triangles: vec![[0, 4, 3], [4, 1, 2], [4, 2, 3]],
            data_triangles: 3,
        };
        let cut = m.clone();
        fill(&mut m, &r, 0.0);
        assert_eq!(m, cut);
    }
}
