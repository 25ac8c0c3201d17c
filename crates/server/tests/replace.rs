//! A pyramid file rebuilt (atomically replaced) under the server while clients read it:
//! every answer is entirely from the old file or entirely from the new one, and requests
//! made after the replacement see the new file, without a restart.

mod common;

use cdp_server::Config;
use cdp_store::Store;
use common::*;
use serde_json::Value;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Which file an answer came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Which {
    Old,
    New,
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn replaced_file_under_concurrent_reads() {
    replaced_under_concurrent_reads(cdp_server::DEFAULT_CACHE_MIB << 20).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn replaced_file_under_concurrent_reads_without_the_cache() {
    replaced_under_concurrent_reads(0).await;
}

/// With the answer cache of `cache_bytes` (0: none).
async fn replaced_under_concurrent_reads(cache_bytes: u64) {
    let d = tempfile::tempdir().unwrap();
    let served = d.path().join("valley.cdp");
    std::fs::copy(sample_file(), &served).unwrap();
    let new_pyramid = valley(LEVELS_B);
    let new_file = d.path().join("new.cdp");
    write(&new_file, &new_pyramid);

    // The questions, and their answers from either file.
    let old_store = Store::open(&served).unwrap();
    let new_store = Store::open(&new_file).unwrap();
    assert_eq!(old_store.info().levels.len(), 6);
    assert_eq!(new_store.info().levels.len(), 3);
    let b = old_store.info().bounds;
    let (w, h) = (b.max_x - b.min_x, b.max_y - b.min_y);
    let mut questions = Vec::new();
    for level in 0..3u32 {
        for (fx, fy, fs) in [
            (0.0, 0.0, 1.0),
            (0.2, 0.3, 0.4),
            (0.5, 0.1, 0.25),
            (0.6, 0.6, 0.4),
        ] {
            let bb = [
                b.min_x + fx * w,
                b.min_y + fy * h,
                b.min_x + (fx + fs) * w,
                b.min_y + (fy + fs) * h,
            ];
            let path = format!(
                "/api/pyramids/valley/levels/{level}/triangles?bbox={}",
                bbox_query(bb)
            );
            let old = expected_mesh(&old_store, level, bb);
            let new = expected_mesh(&new_store, level, bb);
            assert_ne!(old, new, "{path}: the two files must answer differently");
            assert_ne!(old["epsilon"], new["epsilon"]);
            questions.push((path, old, new));
        }
    }
    drop(new_store);
    let questions = Arc::new(questions);

    let mut config = Config::new(vec![served.clone()]);
    config.cache_bytes = cache_bytes;
    let s = Arc::new(start(config).await);
    assert_eq!(s.get_json("/api/pyramids").await[0]["levels"], 6);

    // Readers: each asks the questions in turn until told to stop (bounded in time and in
    // count), recording when each request started and which file answered it.
    let stop = Arc::new(AtomicBool::new(false));
    let log: Arc<Mutex<Vec<(Instant, Which, String)>>> = Arc::default();
    let mut readers = Vec::new();
    for r in 0..8 {
        let (s, q, stop, log) = (s.clone(), questions.clone(), stop.clone(), log.clone());
        readers.push(tokio::spawn(async move {
            let deadline = Instant::now() + Duration::from_secs(30);
            let mut i = r;
            let mut n = 0;
            while !stop.load(Ordering::Relaxed) && Instant::now() < deadline && n < 5000 {
                let (path, old, new) = &q[i % q.len()];
                let started = Instant::now();
                let a = s.get(path).await;
                assert_eq!(
                    a.status,
                    200,
                    "{path}: {}",
                    String::from_utf8_lossy(&a.body)
                );
                let got: Value = a.json();
                let which = if &got == old {
                    Which::Old
                } else if &got == new {
                    Which::New
                } else {
                    panic!(
                        "{path}: an answer from neither file (a mix?): epsilon {}",
                        got["epsilon"]
                    );
                };
                let version = a.headers["x-cdp-version"].to_str().unwrap().to_owned();
                log.lock().unwrap().push((started, which, version));
                i += 1;
                n += 1;
            }
        }));
    }

    // Let the readers run on the old file, then rebuild it in place (write_pyramid writes
    // a temporary file and renames it over the served one, as `cdp build --force` does).
    let wait_for = |n: usize| {
        let log = log.clone();
        async move {
            let t = Instant::now();
            while log.lock().unwrap().len() < n && t.elapsed() < Duration::from_secs(20) {
                tokio::time::sleep(Duration::from_millis(5)).await;
            }
        }
    };
    wait_for(100).await;
    let target = served.clone();
    tokio::task::spawn_blocking(move || write(&target, &new_pyramid))
        .await
        .unwrap();
    let replaced = Instant::now();
    let before = log.lock().unwrap().len();
    wait_for(before + 200).await;
    stop.store(true, Ordering::Relaxed);
    for r in readers {
        r.await.unwrap();
    }

    let log = log.lock().unwrap().clone();
    let old = log.iter().filter(|e| e.1 == Which::Old).count();
    let new = log.iter().filter(|e| e.1 == Which::New).count();
    // Each file's answers name one version of their own.
    for which in [Which::Old, Which::New] {
        let mut versions: Vec<&str> = log
            .iter()
            .filter(|e| e.1 == which)
            .map(|e| e.2.as_str())
            .collect();
        versions.dedup();
        versions.sort();
        versions.dedup();
        assert_eq!(
            versions.len(),
            1,
            "{which:?}: {versions:?} ({old} old, {new} new)"
        );
        assert!(versions[0].starts_with("file-"), "{versions:?}");
    }
    assert_ne!(
        log.iter().find(|e| e.1 == Which::Old).unwrap().2,
        log.iter().find(|e| e.1 == Which::New).unwrap().2
    );
    eprintln!(
        "{old} answers from the old file, {new} from the new one; cache: {:?}",
        s.monitor.cache()
    );
    if let Some(c) = s.monitor.cache() {
        // Both files' answers were cached and served from the cache.
        assert!(c.misses >= 2 * questions.len() as u64, "{c:?}");
        assert!(c.hits + c.coalesced > 200, "{c:?}");
        assert!(c.entries <= questions.len(), "old entries dropped: {c:?}");
    }
    assert!(old >= 100, "{old} answers from the old file");
    assert!(new >= 150, "{new} answers from the new file");
    let stale: Vec<_> = log
        .iter()
        .filter(|e| e.0 > replaced && e.1 == Which::Old)
        .collect();
    assert!(
        stale.is_empty(),
        "{} requests made after the replacement were answered from the old file",
        stale.len()
    );

    // The other routes see the new file too.
    assert_eq!(s.get_json("/api/pyramids").await[0]["levels"], 3);
    let info = s.get_json("/api/pyramids/valley").await;
    assert_eq!(info["levels"].as_array().unwrap().len(), 3);
    let e = s
        .get(&questions[0].0.replace("/levels/0/", "/levels/5/"))
        .await
        .error(400);
    assert!(e["error"].as_str().unwrap().contains("0 to 2"), "{e}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_broken_replacement_keeps_the_last_good_file() {
    let d = tempfile::tempdir().unwrap();
    let served = d.path().join("valley.cdp");
    std::fs::copy(sample_file(), &served).unwrap();
    let s = start(Config::new(vec![served.clone()])).await;
    let path = "/api/pyramids/valley/levels/1/triangles?bbox=500000,5200000,501000,5201000";
    let before = s.get_json(path).await;

    // Something that is not a pyramid renamed over the file: the open version goes on
    // answering.
    let junk = d.path().join("junk");
    std::fs::write(&junk, vec![0u8; 4096]).unwrap();
    std::fs::rename(&junk, &served).unwrap();
    for _ in 0..3 {
        assert_eq!(s.get_json(path).await, before);
    }
    assert_eq!(s.get_json("/api/pyramids").await[0]["levels"], 6);

    // Then a good one: picked up.
    write(&served, &valley(LEVELS_B));
    assert_eq!(s.get_json("/api/pyramids").await[0]["levels"], 3);
    assert_ne!(s.get_json(path).await, before);
}
