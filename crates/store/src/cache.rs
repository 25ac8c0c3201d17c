//! Decoded triangle blocks kept in memory for the window queries of the [`Store`]s of one
//! file ([`Store::use_block_cache`]): a window meets some 35 blocks of about 512 triangles
//! (the fractal's finest level, 10,000-triangle windows), and neighbouring windows meet
//! the same ones, so a block decoded once (zstd frame, byte planes, deltas) answers the
//! windows after it without being read or decoded again.
//!
//! Bounded by bytes (the decoded vertices, coordinates and corners, plus an estimate of
//! the cache's own cost per entry); `quick_cache`'s CLOCK-Pro-like policy evicts first the
//! blocks asked once. A cache holds the blocks of one file: the first `Store` that uses it
//! ties it to its file (its creation time, counts and size), and a `Store` of another file
//! is refused.

use crate::block::Mesh;
use crate::read::Counts;
use crate::{Store, StoreError};
use quick_cache::sync::Cache;
use quick_cache::{OptionsBuilder, Weighter};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

/// What an entry costs beyond its decoded arrays: the key, the `Arc`, the vectors'
/// headers and the policy's links.
const ENTRY_OVERHEAD: u64 = 160;

/// `quick_cache`'s share for blocks asked again; the rest holds new ones until they are
/// asked again. Its default, 97 %, would push a new block out before the next window
/// over the same place asks it.
const HOT_ALLOCATION: f64 = 0.5;

#[derive(Clone)]
struct Weigh;

impl Weighter<u32, Arc<Mesh>> for Weigh {
    fn weight(&self, _: &u32, m: &Arc<Mesh>) -> u64 {
        (m.vertices.len() * 4 + m.coords.len() * 24 + m.corners.len() * 6) as u64 + ENTRY_OVERHEAD
    }
}

/// Which file a cache holds the blocks of.
#[derive(Clone, Debug, PartialEq)]
struct FileKey {
    created_at: String,
    counts: Counts,
    file_size: u64,
}

/// What a [`BlockCache`] holds and has done.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct BlockCacheStats {
    /// The bound, in bytes.
    pub capacity_bytes: u64,
    /// The weight held now (never above the bound).
    pub bytes: u64,
    pub blocks: usize,
    /// Blocks of window queries found decoded.
    pub hits: u64,
    /// Blocks read and decoded (and kept).
    pub misses: u64,
}

/// Decoded triangle blocks of one pyramid file, shared by the [`Store`]s that read it
/// (`Send + Sync`, behind an `Arc`).
pub struct BlockCache {
    inner: Cache<u32, Arc<Mesh>, Weigh>,
    file: Mutex<Option<FileKey>>,
    hits: AtomicU64,
    misses: AtomicU64,
}

impl std::fmt::Debug for BlockCache {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "BlockCache({:?})", self.stats())
    }
}

impl BlockCache {
    /// A cache of at most `capacity` bytes of decoded blocks.
    pub fn new(capacity: u64) -> BlockCache {
        let options = OptionsBuilder::new()
            // About blocks of 12 kB decoded (a rough estimate is enough).
            .estimated_items_capacity(((capacity / 12_000) as usize).max(16))
            .weight_capacity(capacity)
            .hot_allocation(HOT_ALLOCATION)
            .build()
            .expect("complete options");
        BlockCache {
            inner: Cache::with_options(options, Weigh, Default::default(), Default::default()),
            file: Mutex::new(None),
            hits: AtomicU64::new(0),
            misses: AtomicU64::new(0),
        }
    }

    pub fn stats(&self) -> BlockCacheStats {
        BlockCacheStats {
            capacity_bytes: self.inner.capacity(),
            bytes: self.inner.weight(),
            blocks: self.inner.len(),
            hits: self.hits.load(Ordering::Relaxed),
            misses: self.misses.load(Ordering::Relaxed),
        }
    }

    /// Ties the cache to the file of `info` if it is not tied yet; false if it holds the
    /// blocks of another file.
    fn admits(&self, key: FileKey) -> bool {
        let mut file = self.file.lock().unwrap_or_else(|e| e.into_inner());
        match &*file {
            Some(k) => *k == key,
            None => {
                *file = Some(key);
                true
            }
        }
    }

    /// The decoded block `first` if the cache has it (a hit).
    pub(crate) fn get(&self, first: u32) -> Option<Arc<Mesh>> {
        let m = self.inner.get(&first)?;
        self.hits.fetch_add(1, Ordering::Relaxed);
        Some(m)
    }

    /// Keeps the block `first`, just read and decoded (a miss).
    pub(crate) fn keep(&self, first: u32, mesh: Mesh) -> Arc<Mesh> {
        self.misses.fetch_add(1, Ordering::Relaxed);
        let m = Arc::new(mesh);
        self.inner.insert(first, m.clone());
        m
    }
}

impl Store {
    /// Makes the window queries of this store ([`Store::level_window`], [`Store::height`])
    /// take their decoded blocks from `cache` and keep there those they decode, shared with
    /// the other stores of the same file. Fails with
    /// [`StoreError::BlockCacheOfAnotherFile`] if the cache holds another file's blocks.
    pub fn use_block_cache(&mut self, cache: Arc<BlockCache>) -> Result<(), StoreError> {
        let info = self.info();
        let key = FileKey {
            created_at: info.created_at.clone(),
            counts: info.counts,
            file_size: info.file_size,
        };
        if !cache.admits(key) {
            return Err(StoreError::BlockCacheOfAnotherFile {
                path: info.path.clone(),
            });
        }
        self.block_cache = Some(cache);
        Ok(())
    }
}
