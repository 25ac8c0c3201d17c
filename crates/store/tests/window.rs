mod common;

use cdp_store::{write_pyramid, BlockCache, Pyramid, Store, StoreError, WriteOptions};
use common::{assert_indices, brute_window, quadtree, square};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::sync::Arc;

fn check(s: &Store, p: &Pyramid, k: u32, b: Option<[f64; 4]>) -> usize {
    let m = s.level_window(k, b).unwrap();
    let (tris, verts, cons) = brute_window(p, k, b);
    assert_eq!(m.triangles, tris, "level {k} window {b:?}");
    assert_eq!(
        m.vertices.iter().map(|v| v.0).collect::<Vec<_>>(),
        verts,
        "level {k} window {b:?}"
    );
    for (id, q) in &m.vertices {
        assert_eq!(*q, p.points[*id as usize]);
    }
    assert_eq!(m.constraints, cons, "level {k} window {b:?}");
    assert_eq!(m.epsilon, p.levels[k as usize].epsilon);
    assert_eq!(m.max_error, p.levels[k as usize].max_error);
    assert_indices(&m, &format!("level {k} window {b:?}"));
    if let Some(b) = b {
        let count = s.count_window(k, b).unwrap();
        assert!(count >= m.triangles.len() as u64);
        assert!(s.count_window_blocks(k, b).unwrap() >= count);
    }
    m.triangles.len()
}

#[test]
fn square_windows_match_brute_force() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("s.cdp");
    let p = square();
    write_pyramid(&path, &p, &WriteOptions::default(), &mut |_, _, _| {}).unwrap();
    let s = Store::open(&path).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    for k in 0..2 {
        check(&s, &p, k, None);
        for _ in 0..500 {
            // Coordinates on a 0.5 grid: many exact touches of vertices and edges.
            let mut c = || rng.gen_range(-2..24) as f64 * 0.5;
            let (x0, x1, y0, y1) = (c(), c(), c(), c());
            check(
                &s,
                &p,
                k,
                Some([x0.min(x1), y0.min(y1), x0.max(x1), y0.max(y1)]),
            );
        }
    }
}

#[test]
fn random_windows_match_brute_force() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("q.cdp");
    let p = quadtree(7, 16, 5, 0.45);
    assert!(p.triangles.len() > 5000, "{}", p.triangles.len());
    write_pyramid(&path, &p, &WriteOptions::default(), &mut |_, _, _| {}).unwrap();
    let s = Store::open(&path).unwrap();
    // The same queries through a cache of decoded blocks, small enough to evict, shared
    // by two stores.
    let cache = Arc::new(BlockCache::new(256 << 10));
    let cached: Vec<Store> = (0..2)
        .map(|_| {
            let mut c = Store::open(&path).unwrap();
            c.use_block_cache(cache.clone()).unwrap();
            c
        })
        .collect();
    let b = p.bounds;
    let (w, h) = (b.max_x - b.min_x, b.max_y - b.min_y);
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut nonempty = 0;
    let mut extra_candidates = 0u64;
    for k in 0..p.levels.len() as u32 {
        check(&s, &p, k, None);
        for i in 0..400 {
            let bbox = match i % 4 {
                // Anywhere, any size, partly outside the data.
                0 => {
                    let x = b.min_x - 0.1 * w + rng.gen::<f64>() * 1.2 * w;
                    let y = b.min_y - 0.1 * h + rng.gen::<f64>() * 1.2 * h;
                    let s = rng.gen::<f64>().powi(3) * w;
                    [x, y, x + s * rng.gen::<f64>(), y + s * rng.gen::<f64>()]
                }
                // Corners on data vertices: exact touches.
                1 => {
                    let a = p.points[rng.gen_range(0..p.points.len())];
                    let c = p.points[rng.gen_range(0..p.points.len())];
                    [a.x.min(c.x), a.y.min(c.y), a.x.max(c.x), a.y.max(c.y)]
                }
                // A degenerate window: a point, possibly a vertex.
                2 => {
                    let a = p.points[rng.gen_range(0..p.points.len())];
                    let (dx, dy) = if rng.gen_bool(0.5) {
                        (0.0, 0.0)
                    } else {
                        (rng.gen_range(-0.2..0.2), rng.gen_range(-0.2..0.2))
                    };
                    [a.x + dx, a.y + dy, a.x + dx, a.y + dy]
                }
                // Tiny windows, below the float32 resolution at these coordinates.
                _ => {
                    let a = p.points[rng.gen_range(0..p.points.len())];
                    let x = a.x + rng.gen_range(-0.3..0.3);
                    let y = a.y + rng.gen_range(-0.3..0.3);
                    [x, y, x + 1e-6, y + rng.gen_range(0.0..0.01)]
                }
            };
            let n = check(&s, &p, k, Some(bbox));
            let c = &cached[i % 2];
            assert_eq!(check(c, &p, k, Some(bbox)), n);
            let (x, y) = (bbox[0], bbox[1]);
            assert_eq!(
                c.height(k, x, y).unwrap().map(f64::to_bits),
                s.height(k, x, y).unwrap().map(f64::to_bits)
            );
            if n > 0 {
                nonempty += 1;
            }
            extra_candidates += s.count_window(k, bbox).unwrap() - n as u64;
        }
    }
    assert!(nonempty > 1000, "{nonempty}");
    let st = cache.stats();
    assert!(st.hits > 0 && st.misses > 0, "{st:?}");
    assert!(st.bytes <= st.capacity_bytes, "{st:?}");
    // Fewer blocks kept than decoded: the bound evicted some.
    assert!((st.blocks as u64) < st.misses, "{st:?}");
    // The float32 boxes are coarse here: the exact filter had work to do.
    assert!(extra_candidates > 0);
}

#[test]
fn a_block_cache_serves_one_file() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a.cdp"), dir.path().join("b.cdp"));
    write_pyramid(&a, &square(), &WriteOptions::default(), &mut |_, _, _| {}).unwrap();
    let q = quadtree(4, 16, 3, 0.45);
    write_pyramid(&b, &q, &WriteOptions::default(), &mut |_, _, _| {}).unwrap();
    let cache = Arc::new(BlockCache::new(1 << 20));
    let mut sa = Store::open(&a).unwrap();
    sa.use_block_cache(cache.clone()).unwrap();
    // Another store of the same file shares it; a store of another file is refused.
    Store::open(&a)
        .unwrap()
        .use_block_cache(cache.clone())
        .unwrap();
    let e = Store::open(&b).unwrap().use_block_cache(cache.clone());
    assert!(
        matches!(e, Err(StoreError::BlockCacheOfAnotherFile { .. })),
        "{e:?}"
    );
    let w = [0.0, 0.0, 5.0, 5.0];
    let first = sa.level_window(1, Some(w)).unwrap();
    let misses = cache.stats().misses;
    assert!(misses > 0 && cache.stats().hits == 0);
    // Asked again: the same answer, from the blocks kept.
    assert_eq!(sa.level_window(1, Some(w)).unwrap(), first);
    assert_eq!(cache.stats().misses, misses);
    assert_eq!(cache.stats().hits, misses);
}
