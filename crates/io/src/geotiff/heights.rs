//! The heights of a float32 GeoTIFF's cells read on demand ([`GeoTiffHeights`]), for a
//! build that keeps only a bounded cache of them in memory instead of 4 bytes a cell.

use std::cell::RefCell;
use std::fmt;
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, OnceLock};

use cdp_pyramid::HeightReader;

use super::chunks::{Chunk, NonFinite, Rect};
use super::{unsupported, GeoTiffGrid, SampleType};
use crate::{invalid, ReadError};

/// A number for every [`GeoTiffHeights`], for the per-thread memo of the last chunk read.
static NEXT_ID: AtomicU64 = AtomicU64::new(0);

thread_local! {
    /// The last chunk this thread read heights from: (reader, chunk index, chunk). Runs of
    /// consecutive cells mostly stay in one chunk; they then skip the shared cache.
    static LAST: RefCell<Option<(u64, u32, Arc<Chunk>)>> = const { RefCell::new(None) };
}

/// The heights of a single-band float32 GeoTIFF without a no-data value, cell `row * cols +
/// col` read on demand through the chunk cache of a [`GeoTiffGrid`] (bounded by bytes) and a
/// per-thread memo of the last chunk read: the heights of a tiled build's grid, 4 bytes a
/// cell not held. Every height was checked to be finite when it was opened
/// ([`GeoTiffHeights::open`]); a read that fails later (the file gone or changed) gives
/// NaN heights and keeps its error ([`HeightReader::failure`]).
pub struct GeoTiffHeights {
    grid: GeoTiffGrid,
    id: u64,
    failure: OnceLock<String>,
}

impl fmt::Debug for GeoTiffHeights {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("GeoTiffHeights")
            .field("grid", &self.grid)
            .finish_non_exhaustive()
    }
}

impl GeoTiffHeights {
    /// Opens `path`, a float32 GeoTIFF without a GDAL_NODATA tag, with a cache of at most
    /// `cache_bytes` bytes of decoded chunks, and checks every height finite: one pass over
    /// the chunks, a chunk row at a time (`progress(done, total)` in cells).
    ///
    /// # Errors
    /// Those of [`GeoTiffGrid::open`]; another sample type or a no-data value
    /// ([`ReadError::Unsupported`]); the first NaN or infinite height in row order, as
    /// [`crate::read_points`] reports it; each naming the file.
    pub fn open(
        path: &Path,
        cache_bytes: u64,
        progress: &mut dyn FnMut(u64, u64),
    ) -> Result<GeoTiffHeights, ReadError> {
        let grid = GeoTiffGrid::open_with_cache(path, cache_bytes)?;
        if grid.sample_type != SampleType::F32 || grid.nodata.is_some() {
            return Err(unsupported(
                path,
                "raster for heights read on demand",
                format!(
                    "{}{}; float32 without no-data is read so",
                    grid.sample_type,
                    if grid.nodata.is_some() {
                        " with a no-data value"
                    } else {
                        ""
                    }
                ),
            ));
        }
        let (cols, rows) = (grid.layout.cols, grid.layout.rows);
        let total = cols as u64 * rows as u64;
        progress(0, total);
        let chunks = &grid.chunks;
        let across = cols.div_ceil(chunks.chunk_cols) as u32;
        let mut out = Vec::new();
        for first in (0..chunks.count()).step_by(across as usize) {
            let mut bad = None;
            for index in first..first + across {
                let chunk = chunks.decode(index)?;
                let r: Rect = chunks.rect(index);
                out.clear();
                out.resize(r.cols * r.rows, f64::NAN);
                chunks.copy(index, &chunk, r, &mut out, &mut bad)?;
            }
            if let Some(b) = bad {
                return Err(NonFinite::error(b, path));
            }
            let r = chunks.rect(first);
            progress((r.row + r.rows) as u64 * cols as u64, total);
        }
        Ok(GeoTiffHeights {
            grid,
            id: NEXT_ID.fetch_add(1, Ordering::Relaxed),
            failure: OnceLock::new(),
        })
    }

    /// The grid.
    pub fn grid(&self) -> &GeoTiffGrid {
        &self.grid
    }

    /// `f(chunk)` of chunk `index`, from this thread's memo or the grid's cache (decoded if
    /// in neither).
    fn with_chunk<T>(&self, index: u32, f: impl FnOnce(&Chunk) -> T) -> Result<T, ReadError> {
        LAST.with(|last| {
            let mut last = last.borrow_mut();
            if let Some((id, i, c)) = &*last {
                if *id == self.id && *i == index {
                    return Ok(f(c));
                }
            }
            let c = self.grid.chunks.get(index)?;
            let t = f(&c);
            *last = Some((self.id, index, c));
            Ok(t)
        })
    }
}

impl HeightReader for GeoTiffHeights {
    fn len(&self) -> usize {
        self.grid.layout.cols * self.grid.layout.rows
    }

    fn read(&self, first: usize, out: &mut [f64]) {
        let cols = self.grid.layout.cols;
        let chunks = &self.grid.chunks;
        let mut done = 0;
        while done < out.len() {
            let cell = first + done;
            let (col, row) = (cell % cols, cell / cols);
            let index = chunks.index_at(col, row);
            let r = chunks.rect(index);
            let n = (r.col + r.cols - col).min(out.len() - done);
            let dst = &mut out[done..done + n];
            let copied = self.with_chunk(index, |c| {
                let from = (row - r.row) * c.cols + col - r.col;
                let src = c.f32s()?.get(from..from + n)?;
                for (d, &s) in dst.iter_mut().zip(src) {
                    *d = s as f64;
                }
                Some(())
            });
            let failed = match copied {
                Ok(Some(())) => None,
                Ok(None) => Some(invalid(
                    self.grid.path(),
                    None,
                    format!("chunk {index} no longer decodes as the float32 cells it had"),
                )),
                Err(e) => Some(e),
            };
            if let Some(e) = failed {
                self.failure
                    .get_or_init(|| format!("reading the heights again during the build: {e}"));
                dst.fill(f64::NAN);
            }
            done += n;
        }
    }

    fn failure(&self) -> Option<String> {
        self.failure.get().cloned()
    }
}
