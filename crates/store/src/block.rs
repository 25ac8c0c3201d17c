//! The blobs of a pyramid file (`docs/FORMAT.md`): a triangle block's mesh and children,
//! and a chunk of points. Each is made from the pyramid by an `encode` and read back by
//! a `decode`, exactly: ids as they are, coordinates bit for bit.

use crate::codec::{bits, compress, decompress, put_delta, put_plain, put_u32, Reader};
use cdp_pyramid::{Point3, PyramidSource};

/// Triangles per block at most: a block is a run of consecutive ids of one lifetime, cut
/// into pieces of about this size (measured on the fractal's window queries: see
/// BENCHMARKS.md, issue 12).
pub(crate) const BLOCK_TRIANGLES: usize = 512;

/// Points per chunk of the `point_chunks` table.
pub(crate) const CHUNK_POINTS: usize = 65536;

/// Appends the x, y and z columns of `points` (f64 bits, delta, one column each).
fn put_coords(out: &mut Vec<u8>, points: &[Point3]) {
    put_delta(out, &bits(points.iter().map(|q| q.x)));
    put_delta(out, &bits(points.iter().map(|q| q.y)));
    put_delta(out, &bits(points.iter().map(|q| q.z)));
}

/// `n` points written by [`put_coords`].
fn read_coords(r: &mut Reader, n: usize) -> Result<Vec<Point3>, String> {
    let (x, y, z) = (r.f64s(n)?, r.f64s(n)?, r.f64s(n)?);
    Ok((0..n)
        .map(|i| Point3 {
            x: x[i],
            y: y[i],
            z: z[i],
        })
        .collect())
}

/// The triangles `first_id .. first_id + count` of a pyramid: one row of
/// `triangle_blocks`, all of one lifetime.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct BlockSpan {
    pub first_id: u32,
    pub count: u32,
    pub first_level: u32,
    pub last_level: u32,
}

/// The blocks of `p`: its runs of consecutive triangles of one lifetime, each cut into
/// `ceil(run / BLOCK_TRIANGLES)` blocks of nearly equal size. In storage order
/// (`cdp_pyramid::order`) a run is a Hilbert-ordered patch, and so is each block.
pub(crate) fn spans(p: &dyn PyramidSource) -> Vec<BlockSpan> {
    let mut out = Vec::new();
    let t = p.triangles();
    let mut start = 0;
    while start < t.len() {
        let life = (t[start].first_level, t[start].last_level);
        let mut end = start + 1;
        while end < t.len() && (t[end].first_level, t[end].last_level) == life {
            end += 1;
        }
        let run = end - start;
        let pieces = run.div_ceil(BLOCK_TRIANGLES);
        for i in 0..pieces {
            let (a, b) = (start + run * i / pieces, start + run * (i + 1) / pieces);
            out.push(BlockSpan {
                first_id: a as u32,
                count: (b - a) as u32,
                first_level: life.0,
                last_level: life.1,
            });
        }
        start = end;
    }
    out
}

/// A triangle block's mesh, decoded: its vertices (point ids ascending, with their
/// coordinates) and its triangles as indices into them.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Mesh {
    pub vertices: Vec<u32>,
    pub coords: Vec<Point3>,
    /// Per triangle, in id order: the indices of its corners in `vertices`, counter-clockwise.
    pub corners: Vec<[u16; 3]>,
}

impl Mesh {
    /// The point ids of triangle `i` of the block.
    pub(crate) fn triangle(&self, i: usize) -> [u32; 3] {
        self.corners[i].map(|c| self.vertices[c as usize])
    }

    pub(crate) fn corner_coords(&self, i: usize) -> [Point3; 3] {
        self.corners[i].map(|c| self.coords[c as usize])
    }

    /// `[min_x, min_y, max_x, max_y]` of the vertices.
    pub(crate) fn bbox(&self) -> [f64; 4] {
        cdp_pyramid::geom::bounds(self.coords.iter().map(|q| [q.x, q.y, q.x, q.y]))
    }
}

/// The mesh of the block `s` of `p`, as stored (see [`decode_mesh`] for the layout).
pub(crate) fn mesh_of(p: &dyn PyramidSource, s: BlockSpan) -> Mesh {
    let tris = &p.triangles()[s.first_id as usize..(s.first_id + s.count) as usize];
    let mut vertices: Vec<u32> = tris.iter().flat_map(|t| t.v).collect();
    vertices.sort_unstable();
    vertices.dedup();
    let local = |v: u32| vertices.binary_search(&v).expect("a corner") as u16;
    let corners = tris.iter().map(|t| t.v.map(local)).collect();
    let coords = vertices.iter().map(|&v| p.point(v)).collect();
    Mesh {
        vertices,
        coords,
        corners,
    }
}

/// The `mesh` blob: one zstd frame of
/// `m: u32`, the `m` vertex ids (u32, delta), their x, y and z (f64 bits, delta, one
/// column each), then the `3 × count` corners (u16, delta) in triangle order.
pub(crate) fn encode_mesh(m: &Mesh) -> Vec<u8> {
    let n = m.vertices.len();
    let mut out = Vec::with_capacity(4 + n * 28 + m.corners.len() * 6);
    put_u32(&mut out, n as u32);
    put_delta(&mut out, &m.vertices);
    put_coords(&mut out, &m.coords);
    let flat: Vec<u16> = m.corners.iter().flatten().copied().collect();
    put_delta(&mut out, &flat);
    compress(&out)
}

/// Reads a `mesh` blob of a block of `count` triangles; fails on any inconsistency of the
/// blob itself (a short or long payload, a corner index past the vertices).
pub(crate) fn decode_mesh(blob: &[u8], count: u32) -> Result<Mesh, String> {
    let data = decompress(blob)?;
    let mut r = Reader::new(&data);
    let n = r.u32()? as usize;
    let vertices: Vec<u32> = r.delta(n)?;
    let coords = read_coords(&mut r, n)?;
    let flat: Vec<u16> = r.delta(3 * count as usize)?;
    r.end()?;
    if let Some(c) = flat.iter().find(|&&c| c as usize >= n) {
        return Err(format!("corner index {c} but {n} vertices"));
    }
    let corners = flat.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
    Ok(Mesh {
        vertices,
        coords,
        corners,
    })
}

/// The `children` blob of the block `s`, `None` if none of its triangles has children:
/// one zstd frame of the `count` child counts (u32, plain), then all the children (u32,
/// delta), those of the block's first triangle first, each triangle's ascending.
/// `links` are the pyramid's links from the block's triangles (sorted by parent, child).
pub(crate) fn encode_children(s: BlockSpan, links: &[cdp_pyramid::Link]) -> Option<Vec<u8>> {
    if links.is_empty() {
        return None;
    }
    let mut counts = vec![0u32; s.count as usize];
    for l in links {
        counts[(l.parent - s.first_id) as usize] += 1;
    }
    let children: Vec<u32> = links.iter().map(|l| l.child).collect();
    let mut out = Vec::with_capacity(4 * (counts.len() + children.len()));
    put_plain(&mut out, &counts);
    put_delta(&mut out, &children);
    Some(compress(&out))
}

/// The children of a block's triangles, decoded: `children[start[i]..start[i + 1]]` are
/// those of its triangle `i`.
pub(crate) struct Children {
    pub start: Vec<usize>,
    pub children: Vec<u32>,
}

impl Children {
    pub(crate) fn of(&self, i: usize) -> &[u32] {
        &self.children[self.start[i]..self.start[i + 1]]
    }
}

/// Reads a `children` blob (or its absence) of a block of `count` triangles.
pub(crate) fn decode_children(blob: Option<&[u8]>, count: u32) -> Result<Children, String> {
    let n = count as usize;
    let Some(blob) = blob else {
        return Ok(Children {
            start: vec![0; n + 1],
            children: Vec::new(),
        });
    };
    let data = decompress(blob)?;
    let mut r = Reader::new(&data);
    let counts: Vec<u32> = r.plain(n)?;
    let mut start = Vec::with_capacity(n + 1);
    start.push(0usize);
    for &c in &counts {
        start.push(start.last().expect("pushed") + c as usize);
    }
    let children = r.delta(start[n])?;
    r.end()?;
    Ok(Children { start, children })
}

/// The `data` blob of the chunk of points `first .. first + count`: one zstd frame of
/// their x, y and z (f64 bits, delta, one column each), then their first levels (u32,
/// plain: 0 for a point that is never a vertex, else first level + 1).
pub(crate) fn encode_points(p: &dyn PyramidSource, first: usize, count: usize) -> Vec<u8> {
    let mut out = Vec::with_capacity(count * 28);
    put_coords(&mut out, &p.points(first, count));
    let levels: Vec<u32> = (first as u32..(first + count) as u32)
        .map(|i| p.first_level(i).map_or(0, |l| l + 1))
        .collect();
    put_plain(&mut out, &levels);
    compress(&out)
}

/// Reads a chunk of `count` points: their coordinates and first levels.
pub(crate) fn decode_points(
    blob: &[u8],
    count: usize,
) -> Result<(Vec<Point3>, Vec<Option<u32>>), String> {
    let data = decompress(blob)?;
    let mut r = Reader::new(&data);
    let pts = read_coords(&mut r, count)?;
    let levels: Vec<u32> = r.plain(count)?;
    r.end()?;
    Ok((pts, levels.iter().map(|&l| l.checked_sub(1)).collect()))
}
