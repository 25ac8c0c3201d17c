//! A bounded in-memory cache of encoded answers of the triangles route (JSON and binary
//! bodies), so that many clients browsing one terrain, asking the same windows, are
//! answered without a store query each.
//!
//! * **Key**: everything the body depends on: the pyramid, the **generation** of its open
//!   file (a new number each time a replaced file is opened, [`crate::pool::Pool`]), the
//!   level, the exact window (the bits of its four `f64`s, after parsing) and the format.
//!   `--max-triangles` only decides whether an answer is refused (413), and refusals are
//!   not cached.
//! * **Bound**: the sum of the entries' weights (body bytes plus [`ENTRY_OVERHEAD`]) never
//!   exceeds the capacity; the least valuable entries are evicted first (`quick_cache`'s
//!   CLOCK-Pro-like policy: an entry asked once goes before one asked again). An answer
//!   heavier than half a shard of the cache is served but not kept.
//! * **Single flight**: concurrent requests for a window not cached wait for the one that
//!   computes it, so a burst of identical cold requests costs one store query.
//! * **Invalidation**: a replaced file gets a new generation, so no request started after
//!   the replacement is picked up can match an entry of the old file; the entries of older
//!   generations are dropped when a request first sees the new one.

use axum::body::Bytes;
use quick_cache::sync::{Cache, DefaultLifecycle, PlaceholderGuard};
use quick_cache::{DefaultHashBuilder, OptionsBuilder, Weighter};
use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Mutex;

/// What an entry costs beyond its body: the key, the map slot and the policy's links
/// (a generous estimate, so that the bound holds for the process's memory too).
pub const ENTRY_OVERHEAD: u64 = 256;

/// The largest shard: a bigger cache is split into more shards (at most [`MAX_SHARDS`])
/// for less lock contention; an answer heavier than half a shard is not kept.
const SHARD_BYTES: u64 = 32 << 20;
const MAX_SHARDS: u64 = 8;
/// `quick_cache`'s share of a shard for "hot" entries (asked again since they were
/// cached); the rest is for new entries, which must be asked again before they are
/// pushed out of it to become hot. Its default, 97 %, leaves new entries so little room
/// (about 2 answers of 490 kB per shard) that a window asked by a second user a few seconds
/// after the first is already gone; half gives a new window the time of half the cache's
/// worth of other new answers, and keeps the other half safe from a scan of one-off
/// windows. It is also the heaviest entry kept.
const HOT_ALLOCATION: f64 = 0.5;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub(crate) enum BodyFormat {
    Json,
    Bin,
}

/// Everything that determines a body of the triangles route.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub(crate) struct Key {
    pyramid: String,
    generation: u64,
    level: u32,
    bbox: [u64; 4],
    format: BodyFormat,
}

impl Key {
    pub fn new(
        pyramid: &str,
        generation: u64,
        level: u32,
        bbox: [f64; 4],
        format: BodyFormat,
    ) -> Key {
        Key {
            pyramid: pyramid.to_string(),
            generation,
            level,
            bbox: bbox.map(f64::to_bits),
            format,
        }
    }

    pub fn generation(&self) -> u64 {
        self.generation
    }

    /// The same question asked of another version of the file.
    pub fn with_generation(&self, generation: u64) -> Key {
        Key {
            generation,
            ..self.clone()
        }
    }
}

#[derive(Clone)]
pub(crate) struct Weigh;

impl Weighter<Key, Bytes> for Weigh {
    fn weight(&self, key: &Key, body: &Bytes) -> u64 {
        body.len() as u64 + key.pyramid.len() as u64 + ENTRY_OVERHEAD
    }
}

type Inner = Cache<Key, Bytes, Weigh, DefaultHashBuilder, DefaultLifecycle<Key, Bytes>>;
pub(crate) type Guard<'a> =
    PlaceholderGuard<'a, Key, Bytes, Weigh, DefaultHashBuilder, DefaultLifecycle<Key, Bytes>>;

/// What the cache holds and has done since the server started.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CacheStats {
    /// The bound, in bytes (`--cache-mib`).
    pub capacity_bytes: u64,
    /// The weight held now: bodies plus [`ENTRY_OVERHEAD`] each; never above the bound.
    pub bytes: u64,
    pub entries: usize,
    /// Requests answered from an entry already there.
    pub hits: u64,
    /// Requests that waited for another request computing the same body and got its.
    pub coalesced: u64,
    /// Requests that computed their body (store query and encoding).
    pub misses: u64,
    /// Bodies computed but too heavy to keep.
    pub not_kept: u64,
    /// The heaviest entry kept, in bytes (half a shard).
    pub max_entry_bytes: u64,
}

pub(crate) struct BodyCache {
    inner: Inner,
    capacity: u64,
    max_entry: u64,
    hits: AtomicU64,
    coalesced: AtomicU64,
    misses: AtomicU64,
    not_kept: AtomicU64,
    /// Per pyramid, the newest generation seen: entries of older ones have been dropped.
    newest: Mutex<HashMap<String, u64>>,
}

/// What a lookup found.
pub(crate) enum Lookup<'a> {
    /// The body, cached (or computed meanwhile by a concurrent request).
    Found(Bytes),
    /// Not cached: compute it, then [`BodyCache::fill`] the guard (concurrent requests for
    /// the same key wait until then, or until it is dropped).
    Compute(Guard<'a>),
}

impl BodyCache {
    /// A cache of at most `capacity` bytes (`None` for 0: no cache).
    pub fn new(capacity: u64) -> Option<BodyCache> {
        if capacity == 0 {
            return None;
        }
        let shards = (capacity / SHARD_BYTES).clamp(1, MAX_SHARDS);
        // A power of two no larger (quick_cache rounds up otherwise).
        let shards = 1u64 << (63 - shards.leading_zeros());
        let shard_capacity = capacity / shards;
        let inner = Inner::with_options(
            OptionsBuilder::new()
                .shards(shards as usize)
                // About the entries of 16 kB (ghost tracking; a rough estimate is enough),
                // and at least 32 per shard so that quick_cache keeps the shards asked.
                .estimated_items_capacity(((capacity / 16_384) as usize).max(32 * shards as usize))
                .weight_capacity(shard_capacity * shards)
                .hot_allocation(HOT_ALLOCATION)
                .build()
                .expect("complete options"),
            Weigh,
            DefaultHashBuilder::default(),
            DefaultLifecycle::default(),
        );
        let max_entry = (inner.shard_capacity() as f64 * HOT_ALLOCATION) as u64;
        Some(BodyCache {
            capacity: inner.capacity(),
            inner,
            max_entry,
            hits: AtomicU64::new(0),
            coalesced: AtomicU64::new(0),
            misses: AtomicU64::new(0),
            not_kept: AtomicU64::new(0),
            newest: Mutex::new(HashMap::new()),
        })
    }

    /// The body of `key`, or a guard to compute it with (waiting first if another request
    /// is computing it).
    pub async fn lookup(&self, key: &Key) -> Lookup<'_> {
        self.saw_generation(&key.pyramid, key.generation);
        if let Some(b) = self.inner.get(key) {
            self.hits.fetch_add(1, Ordering::Relaxed);
            return Lookup::Found(b);
        }
        match self.inner.get_value_or_guard_async(key).await {
            Ok(b) => {
                self.coalesced.fetch_add(1, Ordering::Relaxed);
                Lookup::Found(b)
            }
            Err(g) => Lookup::Compute(g),
        }
    }

    /// Keeps the body computed for `guard`'s key (and hands it to the requests waiting).
    pub fn fill(&self, guard: Guard<'_>, body: Bytes) {
        self.count_miss(&body);
        let _ = guard.insert(body);
    }

    /// Keeps a body computed without a guard (the file was replaced between the lookup and
    /// the query: `key` is that of the version the body was read from).
    pub fn put(&self, key: Key, body: Bytes) {
        self.saw_generation(&key.pyramid, key.generation);
        self.count_miss(&body);
        self.inner.insert(key, body);
    }

    fn count_miss(&self, body: &Bytes) {
        self.misses.fetch_add(1, Ordering::Relaxed);
        // The weight as `Weigh` computes it, without the name (a few bytes).
        if body.len() as u64 + ENTRY_OVERHEAD > self.max_entry {
            self.not_kept.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Drops the entries of the older generations of `pyramid` the first time `generation`
    /// is seen.
    fn saw_generation(&self, pyramid: &str, generation: u64) {
        {
            let mut newest = self.newest.lock().unwrap_or_else(|e| e.into_inner());
            match newest.get_mut(pyramid) {
                Some(g) if *g >= generation => return,
                Some(g) => *g = generation,
                None => {
                    // The first request for this pyramid: nothing older can be cached.
                    newest.insert(pyramid.to_string(), generation);
                    return;
                }
            }
        }
        self.inner
            .retain(|k, _| k.pyramid != pyramid || k.generation >= generation);
    }

    pub fn stats(&self) -> CacheStats {
        CacheStats {
            capacity_bytes: self.capacity,
            bytes: self.inner.weight(),
            entries: self.inner.len(),
            hits: self.hits.load(Ordering::Relaxed),
            coalesced: self.coalesced.load(Ordering::Relaxed),
            misses: self.misses.load(Ordering::Relaxed),
            not_kept: self.not_kept.load(Ordering::Relaxed),
            max_entry_bytes: self.max_entry,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn key(i: u32) -> Key {
        Key::new("p", 1, 0, [i as f64, 0.0, 1.0, 1.0], BodyFormat::Json)
    }

    #[test]
    fn zero_is_no_cache() {
        assert!(BodyCache::new(0).is_none());
    }

    #[test]
    fn shards_and_bounds() {
        let c = BodyCache::new(256 << 20).unwrap();
        assert_eq!(c.inner.num_shards(), 8);
        assert_eq!(c.stats().capacity_bytes, 256 << 20);
        assert_eq!(c.stats().max_entry_bytes, 16 << 20);
        let c = BodyCache::new(1 << 20).unwrap();
        assert_eq!(c.inner.num_shards(), 1);
        assert_eq!(c.stats().capacity_bytes, 1 << 20);
        let c = BodyCache::new(100 << 20).unwrap();
        assert_eq!(c.inner.num_shards(), 2);
        assert!(c.stats().capacity_bytes <= 100 << 20);
    }

    #[test]
    fn bounded_by_bytes() {
        let c = BodyCache::new(100_000).unwrap();
        for i in 0..200 {
            c.put(
                key(i),
                Bytes::from(vec![0u8; 3_000 + (i as usize * 37) % 2_000]),
            );
            let s = c.stats();
            assert!(s.bytes <= 100_000, "{s:?}");
        }
        let s = c.stats();
        assert!(s.bytes > 50_000, "{s:?}");
        assert!(s.entries < 200 && s.entries > 10, "{s:?}");
        // Too heavy: served by the caller, not kept.
        c.put(key(1000), Bytes::from(vec![0u8; 60_000]));
        assert!(c.inner.get(&key(1000)).is_none());
        assert_eq!(c.stats().not_kept, 1);
    }

    #[test]
    fn a_new_generation_drops_the_old_entries() {
        let c = BodyCache::new(1 << 20).unwrap();
        c.put(key(1), Bytes::from_static(b"old"));
        c.put(key(2), Bytes::from_static(b"old"));
        let other = Key::new("q", 1, 0, [0.0; 4], BodyFormat::Bin);
        c.put(other.clone(), Bytes::from_static(b"q"));
        assert_eq!(c.stats().entries, 3);
        c.put(key(1).with_generation(2), Bytes::from_static(b"new"));
        assert_eq!(c.stats().entries, 2);
        assert!(c.inner.get(&key(1)).is_none());
        assert!(c.inner.get(&other).is_some());
        assert_eq!(
            c.inner.get(&key(1).with_generation(2)).as_deref(),
            Some(&b"new"[..])
        );
    }
}
