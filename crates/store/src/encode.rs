//! The encoded rows of a pyramid, in id order, for every backend's writer: the point
//! chunks and the triangle blocks (`block.rs` makes their blobs), encoded on the threads of
//! the current rayon pool a batch at a time and handed over in order.

use crate::block::{self, BlockSpan, CHUNK_POINTS};
use crate::StoreError;
use cdp_pyramid::PyramidSource;

/// Blocks (or chunks) encoded on all cores at a time, then handed over.
const BATCH_BLOCKS: usize = 256;

/// `f(i)` for `i` in `range`, in order, computed on the threads of the current rayon pool
/// (the global one: all cores, or `--threads`).
fn on_all_cores<T: Send>(
    range: std::ops::Range<usize>,
    f: &(impl Fn(usize) -> T + Sync),
) -> Vec<T> {
    use rayon::prelude::*;
    range.into_par_iter().map(f).collect()
}

/// One encoded triangle block.
pub(crate) struct EncodedBlock {
    pub span: BlockSpan,
    /// The exact xy box of its vertices, `[min_x, min_y, max_x, max_y]`.
    pub bbox: [f64; 4],
    pub mesh: Vec<u8>,
    pub children: Option<Vec<u8>>,
}

/// `put(first, count, data)` for each point chunk of [`CHUNK_POINTS`] consecutive ids, in
/// order.
pub(crate) fn point_chunks(
    p: &dyn PyramidSource,
    put: &mut dyn FnMut(usize, usize, Vec<u8>) -> Result<(), StoreError>,
) -> Result<(), StoreError> {
    let n = p.point_count();
    let chunks = n.div_ceil(CHUNK_POINTS);
    for batch in (0..chunks).step_by(BATCH_BLOCKS) {
        let range = batch..chunks.min(batch + BATCH_BLOCKS);
        let blobs = on_all_cores(range, &|c| {
            let first = c * CHUNK_POINTS;
            let count = CHUNK_POINTS.min(n - first);
            (first, count, block::encode_points(p, first, count))
        });
        for (first, count, data) in blobs {
            put(first, count, data)?;
        }
    }
    Ok(())
}

/// `put(block)` for each triangle block ([`block::spans`]), in order.
pub(crate) fn triangle_blocks(
    p: &dyn PyramidSource,
    put: &mut dyn FnMut(EncodedBlock) -> Result<(), StoreError>,
) -> Result<(), StoreError> {
    let spans = block::spans(p);
    let encode = |i: usize| {
        let span = spans[i];
        let mesh = block::mesh_of(p, span);
        EncodedBlock {
            span,
            bbox: mesh.bbox(),
            mesh: block::encode_mesh(&mesh),
            children: block::encode_children(
                span,
                p.links_of(span.first_id..span.first_id + span.count),
            ),
        }
    };
    for batch in (0..spans.len()).step_by(BATCH_BLOCKS) {
        for e in on_all_cores(batch..spans.len().min(batch + BATCH_BLOCKS), &encode) {
            put(e)?;
        }
    }
    Ok(())
}
