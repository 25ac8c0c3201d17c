//! The strips or tiles of a GeoTIFF, decoded one at a time: the decoders (one per thread
//! that decodes at once), the bounded cache of decoded chunks, and the copy of a chunk's
//! cells into a window of heights.

use std::fs::File;
use std::io::BufReader;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use quick_cache::sync::Cache;
use quick_cache::{OptionsBuilder, Weighter};
use tiff::decoder::{Decoder, DecodingResult, Limits};

use crate::{invalid, io_err, Location, ReadError};

pub(crate) type TiffDecoder = Decoder<BufReader<File>>;

/// What a cache entry costs beyond its samples: the key, the `Arc`, the policy's links.
const ENTRY_OVERHEAD: u64 = 128;

pub(crate) fn tiff_err(path: &Path) -> impl Fn(tiff::TiffError) -> ReadError + '_ {
    move |source| ReadError::Tiff {
        path: path.to_path_buf(),
        source,
    }
}

/// A decoder of `path` at its first image, with the limits of the readers: a chunk (or, in
/// a file of one strip, the image) of up to 16 GiB decoded, 1 GiB compressed.
pub(crate) fn open_decoder(path: &Path) -> Result<TiffDecoder, ReadError> {
    let file = File::open(path).map_err(|e| io_err(path, e))?;
    let mut limits = Limits::unlimited();
    limits.decoding_buffer_size = 16 << 30;
    limits.intermediate_buffer_size = 1 << 30;
    limits.ifd_value_size = 256 << 20;
    Ok(Decoder::new(BufReader::new(file))
        .map_err(tiff_err(path))?
        .with_limits(limits))
}

/// One decoded strip or tile: its cells row by row, `cols` a row.
pub(crate) struct Chunk {
    samples: DecodingResult,
    pub(crate) cols: usize,
    bytes: u64,
}

impl Chunk {
    /// The samples of a float32 chunk, row by row.
    pub(crate) fn f32s(&self) -> Option<&[f32]> {
        match &self.samples {
            DecodingResult::F32(v) => Some(v),
            _ => None,
        }
    }
}

#[derive(Clone)]
struct Weigh;

impl Weighter<u32, Arc<Chunk>> for Weigh {
    fn weight(&self, _: &u32, c: &Arc<Chunk>) -> u64 {
        c.bytes + ENTRY_OVERHEAD
    }
}

/// A cell rectangle: first column and row, width and height.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Rect {
    pub col: usize,
    pub row: usize,
    pub cols: usize,
    pub rows: usize,
}

/// The first height (in row order) of a window that is NaN or infinite and not no-data.
#[derive(Clone, Copy)]
pub(crate) struct NonFinite {
    col: usize,
    row: usize,
    value: f64,
}

impl NonFinite {
    fn keep_first(slot: &mut Option<NonFinite>, new: NonFinite) {
        if slot.is_none_or(|old| (new.row, new.col) < (old.row, old.col)) {
            *slot = Some(new);
        }
    }

    pub(crate) fn error(self, path: &Path) -> ReadError {
        ReadError::NonFinite {
            path: path.to_path_buf(),
            location: Location::Pixel {
                col: self.col as u64,
                row: self.row as u64,
            },
            what: "height",
            value: self.value,
        }
    }
}

/// The chunks of one image: their layout, the decoders, the cache.
pub(crate) struct Chunks {
    path: PathBuf,
    /// The image's size in cells.
    width: usize,
    height: usize,
    /// A full chunk's size in cells (a strip: the image's width, its rows; never more rows
    /// than the image).
    pub chunk_cols: usize,
    pub chunk_rows: usize,
    /// Chunks per chunk row.
    across: usize,
    /// The no-data value (GDAL_NODATA).
    nodata: Option<f64>,
    /// Decoders not in use; a thread that finds none opens another.
    idle: Mutex<Vec<TiffDecoder>>,
    /// `None` with a budget of 0 bytes.
    cache: Option<Cache<u32, Arc<Chunk>, Weigh>>,
    decoded: AtomicU64,
}

impl Chunks {
    /// The chunks of the `width` x `height` image `dec` is at (checked to be one band of a
    /// sample type we read), with a cache of `cache_bytes` bytes of decoded chunks.
    pub(crate) fn new(
        path: &Path,
        dec: TiffDecoder,
        (width, height): (usize, usize),
        nodata: Option<f64>,
        cache_bytes: u64,
    ) -> Result<Chunks, ReadError> {
        let (cw, ch) = dec.chunk_dimensions();
        let chunk_cols = (cw as usize).min(width.max(1));
        let chunk_rows = (ch as usize).min(height.max(1));
        if chunk_cols == 0 || chunk_rows == 0 {
            return Err(invalid(path, None, format!("chunks of {cw} x {ch} cells")));
        }
        let cache = (cache_bytes > 0).then(|| {
            let chunk_bytes = (chunk_cols * chunk_rows * 8) as u64;
            let options = OptionsBuilder::new()
                .estimated_items_capacity(((cache_bytes / chunk_bytes.max(1)) as usize).max(4))
                .weight_capacity(cache_bytes)
                // One shard: the budget is not split, so a chunk of up to the whole budget
                // is kept.
                .shards(1)
                .build()
                .expect("complete options");
            Cache::with_options(options, Weigh, Default::default(), Default::default())
        });
        Ok(Chunks {
            path: path.to_path_buf(),
            width,
            height,
            chunk_cols,
            chunk_rows,
            across: width.div_ceil(chunk_cols),
            nodata,
            idle: Mutex::new(vec![dec]),
            cache,
            decoded: AtomicU64::new(0),
        })
    }

    /// How many chunks have been decoded so far.
    pub(crate) fn decoded(&self) -> u64 {
        self.decoded.load(Ordering::Relaxed)
    }

    /// The indices of the chunks that meet `w`, by chunk row, west to east.
    pub(crate) fn meeting(&self, w: Rect) -> impl Iterator<Item = u32> + '_ {
        let (c0, c1) = (
            w.col / self.chunk_cols,
            (w.col + w.cols - 1) / self.chunk_cols,
        );
        let (r0, r1) = (
            w.row / self.chunk_rows,
            (w.row + w.rows - 1) / self.chunk_rows,
        );
        (r0..=r1).flat_map(move |r| (c0..=c1).map(move |c| (r * self.across + c) as u32))
    }

    /// The chunk that holds cell (`col`, `row`).
    pub(crate) fn index_at(&self, col: usize, row: usize) -> u32 {
        ((row / self.chunk_rows) * self.across + col / self.chunk_cols) as u32
    }

    /// The number of chunks.
    pub(crate) fn count(&self) -> u32 {
        (self.height.div_ceil(self.chunk_rows) * self.across) as u32
    }

    /// The cells of chunk `index`.
    pub(crate) fn rect(&self, index: u32) -> Rect {
        let (r, c) = (index as usize / self.across, index as usize % self.across);
        let (col, row) = (c * self.chunk_cols, r * self.chunk_rows);
        Rect {
            col,
            row,
            cols: self.chunk_cols.min(self.width - col),
            rows: self.chunk_rows.min(self.height - row),
        }
    }

    /// Chunk `index`, from the cache or decoded (and kept there).
    pub(crate) fn get(&self, index: u32) -> Result<Arc<Chunk>, ReadError> {
        match &self.cache {
            Some(cache) => cache.get_or_insert_with(&index, || self.decode(index)),
            None => self.decode(index),
        }
    }

    /// Decodes chunk `index`, not looking at the cache.
    pub(crate) fn decode(&self, index: u32) -> Result<Arc<Chunk>, ReadError> {
        let idle = self.idle.lock().unwrap_or_else(|e| e.into_inner()).pop();
        let mut dec = match idle {
            Some(d) => d,
            None => open_decoder(&self.path)?,
        };
        let mut samples = dec.read_chunk(index).map_err(tiff_err(&self.path))?;
        // The decoder is put back only after a chunk it decoded whole.
        self.idle
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .push(dec);
        self.decoded.fetch_add(1, Ordering::Relaxed);
        let r = self.rect(index);
        let len = sample_count(&samples);
        if len < r.cols * r.rows {
            return Err(invalid(
                &self.path,
                None,
                format!(
                    "decoded {len} samples for the {} x {} cells of chunk {index}",
                    r.cols, r.rows
                ),
            ));
        }
        let bytes = samples.as_buffer(0).byte_len() as u64;
        Ok(Arc::new(Chunk {
            samples,
            cols: r.cols,
            bytes,
        }))
    }

    /// Copies the cells of chunk `index` that are in `w` into `out` (the heights of `w`, row
    /// by row): as `f64`, no-data cells as NaN; the first NaN or infinite height that is not
    /// no-data goes to `bad`.
    pub(crate) fn copy(
        &self,
        index: u32,
        chunk: &Chunk,
        w: Rect,
        out: &mut [f64],
        bad: &mut Option<NonFinite>,
    ) -> Result<(), ReadError> {
        let r = self.rect(index);
        let c0 = r.col.max(w.col);
        let c1 = (r.col + r.cols).min(w.col + w.cols);
        let r0 = r.row.max(w.row);
        let r1 = (r.row + r.rows).min(w.row + w.rows);
        if c0 >= c1 || r0 >= r1 {
            return Ok(());
        }
        let place = Place {
            chunk: r,
            stride: chunk.cols,
            cols: c0..c1,
            rows: r0..r1,
            window: w,
        };
        let nd = self.nodata;
        match &chunk.samples {
            DecodingResult::F32(v) => {
                let n = nd.map(|n| n as f32);
                let is_nodata = |z: f32| n.is_some_and(|n| z == n || (n.is_nan() && z.is_nan()));
                place.copy(v, f64::from, is_nodata, out, bad);
            }
            DecodingResult::F64(v) => {
                let is_nodata = |z: f64| nd.is_some_and(|n| z == n || (n.is_nan() && z.is_nan()));
                place.copy(v, |z| z, is_nodata, out, bad);
            }
            DecodingResult::U8(v) => place.copy(v, f64::from, |z| nd == Some(z.into()), out, bad),
            DecodingResult::I8(v) => place.copy(v, f64::from, |z| nd == Some(z.into()), out, bad),
            DecodingResult::U16(v) => place.copy(v, f64::from, |z| nd == Some(z.into()), out, bad),
            DecodingResult::I16(v) => place.copy(v, f64::from, |z| nd == Some(z.into()), out, bad),
            DecodingResult::U32(v) => place.copy(v, f64::from, |z| nd == Some(z.into()), out, bad),
            DecodingResult::I32(v) => place.copy(v, f64::from, |z| nd == Some(z.into()), out, bad),
            other => {
                return Err(crate::geotiff::unsupported(
                    &self.path,
                    "TIFF sample format",
                    format!("decoded as {}", result_name(other)),
                ))
            }
        }
        Ok(())
    }
}

/// Where the cells of one chunk go in a window.
struct Place {
    chunk: Rect,
    /// The chunk's row length in samples.
    stride: usize,
    /// The cells copied, image columns and rows.
    cols: std::ops::Range<usize>,
    rows: std::ops::Range<usize>,
    window: Rect,
}

impl Place {
    fn copy<T: Copy>(
        &self,
        samples: &[T],
        to_f64: impl Fn(T) -> f64,
        is_nodata: impl Fn(T) -> bool,
        out: &mut [f64],
        bad: &mut Option<NonFinite>,
    ) {
        let w = self.window;
        for row in self.rows.clone() {
            let from = (row - self.chunk.row) * self.stride;
            let src = &samples[from + self.cols.start - self.chunk.col..][..self.cols.len()];
            let to = (row - w.row) * w.cols + self.cols.start - w.col;
            let dst = &mut out[to..to + self.cols.len()];
            for (k, (d, &s)) in dst.iter_mut().zip(src).enumerate() {
                if is_nodata(s) {
                    *d = f64::NAN;
                    continue;
                }
                let z = to_f64(s);
                if !z.is_finite() {
                    let col = self.cols.start + k;
                    NonFinite::keep_first(bad, NonFinite { col, row, value: z });
                }
                *d = z;
            }
        }
    }
}

fn sample_count(r: &DecodingResult) -> usize {
    match r {
        DecodingResult::U8(v) => v.len(),
        DecodingResult::U16(v) => v.len(),
        DecodingResult::U32(v) => v.len(),
        DecodingResult::U64(v) => v.len(),
        DecodingResult::F16(v) => v.len(),
        DecodingResult::F32(v) => v.len(),
        DecodingResult::F64(v) => v.len(),
        DecodingResult::I8(v) => v.len(),
        DecodingResult::I16(v) => v.len(),
        DecodingResult::I32(v) => v.len(),
        DecodingResult::I64(v) => v.len(),
    }
}

fn result_name(r: &DecodingResult) -> &'static str {
    match r {
        DecodingResult::U8(_) => "uint8",
        DecodingResult::U16(_) => "uint16",
        DecodingResult::U32(_) => "uint32",
        DecodingResult::U64(_) => "uint64",
        DecodingResult::F16(_) => "float16",
        DecodingResult::F32(_) => "float32",
        DecodingResult::F64(_) => "float64",
        DecodingResult::I8(_) => "int8",
        DecodingResult::I16(_) => "int16",
        DecodingResult::I32(_) => "int32",
        DecodingResult::I64(_) => "int64",
    }
}
