//! A [`TileMesh`] as a quantized-mesh-1.0 tile, with the `quantized-mesh` crate (the
//! header's centre, heights, bounding sphere and horizon occlusion point; zig-zag delta
//! `u`/`v`/height; high-water-mark indices; the edge lists; oct-encoded normals; gzip).
//!
//! Quantization: `u = round((lon − west) / (east − west) · 32767)` and likewise `v` from the
//! latitude; a vertex on the tile's west (east, south, north) line has `u = 0` (`32767`,
//! `v = 0`, `v = 32767`) exactly, and a vertex off the line is kept off it (`u` within
//! `1..=32766`, moved by at most one unit), so that the edge lists hold the vertices on the
//! tile's edges and only those. Heights are quantized between the tile's lowest and highest
//! vertex; the header's horizon occlusion point is computed from the vertices as decoded.
//! The vertices are ordered by first use in the triangles (the high-water mark's best
//! order), those of no triangle last; the edge lists are sorted along their edge (west and
//! east south to north, south and north west to east).

use crate::cut::TileMesh;
use crate::tiling::Rect;
use quantized_mesh::coords::geodetic_to_ecef;
use quantized_mesh::{
    EdgeIndices, EncodeOptions, QuantizedMeshEncoder, QuantizedMeshHeader, QuantizedVertices,
    TileBounds,
};

/// The largest quantized coordinate.
pub const QMAX: u16 = 32767;

/// How to encode a tile.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct Encoding {
    /// Add the `octvertexnormals` extension (extension 1).
    pub normals: bool,
    /// Gzip the tile (level 6).
    pub gzip: bool,
}

fn quantize(value: f64, lo: f64, hi: f64) -> u16 {
    if value == lo {
        return 0;
    }
    if value == hi {
        return QMAX;
    }
    let q = ((value - lo) / (hi - lo) * QMAX as f64).round();
    q.clamp(1.0, (QMAX - 1) as f64) as u16
}

/// The tile `mesh` of rectangle `rect` in quantized-mesh-1.0 (a mesh covering its
/// rectangle, [`crate::fill`]).
pub fn encode(mesh: &TileMesh, rect: &Rect, how: Encoding) -> Vec<u8> {
    // The vertices in order of first use.
    let mut order: Vec<u32> = Vec::with_capacity(mesh.vertices.len());
    let mut new_index = vec![u32::MAX; mesh.vertices.len()];
    let mut indices = Vec::with_capacity(3 * mesh.triangles.len());
    for t in &mesh.triangles {
        for &v in t {
            if new_index[v as usize] == u32::MAX {
                new_index[v as usize] = order.len() as u32;
                order.push(v);
            }
            indices.push(new_index[v as usize]);
        }
    }
    // Then the vertices of no triangle (points on the tile's edges).
    for (v, n) in new_index.iter_mut().enumerate() {
        if *n == u32::MAX {
            *n = order.len() as u32;
            order.push(v as u32);
        }
    }
    let verts: Vec<[f64; 3]> = order.iter().map(|&v| mesh.vertices[v as usize]).collect();
    let (lo, hi) = verts
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), p| {
            (l.min(p[2]), h.max(p[2]))
        });
    let mut q = QuantizedVertices::with_capacity(verts.len());
    for p in &verts {
        let h = if hi > lo { quantize(p[2], lo, hi) } else { 0 };
        q.push(
            quantize(p[0], rect.west, rect.east),
            quantize(p[1], rect.south, rect.north),
            h,
        );
    }
    let mut edges = EdgeIndices::new();
    for i in 0..verts.len() {
        let (u, v) = (q.u[i], q.v[i]);
        let i = i as u32;
        if u == 0 {
            edges.west.push(i);
        }
        if u == QMAX {
            edges.east.push(i);
        }
        if v == 0 {
            edges.south.push(i);
        }
        if v == QMAX {
            edges.north.push(i);
        }
    }
    edges.west.sort_by_key(|&i| q.v[i as usize]);
    edges.east.sort_by_key(|&i| q.v[i as usize]);
    edges.south.sort_by_key(|&i| q.u[i as usize]);
    edges.north.sort_by_key(|&i| q.u[i as usize]);

    // The header's horizon occlusion point from the vertices as the client decodes them.
    let lerp = |a: f64, b: f64, q: u16| a + (b - a) * (q as f64 / QMAX as f64);
    let decoded = (0..verts.len()).map(|i| {
        [
            lerp(rect.west, rect.east, q.u[i]),
            lerp(rect.south, rect.north, q.v[i]),
            if hi > lo {
                lerp(lo as f32 as f64, hi as f32 as f64, q.height[i])
            } else {
                lo
            },
        ]
    });
    let bounds = TileBounds::new(rect.west, rect.south, rect.east, rect.north);
    let header =
        QuantizedMeshHeader::from_bounds_with_vertices_iter(&bounds, lo as f32, hi as f32, decoded);
    let mut normals = how.normals.then(|| vertex_normals(&verts, &indices));
    // The crate takes 32-bit indices from 65,536 vertices on, the format (and Cesium) only
    // above 65,536: a tile of exactly 65,536 gets one more, unused, vertex inside it.
    if verts.len() == 65_536 {
        q.push(QMAX / 2, QMAX / 2, 0);
        if let Some(n) = &mut normals {
            n.push(n[0]);
        }
    }
    let options = EncodeOptions {
        include_normals: how.normals,
        normals,
        compression_level: if how.gzip { 6 } else { 0 },
        ..EncodeOptions::default()
    };
    QuantizedMeshEncoder::new(header, q, indices, edges).encode_with_options(&options)
}

/// Each vertex's unit normal in Earth-centred coordinates: the sum of the normals of its
/// triangles weighted by their area (in ECEF metres), normalized.
fn vertex_normals(verts: &[[f64; 3]], indices: &[u32]) -> Vec<[f32; 3]> {
    let ecef: Vec<[f64; 3]> = verts
        .iter()
        .map(|p| geodetic_to_ecef(p[0], p[1], p[2]))
        .collect();
    let mut sum = vec![[0.0f64; 3]; verts.len()];
    for t in indices.chunks_exact(3) {
        let [a, b, c] = [t[0], t[1], t[2]].map(|i| ecef[i as usize]);
        let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
        let v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
        let n = [
            u[1] * v[2] - u[2] * v[1],
            u[2] * v[0] - u[0] * v[2],
            u[0] * v[1] - u[1] * v[0],
        ];
        for &i in t {
            let s = &mut sum[i as usize];
            for k in 0..3 {
                s[k] += n[k];
            }
        }
    }
    sum.iter()
        .zip(&ecef)
        .map(|(s, p)| {
            let len = (s[0] * s[0] + s[1] * s[1] + s[2] * s[2]).sqrt();
            // A vertex of triangles of no area only: the ellipsoid's up, near enough.
            let n = if len > 0.0 {
                *s
            } else {
                let l = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
                [p[0] / l, p[1] / l, p[2] / l]
            };
            let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
            [
                (n[0] / len) as f32,
                (n[1] / len) as f32,
                (n[2] / len) as f32,
            ]
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use quantized_mesh::DecodedMesh;

    #[test]
    fn quantization_keeps_edges_exact_and_interiors_off_them() {
        assert_eq!(quantize(10.0, 10.0, 11.0), 0);
        assert_eq!(quantize(11.0, 10.0, 11.0), QMAX);
        assert_eq!(quantize(10.0 + 1e-9, 10.0, 11.0), 1);
        assert_eq!(quantize(11.0 - 1e-9, 10.0, 11.0), QMAX - 1);
        assert_eq!(quantize(10.5, 10.0, 11.0), 16384);
    }

    #[test]
    fn a_tile_without_data_is_the_flat_rectangle_at_the_fill_height() {
        let r = Rect {
            west: 0.0,
            south: 0.0,
            east: 1.0,
            north: 1.0,
        };
        let mut m = TileMesh::default();
        crate::fill::fill(&mut m, &r, 12.5);
        let bytes = encode(&m, &r, Encoding::default());
        let d = DecodedMesh::decode(&bytes).unwrap();
        assert_eq!(d.vertices.len(), 4);
        assert_eq!(d.indices.len(), 6);
        assert_eq!((d.header.min_height, d.header.max_height), (12.5, 12.5));
        assert_eq!(d.edge_indices.west.len(), 2);
        assert_eq!(d.edge_indices.north.len(), 2);
    }
}
