//! glTF 2.0 of one level (binary `.glb`, or `.gltf` with its `.bin` beside it) for Blender,
//! three.js, Cesium and the other tools that read glTF.
//!
//! The scene has one node, `level K`, with one mesh:
//! * the level's triangles: a `TRIANGLES` primitive with `POSITION` (float32), `NORMAL`
//!   (float32, per vertex: the area-weighted mean of the normals of the triangles around the
//!   vertex; `0 0 1` for a vertex of no triangle) and `indices` (unsigned short when every
//!   index fits, unsigned int otherwise), counter-clockwise seen from above;
//! * the constraint edges: one `LINES` primitive per kind present, real then generalized,
//!   over the same `POSITION` accessor, with `extras` `{"kind": "real"|"generalized"}`.
//!
//! Positions are in a local frame: x east, y north, z up, relative to an offset (the centre
//! of the window asked, or of the level's vertices without one; z the middle of the
//! vertices' heights) so that float32 keeps millimetres on projected coordinates. The offset
//! is in the node's `extras` (`offset`: `[x, y, z]`, float64; a vertex is its position plus
//! the offset), with the CRS, the level, ε and the level's maximum error; it is not the
//! node's translation, which float32 would round. The node's rotation (−90° about x) turns
//! the z-up frame into glTF's y up, so that tools show the terrain the right way up.
//! Accessors carry their min and max. An empty window gives a scene whose node has no mesh.

use crate::extract::{ends_of_kind, SurfaceInfo};
use cdp_store::{EdgeKind, LevelMesh};
use gltf::json;
use json::validation::{Checked::Valid, USize64};
use serde_json::json as object;
use std::io::Write;

/// A glTF asset before it is written: its JSON and its one binary buffer.
pub struct Document {
    root: json::Root,
    bin: Vec<u8>,
}

/// The glTF of the level `m` (the centre of `info.window` is the offset's x, y).
pub fn document(m: &LevelMesh, info: &SurfaceInfo) -> Document {
    let offset = offset(m, info.window);
    let mut root = json::Root {
        asset: json::Asset {
            generator: Some(format!("cdp {}", env!("CARGO_PKG_VERSION"))),
            ..Default::default()
        },
        ..Default::default()
    };
    let mut bin = Vec::new();
    let mut primitives = Vec::new();
    if !m.vertices.is_empty() {
        let positions: Vec<[f32; 3]> = m
            .vertices
            .iter()
            .map(|(_, p)| {
                [
                    (p.x - offset[0]) as f32,
                    (p.y - offset[1]) as f32,
                    (p.z - offset[2]) as f32,
                ]
            })
            .collect();
        let position = vec3_accessor(&mut root, &mut bin, &positions, true);
        // 65535 is the primitive restart value, which no unsigned short index may hold.
        let wide = m.vertices.len() > u16::MAX as usize;
        if !m.triangle_corners.is_empty() {
            let normal = vec3_accessor(&mut root, &mut bin, &normals(m), false);
            let indices: Vec<u32> = m.triangle_corners.iter().flatten().copied().collect();
            let material = material(&mut root, "terrain", [0.62, 0.58, 0.5, 1.0]);
            primitives.push(json::mesh::Primitive {
                attributes: [
                    (Valid(json::mesh::Semantic::Positions), position),
                    (Valid(json::mesh::Semantic::Normals), normal),
                ]
                .into(),
                extensions: None,
                extras: None,
                indices: Some(index_accessor(&mut root, &mut bin, &indices, wide)),
                material: Some(material),
                mode: Valid(json::mesh::Mode::Triangles),
                targets: None,
            });
        }
        for (kind, colour) in [
            (EdgeKind::Real, [0.1, 0.3, 0.9, 1.0]),
            (EdgeKind::Generalized, [0.95, 0.45, 0.05, 1.0]),
        ] {
            let indices: Vec<u32> = ends_of_kind(m, kind).flatten().collect();
            if indices.is_empty() {
                continue;
            }
            let name = format!("{} constraint edges", kind.as_str());
            let material = material(&mut root, &name, colour);
            primitives.push(json::mesh::Primitive {
                attributes: [(Valid(json::mesh::Semantic::Positions), position)].into(),
                extensions: None,
                extras: extras(object!({"kind": kind.as_str()})),
                indices: Some(index_accessor(&mut root, &mut bin, &indices, wide)),
                material: Some(material),
                mode: Valid(json::mesh::Mode::Lines),
                targets: None,
            });
        }
    }
    let mesh = (!primitives.is_empty()).then(|| {
        root.push(json::Mesh {
            extensions: None,
            extras: None,
            name: Some(info.name.to_string()),
            primitives,
            weights: None,
        })
    });
    let half = std::f32::consts::FRAC_1_SQRT_2;
    let node = root.push(json::Node {
        mesh,
        name: Some(info.name.to_string()),
        rotation: Some(json::scene::UnitQuaternion([-half, 0.0, 0.0, half])),
        extras: extras(object!({
            "offset": offset,
            "frame": "a vertex is its position plus offset: x east, y north, z up \
                      (the node's rotation turns z up into glTF's y up)",
            "crs": info.crs,
            "level": m.level,
            "epsilon": m.epsilon,
            "max_error": m.max_error,
        })),
        ..Default::default()
    });
    let scene = root.push(json::Scene {
        extensions: None,
        extras: None,
        name: Some(info.name.to_string()),
        nodes: vec![node],
    });
    root.scene = Some(scene);
    if !bin.is_empty() {
        root.push(json::Buffer {
            byte_length: USize64::from(bin.len()),
            extensions: None,
            extras: None,
            name: None,
            uri: None,
        });
    }
    Document { root, bin }
}

/// Writes `d` as binary glTF (`.glb`): the JSON and the buffer in one file.
pub fn write_glb(w: &mut (impl Write + ?Sized), d: &Document) -> std::io::Result<()> {
    let json = d.root.to_vec().map_err(std::io::Error::other)?;
    let glb = gltf::binary::Glb {
        header: gltf::binary::Header {
            magic: *b"glTF",
            version: 2,
            // Computed by to_writer.
            length: 0,
        },
        json: json.into(),
        bin: (!d.bin.is_empty()).then(|| d.bin.as_slice().into()),
    };
    glb.to_writer(w).map_err(|e| match e {
        gltf::Error::Io(e) => e,
        e => std::io::Error::other(e),
    })
}

/// Writes `d` as `.gltf` JSON to `w`, its buffer referred to as `bin_name` (the `.bin` file
/// beside it, which [`write_bin`] writes).
pub fn write_gltf(
    w: &mut (impl Write + ?Sized),
    d: &Document,
    bin_name: &str,
) -> std::io::Result<()> {
    let mut root = d.root.clone();
    if let Some(buffer) = root.buffers.first_mut() {
        buffer.uri = Some(uri_escape(bin_name));
    }
    root.to_writer_pretty(&mut *w)
        .map_err(std::io::Error::other)?;
    writeln!(w)
}

/// Writes the buffer of `d` (the `.bin` of a `.gltf`).
pub fn write_bin(w: &mut (impl Write + ?Sized), d: &Document) -> std::io::Result<()> {
    w.write_all(&d.bin)
}

/// Whether `d` has a buffer (a `.gltf` of it needs a `.bin`).
pub fn has_buffer(d: &Document) -> bool {
    !d.bin.is_empty()
}

/// A relative URI for a file name: RFC 3986 unreserved characters kept, the rest
/// percent-encoded.
fn uri_escape(name: &str) -> String {
    let mut out = String::new();
    for b in name.bytes() {
        if b.is_ascii_alphanumeric() || b"-._~".contains(&b) {
            out.push(b as char);
        } else {
            out.push_str(&format!("%{b:02X}"));
        }
    }
    out
}

/// The local frame's origin: x, y the centre of `window` (of the vertices without one), z
/// the middle of the vertices' heights.
fn offset(m: &LevelMesh, window: Option<[f64; 4]>) -> [f64; 3] {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for (_, p) in &m.vertices {
        for (k, v) in [p.x, p.y, p.z].into_iter().enumerate() {
            lo[k] = lo[k].min(v);
            hi[k] = hi[k].max(v);
        }
    }
    let mid = |k: usize| {
        if lo[k] <= hi[k] {
            lo[k] + (hi[k] - lo[k]) / 2.0
        } else {
            0.0
        }
    };
    match window {
        Some(b) => [
            b[0] + (b[2] - b[0]) / 2.0,
            b[1] + (b[3] - b[1]) / 2.0,
            mid(2),
        ],
        None => [mid(0), mid(1), mid(2)],
    }
}

/// Per vertex, the unit sum of the (area-weighted) normals of the triangles around it;
/// `0 0 1` where there is none.
fn normals(m: &LevelMesh) -> Vec<[f32; 3]> {
    let mut sum = vec![[0f64; 3]; m.vertices.len()];
    for corners in &m.triangle_corners {
        let [a, b, c] = corners.map(|i| m.vertices[i as usize].1);
        let (u, v) = (
            [b.x - a.x, b.y - a.y, b.z - a.z],
            [c.x - a.x, c.y - a.y, c.z - a.z],
        );
        let n = [
            u[1] * v[2] - u[2] * v[1],
            u[2] * v[0] - u[0] * v[2],
            u[0] * v[1] - u[1] * v[0],
        ];
        for &i in corners {
            let s = &mut sum[i as usize];
            for k in 0..3 {
                s[k] += n[k];
            }
        }
    }
    sum.iter()
        .map(|s| {
            let len = (s[0] * s[0] + s[1] * s[1] + s[2] * s[2]).sqrt();
            if len > 0.0 && len.is_finite() {
                s.map(|v| (v / len) as f32)
            } else {
                [0.0, 0.0, 1.0]
            }
        })
        .collect()
}

/// Appends `bytes` to the buffer as a view (4-byte aligned) for `target`.
fn view(
    root: &mut json::Root,
    bin: &mut Vec<u8>,
    bytes: &[u8],
    target: json::buffer::Target,
) -> json::Index<json::buffer::View> {
    let offset = bin.len();
    bin.extend_from_slice(bytes);
    bin.resize(bin.len().next_multiple_of(4), 0);
    root.push(json::buffer::View {
        buffer: json::Index::new(0),
        byte_length: USize64::from(bytes.len()),
        byte_offset: Some(USize64::from(offset)),
        byte_stride: None,
        extensions: None,
        extras: None,
        name: None,
        target: Some(Valid(target)),
    })
}

/// A float32 VEC3 accessor of `values` (non-empty), with its min and max; `name`d
/// positions or normals.
fn vec3_accessor(
    root: &mut json::Root,
    bin: &mut Vec<u8>,
    values: &[[f32; 3]],
    positions: bool,
) -> json::Index<json::Accessor> {
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    let mut bytes = Vec::with_capacity(values.len() * 12);
    for v in values {
        for k in 0..3 {
            lo[k] = lo[k].min(v[k]);
            hi[k] = hi[k].max(v[k]);
            bytes.extend_from_slice(&v[k].to_le_bytes());
        }
    }
    let view = view(root, bin, &bytes, json::buffer::Target::ArrayBuffer);
    root.push(json::Accessor {
        buffer_view: Some(view),
        byte_offset: None,
        count: USize64::from(values.len()),
        component_type: Valid(json::accessor::GenericComponentType(
            json::accessor::ComponentType::F32,
        )),
        extensions: None,
        extras: None,
        type_: Valid(json::accessor::Type::Vec3),
        min: Some(object!(lo)),
        max: Some(object!(hi)),
        name: Some(if positions { "positions" } else { "normals" }.into()),
        normalized: false,
        sparse: None,
    })
}

/// An index accessor of `indices` (non-empty): unsigned int if `wide`, else unsigned short.
fn index_accessor(
    root: &mut json::Root,
    bin: &mut Vec<u8>,
    indices: &[u32],
    wide: bool,
) -> json::Index<json::Accessor> {
    let bytes: Vec<u8> = if wide {
        indices.iter().flat_map(|i| i.to_le_bytes()).collect()
    } else {
        indices
            .iter()
            .flat_map(|&i| (i as u16).to_le_bytes())
            .collect()
    };
    let view = view(root, bin, &bytes, json::buffer::Target::ElementArrayBuffer);
    let ty = if wide {
        json::accessor::ComponentType::U32
    } else {
        json::accessor::ComponentType::U16
    };
    root.push(json::Accessor {
        buffer_view: Some(view),
        byte_offset: None,
        count: USize64::from(indices.len()),
        component_type: Valid(json::accessor::GenericComponentType(ty)),
        extensions: None,
        extras: None,
        type_: Valid(json::accessor::Type::Scalar),
        min: indices.iter().min().map(|v| object!([v])),
        max: indices.iter().max().map(|v| object!([v])),
        name: None,
        normalized: false,
        sparse: None,
    })
}

/// A matte material of one colour.
fn material(root: &mut json::Root, name: &str, colour: [f32; 4]) -> json::Index<json::Material> {
    root.push(json::Material {
        name: Some(name.into()),
        pbr_metallic_roughness: json::material::PbrMetallicRoughness {
            base_color_factor: json::material::PbrBaseColorFactor(colour),
            metallic_factor: json::material::StrengthFactor(0.0),
            roughness_factor: json::material::StrengthFactor(1.0),
            ..Default::default()
        },
        ..Default::default()
    })
}

fn extras(v: serde_json::Value) -> json::Extras {
    Some(serde_json::value::to_raw_value(&v).expect("a JSON value serializes"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uri_escape_keeps_unreserved_characters() {
        assert_eq!(uri_escape("a-b_c.d~1.bin"), "a-b_c.d~1.bin");
        assert_eq!(uri_escape("level 3#.bin"), "level%203%23.bin");
    }
}
