//! Single-band GeoTIFF with the pure-Rust `tiff` decoder: the header (layout, CRS, no-data
//! value, sample type) and the heights of any window of cells, decoding only the strips or
//! tiles that meet it ([`GeoTiffGrid`]); the whole-file reader goes through the same chunks,
//! a chunk row at a time.

mod chunks;
mod heights;

use std::fmt;
use std::path::{Path, PathBuf};

use tiff::decoder::ChunkType;
use tiff::tags::Tag;

use crate::cells::CellPoints;
use crate::{invalid, GridLayout, Location, Raw, ReadError};
use chunks::{open_decoder, tiff_err, Chunks, Rect, TiffDecoder};
pub use heights::GeoTiffHeights;

const RASTER_TYPE_KEY: u16 = 1025;
const GEOGRAPHIC_TYPE_KEY: u16 = 2048;
const PROJECTED_CS_TYPE_KEY: u16 = 3072;

/// Per-column x and per-row y of an unrotated grid (`geotransform[2] == geotransform[4] == 0`),
/// and whether all cell points are distinct (both strictly monotone).
pub(crate) fn grid_coords(grid: &GridLayout) -> (Vec<f64>, Vec<f64>, bool) {
    let o = if grid.pixel_is_point { 0.0 } else { 0.5 };
    let g = &grid.geotransform;
    let xs: Vec<f64> = (0..grid.cols)
        .map(|c| g[0] + (c as f64 + o) * g[1])
        .collect();
    let ys: Vec<f64> = (0..grid.rows)
        .map(|r| g[3] + (r as f64 + o) * g[5])
        .collect();
    let distinct = strictly_monotone(&xs) && strictly_monotone(&ys);
    (xs, ys, distinct)
}

fn strictly_monotone(v: &[f64]) -> bool {
    v.windows(2).all(|w| w[0] < w[1]) || v.windows(2).all(|w| w[0] > w[1])
}

pub(crate) fn unsupported(path: &Path, what: &'static str, found: String) -> ReadError {
    ReadError::Unsupported {
        path: path.to_path_buf(),
        what,
        found,
    }
}

fn compression_name(c: u16) -> Option<&'static str> {
    Some(match c {
        1 => "none",
        2 => "CCITT RLE",
        3 => "CCITT fax 3",
        4 => "CCITT fax 4",
        5 => "LZW",
        6 | 7 => "JPEG",
        8 | 32946 => "Deflate",
        32773 => "PackBits",
        34712 => "JPEG 2000",
        34887 => "LERC",
        34925 => "LZMA",
        50000 => "ZSTD",
        50001 => "WebP",
        _ => return None,
    })
}

fn sample_format_name(format: u16, bits: u16) -> String {
    let kind = match format {
        1 => "unsigned integer",
        2 => "signed integer",
        3 => "floating point",
        4 => "untyped",
        5 => "complex signed integer",
        6 => "complex floating point",
        _ => "unknown",
    };
    format!("{bits}-bit {kind} (SampleFormat {format})")
}

/// The GeoTIFF geo keys we use.
#[derive(Default)]
struct GeoKeys {
    raster_type: Option<u16>,
    epsg: Option<u16>,
}

fn parse_geo_keys(dir: &[u16]) -> GeoKeys {
    let mut keys = GeoKeys::default();
    let mut projected = None;
    let mut geographic = None;
    let n = dir.get(3).copied().unwrap_or(0) as usize;
    for k in 0..n {
        let Some(e) = dir.get(4 + 4 * k..8 + 4 * k) else {
            break;
        };
        // Only short values stored in the directory itself (location 0).
        if e[1] != 0 {
            continue;
        }
        match e[0] {
            RASTER_TYPE_KEY => keys.raster_type = Some(e[3]),
            PROJECTED_CS_TYPE_KEY => projected = Some(e[3]),
            GEOGRAPHIC_TYPE_KEY => geographic = Some(e[3]),
            _ => {}
        }
    }
    // 0 = undefined, 32767 = user-defined, >= 32768 private: no EPSG code.
    let code = |v: Option<u16>| v.filter(|&c| (1..32767).contains(&c));
    keys.epsg = code(projected).or(code(geographic));
    keys
}

/// The sample type of a GeoTIFF's band (those we read).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum SampleType {
    /// 8-bit unsigned integer.
    U8,
    /// 8-bit signed integer.
    I8,
    /// 16-bit unsigned integer.
    U16,
    /// 16-bit signed integer.
    I16,
    /// 32-bit unsigned integer.
    U32,
    /// 32-bit signed integer.
    I32,
    /// 32-bit float.
    F32,
    /// 64-bit float.
    F64,
}

impl SampleType {
    /// The type of TIFF SampleFormat `format` with `bits` bits a sample, if we read it.
    fn of(format: u16, bits: u16) -> Option<SampleType> {
        Some(match (format, bits) {
            (1, 8) => SampleType::U8,
            (1, 16) => SampleType::U16,
            (1, 32) => SampleType::U32,
            (2, 8) => SampleType::I8,
            (2, 16) => SampleType::I16,
            (2, 32) => SampleType::I32,
            (3, 32) => SampleType::F32,
            (3, 64) => SampleType::F64,
            _ => return None,
        })
    }

    /// Bytes a sample.
    pub fn bytes(self) -> usize {
        match self {
            SampleType::U8 | SampleType::I8 => 1,
            SampleType::U16 | SampleType::I16 => 2,
            SampleType::U32 | SampleType::I32 | SampleType::F32 => 4,
            SampleType::F64 => 8,
        }
    }

    /// The name (`"float32"`, `"int16"`, ...).
    pub fn name(self) -> &'static str {
        match self {
            SampleType::U8 => "uint8",
            SampleType::I8 => "int8",
            SampleType::U16 => "uint16",
            SampleType::I16 => "int16",
            SampleType::U32 => "uint32",
            SampleType::I32 => "int32",
            SampleType::F32 => "float32",
            SampleType::F64 => "float64",
        }
    }
}

impl fmt::Display for SampleType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A single-band GeoTIFF opened for reading window by window: its header, and the heights
/// of any rectangle of cells ([`GeoTiffGrid::read_window`]), for which only the strips or
/// tiles that meet the rectangle are decoded. Decoded chunks are kept in a cache bounded by
/// bytes (`quick_cache`), so neighbouring windows do not decode them again.
///
/// `Send + Sync`: windows can be read from several threads at once (each thread that
/// decodes while another does gets a decoder of its own; two threads wanting the same chunk
/// decode it once).
pub struct GeoTiffGrid {
    path: PathBuf,
    layout: GridLayout,
    crs: Option<String>,
    nodata: Option<f64>,
    sample_type: SampleType,
    tiled: bool,
    chunks: Chunks,
}

impl fmt::Debug for GeoTiffGrid {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("GeoTiffGrid")
            .field("path", &self.path)
            .field("layout", &self.layout)
            .field("crs", &self.crs)
            .field("nodata", &self.nodata)
            .field("sample_type", &self.sample_type)
            .field("chunk_size", &self.chunk_size())
            .finish_non_exhaustive()
    }
}

impl GeoTiffGrid {
    /// The cache bound of [`GeoTiffGrid::open`]: 64 MiB of decoded chunks.
    pub const DEFAULT_CACHE_BYTES: u64 = 64 << 20;

    /// Opens `path` and reads its header, with a cache of
    /// [`GeoTiffGrid::DEFAULT_CACHE_BYTES`]. The errors of [`crate::read_points`] on a bad
    /// header (unsupported layout, sample format or compression, no or bad georeferencing, a
    /// bad GDAL_NODATA tag), each naming the file.
    pub fn open(path: &Path) -> Result<GeoTiffGrid, ReadError> {
        GeoTiffGrid::open_with_cache(path, GeoTiffGrid::DEFAULT_CACHE_BYTES)
    }

    /// [`GeoTiffGrid::open`] with a cache of at most `cache_bytes` bytes of decoded chunks
    /// (0: none; every window decodes the chunks it meets; a chunk larger than the bound is
    /// decoded for every window that meets it).
    pub fn open_with_cache(path: &Path, cache_bytes: u64) -> Result<GeoTiffGrid, ReadError> {
        let mut dec = open_decoder(path)?;
        let (width, height) = dec.dimensions().map_err(tiff_err(path))?;
        let sample_type = sample_type(path, &mut dec)?;
        let geotransform = georeferencing(path, &mut dec)?;
        let keys = match dec
            .find_tag_unsigned_vec::<u16>(Tag::GeoKeyDirectoryTag)
            .map_err(tiff_err(path))?
        {
            Some(dir) => parse_geo_keys(&dir),
            None => GeoKeys::default(),
        };
        let pixel_is_point = keys.raster_type == Some(2);
        let crs = keys.epsg.map(|c| format!("EPSG:{c}"));
        let nodata = nodata_tag(path, &mut dec)?;
        let layout = GridLayout {
            cols: width as usize,
            rows: height as usize,
            geotransform,
            pixel_is_point,
            origin: [0, 0],
        };
        let tiled = dec.get_chunk_type() == ChunkType::Tile;
        let size = (layout.cols, layout.rows);
        Ok(GeoTiffGrid {
            path: path.to_path_buf(),
            layout,
            crs,
            nodata,
            sample_type,
            tiled,
            chunks: Chunks::new(path, dec, size, nodata, cache_bytes)?,
        })
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The grid: size, geotransform, pixel-is-point.
    pub fn layout(&self) -> &GridLayout {
        &self.layout
    }

    /// The CRS, `"EPSG:NNNN"`, if the geo keys name one.
    pub fn crs(&self) -> Option<&str> {
        self.crs.as_deref()
    }

    /// The no-data value (the GDAL_NODATA tag), if any.
    pub fn nodata(&self) -> Option<f64> {
        self.nodata
    }

    /// The band's sample type.
    pub fn sample_type(&self) -> SampleType {
        self.sample_type
    }

    /// Whether the image is stored in tiles (otherwise in strips).
    pub fn is_tiled(&self) -> bool {
        self.tiled
    }

    /// The size of a full strip or tile in cells, `(cols, rows)` (a strip is the image's
    /// width): windows aligned to it decode each chunk once.
    pub fn chunk_size(&self) -> (usize, usize) {
        (self.chunks.chunk_cols, self.chunks.chunk_rows)
    }

    /// How many strips or tiles this grid has decoded so far (cache misses).
    pub fn chunks_decoded(&self) -> u64 {
        self.chunks.decoded()
    }

    /// The heights of the `cols` x `rows` cells from column `col`, row `row` (row 0 the
    /// file's first), row by row: each as the whole-file reader gives it (the sample as
    /// `f64`, exactly), a no-data cell as NaN.
    ///
    /// # Errors
    /// A window outside the grid; a NaN or infinite height that is not no-data (naming the
    /// first such cell in row order, as the whole-file reader does); the decoder's errors;
    /// each naming the file.
    pub fn read_window(
        &self,
        col: usize,
        row: usize,
        cols: usize,
        rows: usize,
    ) -> Result<Vec<f64>, ReadError> {
        let mut out = vec![f64::NAN; cols * rows];
        self.read_window_into(col, row, cols, rows, &mut out)?;
        Ok(out)
    }

    /// [`GeoTiffGrid::read_window`] into `out` (`cols * rows` values).
    pub fn read_window_into(
        &self,
        col: usize,
        row: usize,
        cols: usize,
        rows: usize,
        out: &mut [f64],
    ) -> Result<(), ReadError> {
        let w = self.window(col, row, cols, rows, out.len())?;
        if cols == 0 || rows == 0 {
            return Ok(());
        }
        let mut bad = None;
        for index in self.chunks.meeting(w) {
            let chunk = self.chunks.get(index)?;
            self.chunks.copy(index, &chunk, w, out, &mut bad)?;
        }
        match bad {
            Some(b) => Err(b.error(&self.path)),
            None => Ok(()),
        }
    }

    /// The window, checked to be inside the grid and to fit `len` values.
    fn window(
        &self,
        col: usize,
        row: usize,
        cols: usize,
        rows: usize,
        len: usize,
    ) -> Result<Rect, ReadError> {
        let inside = col.checked_add(cols).is_some_and(|c| c <= self.layout.cols)
            && row.checked_add(rows).is_some_and(|r| r <= self.layout.rows);
        if !inside || len != cols * rows {
            return Err(invalid(
                &self.path,
                None,
                format!(
                    "window of {cols} x {rows} cells from (col {col}, row {row}) into {len} values: not inside the {} x {} grid",
                    self.layout.cols, self.layout.rows
                ),
            ));
        }
        Ok(Rect {
            col,
            row,
            cols,
            rows,
        })
    }
}

/// The sample type of a single-band image with a compression we decode.
fn sample_type(path: &Path, dec: &mut TiffDecoder) -> Result<SampleType, ReadError> {
    let te = tiff_err(path);
    let samples = dec
        .find_tag_unsigned::<u16>(Tag::SamplesPerPixel)
        .map_err(&te)?
        .unwrap_or(1);
    if samples != 1 {
        return Err(unsupported(
            path,
            "TIFF layout",
            format!("{samples} samples (bands) per pixel; only single-band rasters are read"),
        ));
    }
    let bits = dec
        .find_tag_unsigned_vec::<u16>(Tag::BitsPerSample)
        .map_err(&te)?
        .and_then(|v| v.first().copied())
        .unwrap_or(1);
    let format = dec
        .find_tag_unsigned_vec::<u16>(Tag::SampleFormat)
        .map_err(&te)?
        .and_then(|v| v.first().copied())
        .unwrap_or(1);
    let Some(sample_type) = SampleType::of(format, bits) else {
        return Err(unsupported(
            path,
            "TIFF sample format",
            format!(
                "{}; supported are float32, float64, int8, uint8, int16, uint16, int32 and uint32",
                sample_format_name(format, bits)
            ),
        ));
    };
    let compression = dec
        .find_tag_unsigned::<u16>(Tag::Compression)
        .map_err(&te)?
        .unwrap_or(1);
    if !matches!(compression, 1 | 5 | 8 | 32946 | 32773) {
        return Err(unsupported(
            path,
            "TIFF compression",
            format!(
                "{} ({compression}); supported are none, LZW, Deflate and PackBits",
                compression_name(compression).unwrap_or("unknown")
            ),
        ));
    }
    Ok(sample_type)
}

/// The geotransform of the ModelTransformation tag or of ModelPixelScale + ModelTiepoint.
fn georeferencing(path: &Path, dec: &mut TiffDecoder) -> Result<[f64; 6], ReadError> {
    let te = tiff_err(path);
    let f64s = |dec: &mut TiffDecoder, tag| -> Result<Option<Vec<f64>>, ReadError> {
        match dec.find_tag(tag).map_err(&te)? {
            None => Ok(None),
            Some(v) => v.into_f64_vec().map(Some).map_err(&te),
        }
    };
    let scale = f64s(dec, Tag::ModelPixelScaleTag)?;
    let tiepoints = f64s(dec, Tag::ModelTiepointTag)?;
    let transform = f64s(dec, Tag::ModelTransformationTag)?;
    let geotransform = match (&transform, &scale, &tiepoints) {
        (Some(m), _, _) => {
            if m.len() < 16 {
                return Err(invalid(
                    path,
                    None,
                    format!("ModelTransformation tag has {} values, not 16", m.len()),
                ));
            }
            [m[3], m[0], m[1], m[7], m[4], m[5]]
        }
        (None, Some(s), Some(t)) => {
            if s.len() < 2 || t.len() < 6 {
                return Err(invalid(
                    path,
                    None,
                    format!(
                        "ModelPixelScale ({} values) or ModelTiepoint ({} values) too short",
                        s.len(),
                        t.len()
                    ),
                ));
            }
            if !(s[0] != 0.0 && s[1] != 0.0) {
                return Err(invalid(
                    path,
                    None,
                    format!("ModelPixelScale ({}, {}) has a zero scale", s[0], s[1]),
                ));
            }
            // As GDAL: origin = tiepoint model point - tiepoint raster point * scale.
            [t[3] - t[0] * s[0], s[0], 0.0, t[4] - t[1] * -s[1], 0.0, -s[1]]
        }
        (None, None, Some(t)) if t.len() >= 6 => {
            return Err(unsupported(
                path,
                "TIFF georeferencing",
                format!(
                    "{} ground control points (ModelTiepoint without ModelPixelScale); need ModelPixelScale + ModelTiepoint or ModelTransformation",
                    t.len() / 6
                ),
            ))
        }
        _ => {
            return Err(invalid(
                path,
                None,
                "no georeferencing: the TIFF has neither ModelPixelScale + ModelTiepoint nor ModelTransformation tags",
            ))
        }
    };
    if let Some(k) = geotransform.iter().position(|v| !v.is_finite()) {
        return Err(invalid(
            path,
            None,
            format!("geotransform term {k} is {}", geotransform[k]),
        ));
    }
    Ok(geotransform)
}

/// The GDAL_NODATA tag's value, if any.
fn nodata_tag(path: &Path, dec: &mut TiffDecoder) -> Result<Option<f64>, ReadError> {
    let te = tiff_err(path);
    Ok(match dec.find_tag(Tag::GdalNodata).map_err(&te)? {
        None => None,
        Some(v) => {
            let s = v.into_string().map_err(&te)?;
            let t = s.trim_matches(|c: char| c == '\0' || c.is_whitespace());
            if t.is_empty() {
                None
            } else {
                Some(t.parse::<f64>().map_err(|_| {
                    invalid(
                        path,
                        None,
                        format!("GDAL_NODATA tag value {t:?} is not a number"),
                    )
                })?)
            }
        }
    })
}

/// Whether `grid` is read as [`GeoTiffHeights`] by [`crate::read_grid_heights`]: float32,
/// no no-data value, at least 2 x 2 cells, its cell points those of
/// [`GridLayout::cell_point`] and pairwise distinct (unrotated), as the whole-file reader
/// makes every cell a node.
pub(crate) fn heights_on_demand(grid: &GeoTiffGrid) -> bool {
    let l = &grid.layout;
    if grid.sample_type != SampleType::F32 || grid.nodata.is_some() || l.cols < 2 || l.rows < 2 {
        return false;
    }
    if l.geotransform[2] != 0.0 || l.geotransform[4] != 0.0 {
        return false;
    }
    let (xs, ys, distinct) = grid_coords(l);
    crate::cells::nodes_allowed(l, (&xs, &ys), distinct)
}

/// Rows of heights the whole-file reader converts at a time.
const ROWS_AT_A_TIME: usize = 64;

/// The whole file: its chunks decoded a chunk row at a time (held only while their rows are
/// turned into points), without the cache; the points of the cells that are not no-data, as
/// the grid's nodes where it can if `nodes` ([`CellPoints`]).
pub(crate) fn read(
    path: &Path,
    progress: &mut dyn FnMut(u64, u64),
    nodes: bool,
) -> Result<Raw, ReadError> {
    let grid = GeoTiffGrid::open_with_cache(path, 0)?;
    let layout = grid.layout;
    let (cols, rows) = (layout.cols, layout.rows);
    let total = cols as u64 * rows as u64;
    // The decoder's own bound on a decoded image (as when the image was decoded whole).
    if total.saturating_mul(grid.sample_type.bytes() as u64) > 16 << 30 {
        return Err(ReadError::Tiff {
            path: path.to_path_buf(),
            source: tiff::TiffError::LimitsExceeded,
        });
    }
    progress(0, total);
    let rotated = layout.geotransform[2] != 0.0 || layout.geotransform[4] != 0.0;
    let (xs, ys, distinct_xy) = if rotated {
        (Vec::new(), Vec::new(), false)
    } else {
        grid_coords(&layout)
    };
    let mut points = CellPoints::new(layout, (&xs, &ys), distinct_xy, nodes, total as usize);
    let chunk_rows = grid.chunks.chunk_rows;
    let mut z = Vec::new();
    for top in (0..rows).step_by(chunk_rows) {
        let band = Rect {
            col: 0,
            row: top,
            cols,
            rows: chunk_rows.min(rows - top),
        };
        let held = grid
            .chunks
            .meeting(band)
            .map(|i| Ok((i, grid.chunks.decode(i)?)))
            .collect::<Result<Vec<_>, ReadError>>()?;
        for first in (band.row..band.row + band.rows).step_by(ROWS_AT_A_TIME) {
            let w = Rect {
                col: 0,
                row: first,
                cols,
                rows: ROWS_AT_A_TIME.min(band.row + band.rows - first),
            };
            z.clear();
            z.resize(w.cols * w.rows, f64::NAN);
            let mut bad = None;
            for (index, chunk) in &held {
                grid.chunks.copy(*index, chunk, w, &mut z, &mut bad)?;
            }
            if let Some(b) = bad {
                return Err(b.error(path));
            }
            for (k, line) in z.chunks_exact(cols).enumerate() {
                let row = w.row + k;
                for (col, &h) in line.iter().enumerate() {
                    if h.is_nan() {
                        points.skipped(col, row);
                        continue;
                    }
                    let [x, y] = if rotated {
                        layout.cell_point(col, row)
                    } else {
                        [xs[col], ys[row]]
                    };
                    for (what, v) in [("x", x), ("y", y)] {
                        if !v.is_finite() {
                            return Err(ReadError::NonFinite {
                                path: path.to_path_buf(),
                                location: Location::Pixel {
                                    col: col as u64,
                                    row: row as u64,
                                },
                                what,
                                value: v,
                            });
                        }
                    }
                    points.kept(col, row, [x, y, h]);
                }
            }
            progress((w.row + w.rows) as u64 * cols as u64, total);
        }
    }
    progress(total, total);
    let (points, origins) = points.finish();
    Ok(Raw {
        points,
        origins,
        crs: grid.crs,
        grid: Some(layout),
    })
}
