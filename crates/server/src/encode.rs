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

/// The JSON of `cdp extract --format json` for a mesh, without a final newline:
/// `{"level","epsilon","max_error","vertices":[[id,x,y,z]...],"triangles":[[a,b,c]...],
/// "constraints":[[a,b,"real"|"generalized"]...]}` with point ids. Floats are in shortest
/// round-trip form, as serde_json writes them (`null` for a non-finite value; a level's
/// numbers are finite in a valid file).
pub fn mesh_json(m: &LevelMesh) -> Vec<u8> {
    let mut out = JsonText::with_capacity(json_size_estimate(m));
    out.mesh(m, &mut |_| Ok(()))
        .expect("writing to a Vec cannot fail");
    out.buf
}

/// Writes [`mesh_json`]'s JSON piecewise to `w` (a level can hold millions of triangles):
/// the one encoder behind both `cdp extract --format json` and the triangles route.
pub fn write_mesh_json(w: &mut impl std::io::Write, m: &LevelMesh) -> std::io::Result<()> {
    const PIECE: usize = 1 << 16;
    let mut out = JsonText::with_capacity(PIECE + 256);
    out.mesh(m, &mut |buf| {
        if buf.len() >= PIECE {
            w.write_all(buf)?;
            buf.clear();
        }
        Ok(())
    })?;
    w.write_all(&out.buf)
}

/// About the bytes of a mesh's JSON: vertices of ~66 bytes (seven-digit ids, coordinates
/// of 17 significant digits), triangles of ~26, constraints of ~30.
fn json_size_estimate(m: &LevelMesh) -> usize {
    96 + m.vertices.len() * 66 + m.triangles.len() * 26 + m.constraints.len() * 30
}

/// A JSON text written into a byte buffer, numbers formatted by `itoa` and `zmij` (the
/// formatters serde_json itself uses, so the bytes are serde_json's).
struct JsonText {
    buf: Vec<u8>,
    ints: itoa::Buffer,
    floats: zmij::Buffer,
}

impl JsonText {
    fn with_capacity(n: usize) -> JsonText {
        JsonText {
            buf: Vec::with_capacity(n),
            ints: itoa::Buffer::new(),
            floats: zmij::Buffer::new(),
        }
    }

    fn raw(&mut self, s: &[u8]) {
        self.buf.extend_from_slice(s);
    }

    fn uint(&mut self, v: u32) {
        self.buf.extend_from_slice(self.ints.format(v).as_bytes());
    }

    /// As `serde_json::to_writer(&v)`: shortest round-trip form, `null` if not finite.
    fn float(&mut self, v: f64) {
        if v.is_finite() {
            self.buf
                .extend_from_slice(self.floats.format_finite(v).as_bytes());
        } else {
            self.buf.extend_from_slice(b"null");
        }
    }

    /// `[a,b,c,...]` of the items of `list`, each written by `item`, with `flush` called on
    /// the buffer after each.
    fn list<T>(
        &mut self,
        list: &[T],
        flush: &mut dyn FnMut(&mut Vec<u8>) -> std::io::Result<()>,
        mut item: impl FnMut(&mut JsonText, &T),
    ) -> std::io::Result<()> {
        self.raw(b"[");
        for (i, t) in list.iter().enumerate() {
            if i > 0 {
                self.raw(b",");
            }
            item(self, t);
            flush(&mut self.buf)?;
        }
        self.raw(b"]");
        Ok(())
    }

    /// The mesh's JSON; `flush` may take the text written so far out of the buffer.
    fn mesh(
        &mut self,
        m: &LevelMesh,
        flush: &mut dyn FnMut(&mut Vec<u8>) -> std::io::Result<()>,
    ) -> std::io::Result<()> {
        self.raw(b"{\"level\":");
        self.uint(m.level);
        self.raw(b",\"epsilon\":");
        self.float(m.epsilon);
        self.raw(b",\"max_error\":");
        self.float(m.max_error);
        self.raw(b",\"vertices\":");
        self.list(&m.vertices, flush, |o, (id, p)| {
            o.raw(b"[");
            o.uint(*id);
            for v in [p.x, p.y, p.z] {
                o.raw(b",");
                o.float(v);
            }
            o.raw(b"]");
        })?;
        self.raw(b",\"triangles\":");
        self.list(&m.triangles, flush, |o, (_, [a, b, c])| {
            o.raw(b"[");
            o.uint(*a);
            o.raw(b",");
            o.uint(*b);
            o.raw(b",");
            o.uint(*c);
            o.raw(b"]");
        })?;
        self.raw(b",\"constraints\":");
        self.list(&m.constraints, flush, |o, (a, b, k)| {
            o.raw(b"[");
            o.uint(*a);
            o.raw(b",");
            o.uint(*b);
            o.raw(b",\"");
            o.raw(k.as_str().as_bytes());
            o.raw(b"\"]");
        })?;
        self.raw(b"}");
        Ok(())
    }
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
    for c in m.triangle_corners.iter().flatten() {
        out.extend_from_slice(&c.to_le_bytes());
    }
    for (&[a, b], &(_, _, k)) in m.constraint_ends.iter().zip(&m.constraints) {
        out.extend_from_slice(&a.to_le_bytes());
        out.extend_from_slice(&b.to_le_bytes());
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
            triangle_corners: vec![[0, 1, 2]],
            constraint_ends: vec![[0, 1], [1, 2]],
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

    /// The JSON text as the first encoder wrote it, through serde_json number by number:
    /// the bytes the API has always sent.
    fn serde_json_text(m: &LevelMesh) -> String {
        let f = |v: f64| serde_json::to_string(&v).unwrap();
        let vertices: Vec<String> = m
            .vertices
            .iter()
            .map(|(id, p)| format!("[{id},{},{},{}]", f(p.x), f(p.y), f(p.z)))
            .collect();
        let triangles: Vec<String> = m
            .triangles
            .iter()
            .map(|(_, [a, b, c])| format!("[{a},{b},{c}]"))
            .collect();
        let constraints: Vec<String> = m
            .constraints
            .iter()
            .map(|(a, b, k)| format!("[{a},{b},\"{}\"]", k.as_str()))
            .collect();
        format!(
            "{{\"level\":{},\"epsilon\":{},\"max_error\":{},\"vertices\":[{}],\"triangles\":[{}],\"constraints\":[{}]}}",
            m.level,
            f(m.epsilon),
            f(m.max_error),
            vertices.join(","),
            triangles.join(","),
            constraints.join(",")
        )
    }

    /// Floats of every kind: the awkward ones, then bit patterns of every exponent.
    fn floats() -> Vec<f64> {
        let mut v = vec![
            0.0,
            -0.0,
            1.0,
            -1.5,
            0.1 + 0.2,
            1e21,
            1e22,
            1e-7,
            123456789012345680.0,
            500530.0,
            5201720.123456789,
            371.156,
            f64::MAX,
            f64::MIN,
            f64::MIN_POSITIVE,
            5e-324,
            f64::EPSILON,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ];
        let mut x = 0x9e37_79b9_7f4a_7c15u64;
        for _ in 0..20_000 {
            // xorshift64*
            x ^= x >> 12;
            x ^= x << 25;
            x ^= x >> 27;
            v.push(f64::from_bits(x.wrapping_mul(0x2545_f491_4f6c_dd1d)));
        }
        v
    }

    #[test]
    fn json_bytes_are_serde_jsons() {
        let fl = floats();
        let p = |i: usize| Point3 {
            x: fl[i % fl.len()],
            y: fl[(i + 7) % fl.len()],
            z: fl[(i + 13) % fl.len()],
        };
        let n = fl.len() as u32;
        let m = LevelMesh {
            level: 4_000_000_000,
            epsilon: fl[4],
            max_error: f64::NAN,
            vertices: (0..n).map(|i| (i * 211_111 % n, p(i as usize))).collect(),
            triangles: (0..n).map(|i| (i, [i, u32::MAX - i, 7])).collect(),
            constraints: vec![
                (0, u32::MAX, EdgeKind::Real),
                (9, 10, EdgeKind::Generalized),
            ],
            triangle_corners: vec![],
            constraint_ends: vec![],
        };
        let want = serde_json_text(&m);
        assert_eq!(String::from_utf8(mesh_json(&m)).unwrap(), want);
        // Written piecewise (the vertices alone are several pieces), the same bytes.
        let mut w = Vec::new();
        write_mesh_json(&mut w, &m).unwrap();
        assert!(w.len() > 4 << 16);
        assert_eq!(String::from_utf8(w).unwrap(), want);
        // And with nothing in the lists.
        let empty = LevelMesh {
            vertices: vec![],
            triangles: vec![],
            constraints: vec![],
            ..mesh()
        };
        assert_eq!(
            String::from_utf8(mesh_json(&empty)).unwrap(),
            serde_json_text(&empty)
        );
        assert_eq!(serde_json_text(&mesh()).as_bytes(), &mesh_json(&mesh())[..]);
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
