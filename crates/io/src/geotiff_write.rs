//! A GeoTIFF writer for test and benchmark grids: single-band float32, uncompressed,
//! pixel-is-area, in strips (with an optional no-data value, the GDAL_NODATA tag) or in
//! square tiles.

use std::fs::File;
use std::io::{BufWriter, Seek, Write};
use std::path::Path;

use tiff::encoder::{colortype, DirectoryEncoder, TiffEncoder, TiffKind};
use tiff::tags::Tag;

/// Writes `data` (`rows` rows of `cols` values, row 0 first) as a single-band float32
/// GeoTIFF, uncompressed strips, pixel-is-area.
///
/// `geotransform` is GDAL's `(x0, dx, rx, y0, ry, dy)`, `(x0, y0)` the outer corner of cell
/// (0, 0): unrotated north-up grids (`rx = ry = 0`, `dx > 0`, `dy < 0`) get ModelPixelScale +
/// ModelTiepoint, others a ModelTransformation. `epsg` is written as ProjectedCSTypeGeoKey
/// (GTModelType projected); `None` writes no CRS. `nodata` is written as the GDAL_NODATA tag
/// (cells of that value, or NaN cells for a NaN, are no-data to the readers).
///
/// # Errors
/// A value count that is not `cols × rows`, a file that cannot be written, the encoder's
/// errors.
pub fn write_geotiff(
    path: &Path,
    cols: usize,
    rows: usize,
    data: &[f32],
    geotransform: [f64; 6],
    epsg: Option<u16>,
    nodata: Option<f32>,
) -> std::io::Result<()> {
    let (w, h) = checked_size(path, cols, rows, data)?;
    let tiff_err = |e: tiff::TiffError| fail(path, e.to_string());
    let file = File::create(path)?;
    let mut tiff = TiffEncoder::new(BufWriter::new(file)).map_err(tiff_err)?;
    let mut img = tiff
        .new_image::<colortype::Gray32Float>(w, h)
        .map_err(tiff_err)?;
    write_geo_tags(img.encoder(), geotransform, epsg).map_err(tiff_err)?;
    if let Some(nd) = nodata {
        img.encoder()
            .write_tag(Tag::GdalNodata, &nd.to_string()[..])
            .map_err(tiff_err)?;
    }
    img.write_data(data).map_err(tiff_err)?;
    Ok(())
}

/// [`write_geotiff`] in tiles of `tile` x `tile` cells (a multiple of 16, as TIFF wants;
/// the tiles at the east and south edges padded with zeros), without a no-data value.
///
/// # Errors
/// Those of [`write_geotiff`]; a tile size that is not a positive multiple of 16; a file
/// past the 4 GiB of a classic TIFF.
pub fn write_geotiff_tiled(
    path: &Path,
    cols: usize,
    rows: usize,
    data: &[f32],
    geotransform: [f64; 6],
    epsg: Option<u16>,
    tile: u32,
) -> std::io::Result<()> {
    let (w, h) = checked_size(path, cols, rows, data)?;
    if tile == 0 || !tile.is_multiple_of(16) {
        return Err(fail(
            path,
            format!("tiles of {tile} cells: not a multiple of 16"),
        ));
    }
    let tiff_err = |e: tiff::TiffError| fail(path, e.to_string());
    let file = File::create(path)?;
    let mut tiff = TiffEncoder::new(BufWriter::new(file)).map_err(tiff_err)?;
    let mut dir = tiff.image_directory().map_err(tiff_err)?;
    let t = tile as usize;
    let (across, down) = (cols.div_ceil(t), rows.div_ceil(t));
    let mut offsets: Vec<u32> = Vec::with_capacity(across * down);
    let mut buf = vec![0f32; t * t];
    for ty in 0..down {
        for tx in 0..across {
            buf.fill(0.0);
            let (c0, r0) = (tx * t, ty * t);
            let width = t.min(cols - c0);
            for r in 0..t.min(rows - r0) {
                let from = (r0 + r) * cols + c0;
                buf[r * t..r * t + width].copy_from_slice(&data[from..from + width]);
            }
            let offset = dir.write_data(&buf[..]).map_err(tiff_err)?;
            offsets.push(
                u32::try_from(offset)
                    .map_err(|_| fail(path, "past the 4 GiB of a classic TIFF".into()))?,
            );
        }
    }
    let counts = vec![tile * tile * 4; offsets.len()];
    dir.write_tag(Tag::ImageWidth, w).map_err(tiff_err)?;
    dir.write_tag(Tag::ImageLength, h).map_err(tiff_err)?;
    dir.write_tag(Tag::BitsPerSample, 32u16).map_err(tiff_err)?;
    dir.write_tag(Tag::Compression, 1u16).map_err(tiff_err)?;
    dir.write_tag(Tag::PhotometricInterpretation, 1u16)
        .map_err(tiff_err)?;
    dir.write_tag(Tag::SamplesPerPixel, 1u16)
        .map_err(tiff_err)?;
    dir.write_tag(Tag::PlanarConfiguration, 1u16)
        .map_err(tiff_err)?;
    dir.write_tag(Tag::SampleFormat, 3u16).map_err(tiff_err)?;
    dir.write_tag(Tag::TileWidth, tile).map_err(tiff_err)?;
    dir.write_tag(Tag::TileLength, tile).map_err(tiff_err)?;
    dir.write_tag(Tag::TileOffsets, &offsets[..])
        .map_err(tiff_err)?;
    dir.write_tag(Tag::TileByteCounts, &counts[..])
        .map_err(tiff_err)?;
    write_geo_tags(&mut dir, geotransform, epsg).map_err(tiff_err)?;
    dir.finish().map_err(tiff_err)?;
    Ok(())
}

fn fail(path: &Path, e: String) -> std::io::Error {
    std::io::Error::other(format!("{}: {e}", path.display()))
}

/// The image size as TIFF's, checked against the values.
fn checked_size(
    path: &Path,
    cols: usize,
    rows: usize,
    data: &[f32],
) -> std::io::Result<(u32, u32)> {
    if cols == 0 || rows == 0 || data.len() != cols * rows {
        return Err(fail(
            path,
            format!("{} values for {cols} x {rows} cells", data.len()),
        ));
    }
    Ok((
        u32::try_from(cols).map_err(|e| fail(path, e.to_string()))?,
        u32::try_from(rows).map_err(|e| fail(path, e.to_string()))?,
    ))
}

/// The georeferencing tags and geo keys (see [`write_geotiff`]).
fn write_geo_tags<W: Write + Seek, K: TiffKind>(
    dir: &mut DirectoryEncoder<'_, W, K>,
    geotransform: [f64; 6],
    epsg: Option<u16>,
) -> tiff::TiffResult<()> {
    let [x0, dx, rx, y0, ry, dy] = geotransform;
    if rx == 0.0 && ry == 0.0 && dx > 0.0 && dy < 0.0 {
        dir.write_tag(Tag::ModelPixelScaleTag, &[dx, -dy, 0.0][..])?;
        dir.write_tag(Tag::ModelTiepointTag, &[0.0, 0.0, 0.0, x0, y0, 0.0][..])?;
    } else {
        let m = [
            dx, rx, 0.0, x0, //
            ry, dy, 0.0, y0, //
            0.0, 0.0, 0.0, 0.0, //
            0.0, 0.0, 0.0, 1.0,
        ];
        dir.write_tag(Tag::ModelTransformationTag, &m[..])?;
    }
    // GTModelTypeGeoKey = projected, GTRasterTypeGeoKey = PixelIsArea, ProjectedCSTypeGeoKey.
    let mut keys: Vec<[u16; 4]> = vec![[1024, 0, 1, 1], [1025, 0, 1, 1]];
    if let Some(code) = epsg {
        keys.push([3072, 0, 1, code]);
    }
    let mut dirv: Vec<u16> = vec![1, 1, 0, keys.len() as u16];
    for k in keys {
        dirv.extend_from_slice(&k);
    }
    dir.write_tag(Tag::GeoKeyDirectoryTag, &dirv[..])
}
