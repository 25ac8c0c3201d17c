//! Synthetic terrain for the benchmarks: a seeded diamond-square fractal DEM, written as a
//! float32 GeoTIFF (for cdp; in strips, or in tiles as `cdp-bench fractal` and `cdp-bench
//! memory` write it) and as a raw float32 grid (for the Python peers).

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

use anyhow::{bail, Context, Result};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The Hurst exponent of [`fractal_dem`]: each halving of the feature size multiplies the
/// random displacement by `2^-HURST`. Lower is rougher.
pub const HURST: f64 = 0.85;

/// The height range of [`fractal_dem`], in metres: its lowest cell is exactly `Z_MIN`, its
/// highest exactly `Z_MAX`.
pub const Z_MIN: f32 = 0.0;
pub const Z_MAX: f32 = 1000.0;

/// The side of the grid of [`fractal_dem`]: `2^size_exp + 1` (2049 for 11).
pub fn fractal_side(size_exp: u32) -> usize {
    (1usize << size_exp) + 1
}

/// A deterministic fractal DEM of `(2^size_exp + 1)^2` cells (2049 x 2049 for `size_exp = 11`),
/// row-major with row 0 north, heights from [`Z_MIN`] to [`Z_MAX`] metres. Diamond-square
/// midpoint displacement with Hurst exponent [`HURST`] and uniform displacements from a
/// ChaCha8 stream seeded with `seed`: the same `(size_exp, seed)` gives the same grid, bit for
/// bit, on every platform.
pub fn fractal_dem(size_exp: u32, seed: u64) -> Vec<f32> {
    fractal_dem_hurst(size_exp, seed, HURST)
}

/// [`fractal_dem`] with a chosen Hurst exponent (0 < `hurst` <= 1 is sensible).
pub fn fractal_dem_hurst(size_exp: u32, seed: u64, hurst: f64) -> Vec<f32> {
    assert!(
        (1..=15).contains(&size_exp),
        "size_exp {size_exp} not in 1..=15"
    );
    let n = fractal_side(size_exp);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut h = vec![0f64; n * n];
    let last = n - 1;
    for (r, c) in [(0, 0), (0, last), (last, 0), (last, last)] {
        h[r * n + c] = rng.gen_range(-1.0..1.0);
    }
    let decay = 0.5f64.powf(hurst);
    let mut amp = decay;
    let mut step = last;
    while step > 1 {
        let half = step / 2;
        // Diamond step: the centre of each square is the mean of its four corners.
        for r in (half..n).step_by(step) {
            for c in (half..n).step_by(step) {
                let mean = (h[(r - half) * n + c - half]
                    + h[(r - half) * n + c + half]
                    + h[(r + half) * n + c - half]
                    + h[(r + half) * n + c + half])
                    / 4.0;
                h[r * n + c] = mean + amp * rng.gen_range(-1.0..1.0);
            }
        }
        // Square step: each edge midpoint is the mean of its (up to four) diamond neighbours.
        for r in (0..n).step_by(half) {
            for c in ((r + half) % step..n).step_by(step) {
                let mut sum = 0.0;
                let mut k = 0.0;
                if r >= half {
                    sum += h[(r - half) * n + c];
                    k += 1.0;
                }
                if r + half < n {
                    sum += h[(r + half) * n + c];
                    k += 1.0;
                }
                if c >= half {
                    sum += h[r * n + c - half];
                    k += 1.0;
                }
                if c + half < n {
                    sum += h[r * n + c + half];
                    k += 1.0;
                }
                h[r * n + c] = sum / k + amp * rng.gen_range(-1.0..1.0);
            }
        }
        amp *= decay;
        step = half;
    }
    let (lo, hi) = h
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
            (lo.min(v), hi.max(v))
        });
    let scale = if hi > lo {
        f64::from(Z_MAX - Z_MIN) / (hi - lo)
    } else {
        0.0
    };
    h.iter()
        .map(|&v| (f64::from(Z_MIN) + (v - lo) * scale) as f32)
        .collect()
}

/// The tiles of [`Layout::Tiles`]: 256 x 256 cells (GDAL's default block).
pub const TILE: u32 = 256;

/// How [`write_geotiff`] stores the cells.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Layout {
    /// In strips ([`cdp_io::write_geotiff`]).
    Strips,
    /// In tiles of [`TILE`]² cells ([`cdp_io::write_geotiff_tiled`]).
    Tiles,
}

/// Writes a single-band float32 GeoTIFF without no-data cells, in strips or tiles.
pub fn write_geotiff(
    path: &Path,
    cols: usize,
    rows: usize,
    data: &[f32],
    geotransform: [f64; 6],
    epsg: Option<u16>,
    layout: Layout,
) -> Result<()> {
    match layout {
        Layout::Strips => cdp_io::write_geotiff(path, cols, rows, data, geotransform, epsg, None),
        Layout::Tiles => {
            cdp_io::write_geotiff_tiled(path, cols, rows, data, geotransform, epsg, TILE)
        }
    }
    .with_context(|| format!("writing {}", path.display()))
}

/// Writes `data` as headerless little-endian float32 (the layout the Python peers read with
/// `numpy.fromfile(path, "<f4").reshape(rows, cols)`), plus a sidecar `PATH.json` naming the
/// width and height.
pub fn write_raw_f32(path: &Path, cols: usize, rows: usize, data: &[f32]) -> Result<()> {
    if data.len() != cols * rows {
        bail!(
            "write_raw_f32: {} values for {cols} x {rows} cells",
            data.len()
        );
    }
    let file = File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let mut out = BufWriter::new(file);
    for v in data {
        out.write_all(&v.to_le_bytes())?;
    }
    out.flush()?;
    let mut side = path.as_os_str().to_owned();
    side.push(".json");
    let meta = serde_json::json!({
        "width": cols,
        "height": rows,
        "dtype": "<f4",
        "order": "row-major, row 0 north",
    });
    std::fs::write(&side, format!("{meta}\n"))
        .with_context(|| format!("writing {}", Path::new(&side).display()))?;
    Ok(())
}

/// Reads a grid written by [`write_raw_f32`].
#[cfg(test)]
pub fn read_raw_f32(path: &Path, cols: usize, rows: usize) -> Result<Vec<f32>> {
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    anyhow::ensure!(
        bytes.len() == cols * rows * 4,
        "{} has {} bytes, not {cols} x {rows} x 4",
        path.display(),
        bytes.len()
    );
    Ok(bytes
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect())
}

/// The geotransform `cdp-bench fractal` gives a grid: `cell`-metre cells, north-up, the
/// south-west corner at (500000, 5000000) (meant for EPSG:32633).
pub fn default_geotransform(rows: usize, cell: f64) -> [f64; 6] {
    [
        500_000.0,
        cell,
        0.0,
        5_000_000.0 + rows as f64 * cell,
        0.0,
        -cell,
    ]
}

/// `cdp-bench fractal`: writes `STEM.tif` (tiled, [`TILE`]² cells a tile) and `STEM.f32` (+
/// `STEM.f32.json`) and prints a JSON line describing them.
pub fn run(size_exp: u32, seed: u64, cell: f64, stem: &Path) -> Result<()> {
    let n = fractal_side(size_exp);
    let t = std::time::Instant::now();
    let z = fractal_dem(size_exp, seed);
    let gen_s = t.elapsed().as_secs_f64();
    let with_ext = |ext: &str| {
        let mut p = stem.as_os_str().to_owned();
        p.push(ext);
        std::path::PathBuf::from(p)
    };
    let (tif, raw) = (with_ext(".tif"), with_ext(".f32"));
    if let Some(dir) = tif.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)?;
    }
    write_geotiff(
        &tif,
        n,
        n,
        &z,
        default_geotransform(n, cell),
        Some(32633),
        Layout::Tiles,
    )?;
    write_raw_f32(&raw, n, n, &z)?;
    let line = serde_json::json!({
        "tif": tif,
        "tif_tile": TILE,
        "raw": raw,
        "width": n,
        "height": n,
        "size_exp": size_exp,
        "seed": seed,
        "hurst": HURST,
        "cell": cell,
        "z_min": Z_MIN,
        "z_max": Z_MAX,
        "generate_s": gen_s,
    });
    println!("{line}");
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use cdp_io::{read_points, PointCloud, ReadOptions};

    #[test]
    fn deterministic_and_in_range() {
        let a = fractal_dem(6, 7);
        assert_eq!(a.len(), 65 * 65);
        assert_eq!(a, fractal_dem(6, 7));
        assert_ne!(a, fractal_dem(6, 8));
        let lo = a.iter().copied().fold(f32::INFINITY, f32::min);
        let hi = a.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        assert_eq!((lo, hi), (Z_MIN, Z_MAX));
        // Not flat anywhere large: neighbouring cells differ.
        let same = a.windows(2).filter(|w| w[0] == w[1]).count();
        assert!(same < a.len() / 100, "{same} equal neighbours");
        assert_eq!(fractal_side(11), 2049);
    }

    #[test]
    fn geotiff_round_trip_through_cdp_io() {
        let d = tempfile::tempdir().unwrap();
        // 129 x 129 float32: several strips.
        let n = fractal_side(7);
        let z = fractal_dem(7, 3);
        let gt = default_geotransform(n, 10.0);
        let path = d.path().join("f.tif");
        write_geotiff(&path, n, n, &z, gt, Some(32633), Layout::Strips).unwrap();
        let pc = read_points(&path, &ReadOptions::default()).unwrap();
        assert_eq!(pc.crs.as_deref(), Some("EPSG:32633"));
        let g = pc.grid.unwrap();
        assert_eq!((g.cols, g.rows, g.pixel_is_point), (n, n, false));
        assert_eq!(g.geotransform, gt);
        assert_eq!(pc.points.len(), n * n);
        for r in 0..n {
            for c in 0..n {
                let p = pc.points[r * n + c];
                let x = 500_000.0 + (c as f64 + 0.5) * 10.0;
                let y = 5_000_000.0 + n as f64 * 10.0 - (r as f64 + 0.5) * 10.0;
                assert_eq!(p, [x, y, f64::from(z[r * n + c])], "cell ({c}, {r})");
            }
        }
        // Row 0 is the northern row.
        assert!(pc.points[0][1] > pc.points[n * n - 1][1]);

        // A rotated grid goes through ModelTransformation; no CRS.
        let gt = [1000.0, 8.0, 6.0, 2000.0, 6.0, -8.0];
        write_geotiff(&path, n, n, &z, gt, None, Layout::Strips).unwrap();
        let pc = read_points(&path, &ReadOptions::default()).unwrap();
        assert_eq!(pc.crs, None);
        let g = pc.grid.unwrap();
        assert_eq!(g.geotransform, gt);
        assert_eq!(pc.points[n + 2], {
            let [x, y] = g.cell_point(2, 1);
            [x, y, f64::from(z[n + 2])]
        });
    }

    #[test]
    fn tiled_geotiff_reads_as_the_strips() {
        let d = tempfile::tempdir().unwrap();
        // 513 x 513: 3 x 3 tiles of 256, the last ones one cell wide.
        let n = fractal_side(9);
        let z = fractal_dem(9, 3);
        let gt = default_geotransform(n, 10.0);
        let (strips, tiles) = (d.path().join("s.tif"), d.path().join("t.tif"));
        write_geotiff(&strips, n, n, &z, gt, Some(32633), Layout::Strips).unwrap();
        write_geotiff(&tiles, n, n, &z, gt, Some(32633), Layout::Tiles).unwrap();
        let grid = cdp_io::GeoTiffGrid::open(&tiles).unwrap();
        assert!(grid.is_tiled());
        assert_eq!(grid.chunk_size(), (TILE as usize, TILE as usize));
        let a = read_points(&strips, &ReadOptions::default()).unwrap();
        let b = read_points(&tiles, &ReadOptions::default()).unwrap();
        assert_eq!(
            a,
            PointCloud {
                source: a.source.clone(),
                ..b
            }
        );
    }

    #[test]
    fn raw_round_trip() {
        let d = tempfile::tempdir().unwrap();
        let z = fractal_dem(3, 1);
        let path = d.path().join("f.f32");
        write_raw_f32(&path, 9, 9, &z).unwrap();
        assert_eq!(std::fs::metadata(&path).unwrap().len(), 9 * 9 * 4);
        assert_eq!(read_raw_f32(&path, 9, 9).unwrap(), z);
        let meta: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(d.path().join("f.f32.json")).unwrap())
                .unwrap();
        assert_eq!(
            (meta["width"].as_u64(), meta["height"].as_u64()),
            (Some(9), Some(9))
        );
        assert!(write_raw_f32(&path, 9, 8, &z).is_err());
    }
}
