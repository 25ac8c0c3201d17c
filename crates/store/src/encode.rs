//! The encoded rows of a pyramid, in id order, for every backend's writer: the point
//! chunks and the triangle blocks (`block.rs` makes their blobs), encoded on the threads of
//! the global rayon pool a batch at a time and handed over in order, the next batch encoded
//! while the writer stores the last.

use crate::block::{self, BlockSpan, CHUNK_POINTS};
use crate::StoreError;
use cdp_pyramid::PyramidSource;

/// Triangle blocks (of at most [`block::BLOCK_TRIANGLES`]) encoded on all cores at a time,
/// then handed over.
const BATCH_BLOCKS: usize = 256;

/// Point chunks (of [`CHUNK_POINTS`]) encoded at a time per thread of the pool, then handed
/// over: a batch of chunks is a few frames a thread (the frames of a batch of 256 chunks,
/// 16.7M points, held three times over — the batch stored, the one sent, the one encoded —
/// made the write's peak grow with the points).
const BATCH_CHUNKS_PER_THREAD: usize = 4;

/// `put(f(i))` for `i` in `0..count`, in order: `f` computed on the threads of the global
/// rayon pool (all cores, or `--threads`) `batch` at a time by a thread of its own, one
/// batch ahead of `put` on this thread (so that the writer's own work and the encoding
/// overlap). Stops at `put`'s first error.
fn in_order<T: Send>(
    count: usize,
    batch: usize,
    f: &(impl Fn(usize) -> T + Sync),
    put: &mut dyn FnMut(T) -> Result<(), StoreError>,
) -> Result<(), StoreError> {
    use rayon::prelude::*;
    std::thread::scope(|s| {
        let (batches, encoded) = std::sync::mpsc::sync_channel::<Vec<T>>(1);
        s.spawn(move || {
            for first in (0..count).step_by(batch) {
                let batch = (first..count.min(first + batch))
                    .into_par_iter()
                    .map(f)
                    .collect();
                // The writer stopped (an error): so does the encoding.
                if batches.send(batch).is_err() {
                    break;
                }
            }
        });
        for batch in encoded {
            for item in batch {
                put(item)?;
            }
        }
        Ok(())
    })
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
    in_order(
        n.div_ceil(CHUNK_POINTS),
        BATCH_CHUNKS_PER_THREAD * rayon::current_num_threads(),
        &|c| {
            let first = c * CHUNK_POINTS;
            let count = CHUNK_POINTS.min(n - first);
            (first, count, block::encode_points(p, first, count))
        },
        &mut |(first, count, data)| put(first, count, data),
    )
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
    in_order(spans.len(), BATCH_BLOCKS, &encode, put)
}
