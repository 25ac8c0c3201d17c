//! `read_grid_heights`: a float32 GeoTIFF's nodes with their heights read from the file on
//! demand give the points of the whole-file reader bit for bit, by id and in runs, with any
//! cache (none, a chunk, all); other rasters are left to the whole-file reader; a bad height
//! is the whole-file reader's error; a read that fails later names the file; a tiled build
//! over heights read on demand is the build over heights held.

use std::path::Path;
use std::process::Command;

use cdp_io::{
    read_grid_heights, read_points, read_points_implicit_with_progress, write_geotiff,
    write_geotiff_tiled, ReadOptions,
};
use cdp_pyramid::{build_tiled, BuildOptions, HeightReader, LevelSpec, Points, Tiling};

const GT: [f64; 6] = [500_000.0, 2.5, 0.0, 5_000_000.0, 0.0, -2.5];

/// Rough heights (f32) that differ from cell to cell.
fn heights(cols: usize, rows: usize) -> Vec<f32> {
    (0..rows)
        .flat_map(|r| {
            (0..cols).map(move |c| {
                let h =
                    ((c as u64 * 2_654_435_761) ^ (r as u64 * 40_503)).wrapping_mul(0x9E37_79B9);
                let noise = (h >> 40) as f32 / (1u64 << 24) as f32;
                100.0
                    + (c as f32 * 0.11).sin() * 30.0
                    + (r as f32 * 0.07).cos() * 20.0
                    + noise * 3.0
            })
        })
        .collect()
}

/// The file `name` in `dir`: strips (cdp-io's writer) or tiles of 16².
fn file(dir: &Path, name: &str, cols: usize, rows: usize, tiled: bool) -> std::path::PathBuf {
    let path = dir.join(name);
    let z = heights(cols, rows);
    if tiled {
        write_geotiff_tiled(&path, cols, rows, &z, GT, Some(32633), 16).unwrap();
    } else {
        write_geotiff(&path, cols, rows, &z, GT, Some(32633), None).unwrap();
    }
    path
}

#[test]
fn heights_read_on_demand_are_the_points_of_the_whole_file_reader() {
    let dir = tempfile::tempdir().unwrap();
    let (cols, rows) = (45, 37);
    for tiled in [false, true] {
        let path = file(dir.path(), &format!("g{tiled}.tif"), cols, rows, tiled);
        let list = read_points(&path, &ReadOptions::default()).unwrap();
        // No cache, about one 16² chunk, everything.
        for cache in [0, 1 << 10, 64 << 20] {
            let (cloud, reader) = read_grid_heights(&path, cache, 0, &mut |_, _| {})
                .unwrap()
                .expect("a float32 GeoTIFF without no-data");
            assert!(matches!(cloud.points, Points::Grid(_)));
            assert_eq!(cloud.grid, list.grid);
            assert_eq!(cloud.crs, list.crs);
            assert_eq!(cloud.points.len(), list.points.len());
            let bits = |q: [f64; 3]| q.map(f64::to_bits);
            for (i, q) in list.points.iter().enumerate() {
                assert_eq!(bits(cloud.points.get(i as u32)), bits(*q), "point {i}");
            }
            let all: Vec<[f64; 3]> = cloud.points.iter().collect();
            assert_eq!(all, list.points);
            // Runs across rows and chunks, read at once.
            for (first, n) in [(0, 1), (3, 40), (44, 2), (15, 17), (100, 400), (1600, 65)] {
                let mut z = vec![0.0; n];
                reader.read(first, &mut z);
                let want: Vec<f64> = list.points[first..first + n].iter().map(|q| q[2]).collect();
                assert_eq!(z, want, "cells {first}..{} (cache {cache})", first + n);
            }
            assert_eq!(reader.failure(), None);
        }
    }
}

#[test]
fn other_rasters_are_left_to_the_whole_file_reader() {
    let dir = tempfile::tempdir().unwrap();
    let z = heights(9, 7);
    let nodata = dir.path().join("nodata.tif");
    write_geotiff(&nodata, 9, 7, &z, GT, None, Some(-9999.0)).unwrap();
    assert!(read_grid_heights(&nodata, 1 << 20, 0, &mut |_, _| {})
        .unwrap()
        .is_none());
    // One row: its cells lie on a line.
    let row = dir.path().join("row.tif");
    write_geotiff(&row, 9, 1, &z[..9], GT, None, None).unwrap();
    assert!(read_grid_heights(&row, 1 << 20, 0, &mut |_, _| {})
        .unwrap()
        .is_none());
    // Not a GeoTIFF.
    assert!(
        read_grid_heights(&dir.path().join("a.xyz"), 1 << 20, 0, &mut |_, _| {})
            .unwrap()
            .is_none()
    );
    // float64 (GDAL, installed by scripts/test.sh).
    let plain = file(dir.path(), "plain.tif", 9, 7, false);
    let f64_tif = dir.path().join("f64.tif");
    let out = Command::new("gdal_translate")
        .args(["-q", "-ot", "Float64"])
        .arg(&plain)
        .arg(&f64_tif)
        .output()
        .expect("gdal_translate runs (scripts/test.sh installs gdal-bin)");
    assert!(out.status.success());
    assert!(read_grid_heights(&f64_tif, 1 << 20, 0, &mut |_, _| {})
        .unwrap()
        .is_none());
}

#[test]
fn a_bad_height_is_the_whole_file_readers_error() {
    let dir = tempfile::tempdir().unwrap();
    let (cols, rows) = (40, 35);
    let mut z = heights(cols, rows);
    // Two bad cells in two chunks of one chunk row: the first in row order is named.
    z[20 * cols + 30] = f32::INFINITY;
    z[21 * cols + 3] = f32::NAN;
    let path = dir.path().join("bad.tif");
    write_geotiff_tiled(&path, cols, rows, &z, GT, None, 16).unwrap();
    let whole = read_points(&path, &ReadOptions::default()).unwrap_err();
    let on_demand = read_grid_heights(&path, 1 << 20, 0, &mut |_, _| {}).unwrap_err();
    assert_eq!(on_demand.to_string(), whole.to_string());
    assert!(on_demand.to_string().contains("bad.tif"), "{on_demand}");
}

#[test]
fn a_read_that_fails_later_is_kept_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = file(dir.path(), "gone.tif", 45, 37, true);
    // No cache: every chunk is decoded from the file when it is read.
    let (cloud, reader) = read_grid_heights(&path, 0, 0, &mut |_, _| {})
        .unwrap()
        .unwrap();
    // The file cut short after it was opened.
    let f = std::fs::OpenOptions::new().write(true).open(&path).unwrap();
    f.set_len(200).unwrap();
    drop(f);
    let mut z = vec![0.0; 45 * 37];
    reader.read(0, &mut z);
    assert!(z.iter().any(|h| h.is_nan()));
    let failure = reader.failure().expect("the failed read kept");
    assert!(failure.contains("gone.tif"), "{failure}");
    assert_eq!(cloud.points.read_failure(), Some(failure));
}

#[test]
fn a_tiled_build_over_heights_read_on_demand_is_the_build_over_heights_held() {
    let dir = tempfile::tempdir().unwrap();
    let (cols, rows) = (97, 83);
    let path = file(dir.path(), "build.tif", cols, rows, true);
    let held =
        read_points_implicit_with_progress(&path, &ReadOptions::default(), &mut |_, _| {}).unwrap();
    assert!(matches!(held.points, Points::Grid(_)));
    let opts = BuildOptions {
        levels: "5%,2%,1%,0.5%".parse::<LevelSpec>().unwrap(),
        grid: held.grid,
        ..Default::default()
    };
    // Coarse levels of all the data then tiles, and every level from the tiles.
    for coarse in [16, 0] {
        let tiling = Tiling {
            coarse_vertices_per_tile: coarse,
            ..Tiling::new(32, 2)
        };
        let want = build_tiled(held.points.clone(), &opts, tiling, &mut |_| {}).unwrap();
        for cache in [1 << 12, 64 << 20] {
            let (cloud, reader) = read_grid_heights(&path, cache, 0, &mut |_, _| {})
                .unwrap()
                .unwrap();
            let got = build_tiled(cloud.points, &opts, tiling, &mut |_| {}).unwrap();
            assert!(got.levels.len() == 4 && want.levels.len() == 4);
            assert!(got == want, "coarse {coarse}, cache {cache}");
            assert_eq!(reader.failure(), None);
        }
    }
}

#[test]
fn heights_that_fit_the_hold_limit_are_left_to_the_caller() {
    let dir = tempfile::tempdir().unwrap();
    let (cols, rows) = (45, 37);
    let path = file(dir.path(), "held.tif", cols, rows, true);
    let bytes = 4 * (cols * rows) as u64;
    // Held when 4 B a cell fit the limit, read from the file when they do not.
    assert!(read_grid_heights(&path, 1 << 20, bytes, &mut |_, _| {})
        .unwrap()
        .is_none());
    assert!(read_grid_heights(&path, 1 << 20, bytes - 1, &mut |_, _| {})
        .unwrap()
        .is_some());
}
