//! Open pyramid files: a small pool of read-only [`Store`]s per file, replaced by a fresh
//! pool when the file on disk is replaced (a rebuild renames a new file over it).
//!
//! [`Store`] is `Send` but not `Sync`, so a request checks one out of the pool, uses it on
//! a blocking thread and gives it back. Every answer is made from one `Store`, that is one
//! open file: a file renamed over the served path does not change what an open `Store`
//! reads (the old inode stays readable while it is open), so no answer mixes two files.

use cdp_store::{BlockCache, Store, StoredInfo};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

/// What identifies one version of a file on disk: device, inode, modification time and
/// size. A rebuild (a new file renamed over the old one) changes the inode.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FileId {
    dev: u64,
    ino: u64,
    mtime_ns: i128,
    size: u64,
}

impl FileId {
    pub fn of(path: &Path) -> std::io::Result<FileId> {
        let md = std::fs::metadata(path)?;
        let mtime_ns = md
            .modified()
            .ok()
            .and_then(|t| {
                t.duration_since(std::time::UNIX_EPOCH)
                    .ok()
                    .map(|d| d.as_nanos() as i128)
            })
            .unwrap_or(0);
        #[cfg(unix)]
        let (dev, ino) = {
            use std::os::unix::fs::MetadataExt;
            (md.dev(), md.ino())
        };
        #[cfg(not(unix))]
        let (dev, ino) = (0, 0);
        Ok(FileId {
            dev,
            ino,
            mtime_ns,
            size: md.len(),
        })
    }
}

/// The open `Store`s of one version of a pyramid file.
pub struct Pool {
    pub id: FileId,
    /// The file's summary, as read by the first `Store` of the pool.
    pub info: Arc<StoredInfo>,
    /// The `info --json` text of this version, built once.
    pub info_json: Arc<str>,
    /// Increases by one for each version of the file opened while the server runs.
    pub generation: u64,
    /// The decoded blocks of this version, shared by its stores (`None`: no cache).
    pub blocks: Option<Arc<BlockCache>>,
    idle: Mutex<Vec<Store>>,
    max_idle: usize,
}

impl Pool {
    /// `store`, reading this pool's version of the file, made to share its block cache.
    fn adopt(&self, mut store: Store) -> Store {
        if let Some(c) = &self.blocks {
            if let Err(e) = store.use_block_cache(c.clone()) {
                // Not reached: the pool's stores read one version of the file. Served
                // without the cache rather than refused.
                eprintln!("cdp serve: {e}");
            }
        }
        store
    }

    fn give_back(&self, store: Store) {
        let mut idle = self.idle.lock().unwrap_or_else(|e| e.into_inner());
        if idle.len() < self.max_idle {
            idle.push(store);
        }
    }

    fn take(&self) -> Option<Store> {
        self.idle.lock().unwrap_or_else(|e| e.into_inner()).pop()
    }
}

/// A `Store` checked out of a pool; it goes back to its pool when dropped. The pool is the
/// one of the file version the store reads, even if a newer version has replaced it since.
pub struct Lease {
    pool: Arc<Pool>,
    store: Option<Store>,
}

impl Lease {
    pub fn store(&self) -> &Store {
        self.store.as_ref().expect("present until dropped")
    }

    /// The pool of the file version this store reads (its `info` describes this store).
    pub fn pool(&self) -> &Arc<Pool> {
        &self.pool
    }

    pub fn info(&self) -> &StoredInfo {
        &self.pool.info
    }
}

impl Drop for Lease {
    fn drop(&mut self) {
        if let Some(s) = self.store.take() {
            self.pool.give_back(s);
        }
    }
}

/// Why no `Store` could be had for a request.
#[derive(Debug)]
pub enum CheckoutError {
    /// The file cannot be opened (and no earlier version is open to answer from).
    Unavailable(String),
}

struct Current {
    pool: Arc<Pool>,
    /// A version of the file that failed to open, so that it is not retried on every
    /// request; the current pool goes on answering meanwhile.
    failed: Option<FileId>,
}

/// One served pyramid file: its name, path and the pool of its current version.
pub struct PyramidFile {
    pub name: String,
    pub path: PathBuf,
    current: Mutex<Current>,
    max_idle: usize,
    block_cache_bytes: u64,
}

/// How often a checkout retries when the file changes while a `Store` is being opened.
const RETRIES: usize = 8;

impl PyramidFile {
    /// Opens the file (it must be a pyramid) and makes its first pool, whose stores share
    /// a cache of `block_cache_bytes` of decoded blocks (0: none).
    pub fn open(
        name: String,
        path: PathBuf,
        max_idle: usize,
        block_cache_bytes: u64,
    ) -> Result<PyramidFile, String> {
        let (store, id) = open_verified(&path)?;
        let pool = new_pool(store, id, 1, max_idle, block_cache_bytes);
        Ok(PyramidFile {
            name,
            path,
            current: Mutex::new(Current { pool, failed: None }),
            max_idle: max_idle.max(1),
            block_cache_bytes,
        })
    }

    /// The pool of the version of the file currently on disk (after opening it if it is
    /// new); the last version that opened if the file is missing or does not open.
    /// Blocking: call it on a blocking thread.
    pub fn pool(&self) -> Arc<Pool> {
        let on_disk = FileId::of(&self.path).ok();
        let (pool, failed) = {
            let c = self.lock();
            (c.pool.clone(), c.failed)
        };
        let Some(id) = on_disk else { return pool };
        if id == pool.id || Some(id) == failed {
            return pool;
        }
        match open_verified(&self.path) {
            Ok((store, id)) => self.install(store, id),
            Err(e) => {
                eprintln!(
                    "cdp serve: {}: keeping the version already open: {e}",
                    self.path.display()
                );
                let mut c = self.lock();
                c.failed = Some(id);
                c.pool.clone()
            }
        }
    }

    /// The pool [`PyramidFile::pool`] would return, if that needs no open: the file on disk
    /// is the version already open (or is missing, or is a version that failed to open,
    /// and the open one goes on answering). `None` if the file was replaced by a version
    /// not opened yet. One `stat` of the file and no open: quick enough for the async
    /// threads (the cache's hits do not go to a blocking thread).
    pub fn pool_if_current(&self) -> Option<Arc<Pool>> {
        let on_disk = FileId::of(&self.path).ok();
        let c = self.lock();
        match on_disk {
            Some(id) if id != c.pool.id && Some(id) != c.failed => None,
            _ => Some(c.pool.clone()),
        }
    }

    /// A `Store` of the current version of the file. Blocking.
    pub fn checkout(&self) -> Result<Lease, CheckoutError> {
        let mut last_err = String::new();
        for _ in 0..RETRIES {
            let pool = self.pool();
            if let Some(store) = pool.take() {
                return Ok(Lease {
                    pool,
                    store: Some(store),
                });
            }
            // No idle store: open one more, for this pool only if it reads the same file.
            match open_verified(&self.path) {
                Ok((store, id)) if id == pool.id => {
                    let store = pool.adopt(store);
                    return Ok(Lease {
                        pool,
                        store: Some(store),
                    });
                }
                Ok((store, id)) => {
                    // The file was replaced meanwhile: this store starts the new pool.
                    let pool = self.install(store, id);
                    if let Some(store) = pool.take() {
                        return Ok(Lease {
                            pool,
                            store: Some(store),
                        });
                    }
                }
                Err(e) => last_err = e,
            }
        }
        Err(CheckoutError::Unavailable(format!(
            "{} cannot be opened: {last_err}",
            self.path.display()
        )))
    }

    /// Makes the pool of `store` (which reads version `id`) the current one, unless a pool
    /// of that version is already current; returns the current pool.
    fn install(&self, store: Store, id: FileId) -> Arc<Pool> {
        let mut c = self.lock();
        if c.pool.id == id {
            let store = c.pool.adopt(store);
            c.pool.give_back(store);
            return c.pool.clone();
        }
        let pool = new_pool(
            store,
            id,
            c.pool.generation + 1,
            self.max_idle,
            self.block_cache_bytes,
        );
        c.pool = pool.clone();
        c.failed = None;
        pool
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Current> {
        self.current.lock().unwrap_or_else(|e| e.into_inner())
    }
}

fn new_pool(
    store: Store,
    id: FileId,
    generation: u64,
    max_idle: usize,
    block_cache_bytes: u64,
) -> Arc<Pool> {
    let info = Arc::new(store.info().clone());
    let info_json: Arc<str> = crate::info::info_json(&info).into();
    let pool = Pool {
        id,
        info,
        info_json,
        generation,
        blocks: (block_cache_bytes > 0).then(|| Arc::new(BlockCache::new(block_cache_bytes))),
        idle: Mutex::new(Vec::new()),
        max_idle: max_idle.max(1),
    };
    let store = pool.adopt(store);
    pool.give_back(store);
    Arc::new(pool)
}

/// Opens a `Store` and tells which version of the file it reads: the file's identity is
/// taken before and after opening, and must be the same (else the file was replaced while
/// it was being opened, and the open is retried).
fn open_verified(path: &Path) -> Result<(Store, FileId), String> {
    let mut last = String::from("the file kept changing while it was opened");
    for _ in 0..RETRIES {
        let before = FileId::of(path).map_err(|e| format!("{}: {e}", path.display()))?;
        let store = match Store::open(path) {
            Ok(s) => s,
            Err(e) => {
                last = e.to_string();
                // A failed open of a file that did not change is final.
                if FileId::of(path).ok() == Some(before) {
                    return Err(last);
                }
                continue;
            }
        };
        if FileId::of(path).ok() == Some(before) {
            return Ok((store, before));
        }
    }
    Err(last)
}
