//! The cache of encoded window answers, against a real server on 127.0.0.1:0: cached
//! answers are the bytes of uncached ones, a replaced file is never answered from the
//! cache, `cache_bytes = 0` turns it off, the byte bound holds, and concurrent identical
//! misses are computed once.

mod common;

use cdp_server::{mesh_bin, mesh_json, CacheStats, Config};
use cdp_store::Store;
use common::*;
use std::sync::Arc;

fn with_cache(file: std::path::PathBuf, bytes: u64) -> Config {
    let mut c = Config::new(vec![file]);
    c.cache_bytes = bytes;
    c
}

fn stats(s: &Running) -> CacheStats {
    s.monitor.cache().expect("the cache is on")
}

fn x_cache(a: &Answer) -> Option<&str> {
    a.headers.get("x-cache").and_then(|v| v.to_str().ok())
}

/// Windows of the sample at fractions of its bounds.
fn window(store: &Store, fx: f64, fy: f64, fs: f64) -> [f64; 4] {
    let b = store.info().bounds;
    let (w, h) = (b.max_x - b.min_x, b.max_y - b.min_y);
    [
        b.min_x + fx * w,
        b.min_y + fy * h,
        b.min_x + (fx + fs) * w,
        b.min_y + (fy + fs) * h,
    ]
}

fn triangles_path(level: u32, bb: [f64; 4], format: &str) -> String {
    format!(
        "/api/pyramids/valley/levels/{level}/triangles?bbox={}{format}",
        bbox_query(bb)
    )
}

/// The bytes the server must send for a window, made directly on the store.
fn expected(store: &Store, level: u32, bb: [f64; 4], bin: bool) -> Vec<u8> {
    let m = store.level_window(level, Some(bb)).unwrap();
    if bin {
        mesh_bin(&m)
    } else {
        mesh_json(&m)
    }
}

async fn ok(s: &Running, path: &str, accept: Option<&str>) -> Answer {
    let a = s.request("GET", path, accept).await;
    assert_eq!(
        a.status,
        200,
        "{path}: {}",
        String::from_utf8_lossy(&a.body)
    );
    a
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn cached_answers_are_the_uncached_bytes() {
    let store = Store::open(&sample_file()).unwrap();
    let cached = start(Config::new(vec![sample_file()])).await;
    let uncached = start(with_cache(sample_file(), 0)).await;
    assert!(uncached.monitor.cache().is_none());
    assert_eq!(
        stats(&cached).capacity_bytes,
        cdp_server::DEFAULT_CACHE_MIB << 20
    );

    let mut keys = 0;
    for level in [0u32, 3, 5] {
        for (fx, fy, fs) in [(0.0, 0.0, 1.0), (0.2, 0.3, 0.3), (0.6, 0.1, 0.25)] {
            let bb = window(&store, fx, fy, fs);
            for (format, accept, bin) in [
                ("", None, false),
                ("&format=json", None, false),
                ("&format=bin", None, true),
                ("", Some("application/octet-stream"), true),
            ] {
                let path = triangles_path(level, bb, format);
                let want = expected(&store, level, bb, bin);
                let u = ok(&uncached, &path, accept).await;
                assert_eq!(x_cache(&u), None, "{path}");
                assert_eq!(u.body, want, "{path}: uncached");
                // The first of each (window, format) is computed, the others are hits.
                let first_of_format =
                    (format.is_empty() && accept.is_none()) || format == "&format=bin";
                let a = ok(&cached, &path, accept).await;
                let b = ok(&cached, &path, accept).await;
                assert_eq!(
                    x_cache(&a),
                    Some(if first_of_format { "miss" } else { "hit" }),
                    "{path} {accept:?}"
                );
                assert_eq!(
                    x_cache(&b),
                    Some("hit"),
                    "{path} {accept:?} {:?}",
                    cached.monitor.cache()
                );
                assert_eq!(a.body, want, "{path}: computed");
                assert_eq!(b.body, want, "{path}: cached");
                assert_eq!(a.content_type(), u.content_type(), "{path}");
                assert_eq!(b.content_type(), u.content_type(), "{path}");
                keys += first_of_format as u64;
            }
            // The same numbers written otherwise are the same question.
            let [x0, y0, x1, y1] = bb;
            let other = format!(
                "/api/pyramids/valley/levels/{level}/triangles?bbox=+{x0:e},{y0:.12},{x1},{y1}"
            );
            let a = ok(&cached, &other, None).await;
            assert_eq!(x_cache(&a), Some("hit"), "{other}");
            assert_eq!(a.body, expected(&store, level, bb, false));
        }
    }
    let st = stats(&cached);
    assert_eq!(st.misses, keys, "{st:?}");
    assert_eq!(st.entries as u64, keys, "{st:?}");
    assert_eq!(st.hits + st.coalesced, 9 * (4 * 2 + 1) - keys, "{st:?}");
    assert_eq!(st.not_kept, 0);

    // Errors are not cached: a level out of range, a window over the limit.
    let mut small = Config::new(vec![sample_file()]);
    small.max_triangles = 10;
    let s = start(small).await;
    let big = triangles_path(5, window(&store, 0.0, 0.0, 1.0), "");
    for _ in 0..2 {
        let a = s.get(&big).await;
        a.error(413);
        assert_eq!(x_cache(&a), None);
    }
    assert_eq!(
        s.get(&triangles_path(9, window(&store, 0.0, 0.0, 1.0), ""))
            .await
            .error(400)["levels"],
        6
    );
    assert_eq!(stats(&s).entries, 0);
    assert_eq!(stats(&s).misses, 0);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn concurrent_identical_misses_are_computed_once() {
    let store = Store::open(&sample_file()).unwrap();
    let s = Arc::new(start(Config::new(vec![sample_file()])).await);
    // The whole finest level: the slowest window of the sample.
    let bb = window(&store, -0.1, -0.1, 1.2);
    let want = Arc::new(expected(&store, 5, bb, false));
    let path = Arc::new(triangles_path(5, bb, ""));
    let mut tasks = Vec::new();
    for _ in 0..32 {
        let (s, path, want) = (s.clone(), path.clone(), want.clone());
        tasks.push(tokio::spawn(async move {
            let a = ok(&s, &path, None).await;
            assert_eq!(a.body, *want);
            x_cache(&a).map(str::to_string)
        }));
    }
    let mut misses = 0;
    for t in tasks {
        misses += (t.await.unwrap().as_deref() == Some("miss")) as u32;
    }
    let st = stats(&s);
    eprintln!("{st:?}");
    assert_eq!(misses, 1, "{st:?}");
    assert_eq!(st.misses, 1, "{st:?}");
    assert_eq!(st.hits + st.coalesced, 31, "{st:?}");
    assert_eq!(st.entries, 1);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_replaced_file_is_never_answered_from_the_cache() {
    let d = tempfile::tempdir().unwrap();
    let served = d.path().join("valley.cdp");
    std::fs::copy(sample_file(), &served).unwrap();
    let old_store = Store::open(&served).unwrap();
    let new_file = d.path().join("new.cdp");
    write(&new_file, &valley(LEVELS_B));
    let new_store = Store::open(&new_file).unwrap();
    let s = start(with_cache(served.clone(), 64 << 20)).await;

    let questions: Vec<(u32, [f64; 4], bool)> = [0u32, 1, 2]
        .into_iter()
        .flat_map(|level| {
            [(0.0, 0.0, 1.0), (0.3, 0.2, 0.4)]
                .map(|(fx, fy, fs)| (level, window(&old_store, fx, fy, fs)))
        })
        .flat_map(|(level, bb)| [(level, bb, false), (level, bb, true)])
        .collect();
    for q in &questions {
        let want = expected(&old_store, q.0, q.1, q.2);
        assert_ne!(
            want,
            expected(&new_store, q.0, q.1, q.2),
            "the files must differ"
        );
    }
    async fn ask_all(s: &Running, store: &Store, questions: &[(u32, [f64; 4], bool)], first: &str) {
        for &(level, bb, bin) in questions {
            let p = triangles_path(level, bb, if bin { "&format=bin" } else { "" });
            let want = expected(store, level, bb, bin);
            for expect in [first, "hit"] {
                let a = ok(s, &p, None).await;
                assert_eq!(x_cache(&a), Some(expect), "{p}: {:?}", s.monitor.cache());
                assert!(a.body == want, "{p}: not the answer of the file on disk");
            }
        }
    }
    let n = questions.len();
    ask_all(&s, &old_store, &questions, "miss").await;
    assert_eq!(stats(&s).entries, n);

    // Rebuilt in place (a new file renamed over the served one): every answer is the new
    // file's, computed anew, and the old file's entries are dropped.
    write(&served, &valley(LEVELS_B));
    ask_all(&s, &new_store, &questions, "miss").await;
    assert_eq!(stats(&s).entries, n, "{:?}", stats(&s));
    assert_eq!(stats(&s).misses, 2 * n as u64);

    // Something that is not a pyramid renamed over it: the version open goes on answering,
    // from the cache too.
    let junk = d.path().join("junk");
    std::fs::write(&junk, vec![0u8; 4096]).unwrap();
    std::fs::rename(&junk, &served).unwrap();
    ask_all(&s, &new_store, &questions, "hit").await;

    // The first file again (a copy: a new inode): its answers, computed anew.
    let back = d.path().join("back.cdp");
    std::fs::copy(sample_file(), &back).unwrap();
    std::fs::rename(&back, &served).unwrap();
    ask_all(&s, &old_store, &questions, "miss").await;
    let st = stats(&s);
    assert_eq!(st.entries, n, "{st:?}");
    assert_eq!(st.misses, 3 * n as u64, "{st:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn cache_bytes_0_turns_it_off() {
    let store = Store::open(&sample_file()).unwrap();
    let s = start(with_cache(sample_file(), 0)).await;
    assert!(s.monitor.cache().is_none());
    let bb = window(&store, 0.2, 0.2, 0.5);
    for (format, bin) in [("", false), ("&format=bin", true)] {
        let p = triangles_path(4, bb, format);
        for _ in 0..3 {
            let a = ok(&s, &p, None).await;
            assert_eq!(x_cache(&a), None, "{p}: {:?}", a.headers);
            assert_eq!(a.body, expected(&store, 4, bb, bin));
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_byte_bound_holds() {
    let store = Store::open(&sample_file()).unwrap();
    // 36 windows of the finest level on a 6 × 6 grid, and what their answers weigh.
    let mut questions = Vec::new();
    for i in 0..6 {
        for j in 0..6 {
            let bb = window(&store, i as f64 / 6.0, j as f64 / 6.0, 1.0 / 6.0);
            questions.push((bb, expected(&store, 5, bb, false)));
        }
    }
    let total: usize = questions.iter().map(|q| q.1.len()).sum();
    let largest = questions.iter().map(|q| q.1.len()).max().unwrap();
    let bound = (total / 5) as u64;
    assert!(largest as u64 * 3 < bound, "{largest} of {total}");
    let s = start(with_cache(sample_file(), bound)).await;
    assert_eq!(stats(&s).capacity_bytes, bound);

    let mut computed = 0;
    for round in 0..2 {
        for (bb, want) in &questions {
            let p = triangles_path(5, *bb, "");
            let a = ok(&s, &p, None).await;
            assert!(a.body == *want, "{p}");
            computed += (x_cache(&a) == Some("miss")) as usize;
            let st = stats(&s);
            assert!(st.bytes <= bound, "round {round}: {st:?}");
            if round == 0 && st.entries == 1 {
                // The weight counts the body's bytes.
                assert!(st.bytes >= want.len() as u64, "{st:?}");
            }
        }
    }
    let st = stats(&s);
    eprintln!("{st:?}, {computed} computed of {}", 2 * questions.len());
    assert!(st.bytes > bound / 2, "the cache is used: {st:?}");
    assert!(st.entries < questions.len(), "{st:?}");
    // Everything was asked twice and only about a fifth fits: most are computed again.
    assert!(
        computed > questions.len() * 3 / 2,
        "{computed} computed: {st:?}"
    );
    assert_eq!(st.not_kept, 0);

    // An answer heavier than the bound (so than half of it) is served and not kept.
    let whole = window(&store, -0.1, -0.1, 1.2);
    let want = expected(&store, 5, whole, false);
    assert!(want.len() as u64 > bound);
    for _ in 0..2 {
        let a = ok(&s, &triangles_path(5, whole, ""), None).await;
        assert_eq!(x_cache(&a), Some("miss"));
        assert!(a.body == want);
        assert!(stats(&s).bytes <= bound);
    }
    assert_eq!(stats(&s).not_kept, 2);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn decoded_blocks_are_shared_and_answer_the_same_bytes() {
    let store = Store::open(&sample_file()).unwrap();
    // No answer cache: every request reads its window, from the blocks kept or not.
    let blocks = start(with_cache(sample_file(), 0)).await;
    let mut config = with_cache(sample_file(), 0);
    config.block_cache_bytes = 0;
    let none = start(config).await;
    let block_stats = |s: &Running| {
        let m = s.monitor.clone();
        async move {
            tokio::task::spawn_blocking(move || m.block_caches())
                .await
                .unwrap()
        }
    };
    assert_eq!(block_stats(&none).await, vec![("valley".to_string(), None)]);
    for round in 0..2 {
        for level in [1u32, 4, 5] {
            for (fx, fy, fs) in [(0.0, 0.0, 1.0), (0.1, 0.5, 0.2), (0.4, 0.4, 0.3)] {
                let bb = window(&store, fx, fy, fs);
                for (format, bin) in [("&format=json", false), ("&format=bin", true)] {
                    let path = triangles_path(level, bb, format);
                    let want = expected(&store, level, bb, bin);
                    assert_eq!(ok(&blocks, &path, None).await.body, want, "{path}");
                    assert_eq!(ok(&none, &path, None).await.body, want, "{path}");
                }
            }
        }
        let s = block_stats(&blocks).await[0].1.expect("on by default");
        assert!(s.misses > 0, "{s:?}");
        // The second round (and the second format of each window) finds them decoded.
        assert!(s.hits >= s.misses, "round {round}: {s:?}");
        assert!(s.bytes <= s.capacity_bytes, "{s:?}");
    }
}
