//! The shipped sample files in `data/`.

use std::path::{Path, PathBuf};

use cdp_io::{read_points, Duplicates, InputFormat, PointCloud, ReadError, ReadOptions};

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../data")
        .join(name)
}

fn read(name: &str) -> PointCloud {
    read_points(&data(name), &ReadOptions::default())
        .unwrap_or_else(|e| panic!("reading {name}: {e}"))
}

fn bits(points: &[[f64; 3]]) -> Vec<[u64; 3]> {
    points
        .iter()
        .map(|p| [p[0].to_bits(), p[1].to_bits(), p[2].to_bits()])
        .collect()
}

#[test]
fn jacksboro_tif_asc_xyz_are_bit_identical() {
    let tif = read("jacksboro.tif");
    let asc = read("jacksboro.asc");
    let xyz = read("jacksboro.xyz");
    assert_eq!(tif.points.len(), 138_632);
    assert_eq!(tif.format, InputFormat::GeoTiff);
    assert_eq!(asc.format, InputFormat::AsciiGrid);
    assert_eq!(xyz.format, InputFormat::Xyz);
    let t = bits(&tif.points);
    assert!(t == bits(&xyz.points), "tif and xyz points differ");
    assert!(t == bits(&asc.points), "tif and asc points differ");
    assert_eq!(tif.crs.as_deref(), Some("EPSG:4326"));
    assert!(asc
        .crs
        .as_deref()
        .unwrap()
        .starts_with("GEOGCS[\"GCS_WGS_1984\""));
    assert_eq!(xyz.crs, None);
    assert_eq!(xyz.grid, None);
    // Same geotransform from both grids.
    let g = tif.grid.unwrap();
    assert_eq!((g.cols, g.rows), (403, 344));
    assert!(!g.pixel_is_point);
    assert_eq!(
        g.geotransform,
        [
            -84.41375,
            0.0008333333333333334,
            0.0,
            36.73291666666667,
            0.0,
            -0.0008333333333333334
        ]
    );
    assert_eq!(asc.grid.unwrap(), g);
    assert_eq!(tif.points[0], [-84.41333333333333, 36.7325, 483.0]);
    assert_eq!(
        tif.points.last().unwrap()[..2],
        [-84.07833333333333, 36.446666666666665]
    );
    for pc in [&tif, &asc, &xyz] {
        assert_eq!(pc.merged_duplicates, 0);
        assert_eq!(pc.merged_conflicts, 0);
    }
    // cell_point reproduces the points.
    assert_eq!(g.cell_point(0, 0), [tif.points[0][0], tif.points[0][1]]);
    let last = g.cell_point(402, 343);
    assert_eq!([last[0], last[1]], tif.points.last().unwrap()[..2]);
}

#[test]
fn asc_top_edge_formula_matches_geotiff() {
    // y0 = yllcorner + nrows * cellsize reproduces the GeoTIFF origin bit for bit.
    let cellsize = 0.0008333333333333334f64;
    let y0 = 36.44625 + 344.0 * cellsize;
    assert_eq!(y0.to_bits(), 36.73291666666667f64.to_bits());
}

#[test]
fn valley_tif() {
    let v = read("valley.tif");
    assert_eq!(v.points.len(), 257 * 257);
    assert_eq!(v.points[0][..2], [500000.0, 5202560.0]);
    assert_eq!(v.points[256][..2], [502560.0, 5202560.0]);
    assert_eq!(v.points.last().unwrap()[..2], [502560.0, 5200000.0]);
    assert_eq!(v.crs.as_deref(), Some("EPSG:32633"));
    let (lo, hi) = v.points.iter().fold((f64::MAX, f64::MIN), |(lo, hi), p| {
        (lo.min(p[2]), hi.max(p[2]))
    });
    assert!(
        (338.0..338.02).contains(&lo) && (597.87..597.89).contains(&hi),
        "{lo} {hi}"
    );
}

#[test]
fn autzen_laz_all_points_and_ground() {
    let mean = read_points(
        &data("autzen_trim.laz"),
        &ReadOptions {
            duplicates: Duplicates::Mean,
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(mean.format, InputFormat::Las);
    // 110,000 points read, 7 pairs with different z merged.
    assert_eq!(
        mean.points.len() + mean.merged_conflicts + mean.merged_duplicates,
        110_000
    );
    assert_eq!(mean.merged_conflicts, 7);
    assert_eq!(mean.merged_duplicates, 0);
    assert_eq!(mean.points.len(), 110_000 - 7);
    let crs = mean.crs.as_deref().unwrap();
    assert!(crs.contains("Lambert_Conformal_Conic"), "{crs}");

    let ground = read_points(
        &data("autzen_trim.laz"),
        &ReadOptions {
            classes: Some(vec![2]),
            duplicates: Duplicates::Error,
        },
    )
    .unwrap();
    assert_eq!(ground.points.len(), 26_107);
    assert!(ground
        .points
        .iter()
        .all(|p| (406.26..=434.06).contains(&p[2])));

    let both = read_points(
        &data("autzen_trim.laz"),
        &ReadOptions {
            classes: Some(vec![1, 2]),
            duplicates: Duplicates::First,
        },
    )
    .unwrap();
    assert_eq!(both.points.len(), 110_000 - 7);
}

#[test]
fn autzen_laz_duplicates() {
    let path = data("autzen_trim.laz");
    let err = read_points(&path, &ReadOptions::default()).unwrap_err();
    let msg = err.to_string();
    assert!(matches!(err, ReadError::Duplicate { .. }), "{msg}");
    assert!(msg.contains("autzen_trim.laz"), "{msg}");
    assert!(msg.contains("duplicate point"), "{msg}");
    assert!(
        msg.contains("point index 3663") && msg.contains("point index 3798"),
        "{msg}"
    );
    assert!(msg.contains("z = 430.68"), "{msg}");

    let get = |d| {
        read_points(
            &path,
            &ReadOptions {
                duplicates: d,
                ..Default::default()
            },
        )
        .unwrap()
    };
    let (first, mean, min, max) = (
        get(Duplicates::First),
        get(Duplicates::Mean),
        get(Duplicates::Min),
        get(Duplicates::Max),
    );
    let n = first.points.len();
    assert_eq!(n, 110_000 - 7);
    let mut changed = 0;
    for i in 0..n {
        let (f, a, lo, hi) = (
            first.points[i],
            mean.points[i],
            min.points[i],
            max.points[i],
        );
        assert_eq!(f[..2], a[..2]);
        assert_eq!(f[..2], lo[..2]);
        assert_eq!(f[..2], hi[..2]);
        assert!(lo[2] <= a[2] && a[2] <= hi[2]);
        assert!(lo[2] <= f[2] && f[2] <= hi[2]);
        if lo[2] != hi[2] {
            changed += 1;
            assert!((a[2] - (lo[2] + hi[2]) / 2.0).abs() < 1e-9);
        }
    }
    assert_eq!(changed, 7);
    // The merged pair from the error message keeps the first point's position in the order.
    let i = first
        .points
        .iter()
        .position(|p| p[0] == 637117.71 && p[1] == 848967.48)
        .unwrap();
    assert_eq!(first.points[i][2], 430.68);
    assert_eq!(min.points[i][2], 430.68);
    assert!((max.points[i][2] - 455.15).abs() < 1e-9);
}
