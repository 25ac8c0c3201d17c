//! Shared helpers for the kernel's tests: seeded inputs and triangle sets.
#![allow(dead_code)]

use std::collections::{BTreeSet, HashMap};

use cdp_cdt::{Cdt, Point, VertexId};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

pub fn uniform(n: usize, seed: u64) -> Vec<Point> {
    let mut r = rng(seed);
    (0..n)
        .map(|_| Point::new(r.gen::<f64>(), r.gen::<f64>()))
        .collect()
}

pub fn grid(cols: usize, rows: usize) -> Vec<Point> {
    let mut out = Vec::with_capacity(cols * rows);
    for j in 0..rows {
        for i in 0..cols {
            out.push(Point::new(i as f64, j as f64));
        }
    }
    out
}

/// A triangle as its vertex ids rotated so the smallest comes first (orientation kept).
pub fn canonical(t: [u32; 3]) -> [u32; 3] {
    let k = (0..3).min_by_key(|&i| t[i]).unwrap();
    [t[k], t[(k + 1) % 3], t[(k + 2) % 3]]
}

pub fn our_triangles(cdt: &Cdt) -> BTreeSet<[u32; 3]> {
    cdt.triangles()
        .map(|(_, [a, b, c])| canonical([a.0, b.0, c.0]))
        .collect()
}

fn key(x: f64, y: f64) -> (u64, u64) {
    (x.to_bits(), y.to_bits())
}

pub fn index_of(points: &[Point]) -> HashMap<(u64, u64), u32> {
    points
        .iter()
        .enumerate()
        .map(|(i, p)| (key(p.x, p.y), i as u32))
        .collect()
}

/// Spade's triangles, mapped back to input indices by position.
pub fn spade_triangles<T>(tri: &T, points: &[Point]) -> BTreeSet<[u32; 3]>
where
    T: spade::Triangulation<Vertex = spade::Point2<f64>>,
{
    let idx = index_of(points);
    tri.inner_faces()
        .map(|f| {
            let v = f.vertices().map(|v| {
                let p = v.position();
                idx[&key(p.x, p.y)]
            });
            canonical(v)
        })
        .collect()
}

pub fn to_spade(points: &[Point]) -> Vec<spade::Point2<f64>> {
    points
        .iter()
        .map(|p| spade::Point2::new(p.x, p.y))
        .collect()
}

/// Random non-crossing segments: edges of the Delaunay triangulation of a random subset,
/// which never cross each other (they may cross edges of the full set, which is the point).
pub fn noncrossing_segments(points: &[Point], count: usize, seed: u64) -> Vec<(u32, u32)> {
    let mut r = rng(seed);
    let m = (2 * count).min(points.len()).max(3);
    let mut ids: Vec<u32> = (0..points.len() as u32).collect();
    for i in 0..m {
        let j = r.gen_range(i..ids.len());
        ids.swap(i, j);
    }
    ids.truncate(m);
    let sub: Vec<Point> = ids.iter().map(|&i| points[i as usize]).collect();
    let cdt = Cdt::bulk(sub).expect("subset triangulates");
    let mut segs: Vec<(u32, u32)> = Vec::new();
    for (_, [a, b, c]) in cdt.triangles() {
        for (u, w) in [(a, b), (b, c), (c, a)] {
            if u < w {
                segs.push((ids[u.index()], ids[w.index()]));
            }
        }
    }
    segs.sort();
    segs.dedup();
    // Shuffle and keep `count`.
    for i in (1..segs.len()).rev() {
        let j = r.gen_range(0..=i);
        segs.swap(i, j);
    }
    segs.truncate(count);
    segs
}

pub fn assert_valid(cdt: &Cdt, what: &str) {
    let v = cdt.check();
    assert!(
        v.is_empty(),
        "{what}: {} violations, first: {:?}",
        v.len(),
        &v[..v.len().min(5)]
    );
}

pub fn vid(i: u32) -> VertexId {
    VertexId(i)
}
