//! `GeoTiffGrid`: windows of strip and tile GeoTIFFs (GDAL's `gdal_translate` writes the
//! tiled and compressed files from a strip file of cdp-io's writer; Debian gdal-bin, installed
//! by scripts/test.sh) against the heights written and against the whole-file reader; the
//! chunks a window decodes; the cache; no-data; errors.

use std::path::{Path, PathBuf};
use std::process::Command;

use cdp_io::{
    read_points, write_geotiff, write_geotiff_tiled, GeoTiffGrid, Location, ReadError, ReadOptions,
};

const W: usize = 45;
const H: usize = 37;
const GT: [f64; 6] = [500_000.0, 2.5, 0.0, 5_000_000.0, 0.0, -2.5];

/// Heights that are not integers and differ from cell to cell (f32).
fn heights() -> Vec<f32> {
    (0..H)
        .flat_map(|r| {
            (0..W).map(move |c| {
                100.0 + c as f32 * 0.371 + (r * r) as f32 * 0.0113 + ((c * 7 + r * 3) % 11) as f32
            })
        })
        .collect()
}

/// Runs `gdal_translate ARGS SRC DST`, which must succeed.
#[track_caller]
fn gdal_translate(src: &Path, dst: &Path, args: &[&str]) {
    let out = Command::new("gdal_translate")
        .args(["-q"])
        .args(args)
        .arg(src)
        .arg(dst)
        .output()
        .unwrap_or_else(|e| {
            panic!("gdal_translate does not run ({e}): scripts/test.sh installs Debian's gdal-bin")
        });
    assert!(
        out.status.success(),
        "gdal_translate {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// The files of one grid: cdp-io's strips, and GDAL's strips and tiles, plain and
/// compressed, with their names.
fn variants(dir: &Path, data: &[f32], nodata: Option<f32>) -> Vec<(String, PathBuf)> {
    let ours = dir.join("ours.tif");
    write_geotiff(&ours, W, H, data, GT, Some(32633), nodata).unwrap();
    let mut files = vec![("ours".to_string(), ours.clone())];
    // LZW only in strips and in a tile of 64 x 64 (one, cropped): the `tiff` crate (0.11)
    // cannot decode GDAL's LZW tiles of 16 x 16 to 32 x 32 float32 cells ("no lzw end code
    // found"; the reader before the windowed one could not either; image-rs/image-tiff
    // issue 395).
    let cases: [(&str, &[&str]); 7] = [
        ("strips5", &["-co", "BLOCKYSIZE=5"]),
        (
            "strips7_lzw",
            &["-co", "BLOCKYSIZE=7", "-co", "COMPRESS=LZW"],
        ),
        (
            "tiles16",
            &[
                "-co",
                "TILED=YES",
                "-co",
                "BLOCKXSIZE=16",
                "-co",
                "BLOCKYSIZE=16",
            ],
        ),
        (
            "tiles16_deflate_pred3",
            &[
                "-co",
                "TILED=YES",
                "-co",
                "BLOCKXSIZE=16",
                "-co",
                "BLOCKYSIZE=16",
                "-co",
                "COMPRESS=DEFLATE",
                "-co",
                "PREDICTOR=3",
            ],
        ),
        (
            "tiles32x16_deflate",
            &[
                "-co",
                "TILED=YES",
                "-co",
                "BLOCKXSIZE=32",
                "-co",
                "BLOCKYSIZE=16",
                "-co",
                "COMPRESS=DEFLATE",
            ],
        ),
        (
            "tiles64_lzw",
            &[
                "-co",
                "TILED=YES",
                "-co",
                "BLOCKXSIZE=64",
                "-co",
                "BLOCKYSIZE=64",
                "-co",
                "COMPRESS=LZW",
            ],
        ),
        (
            "tiles16_deflate_int16_pred2",
            &[
                "-ot",
                "Int16",
                "-co",
                "TILED=YES",
                "-co",
                "BLOCKXSIZE=16",
                "-co",
                "BLOCKYSIZE=16",
                "-co",
                "COMPRESS=DEFLATE",
                "-co",
                "PREDICTOR=2",
            ],
        ),
    ];
    for (name, args) in cases {
        let path = dir.join(format!("{name}.tif"));
        gdal_translate(&ours, &path, args);
        files.push((name.to_string(), path));
    }
    files
}

/// `got` is the height `z` as written into variant `name`: the float32 itself, bit for bit,
/// or for GDAL's Int16 copy an integer within half a unit of it.
#[track_caller]
fn assert_height(name: &str, got: f64, z: f32, cell: (usize, usize)) {
    if name.contains("int16") {
        assert!(
            got.fract() == 0.0 && (got - f64::from(z)).abs() <= 0.5,
            "{name} cell {cell:?}: {got} for {z}"
        );
    } else {
        assert_eq!(
            got.to_bits(),
            f64::from(z).to_bits(),
            "{name} cell {cell:?}"
        );
    }
}

/// Windows at chunk edges (16-cell tiles, 5- and 7-row strips), single cells, the whole
/// image, windows crossing tiles and the partial tiles at the east and south edges.
fn windows() -> Vec<(usize, usize, usize, usize)> {
    vec![
        (0, 0, W, H),
        (0, 0, 1, 1),
        (W - 1, H - 1, 1, 1),
        (15, 15, 2, 2),
        (16, 16, 16, 16),
        (0, 0, 16, 16),
        (15, 0, 1, H),
        (0, 4, W, 2),
        (0, 5, W, 7),
        (3, 7, 30, 20),
        (31, 31, W - 31, H - 31),
        (32, 0, W - 32, H),
        (17, 20, 1, 1),
        (40, 2, 5, 35),
        (10, 30, 0, 3),
    ]
}

#[test]
fn windows_equal_the_heights_and_the_whole_read() {
    let d = tempfile::tempdir().unwrap();
    let data = heights();
    for (name, path) in variants(d.path(), &data, None) {
        let grid = GeoTiffGrid::open(&path).unwrap();
        let g = grid.layout();
        assert_eq!((g.cols, g.rows, g.geotransform), (W, H, GT), "{name}");
        assert_eq!(grid.crs(), Some("EPSG:32633"), "{name}");
        assert_eq!(grid.is_tiled(), name.starts_with("tiles"), "{name}");
        let whole = read_points(&path, &ReadOptions::default()).unwrap();
        assert_eq!(whole.points.len(), W * H, "{name}");
        assert_eq!(whole.valid, None, "{name}");
        for (col, row, cols, rows) in windows() {
            let z = grid.read_window(col, row, cols, rows).unwrap();
            assert_eq!(z.len(), cols * rows);
            for r in 0..rows {
                for c in 0..cols {
                    let (cc, rr) = (col + c, row + r);
                    let got = z[r * cols + c];
                    assert_height(&name, got, data[rr * W + cc], (cc, rr));
                    let p = whole.points[rr * W + cc];
                    assert_eq!(got.to_bits(), p[2].to_bits(), "{name} cell ({cc}, {rr})");
                    assert_eq!([p[0], p[1]], g.cell_point(cc, rr), "{name}");
                }
            }
        }
    }
}

#[test]
fn a_window_decodes_only_the_chunks_it_meets_once() {
    let d = tempfile::tempdir().unwrap();
    let data = heights();
    let files = variants(d.path(), &data, None);
    let path = |n: &str| files.iter().find(|(name, _)| name == n).unwrap().1.clone();

    // Tiles of 16 x 16: 3 across, 3 down.
    let grid = GeoTiffGrid::open(&path("tiles16_deflate_pred3")).unwrap();
    assert_eq!(grid.chunk_size(), (16, 16));
    grid.read_window(17, 20, 3, 3).unwrap();
    assert_eq!(grid.chunks_decoded(), 1);
    // Across the corner of four tiles, one of them the one already decoded.
    grid.read_window(15, 15, 3, 3).unwrap();
    assert_eq!(grid.chunks_decoded(), 4);
    // All from the cache.
    grid.read_window(0, 0, 32, 32).unwrap();
    assert_eq!(grid.chunks_decoded(), 4);
    // The east column of partial tiles.
    grid.read_window(40, 0, 5, H).unwrap();
    assert_eq!(grid.chunks_decoded(), 7);

    // Without a cache every window decodes what it meets.
    let grid = GeoTiffGrid::open_with_cache(&path("tiles16"), 0).unwrap();
    grid.read_window(15, 15, 3, 3).unwrap();
    grid.read_window(15, 15, 3, 3).unwrap();
    assert_eq!(grid.chunks_decoded(), 8);

    // A cache that holds one tile (16 x 16 float32 and a little), not two: of two tiles
    // read again, one is decoded again.
    let grid = GeoTiffGrid::open_with_cache(&path("tiles16"), 16 * 16 * 4 + 200).unwrap();
    grid.read_window(0, 0, 1, 1).unwrap();
    grid.read_window(0, 0, 1, 1).unwrap();
    assert_eq!(grid.chunks_decoded(), 1);
    grid.read_window(16, 0, 1, 1).unwrap();
    assert_eq!(grid.chunks_decoded(), 2);
    grid.read_window(0, 0, 1, 1).unwrap();
    grid.read_window(16, 0, 1, 1).unwrap();
    assert!(grid.chunks_decoded() >= 3, "{}", grid.chunks_decoded());

    // Strips of 7 rows: rows 6..8 meet strips 0 and 1.
    let grid = GeoTiffGrid::open(&path("strips7_lzw")).unwrap();
    assert_eq!(grid.chunk_size(), (W, 7));
    grid.read_window(30, 6, 2, 2).unwrap();
    assert_eq!(grid.chunks_decoded(), 2);
    grid.read_window(0, 35, W, 2).unwrap();
    assert_eq!(grid.chunks_decoded(), 3);
}

#[test]
fn windows_from_threads_at_once() {
    let d = tempfile::tempdir().unwrap();
    let data = heights();
    let path = variants(d.path(), &data, None).pop().unwrap().1;
    let grid = GeoTiffGrid::open(&path).unwrap();
    let want = grid.read_window(0, 0, W, H).unwrap();
    std::thread::scope(|s| {
        for t in 0..4 {
            let (grid, want) = (&grid, &want);
            s.spawn(move || {
                for k in 0..20 {
                    let (col, row) = ((t * 7 + k * 3) % (W - 9), (t * 5 + k * 2) % (H - 9));
                    let z = grid.read_window(col, row, 9, 9).unwrap();
                    for r in 0..9 {
                        for c in 0..9 {
                            let w = want[(row + r) * W + col + c];
                            assert_eq!(z[r * 9 + c].to_bits(), w.to_bits());
                        }
                    }
                }
            });
        }
    });
}

#[test]
fn nodata_cells_are_nan_in_windows_and_left_out_of_the_whole_read() {
    let d = tempfile::tempdir().unwrap();
    let mut data = heights();
    let holes = [(0, 0), (15, 15), (16, 15), (44, 36), (20, 3), (3, 20)];
    for &(c, r) in &holes {
        data[r * W + c] = -9999.0;
    }
    let is_hole = |c: usize, r: usize| holes.contains(&(c, r));
    for (name, path) in variants(d.path(), &data, Some(-9999.0)) {
        let grid = GeoTiffGrid::open(&path).unwrap();
        assert_eq!(grid.nodata(), Some(-9999.0), "{name}");
        let z = grid.read_window(0, 0, W, H).unwrap();
        for r in 0..H {
            for c in 0..W {
                let v = z[r * W + c];
                if is_hole(c, r) {
                    assert!(v.is_nan(), "{name} ({c}, {r}) is {v}");
                } else {
                    assert_height(&name, v, data[r * W + c], (c, r));
                }
            }
        }
        let part = grid.read_window(14, 14, 4, 4).unwrap();
        assert!(
            part[5].is_nan() && part[6].is_nan() && !part[4].is_nan(),
            "{name}"
        );

        let whole = read_points(&path, &ReadOptions::default()).unwrap();
        assert_eq!(whole.points.len(), W * H - holes.len(), "{name}");
        let valid = whole.valid.expect("a mask of the valid cells");
        assert_eq!(valid.len(), W * H);
        let mut k = 0;
        for r in 0..H {
            for c in 0..W {
                assert_eq!(valid[r * W + c], !is_hole(c, r), "{name} ({c}, {r})");
                if !is_hole(c, r) {
                    let p = whole.points[k];
                    assert_eq!(p[2], z[r * W + c], "{name} ({c}, {r})");
                    assert_eq!([p[0], p[1]], grid.layout().cell_point(c, r));
                    k += 1;
                }
            }
        }
    }
}

#[test]
fn a_nan_height_names_the_first_cell_in_row_order() {
    let d = tempfile::tempdir().unwrap();
    let mut data = heights();
    // Row 3 in the second tile column, row 10 in the first: the tile holding (2, 10) is
    // decoded first, but (20, 3) comes first in row order.
    data[10 * W + 2] = f32::NAN;
    data[3 * W + 20] = f32::INFINITY;
    let src = d.path().join("src.tif");
    write_geotiff(&src, W, H, &data, GT, None, None).unwrap();
    let tiled = d.path().join("nan_tiles.tif");
    gdal_translate(
        &src,
        &tiled,
        &[
            "-co",
            "TILED=YES",
            "-co",
            "BLOCKXSIZE=16",
            "-co",
            "BLOCKYSIZE=16",
        ],
    );
    for path in [&src, &tiled] {
        let grid = GeoTiffGrid::open(path).unwrap();
        for err in [
            grid.read_window(0, 0, 32, 16).unwrap_err(),
            read_points(path, &ReadOptions::default()).unwrap_err(),
        ] {
            let msg = err.to_string();
            assert!(
                matches!(
                    err,
                    ReadError::NonFinite {
                        location: Location::Pixel { col: 20, row: 3 },
                        ..
                    }
                ),
                "{msg}"
            );
            assert!(
                msg.contains(&*path.display().to_string()) && msg.contains("inf"),
                "{msg}"
            );
        }
        // A window that holds only the NaN.
        let msg = grid.read_window(0, 8, 16, 8).unwrap_err().to_string();
        assert!(
            msg.contains("pixel (col 2, row 10)") && msg.contains("NaN"),
            "{msg}"
        );
        // Windows without them read.
        assert!(grid.read_window(21, 0, 10, 10).is_ok());
    }
}

#[test]
fn a_window_outside_the_grid_is_an_error_naming_the_file() {
    let d = tempfile::tempdir().unwrap();
    let path = d.path().join("small.tif");
    write_geotiff(&path, W, H, &heights(), GT, None, None).unwrap();
    let grid = GeoTiffGrid::open(&path).unwrap();
    for (col, row, cols, rows) in [
        (40, 0, 6, 1),
        (0, 30, 1, 8),
        (W, 0, 1, 1),
        (usize::MAX, 0, 2, 1),
    ] {
        let msg = grid
            .read_window(col, row, cols, rows)
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains("small.tif") && msg.contains("not inside the 45 x 37 grid"),
            "{msg}"
        );
    }
    let mut out = vec![0.0; 3];
    assert!(grid.read_window_into(0, 0, 2, 2, &mut out).is_err());
}

#[test]
fn an_unsupported_compression_is_refused_naming_the_file() {
    let d = tempfile::tempdir().unwrap();
    let src = d.path().join("src.tif");
    write_geotiff(&src, W, H, &heights(), GT, None, None).unwrap();
    let zstd = d.path().join("zstd.tif");
    gdal_translate(&src, &zstd, &["-co", "TILED=YES", "-co", "COMPRESS=ZSTD"]);
    for msg in [
        GeoTiffGrid::open(&zstd).unwrap_err().to_string(),
        read_points(&zstd, &ReadOptions::default())
            .unwrap_err()
            .to_string(),
    ] {
        assert!(
            msg.contains("zstd.tif") && msg.contains("unsupported TIFF compression: ZSTD (50000)"),
            "{msg}"
        );
    }
}

/// cdp-io's tiled writer: GDAL reads the heights back (as raw float32, `-of ENVI`), and so
/// do the windowed and the whole-file readers.
#[test]
fn the_tiled_writer_is_read_by_gdal() {
    let d = tempfile::tempdir().unwrap();
    let data = heights();
    let path = d.path().join("tiled.tif");
    write_geotiff_tiled(&path, W, H, &data, GT, Some(32633), 16).unwrap();
    let raw = d.path().join("tiled.bin");
    gdal_translate(&path, &raw, &["-of", "ENVI"]);
    let bytes = std::fs::read(&raw).unwrap();
    let back: Vec<f32> = bytes
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect();
    assert_eq!(back.len(), W * H);
    assert!(back
        .iter()
        .zip(&data)
        .all(|(a, b)| a.to_bits() == b.to_bits()));

    let grid = GeoTiffGrid::open(&path).unwrap();
    assert!(grid.is_tiled());
    assert_eq!(grid.chunk_size(), (16, 16));
    assert_eq!(grid.layout().geotransform, GT);
    assert_eq!(grid.crs(), Some("EPSG:32633"));
    let z = grid.read_window(0, 0, W, H).unwrap();
    assert!(z.iter().zip(&data).all(|(a, &b)| *a == f64::from(b)));
    let pc = read_points(&path, &ReadOptions::default()).unwrap();
    assert!(pc
        .points
        .iter()
        .zip(&data)
        .all(|(p, &b)| p[2] == f64::from(b)));
    assert!(write_geotiff_tiled(&path, W, H, &data, GT, None, 20).is_err());
}
