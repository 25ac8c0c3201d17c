//! Single-band GeoTIFF with the pure-Rust `tiff` decoder.

use std::fs::File;
use std::io::BufReader;
use std::path::Path;

use tiff::decoder::{Decoder, DecodingResult, Limits};
use tiff::tags::Tag;

use crate::{invalid, io_err, GridLayout, Location, OriginKind, Raw, ReadError};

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

fn tiff_err(path: &Path) -> impl Fn(tiff::TiffError) -> ReadError + '_ {
    move |source| ReadError::Tiff {
        path: path.to_path_buf(),
        source,
    }
}

fn unsupported(path: &Path, what: &'static str, found: String) -> ReadError {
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

pub(crate) fn read(path: &Path, progress: &mut dyn FnMut(u64, u64)) -> Result<Raw, ReadError> {
    let file = File::open(path).map_err(|e| io_err(path, e))?;
    let te = tiff_err(path);
    let mut limits = Limits::unlimited();
    limits.decoding_buffer_size = 16 << 30;
    limits.intermediate_buffer_size = 1 << 30;
    limits.ifd_value_size = 256 << 20;
    let mut dec = Decoder::new(BufReader::new(file))
        .map_err(&te)?
        .with_limits(limits);

    let (width, height) = dec.dimensions().map_err(&te)?;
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
    let supported = matches!(
        (format, bits),
        (1, 8) | (1, 16) | (1, 32) | (2, 8) | (2, 16) | (2, 32) | (3, 32) | (3, 64)
    );
    if !supported {
        return Err(unsupported(
            path,
            "TIFF sample format",
            format!(
                "{}; supported are float32, float64, int8, uint8, int16, uint16, int32 and uint32",
                sample_format_name(format, bits)
            ),
        ));
    }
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

    // Georeferencing.
    let f64s = |dec: &mut Decoder<BufReader<File>>, tag| -> Result<Option<Vec<f64>>, ReadError> {
        match dec.find_tag(tag).map_err(&te)? {
            None => Ok(None),
            Some(v) => v.into_f64_vec().map(Some).map_err(&te),
        }
    };
    let scale = f64s(&mut dec, Tag::ModelPixelScaleTag)?;
    let tiepoints = f64s(&mut dec, Tag::ModelTiepointTag)?;
    let transform = f64s(&mut dec, Tag::ModelTransformationTag)?;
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

    let keys = match dec
        .find_tag_unsigned_vec::<u16>(Tag::GeoKeyDirectoryTag)
        .map_err(&te)?
    {
        Some(dir) => parse_geo_keys(&dir),
        None => GeoKeys::default(),
    };
    let pixel_is_point = keys.raster_type == Some(2);
    let crs = keys.epsg.map(|c| format!("EPSG:{c}"));

    let nodata = match dec.find_tag(Tag::GdalNodata).map_err(&te)? {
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
    };

    let cols = width as usize;
    let rows = height as usize;
    let total = cols as u64 * rows as u64;
    progress(0, total);
    let data = dec.read_image().map_err(&te)?;
    let grid = GridLayout {
        cols,
        rows,
        geotransform,
        pixel_is_point,
        origin: [0, 0],
    };
    let mut out = Emit {
        path,
        grid: &grid,
        points: Vec::new(),
        origins: Vec::new(),
        progress,
        xs: Vec::new(),
        ys: Vec::new(),
    };
    let rotated = geotransform[2] != 0.0 || geotransform[4] != 0.0;
    let mut distinct_xy = false;
    if !rotated {
        let (xs, ys, distinct) = grid_coords(&grid);
        out.xs = xs;
        out.ys = ys;
        distinct_xy = distinct;
    }
    match data {
        DecodingResult::F32(v) => {
            let nd = nodata.map(|n| n as f32);
            out.run(&v, f64::from, |z| {
                nd.is_some_and(|n| z == n || (n.is_nan() && z.is_nan()))
            })?
        }
        DecodingResult::F64(v) => out.run(
            &v,
            |z| z,
            |z| nodata.is_some_and(|n| z == n || (n.is_nan() && z.is_nan())),
        )?,
        DecodingResult::U8(v) => out.run(&v, f64::from, |z| nodata == Some(f64::from(z)))?,
        DecodingResult::I8(v) => out.run(&v, f64::from, |z| nodata == Some(f64::from(z)))?,
        DecodingResult::U16(v) => out.run(&v, f64::from, |z| nodata == Some(f64::from(z)))?,
        DecodingResult::I16(v) => out.run(&v, f64::from, |z| nodata == Some(f64::from(z)))?,
        DecodingResult::U32(v) => out.run(&v, f64::from, |z| nodata == Some(f64::from(z)))?,
        DecodingResult::I32(v) => out.run(&v, f64::from, |z| nodata == Some(f64::from(z)))?,
        other => {
            return Err(unsupported(
                path,
                "TIFF sample format",
                format!("decoded as {}", result_name(&other)),
            ))
        }
    }
    let Emit {
        points, origins, ..
    } = out;
    Ok(Raw {
        points,
        origins,
        kind: OriginKind::Pixel { cols: cols as u64 },
        crs,
        grid: Some(grid),
        distinct_xy,
    })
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

/// Turns decoded samples into points.
struct Emit<'a, 'p> {
    path: &'a Path,
    grid: &'a GridLayout,
    points: Vec<[f64; 3]>,
    origins: Vec<u64>,
    progress: &'p mut dyn FnMut(u64, u64),
    /// Per-column x and per-row y, for an unrotated grid (empty otherwise).
    xs: Vec<f64>,
    ys: Vec<f64>,
}

impl Emit<'_, '_> {
    fn run<T: Copy>(
        &mut self,
        data: &[T],
        to_f64: impl Fn(T) -> f64,
        is_nodata: impl Fn(T) -> bool,
    ) -> Result<(), ReadError> {
        let cols = self.grid.cols;
        let rows = self.grid.rows;
        let total = cols as u64 * rows as u64;
        if (data.len() as u64) < total {
            return Err(invalid(
                self.path,
                None,
                format!(
                    "decoded {} samples for a {cols} x {rows} raster",
                    data.len()
                ),
            ));
        }
        self.points.reserve(data.len().min(cols * rows));
        self.origins.reserve(data.len().min(cols * rows));
        let unrotated = !self.xs.is_empty() || cols == 0;
        for row in 0..rows {
            let line = &data[row * cols..(row + 1) * cols];
            for (col, &s) in line.iter().enumerate() {
                if is_nodata(s) {
                    continue;
                }
                let z = to_f64(s);
                let [x, y] = if unrotated {
                    [self.xs[col], self.ys[row]]
                } else {
                    self.grid.cell_point(col, row)
                };
                let loc = || Location::Pixel {
                    col: col as u64,
                    row: row as u64,
                };
                for (what, v) in [("height", z), ("x", x), ("y", y)] {
                    if !v.is_finite() {
                        return Err(ReadError::NonFinite {
                            path: self.path.to_path_buf(),
                            location: loc(),
                            what,
                            value: v,
                        });
                    }
                }
                self.points.push([x, y, z]);
                self.origins.push(row as u64 * cols as u64 + col as u64);
            }
            if row % 64 == 63 {
                (self.progress)((row as u64 + 1) * cols as u64, total);
            }
        }
        (self.progress)(total, total);
        Ok(())
    }
}
