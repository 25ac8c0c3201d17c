//! Times writing and reading a generated pyramid:
//! `cargo run --release -p cdp-store --example write_speed -- [CELLS] [LEVELS] [PATH]`.
//! CELLS×CELLS level-0 cells, each split in 4 on every next level (default 77 and 4:
//! about 1.0M triangles). With `--real` (anywhere), the pyramid is reshaped like a real
//! one over a 2049×2049 grid: padded to 4,198,401 points (the extra ones never vertices)
//! and 1,874,675 links, without constraint edges. `--write-only` skips the reads.

#[path = "../tests/common/mod.rs"]
mod common;

use cdp_store::{write_pyramid, Link, Pyramid, Store, WriteOptions};
use rand::{Rng, SeedableRng};
use std::time::Instant;

/// Pads `p` to `points` points (never vertices, inside the bounds) and `links` links
/// (random, kept sorted and unique) and drops its constraint edges.
fn reshape(p: &mut Pyramid, points: usize, links: usize) {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let b = p.bounds;
    while p.points.len() < points {
        p.points.push(common::pt(
            rng.gen_range(b.min_x..=b.max_x),
            rng.gen_range(b.min_y..=b.max_y),
            rng.gen_range(b.min_z..=b.max_z),
        ));
        p.point_first_level.push(None);
    }
    let nt = p.triangles.len() as u32;
    while p.links.len() < links {
        for _ in p.links.len()..links {
            let parent = rng.gen_range(0..nt);
            let child = rng.gen_range(0..nt);
            p.links.push(Link { parent, child });
        }
        p.links.sort_unstable();
        p.links.dedup();
    }
    p.edges.clear();
    p.bounds = common::bounds_of(&p.points);
}

fn main() {
    let mut args: Vec<String> = std::env::args().collect();
    let real = args.iter().any(|a| a == "--real");
    let write_only = args.iter().any(|a| a == "--write-only");
    args.retain(|a| a != "--real" && a != "--write-only");
    let cells: u32 = args.get(1).map_or(77, |a| a.parse().expect("CELLS"));
    let levels: u32 = args.get(2).map_or(4, |a| a.parse().expect("LEVELS"));
    let dir = tempfile::tempdir().expect("tempdir");
    let path = args
        .get(3)
        .map_or_else(|| dir.path().join("bench.cdp"), Into::into);

    let t = Instant::now();
    let mut p = common::quadtree(1, cells, levels, 1.0);
    if real {
        reshape(&mut p, 4_198_401, 1_874_675);
    }
    println!(
        "generated {} points, {} triangles, {} edges, {} links in {:.2?}",
        p.points.len(),
        p.triangles.len(),
        p.edges.len(),
        p.links.len(),
        t.elapsed()
    );

    let t = Instant::now();
    let mut stage_start = Instant::now();
    let mut in_stages = 0.0;
    write_pyramid(
        &path,
        &p,
        &WriteOptions {
            force: true,
            ..Default::default()
        },
        &mut |stage, done, total| {
            if done == 0 {
                stage_start = Instant::now();
            } else if done == total {
                let d = stage_start.elapsed();
                in_stages += d.as_secs_f64();
                println!("  {stage:?}: {total} in {d:.2?}");
            }
        },
    )
    .expect("write");
    let w = t.elapsed().as_secs_f64();
    println!("  outside the stages: {:.2} s", w - in_stages);
    let size = std::fs::metadata(&path).expect("written").len();
    println!(
        "write: {w:.2} s, {:.0} points/s, {:.0} triangles/s, {:.1} MB",
        p.points.len() as f64 / w,
        p.triangles.len() as f64 / w,
        size as f64 / 1e6
    );
    if write_only {
        return;
    }

    let t = Instant::now();
    let s = Store::open(&path).expect("open");
    println!("open: {:.2?}", t.elapsed());
    let t = Instant::now();
    let back = s.read_pyramid().expect("read");
    println!("read_pyramid: {:.2?}", t.elapsed());
    assert!(back == p, "round trip");
    let finest = levels - 1;
    let t = Instant::now();
    let m = s.level_window(finest, None).expect("level");
    println!(
        "level_window({finest}, None): {} triangles in {:.2?}",
        m.triangles.len(),
        t.elapsed()
    );
    let b = p.bounds;
    let (w, h) = (b.max_x - b.min_x, b.max_y - b.min_y);
    let t = Instant::now();
    let mut n = 0;
    for i in 0..100 {
        let x = b.min_x + w * (i as f64 / 100.0) * 0.95;
        let y = b.min_y + h * ((i * 37 % 100) as f64 / 100.0) * 0.95;
        n += s
            .level_window(finest, Some([x, y, x + w * 0.05, y + h * 0.05]))
            .expect("window")
            .triangles
            .len();
    }
    println!(
        "100 windows of 5%×5% on level {finest}: {n} triangles in {:.2?}",
        t.elapsed()
    );
}
