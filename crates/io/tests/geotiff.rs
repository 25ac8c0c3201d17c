//! GeoTIFFs generated with the `tiff` crate's encoder (tiles by cdp-io's tiled writer):
//! sample formats, nodata, strips and tiles, compression, pixel-is-point/area, ModelTransformation, CRS keys and errors.

use std::fs::File;
use std::io::{Seek, Write};
use std::path::{Path, PathBuf};

use cdp_io::{
    read_points, read_points_implicit_with_progress, Duplicates, Location, PointCloud, Points,
    ReadError, ReadOptions,
};
use tiff::encoder::colortype::{self, ColorType};
use tiff::encoder::{
    Compression, DeflateLevel, DirectoryEncoder, Predictor, TiffEncoder, TiffKind, TiffValue,
};
use tiff::tags::Tag;

/// The GeoTIFF tags of a test file.
#[derive(Clone)]
struct Geo {
    /// ModelPixelScale (sx, sy) and ModelTiepoint model point (x, y) for raster point (0, 0).
    scale_tie: Option<([f64; 2], [f64; 2])>,
    /// ModelTransformation, row-major 4x4.
    transform: Option<[f64; 16]>,
    /// RasterTypeGeoKey: 1 area, 2 point.
    raster_type: Option<u16>,
    /// (key id, value), e.g. (3072, 32633).
    crs_key: Option<(u16, u16)>,
    nodata: Option<&'static str>,
}

impl Default for Geo {
    fn default() -> Self {
        Geo {
            scale_tie: Some(([10.0, 10.0], [1000.0, 2000.0])),
            transform: None,
            raster_type: Some(1),
            crs_key: Some((3072, 32633)),
            nodata: None,
        }
    }
}

impl Geo {
    /// The default tags with this GDAL_NODATA.
    fn nodata(nodata: &'static str) -> Geo {
        Geo {
            nodata: Some(nodata),
            ..Geo::default()
        }
    }

    /// The default tags with this ModelTransformation instead of scale and tiepoint.
    fn transform(m: [f64; 16]) -> Geo {
        Geo {
            scale_tie: None,
            transform: Some(m),
            ..Geo::default()
        }
    }
}

fn write_geo<W: Write + Seek, K: TiffKind>(dir: &mut DirectoryEncoder<'_, W, K>, geo: &Geo) {
    if let Some((s, t)) = geo.scale_tie {
        dir.write_tag(Tag::ModelPixelScaleTag, &[s[0], s[1], 0.0][..])
            .unwrap();
        dir.write_tag(Tag::ModelTiepointTag, &[0.0, 0.0, 0.0, t[0], t[1], 0.0][..])
            .unwrap();
    }
    if let Some(m) = geo.transform {
        dir.write_tag(Tag::ModelTransformationTag, &m[..]).unwrap();
    }
    let mut keys: Vec<[u16; 4]> = vec![[1024, 0, 1, 1]];
    if let Some(rt) = geo.raster_type {
        keys.push([1025, 0, 1, rt]);
    }
    if let Some((k, v)) = geo.crs_key {
        keys.push([k, 0, 1, v]);
    }
    let mut dirv: Vec<u16> = vec![1, 1, 0, keys.len() as u16];
    for k in keys {
        dirv.extend_from_slice(&k);
    }
    dir.write_tag(Tag::GeoKeyDirectoryTag, &dirv[..]).unwrap();
    if let Some(nd) = geo.nodata {
        dir.write_tag(Tag::GdalNodata, nd).unwrap();
    }
}

/// How a striped test TIFF is encoded.
#[derive(Clone, Copy)]
struct Enc {
    compression: Compression,
    predictor: Predictor,
    rows_per_strip: Option<u32>,
}

const PLAIN: Enc = Enc {
    compression: Compression::Uncompressed,
    predictor: Predictor::None,
    rows_per_strip: None,
};

/// Writes a striped single-image TIFF.
fn write_tif<C: ColorType>(path: &Path, w: u32, h: u32, data: &[C::Inner], geo: &Geo, enc: Enc)
where
    [C::Inner]: TiffValue,
{
    let file = File::create(path).unwrap();
    let mut tiff = TiffEncoder::new(file)
        .unwrap()
        .with_compression(enc.compression)
        .with_predictor(enc.predictor);
    let mut img = tiff.new_image::<C>(w, h).unwrap();
    if let Some(r) = enc.rows_per_strip {
        img.rows_per_strip(r).unwrap();
    }
    write_geo(img.encoder(), geo);
    img.write_data(data).unwrap();
}

fn write_plain<C: ColorType>(path: &Path, w: u32, h: u32, data: &[C::Inner], geo: &Geo)
where
    [C::Inner]: TiffValue,
{
    write_tif::<C>(path, w, h, data, geo, PLAIN);
}

fn read(path: &Path) -> Result<PointCloud, ReadError> {
    read_points(path, &ReadOptions::default())
}

/// Reading `path` fails with a message that contains each of `wants`.
fn assert_refused(path: &Path, wants: &[&str]) {
    let msg = read(path).unwrap_err().to_string();
    for want in wants {
        assert!(msg.contains(want), "{msg}");
    }
}

fn tmp() -> tempfile::TempDir {
    tempfile::tempdir().unwrap()
}

fn p(dir: &tempfile::TempDir, name: &str) -> PathBuf {
    dir.path().join(name)
}

/// A smooth test surface, not planar, integral values.
fn surface(w: u32, h: u32) -> Vec<f64> {
    (0..h)
        .flat_map(|r| (0..w).map(move |c| (100 + 3 * c + r * r + (c * r) % 7) as f64))
        .collect()
}

fn f32s(z: &[f64]) -> Vec<f32> {
    z.iter().map(|&v| v as f32).collect()
}

/// The expected pixel-is-area points of the default Geo (x0 1000, y0 2000, 10 m cells).
fn expected(w: u32, h: u32, z: &[f64]) -> Vec<[f64; 3]> {
    let mut out = Vec::new();
    for r in 0..h {
        for c in 0..w {
            let x = 1000.0 + (c as f64 + 0.5) * 10.0;
            let y = 2000.0 + (r as f64 + 0.5) * -10.0;
            out.push([x, y, z[(r * w + c) as usize]]);
        }
    }
    out
}

#[test]
fn float32_strips_area_and_crs() {
    let d = tmp();
    let (w, h) = (7, 5);
    let z = surface(w, h);
    let data = f32s(&z);
    let path = p(&d, "a.tif");
    write_tif::<colortype::Gray32Float>(
        &path,
        w,
        h,
        &data,
        &Geo::default(),
        Enc {
            rows_per_strip: Some(2),
            ..PLAIN
        },
    );
    let pc = read(&path).unwrap();
    assert_eq!(pc.points, expected(w, h, &z));
    assert_eq!(pc.crs.as_deref(), Some("EPSG:32633"));
    let g = pc.grid.unwrap();
    assert_eq!((g.cols, g.rows, g.pixel_is_point), (7, 5, false));
    assert_eq!(g.geotransform, [1000.0, 10.0, 0.0, 2000.0, 0.0, -10.0]);
}

#[test]
fn int16_nodata_cells_are_skipped() {
    let d = tmp();
    let (w, h) = (6, 4);
    let z = surface(w, h);
    let mut data: Vec<i16> = z.iter().map(|&v| v as i16).collect();
    let holes = [(0, 0), (3, 1), (5, 3), (2, 2)];
    for &(c, r) in &holes {
        data[r * w as usize + c] = -9999;
    }
    let path = p(&d, "nodata.TIF");
    let geo = Geo::nodata("-9999");
    write_plain::<colortype::GrayI16>(&path, w, h, &data, &geo);
    let pc = read(&path).unwrap();
    let want: Vec<[f64; 3]> = expected(w, h, &z)
        .into_iter()
        .enumerate()
        .filter(|(i, _)| !holes.iter().any(|&(c, r)| *i == r * w as usize + c))
        .map(|(_, p)| p)
        .collect();
    assert_eq!(pc.points.len(), 24 - 4);
    assert_eq!(pc.points, want);
    // The grid still describes the full raster.
    assert_eq!(pc.grid.unwrap().cols, 6);
}

#[test]
fn float32_nan_nodata() {
    let d = tmp();
    let (w, h) = (4, 3);
    let z = surface(w, h);
    let mut data = f32s(&z);
    data[5] = f32::NAN;
    let path = p(&d, "nan.tif");
    let geo = Geo::nodata("nan");
    write_plain::<colortype::Gray32Float>(&path, w, h, &data, &geo);
    let pc = read(&path).unwrap();
    assert_eq!(pc.points.len(), 11);
    // Without the nodata tag the NaN is an error naming the pixel.
    write_plain::<colortype::Gray32Float>(&path, w, h, &data, &Geo::default());
    let err = read(&path).unwrap_err();
    let msg = err.to_string();
    assert!(
        matches!(
            err,
            ReadError::NonFinite {
                location: Location::Pixel { col: 1, row: 1 },
                ..
            }
        ),
        "{msg}"
    );
    assert!(
        msg.contains("nan.tif") && msg.contains("pixel (col 1, row 1)") && msg.contains("NaN"),
        "{msg}"
    );
}

#[test]
fn float64_uint16_int32_uint8() {
    let d = tmp();
    let (w, h) = (5, 4);
    let z = surface(w, h);
    let want = expected(w, h, &z);

    let path = p(&d, "f64.tiff");
    write_plain::<colortype::Gray64Float>(&path, w, h, &z, &Geo::default());
    assert_eq!(read(&path).unwrap().points, want);

    let path = p(&d, "u16.tif");
    let data: Vec<u16> = z.iter().map(|&v| v as u16).collect();
    write_plain::<colortype::Gray16>(&path, w, h, &data, &Geo::default());
    assert_eq!(read(&path).unwrap().points, want);

    let path = p(&d, "i32.tif");
    let data: Vec<i32> = z.iter().map(|&v| v as i32 - 1000).collect();
    write_plain::<colortype::GrayI32>(&path, w, h, &data, &Geo::default());
    let pc = read(&path).unwrap();
    assert!(pc
        .points
        .iter()
        .zip(&want)
        .all(|(a, b)| a[..2] == b[..2] && a[2] == b[2] - 1000.0));

    let path = p(&d, "u8.tif");
    let data: Vec<u8> = z.iter().map(|&v| v as u8).collect();
    write_plain::<colortype::Gray8>(&path, w, h, &data, &Geo::default());
    assert_eq!(read(&path).unwrap().points, want);
}

#[test]
fn float64_nodata_precision() {
    let d = tmp();
    let (w, h) = (3, 3);
    let mut z = surface(w, h);
    z[4] = -3.4028234663852886e38;
    let path = p(&d, "nd.tif");
    let geo = Geo::nodata("-3.4028234663852886e+38");
    write_plain::<colortype::Gray64Float>(&path, w, h, &z, &geo);
    assert_eq!(read(&path).unwrap().points.len(), 8);
    let data = f32s(&z);
    write_plain::<colortype::Gray32Float>(&path, w, h, &data, &geo);
    assert_eq!(read(&path).unwrap().points.len(), 8);
}

#[test]
fn compressed_lzw_deflate_packbits_match_uncompressed() {
    let d = tmp();
    let (w, h) = (33, 21);
    let z = surface(w, h);
    let want = expected(w, h, &z);
    let f32s = f32s(&z);
    let i16s: Vec<i16> = z.iter().map(|&v| v as i16).collect();
    let cases = [
        ("lzw", Compression::Lzw),
        ("deflate", Compression::Deflate(DeflateLevel::Balanced)),
        ("packbits", Compression::Packbits),
    ];
    for (name, comp) in cases {
        let path = p(&d, &format!("{name}-f32.tif"));
        write_tif::<colortype::Gray32Float>(
            &path,
            w,
            h,
            &f32s,
            &Geo::default(),
            Enc {
                compression: comp,
                predictor: Predictor::None,
                rows_per_strip: Some(4),
            },
        );
        assert_eq!(read(&path).unwrap().points, want, "{name} float32");

        let path = p(&d, &format!("{name}-i16-pred.tif"));
        write_tif::<colortype::GrayI16>(
            &path,
            w,
            h,
            &i16s,
            &Geo::default(),
            Enc {
                compression: comp,
                predictor: Predictor::Horizontal,
                rows_per_strip: Some(5),
            },
        );
        assert_eq!(
            read(&path).unwrap().points,
            want,
            "{name} int16 + predictor"
        );
    }
}

#[test]
fn tiled_matches_strips() {
    let d = tmp();
    let (w, h) = (40, 24);
    let z = surface(w, h);
    let f32s = f32s(&z);
    let path = p(&d, "tiled.tif");
    // As Geo::default(): 10 m cells from (1000, 2000), EPSG:32633, pixel-is-area.
    let gt = [1000.0, 10.0, 0.0, 2000.0, 0.0, -10.0];
    cdp_io::write_geotiff_tiled(&path, w as usize, h as usize, &f32s, gt, Some(32633), 16).unwrap();
    let pc = read(&path).unwrap();
    assert_eq!(pc.points, expected(w, h, &z));
    assert_eq!(pc.crs.as_deref(), Some("EPSG:32633"));
}

#[test]
fn pixel_is_point_vs_area() {
    let d = tmp();
    let (w, h) = (4, 3);
    let z = surface(w, h);
    let data = f32s(&z);
    let area = p(&d, "area.tif");
    let point = p(&d, "point.tif");
    let geo = Geo {
        scale_tie: Some(([2.5, 0.1], [500000.0, 5202560.0])),
        ..Geo::default()
    };
    write_plain::<colortype::Gray32Float>(&area, w, h, &data, &geo);
    write_plain::<colortype::Gray32Float>(
        &point,
        w,
        h,
        &data,
        &Geo {
            raster_type: Some(2),
            ..geo.clone()
        },
    );
    let a = read(&area).unwrap();
    let pt = read(&point).unwrap();
    assert!(!a.grid.unwrap().pixel_is_point);
    assert!(pt.grid.unwrap().pixel_is_point);
    for r in 0..h as usize {
        for c in 0..w as usize {
            let i = r * w as usize + c;
            // Area: the tiepoint is the outer corner, the point is the cell centre.
            assert_eq!(a.points[i][0], 500000.0 + (c as f64 + 0.5) * 2.5);
            assert_eq!(a.points[i][1], 5202560.0 + (r as f64 + 0.5) * -0.1);
            // Point: the tiepoint is the first pixel's point.
            assert_eq!(pt.points[i][0], 500000.0 + c as f64 * 2.5);
            assert_eq!(pt.points[i][1], 5202560.0 + r as f64 * -0.1);
            assert_eq!(a.points[i][2], pt.points[i][2]);
        }
    }
    assert_eq!(pt.points[0][..2], [500000.0, 5202560.0]);
    // No RasterTypeGeoKey: pixel-is-area (the GeoTIFF default).
    let none = p(&d, "none.tif");
    write_plain::<colortype::Gray32Float>(
        &none,
        w,
        h,
        &data,
        &Geo {
            raster_type: None,
            ..geo
        },
    );
    assert_eq!(read(&none).unwrap().points, a.points);
}

#[test]
fn model_transformation() {
    let d = tmp();
    let (w, h) = (5, 4);
    let z = surface(w, h);
    // Unrotated: same as scale + tiepoint.
    let m = [
        10.0, 0.0, 0.0, 1000.0, //
        0.0, -10.0, 0.0, 2000.0, //
        0.0, 0.0, 0.0, 0.0, //
        0.0, 0.0, 0.0, 1.0,
    ];
    let path = p(&d, "mt.tif");
    let geo = Geo::transform(m);
    write_plain::<colortype::Gray64Float>(&path, w, h, &z, &geo);
    let pc = read(&path).unwrap();
    assert_eq!(pc.points, expected(w, h, &z));
    assert_eq!(
        pc.grid.unwrap().geotransform,
        [1000.0, 10.0, 0.0, 2000.0, 0.0, -10.0]
    );

    // Rotated / sheared: x = a + (c+.5) b + (r+.5) c', y = d + (c+.5) e + (r+.5) f.
    let m = [
        8.0, 6.0, 0.0, 1000.0, //
        6.0, -8.0, 0.0, 2000.0, //
        0.0, 0.0, 0.0, 0.0, //
        0.0, 0.0, 0.0, 1.0,
    ];
    let geo = Geo::transform(m);
    write_plain::<colortype::Gray64Float>(&path, w, h, &z, &geo);
    let pc = read(&path).unwrap();
    let g = pc.grid.unwrap();
    assert_eq!(g.geotransform, [1000.0, 8.0, 6.0, 2000.0, 6.0, -8.0]);
    for r in 0..h as usize {
        for c in 0..w as usize {
            let (cf, rf) = (c as f64 + 0.5, r as f64 + 0.5);
            let want = [
                1000.0 + cf * 8.0 + rf * 6.0,
                2000.0 + cf * 6.0 + rf * -8.0,
                z[r * w as usize + c],
            ];
            assert_eq!(pc.points[r * w as usize + c], want);
        }
    }
}

#[test]
fn crs_keys() {
    let d = tmp();
    let z = surface(3, 3);
    let path = p(&d, "crs.tif");
    let cases = [
        (Some((2048, 4326)), Some("EPSG:4326")),
        (Some((3072, 32767)), None), // user-defined
        (None, None),
    ];
    for (key, want) in cases {
        let geo = Geo {
            crs_key: key,
            ..Geo::default()
        };
        write_plain::<colortype::Gray64Float>(&path, 3, 3, &z, &geo);
        assert_eq!(read(&path).unwrap().crs.as_deref(), want, "{key:?}");
    }
}

#[test]
fn multi_band_is_unsupported() {
    let d = tmp();
    let path = p(&d, "rgb.tif");
    let data = vec![7u8; 4 * 3 * 3];
    write_plain::<colortype::RGB8>(&path, 4, 3, &data, &Geo::default());
    let err = read(&path).unwrap_err();
    let msg = err.to_string();
    assert!(matches!(err, ReadError::Unsupported { .. }), "{msg}");
    assert!(
        msg.contains("rgb.tif") && msg.contains("3 samples"),
        "{msg}"
    );
}

#[test]
fn int64_sample_format_is_unsupported() {
    let d = tmp();
    let path = p(&d, "i64.tif");
    let data = vec![7i64; 12];
    write_plain::<colortype::GrayI64>(&path, 4, 3, &data, &Geo::default());
    assert_refused(
        &path,
        &["i64.tif", "sample format", "64-bit signed integer"],
    );
}

#[test]
fn no_georeferencing_is_an_error() {
    let d = tmp();
    let path = p(&d, "plain.tif");
    let geo = Geo {
        scale_tie: None,
        ..Geo::default()
    };
    write_plain::<colortype::Gray64Float>(&path, 3, 3, &surface(3, 3), &geo);
    assert_refused(&path, &["plain.tif", "no georeferencing"]);
}

#[test]
fn bad_nodata_tag() {
    let d = tmp();
    let path = p(&d, "badnd.tif");
    let geo = Geo::nodata("none");
    write_plain::<colortype::Gray64Float>(&path, 3, 3, &surface(3, 3), &geo);
    assert_refused(&path, &["badnd.tif", "GDAL_NODATA", "\"none\""]);
}

#[test]
fn all_nodata_and_collinear_grids() {
    let d = tmp();
    let path = p(&d, "holes.tif");
    let geo = Geo::nodata("0");
    write_plain::<colortype::GrayI16>(&path, 3, 3, &[0i16; 9], &geo);
    let err = read(&path).unwrap_err();
    assert!(
        matches!(
            err,
            ReadError::TooFewPoints {
                distinct: 0,
                collinear: false,
                ..
            }
        ),
        "{err}"
    );
    assert!(err.to_string().contains("only 0 distinct points"), "{err}");

    // One row: all points on one line.
    let path = p(&d, "row.tif");
    write_plain::<colortype::GrayI16>(&path, 5, 1, &[1, 2, 3, 4, 5], &Geo::default());
    assert_refused(&path, &["row.tif", "all 5 points are collinear"]);

    // A diagonal of valid cells in a 3x3 grid: collinear too.
    let path = p(&d, "diag.tif");
    write_plain::<colortype::GrayI16>(&path, 3, 3, &[1, 0, 0, 0, 2, 0, 0, 0, 3], &geo);
    assert_refused(&path, &["all 3 points are collinear"]);

    let path = p(&d, "two.tif");
    write_plain::<colortype::GrayI16>(&path, 2, 1, &[1, 2], &Geo::default());
    assert_refused(&path, &["only 2 distinct points"]);
}

#[test]
fn degenerate_transform_duplicates_name_pixels() {
    // x depends on nothing, y on the row only: the cells of a row share (x, y).
    let d = tmp();
    let m = [
        0.0, 0.0, 0.0, 5.0, //
        0.0, -1.0, 0.0, 9.0, //
        0.0, 0.0, 0.0, 0.0, //
        0.0, 0.0, 0.0, 1.0,
    ];
    // Columns 0 and 1 of row 0 have different heights.
    let path = p(&d, "dup.tif");
    let geo = Geo::transform(m);
    write_plain::<colortype::Gray64Float>(&path, 2, 3, &[1.0, 2.0, 3.0, 3.0, 4.0, 4.0], &geo);
    let err = read(&path).unwrap_err();
    let msg = err.to_string();
    assert!(
        msg.contains("dup.tif")
            && msg.contains("pixel (col 0, row 0)")
            && msg.contains("pixel (col 1, row 0)")
            && msg.contains("z = 1")
            && msg.contains("z = 2"),
        "{msg}"
    );
    // Merged by the mean: one point per row, all on the line x = 5: collinear.
    let err = read_points(
        &path,
        &ReadOptions {
            duplicates: Duplicates::Mean,
            ..Default::default()
        },
    )
    .unwrap_err();
    assert!(
        err.to_string().contains("all 3 points are collinear"),
        "{err}"
    );
}

#[test]
fn the_windowed_reader_refuses_bad_headers_as_the_whole_read() {
    let d = tmp();
    let cases: Vec<PathBuf> = vec![
        {
            let path = p(&d, "rgb.tif");
            write_plain::<colortype::RGB8>(&path, 4, 3, &[7u8; 36], &Geo::default());
            path
        },
        {
            let path = p(&d, "i64.tif");
            write_plain::<colortype::GrayI64>(&path, 4, 3, &[7i64; 12], &Geo::default());
            path
        },
        {
            let path = p(&d, "plain.tif");
            let geo = Geo {
                scale_tie: None,
                ..Geo::default()
            };
            write_plain::<colortype::Gray64Float>(&path, 3, 3, &surface(3, 3), &geo);
            path
        },
        {
            let path = p(&d, "badnd.tif");
            let geo = Geo::nodata("none");
            write_plain::<colortype::Gray64Float>(&path, 3, 3, &surface(3, 3), &geo);
            path
        },
        p(&d, "missing.tif"),
    ];
    for path in cases {
        let whole = read(&path).unwrap_err().to_string();
        let windowed = cdp_io::GeoTiffGrid::open(&path).unwrap_err().to_string();
        assert_eq!(windowed, whole);
        assert!(whole.contains(&*path.display().to_string()), "{whole}");
    }
}

/// How `path` reads implicitly: the same points by id as the list read, bit for bit, the
/// same valid cells and counts; whether as a grid's nodes.
fn implicit_is_the_list(path: &Path) -> bool {
    let list = read(path).unwrap();
    let opts = ReadOptions::default();
    let implicit = read_points_implicit_with_progress(path, &opts, &mut |_, _| {}).unwrap();
    let bits = |p: [f64; 3]| p.map(f64::to_bits);
    assert_eq!(implicit.points.len(), list.points.len());
    for (i, &q) in list.points.iter().enumerate() {
        assert_eq!(bits(implicit.points.get(i as u32)), bits(q), "point {i}");
    }
    assert_eq!(
        (&implicit.grid, &implicit.valid, &implicit.crs),
        (&list.grid, &list.valid, &list.crs)
    );
    let grid = matches!(implicit.points, Points::Grid(_));
    assert_eq!(implicit.into_list(), list);
    grid
}

/// A grid whose heights are f32 values reads as its nodes, with no-data cells first, inside
/// and last, pixel-is-area or -point; a float64 grid with a height that is no f32 value (in
/// its last row), a rotated grid: the list; the points by id the list read's either way.
#[test]
fn the_implicit_read_gives_the_points_of_the_list_read() {
    let d = tmp();
    let (w, h) = (7, 5);
    let z = surface(w, h);
    let path = p(&d, "f32.tif");
    for nodata in [&[][..], &[0][..], &[3, 4, 12, 20][..], &[34][..]] {
        for raster_type in [1, 2] {
            let mut data = f32s(&z);
            data.iter_mut().for_each(|v| *v += 0.1);
            for &c in nodata {
                data[c] = f32::NAN;
            }
            let geo = Geo {
                raster_type: Some(raster_type),
                ..Geo::nodata("nan")
            };
            write_plain::<colortype::Gray32Float>(&path, w, h, &data, &geo);
            assert!(implicit_is_the_list(&path), "{nodata:?}");
        }
    }
    let path = p(&d, "i16.tif");
    let data: Vec<i16> = z.iter().map(|&v| v as i16 - 300).collect();
    write_plain::<colortype::GrayI16>(&path, w, h, &data, &Geo::nodata("-300"));
    assert!(implicit_is_the_list(&path));

    let path = p(&d, "f64.tif");
    let mut z64: Vec<f64> = z.iter().map(|v| v + 0.25).collect();
    write_plain::<colortype::Gray64Float>(&path, w, h, &z64, &Geo::default());
    assert!(implicit_is_the_list(&path), "heights that are f32 values");
    z64[31] = 0.1;
    z64[3] = f64::NAN;
    write_plain::<colortype::Gray64Float>(&path, w, h, &z64, &Geo::nodata("nan"));
    assert!(!implicit_is_the_list(&path), "0.1 is no f32 value");

    let path = p(&d, "rotated.tif");
    let m = [
        10.0, 1.0, 0.0, 1000.0, 1.0, -10.0, 0.0, 2000.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0,
    ];
    write_plain::<colortype::Gray32Float>(&path, w, h, &f32s(&z), &Geo::transform(m));
    assert!(!implicit_is_the_list(&path), "a rotated grid");

    let path = p(&d, "grid.asc");
    let mut text = String::from(
        "ncols 4\nnrows 3\nxllcorner 500.5\nyllcorner 20.25\ncellsize 0.5\nNODATA_value -9999\n",
    );
    text.push_str("1.5 2 -9999 4\n5 6.25 7 8\n9 10 11 -9999\n");
    std::fs::write(&path, &text).unwrap();
    assert!(implicit_is_the_list(&path));
    std::fs::write(&path, text.replace("6.25", "6.3")).unwrap();
    assert!(!implicit_is_the_list(&path), "6.3 is no f32 value");
}
