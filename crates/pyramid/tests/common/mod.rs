//! Shared by the pyramid's test files: sample paths, the check assertion, synthetic inputs.
#![allow(dead_code)]

use cdp_pyramid::{check, Pyramid};

pub fn data(name: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../data")
        .join(name)
}

/// The lines of the sample breakline file `name`, as the builder takes them.
pub fn breaklines_of(name: &str) -> Vec<cdp_pyramid::breaklines::Line> {
    cdp_io::read_breaklines(&data(name))
        .unwrap()
        .lines
        .into_iter()
        .map(cdp_pyramid::breaklines::Line::from)
        .collect()
}

/// The pyramid passes its check (the first violations in the message otherwise).
#[track_caller]
pub fn assert_checks(p: &Pyramid, what: &str) {
    let v = check(p);
    assert!(
        v.is_empty(),
        "{what}: {} violations: {:#?}",
        v.len(),
        &v[..v.len().min(10)]
    );
}

/// A tilted plane on a 101 × 101 grid with a V-shaped channel along a meandering line the
/// grid does not resolve, and the channel's thalweg: 201 3D vertices falling from west to
/// east.
pub fn channel() -> (Vec<[f64; 3]>, Vec<[f64; 3]>) {
    let centre = |x: f64| 50.0 + 12.0 * (x / 17.0).sin();
    let mut pts = Vec::new();
    for j in 0..101 {
        for i in 0..101 {
            let (x, y) = (i as f64, j as f64);
            let d = (y - centre(x)).abs();
            pts.push([
                x,
                y,
                100.0 - 0.2 * x + 0.5 * d.min(20.0) + 3.0 * ((x + y) / 9.0).sin(),
            ]);
        }
    }
    let river: Vec<[f64; 3]> = (0..=200)
        .map(|k| {
            let x = k as f64 * 0.5;
            [x, centre(x) + 0.25, 100.0 - 0.2 * x - 4.0]
        })
        .collect();
    (pts, river)
}

/// `n` random points on 1 km² at UTM-like coordinates over a wavy surface (with noise).
pub fn scattered(n: usize, seed: u64) -> Vec<[f64; 3]> {
    use rand::{Rng, SeedableRng};
    let mut r = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            let (x, y) = (
                r.gen::<f64>() * 1000.0 + 6.0e5,
                r.gen::<f64>() * 1000.0 + 5.0e6,
            );
            let z =
                100.0 * ((x - 6.0e5) / 150.0).sin() * ((y - 5.0e6) / 90.0).cos() + r.gen::<f64>();
            [x, y, z]
        })
        .collect()
}

/// The signed area of a ring of `[x, y, z]` (positive counter-clockwise), taken about its
/// first vertex.
pub fn ring_area(r: &[[f64; 3]]) -> f64 {
    (0..r.len())
        .map(|i| {
            let (a, b) = (r[i], r[(i + 1) % r.len()]);
            (a[0] - r[0][0]) * (b[1] - r[0][1]) - (b[0] - r[0][0]) * (a[1] - r[0][1])
        })
        .sum::<f64>()
        / 2.0
}

/// The area of the level-`k` triangles of `p` (their signed areas added).
pub fn level_area(p: &Pyramid, k: u32) -> f64 {
    p.level_triangles(k)
        .map(|t| {
            let v = p.triangles[t as usize].v.map(|v| p.points[v as usize]);
            ((v[1].x - v[0].x) * (v[2].y - v[0].y) - (v[2].x - v[0].x) * (v[1].y - v[0].y)) / 2.0
        })
        .sum()
}

/// A north-up grid of `cols × rows` 10 m cells (pixel-is-area) from (500000, 4000000).
pub fn layout_10m(cols: usize, rows: usize) -> cdp_pyramid::GridLayout {
    cdp_pyramid::GridLayout {
        cols,
        rows,
        geotransform: [500_000.0, 10.0, 0.0, 4_000_000.0, 0.0, -10.0],
        pixel_is_point: false,
        origin: [0, 0],
    }
}
