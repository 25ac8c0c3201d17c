//! `cdp-bench kernel`: our CDT kernel against spade on the four cases of issue 2.

use std::time::Instant;

use anyhow::{bail, Result};
use cdp_cdt::{Cdt, Point};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::{json, Value};
use spade::{
    ConstrainedDelaunayTriangulation, DelaunayTriangulation, HierarchyHintGenerator, Point2,
    Triangulation,
};

use crate::measure::{child, median, peak_rss_mib, round};

const CASES: [&str; 4] = [
    "bulk_uniform",
    "incremental_uniform",
    "cdt_uniform_constraints",
    "bulk_grid",
];

pub fn run(points: usize, constraints: usize, runs: usize, only: Option<&str>) -> Result<()> {
    for case in CASES {
        if only.is_some_and(|o| !case.contains(o)) {
            continue;
        }
        let mut results: Vec<(Vec<f64>, f64, usize)> = Vec::new();
        for implementation in ["ours", "spade"] {
            let mut times = Vec::new();
            let mut rss: f64 = 0.0;
            let mut triangles = 0;
            for _ in 0..runs {
                let args = vec![
                    case.to_string(),
                    implementation.to_string(),
                    "--points".into(),
                    points.to_string(),
                    "--constraints".into(),
                    constraints.to_string(),
                ];
                let m = child(&args)?;
                times.push(m["seconds"].as_f64().unwrap_or(f64::NAN));
                rss = rss.max(m["peak_rss_mib"].as_f64().unwrap_or(f64::NAN));
                triangles = m["triangles"].as_u64().unwrap_or(0) as usize;
            }
            results.push((times, rss, triangles));
        }
        let (ours, peer) = (&results[0], &results[1]);
        let (ours_s, peer_s) = (median(ours.0.clone()), median(peer.0.clone()));
        let line = json!({
            "case": case,
            "points": points,
            "constraints": if case.starts_with("cdt") { constraints } else { 0 },
            "ours_s": round(ours_s, 4),
            "peer": "spade",
            "peer_s": round(peer_s, 4),
            "ratio": round(ours_s / peer_s, 3),
            "ours_peak_rss_mib": round(ours.1, 1),
            "peer_peak_rss_mib": round(peer.1, 1),
            "ours_triangles": ours.2,
            "peer_triangles": peer.2,
            "runs": runs,
        });
        println!("{line}");
    }
    Ok(())
}

fn uniform(n: usize, seed: u64) -> Vec<Point> {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| Point::new(r.gen::<f64>() * 1000.0, r.gen::<f64>() * 1000.0))
        .collect()
}

fn grid(n: usize) -> Vec<Point> {
    let side = (n as f64).sqrt().round() as usize;
    let mut out = Vec::with_capacity(side * side);
    for j in 0..side {
        for i in 0..side {
            out.push(Point::new(i as f64, j as f64));
        }
    }
    out
}

/// Non-crossing segments: edges of the Delaunay triangulation of a random subset.
fn segments(points: &[Point], count: usize, seed: u64) -> Vec<(u32, u32)> {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    let m = (2 * count).clamp(3, points.len());
    let ids: Vec<u32> = rand::seq::index::sample(&mut r, points.len(), m)
        .into_iter()
        .map(|i| i as u32)
        .collect();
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
    segs.sort_unstable();
    segs.dedup();
    rand::seq::SliceRandom::shuffle(segs.as_mut_slice(), &mut r);
    segs.truncate(count);
    segs
}

fn to_spade(points: &[Point]) -> Vec<Point2<f64>> {
    points.iter().map(|p| Point2::new(p.x, p.y)).collect()
}

/// One timed run of one implementation on one case, in this process.
pub fn one(case: &str, implementation: &str, n: usize, constraints: usize) -> Result<Value> {
    let points = if case.ends_with("grid") {
        grid(n)
    } else {
        uniform(n, 42)
    };
    let segs = if case.starts_with("cdt") {
        segments(&points, constraints, 7)
    } else {
        Vec::new()
    };
    let (seconds, triangles) = match (case, implementation) {
        ("bulk_uniform" | "bulk_grid", "ours") => {
            let t = Instant::now();
            let cdt = Cdt::bulk(points)?;
            (t.elapsed().as_secs_f64(), cdt.num_triangles())
        }
        ("bulk_uniform" | "bulk_grid", "spade") => {
            let pts = to_spade(&points);
            drop(points);
            let t = Instant::now();
            let dt = DelaunayTriangulation::<Point2<f64>>::bulk_load(pts)?;
            (t.elapsed().as_secs_f64(), dt.num_inner_faces())
        }
        ("incremental_uniform", "ours") => {
            let t = Instant::now();
            let mut cdt = Cdt::new();
            for p in &points {
                cdt.insert(*p, 0.0, None)?;
            }
            (t.elapsed().as_secs_f64(), cdt.num_triangles())
        }
        ("incremental_uniform", "spade") => {
            let pts = to_spade(&points);
            drop(points);
            let t = Instant::now();
            let mut dt =
                DelaunayTriangulation::<Point2<f64>, (), (), (), HierarchyHintGenerator<f64>>::new(
                );
            for p in pts {
                dt.insert(p)?;
            }
            (t.elapsed().as_secs_f64(), dt.num_inner_faces())
        }
        ("cdt_uniform_constraints", "ours") => {
            let t = Instant::now();
            let (cdt, _) = Cdt::bulk_with_constraints(points, &segs)?;
            (t.elapsed().as_secs_f64(), cdt.num_triangles())
        }
        ("cdt_uniform_constraints", "spade") => {
            let pts = to_spade(&points);
            drop(points);
            let edges: Vec<[usize; 2]> = segs
                .iter()
                .map(|&(a, b)| [a as usize, b as usize])
                .collect();
            let t = Instant::now();
            let cdt = ConstrainedDelaunayTriangulation::<Point2<f64>>::bulk_load_cdt(pts, edges)?;
            (t.elapsed().as_secs_f64(), cdt.num_inner_faces())
        }
        _ => bail!("unknown case {case} / implementation {implementation}"),
    };
    Ok(json!({"seconds": seconds, "triangles": triangles, "peak_rss_mib": peak_rss_mib()}))
}
