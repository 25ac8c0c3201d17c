//! The two encodings of a level in a window: JSON (the shape of `cdp extract --format
//! json`) and the compact little-endian binary `CDPM` (docs/API.md).

use cdp_store::{EdgeKind, LevelMesh, Point3};

/// The magic number of the binary mesh format.
pub const MESH_MAGIC: &[u8; 4] = b"CDPM";
/// The version of the binary mesh format.
pub const MESH_VERSION: u32 = 1;
/// Bytes of the header: magic, version, level, epsilon, max_error, nv, nt, nc.
pub const MESH_HEADER_BYTES: usize = 4 + 4 + 4 + 8 + 8 + 4 + 4 + 4;
/// Bytes of one vertex record: id u32, x f64, y f64, z f32.
pub const VERTEX_BYTES: usize = 4 + 8 + 8 + 4;
/// Bytes of one triangle record: three u32 indices into the vertex list.
pub const TRIANGLE_BYTES: usize = 12;
/// Bytes of one constraint record: two u32 indices into the vertex list, kind u8.
pub const CONSTRAINT_BYTES: usize = 9;

/// The code of a constraint kind in the binary format (as in `cdp extract --format ply`).
pub fn kind_code(k: EdgeKind) -> u8 {
    match k {
        EdgeKind::Real => 1,
        EdgeKind::Generalized => 2,
    }
}

/// A float as JSON, in shortest round-trip form (serde_json's, as `cdp extract` writes);
/// `null` for a non-finite value (a level's numbers are finite in a valid file).
/// The JSON of `cdp extract --format json` for a mesh, without a final newline:
/// `{"level","epsilon","max_error","vertices":[[id,x,y,z]...],"triangles":[[a,b,c]...],
/// "constraints":[[a,b,"real"|"generalized"]...]}` with point ids.
pub fn mesh_json(m: &LevelMesh) -> Vec<u8> {
    let mut out = Vec::with_capacity(64 + m.vertices.len() * 60 + m.triangles.len() * 22);
    write_mesh_json(&mut out, m).expect("writing to a Vec cannot fail");
    out
}

/// Writes [`mesh_json`]'s JSON piecewise to `w` (a level can hold millions of triangles):
/// the one encoder behind both `cdp extract --format json` and the triangles route.
pub fn write_mesh_json(w: &mut impl std::io::Write, m: &LevelMesh) -> std::io::Result<()> {
    let f = |w: &mut dyn std::io::Write, v: f64| {
        serde_json::to_writer(w, &v).map_err(std::io::Error::from)
    };
    write!(w, "{{\"level\":{},\"epsilon\":", m.level)?;
    f(w, m.epsilon)?;
    w.write_all(b",\"max_error\":")?;
    f(w, m.max_error)?;
    w.write_all(b",\"vertices\":[")?;
    for (i, (id, p)) in m.vertices.iter().enumerate() {
        write!(w, "{}[{id},", if i == 0 { "" } else { "," })?;
        f(w, p.x)?;
        w.write_all(b",")?;
        f(w, p.y)?;
        w.write_all(b",")?;
        f(w, p.z)?;
        w.write_all(b"]")?;
    }
    w.write_all(b"],\"triangles\":[")?;
    for (i, (_, [a, b, c])) in m.triangles.iter().enumerate() {
        write!(w, "{}[{a},{b},{c}]", if i == 0 { "" } else { "," })?;
    }
    w.write_all(b"],\"constraints\":[")?;
    for (i, (a, b, k)) in m.constraints.iter().enumerate() {
        write!(
            w,
            "{}[{a},{b},\"{}\"]",
            if i == 0 { "" } else { "," },
            k.as_str()
        )?;
    }
    w.write_all(b"]}")
}

/// The index of point `id` in `m.vertices`, as the binary format's u32.
fn index_of(m: &LevelMesh, id: u32) -> u32 {
    m.index_of(id) as u32
}

/// The binary `CDPM` encoding of a mesh (docs/API.md): a 40-byte header, then the
/// vertices, the triangles and the constraints, little-endian, without padding. Triangles
/// and constraints refer to vertices by their index in the vertex list.
pub fn mesh_bin(m: &LevelMesh) -> Vec<u8> {
    let (nv, nt, nc) = (m.vertices.len(), m.triangles.len(), m.constraints.len());
    let mut out = Vec::with_capacity(
        MESH_HEADER_BYTES + nv * VERTEX_BYTES + nt * TRIANGLE_BYTES + nc * CONSTRAINT_BYTES,
    );
    out.extend_from_slice(MESH_MAGIC);
    out.extend_from_slice(&MESH_VERSION.to_le_bytes());
    out.extend_from_slice(&m.level.to_le_bytes());
    out.extend_from_slice(&m.epsilon.to_le_bytes());
    out.extend_from_slice(&m.max_error.to_le_bytes());
    for n in [nv, nt, nc] {
        out.extend_from_slice(&(n as u32).to_le_bytes());
    }
    for (id, p) in &m.vertices {
        out.extend_from_slice(&id.to_le_bytes());
        out.extend_from_slice(&p.x.to_le_bytes());
        out.extend_from_slice(&p.y.to_le_bytes());
        out.extend_from_slice(&(p.z as f32).to_le_bytes());
    }
    for (_, v) in &m.triangles {
        for &id in v {
            out.extend_from_slice(&index_of(m, id).to_le_bytes());
        }
    }
    for &(a, b, k) in &m.constraints {
        out.extend_from_slice(&index_of(m, a).to_le_bytes());
        out.extend_from_slice(&index_of(m, b).to_le_bytes());
        out.push(kind_code(k));
    }
    out
}

/// A decoded `CDPM` message (for clients written in Rust, the tests and the benchmark).
#[derive(Clone, Debug, PartialEq)]
pub struct BinMesh {
    pub level: u32,
    pub epsilon: f64,
    pub max_error: f64,
    /// `(point id, x, y, z)`; z as sent (float32).
    pub vertices: Vec<(u32, f64, f64, f32)>,
    /// Indices into `vertices`.
    pub triangles: Vec<[u32; 3]>,
    /// Indices into `vertices` and the kind code (1 real, 2 generalized).
    pub constraints: Vec<(u32, u32, u8)>,
}

/// Decodes a `CDPM` message, checking its magic, version, length and indices.
pub fn decode_mesh_bin(b: &[u8]) -> Result<BinMesh, String> {
    if b.len() < MESH_HEADER_BYTES {
        return Err(format!("{} bytes: shorter than the header", b.len()));
    }
    if &b[0..4] != MESH_MAGIC {
        return Err("not a CDPM message (bad magic)".into());
    }
    let u32_at = |o: usize| u32::from_le_bytes(b[o..o + 4].try_into().expect("4 bytes"));
    let f64_at = |o: usize| f64::from_le_bytes(b[o..o + 8].try_into().expect("8 bytes"));
    let version = u32_at(4);
    if version != MESH_VERSION {
        return Err(format!("version {version}, expected {MESH_VERSION}"));
    }
    let level = u32_at(8);
    let epsilon = f64_at(12);
    let max_error = f64_at(20);
    let (nv, nt, nc) = (
        u32_at(28) as usize,
        u32_at(32) as usize,
        u32_at(36) as usize,
    );
    let want = MESH_HEADER_BYTES as u64
        + nv as u64 * VERTEX_BYTES as u64
        + nt as u64 * TRIANGLE_BYTES as u64
        + nc as u64 * CONSTRAINT_BYTES as u64;
    if b.len() as u64 != want {
        return Err(format!(
            "{} bytes where the counts ({nv}, {nt}, {nc}) make {want}",
            b.len()
        ));
    }
    let mut o = MESH_HEADER_BYTES;
    let mut vertices = Vec::with_capacity(nv);
    for _ in 0..nv {
        let z = f32::from_le_bytes(b[o + 20..o + 24].try_into().expect("4 bytes"));
        vertices.push((u32_at(o), f64_at(o + 4), f64_at(o + 12), z));
        o += VERTEX_BYTES;
    }
    let index = |i: u32| {
        if (i as usize) < nv {
            Ok(i)
        } else {
            Err(format!("index {i} outside the {nv} vertices"))
        }
    };
    let mut triangles = Vec::with_capacity(nt);
    for _ in 0..nt {
        triangles.push([
            index(u32_at(o))?,
            index(u32_at(o + 4))?,
            index(u32_at(o + 8))?,
        ]);
        o += TRIANGLE_BYTES;
    }
    let mut constraints = Vec::with_capacity(nc);
    for _ in 0..nc {
        constraints.push((index(u32_at(o))?, index(u32_at(o + 4))?, b[o + 8]));
        o += CONSTRAINT_BYTES;
    }
    Ok(BinMesh {
        level,
        epsilon,
        max_error,
        vertices,
        triangles,
        constraints,
    })
}

/// The vertex coordinates of a mesh as `[x, y, z]` (for children answers).
pub fn xyz(p: Point3) -> [f64; 3] {
    [p.x, p.y, p.z]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mesh() -> LevelMesh {
        let p = |x, y, z| Point3 { x, y, z };
        LevelMesh {
            level: 1,
            epsilon: 0.5,
            max_error: 0.25,
            vertices: vec![
                (3, p(0.0, 0.0, 1.0)),
                (7, p(1.0, 0.0, 2.0)),
                (9, p(0.0, 1.0, 3.5)),
            ],
            triangles: vec![(4, [3, 7, 9])],
            constraints: vec![(3, 7, EdgeKind::Real), (7, 9, EdgeKind::Generalized)],
        }
    }

    #[test]
    fn json_shape() {
        let j: serde_json::Value = serde_json::from_slice(&mesh_json(&mesh())).unwrap();
        assert_eq!(
            j,
            serde_json::json!({"level": 1, "epsilon": 0.5, "max_error": 0.25,
                "vertices": [[3, 0.0, 0.0, 1.0], [7, 1.0, 0.0, 2.0], [9, 0.0, 1.0, 3.5]],
                "triangles": [[3, 7, 9]],
                "constraints": [[3, 7, "real"], [7, 9, "generalized"]]})
        );
    }

    #[test]
    fn bin_round_trip() {
        let b = mesh_bin(&mesh());
        assert_eq!(
            b.len(),
            MESH_HEADER_BYTES + 3 * VERTEX_BYTES + TRIANGLE_BYTES + 2 * CONSTRAINT_BYTES
        );
        let d = decode_mesh_bin(&b).unwrap();
        assert_eq!(d.level, 1);
        assert_eq!(d.epsilon, 0.5);
        assert_eq!(d.vertices[2], (9, 0.0, 1.0, 3.5));
        assert_eq!(d.triangles, vec![[0, 1, 2]]);
        assert_eq!(d.constraints, vec![(0, 1, 1), (1, 2, 2)]);
        assert!(decode_mesh_bin(&b[..b.len() - 1]).is_err());
        let mut bad = b.clone();
        bad[0] = b'X';
        assert!(decode_mesh_bin(&bad).is_err());
    }
}
