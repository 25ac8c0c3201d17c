//! A GeoTIFF writer for test and benchmark grids: single-band float32, uncompressed strips,
//! pixel-is-area, with an optional no-data value (the GDAL_NODATA tag).

use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

use tiff::encoder::{colortype, TiffEncoder};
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
    let fail = |e: String| std::io::Error::other(format!("{}: {e}", path.display()));
    if cols == 0 || rows == 0 || data.len() != cols * rows {
        return Err(fail(format!(
            "{} values for {cols} x {rows} cells",
            data.len()
        )));
    }
    let (w, h) = (
        u32::try_from(cols).map_err(|e| fail(e.to_string()))?,
        u32::try_from(rows).map_err(|e| fail(e.to_string()))?,
    );
    let tiff_err = |e: tiff::TiffError| fail(e.to_string());
    let file = File::create(path)?;
    let mut tiff = TiffEncoder::new(BufWriter::new(file)).map_err(tiff_err)?;
    let mut img = tiff
        .new_image::<colortype::Gray32Float>(w, h)
        .map_err(tiff_err)?;
    let dir = img.encoder();
    let [x0, dx, rx, y0, ry, dy] = geotransform;
    if rx == 0.0 && ry == 0.0 && dx > 0.0 && dy < 0.0 {
        dir.write_tag(Tag::ModelPixelScaleTag, &[dx, -dy, 0.0][..])
            .map_err(tiff_err)?;
        dir.write_tag(Tag::ModelTiepointTag, &[0.0, 0.0, 0.0, x0, y0, 0.0][..])
            .map_err(tiff_err)?;
    } else {
        let m = [
            dx, rx, 0.0, x0, //
            ry, dy, 0.0, y0, //
            0.0, 0.0, 0.0, 0.0, //
            0.0, 0.0, 0.0, 1.0,
        ];
        dir.write_tag(Tag::ModelTransformationTag, &m[..])
            .map_err(tiff_err)?;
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
        .map_err(tiff_err)?;
    if let Some(nd) = nodata {
        dir.write_tag(Tag::GdalNodata, &nd.to_string()[..])
            .map_err(tiff_err)?;
    }
    img.write_data(data).map_err(tiff_err)?;
    Ok(())
}
