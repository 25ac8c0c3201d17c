//! Open pyramids: a small pool of read-only [`Store`]s per version of each served pyramid,
//! replaced by a fresh pool when a new version appears: a pyramid file replaced on disk (a
//! rebuild renames a new file over it), or a new version published in PostgreSQL (a
//! rebuild publishes a new version schema and drops the old one).
//!
//! [`Store`] is `Send` but not `Sync`, so a request checks one out of the pool, uses it on
//! a blocking thread and gives it back. Every answer is made from one `Store`, that is one
//! version: a file renamed over the served path does not change what an open `Store` reads
//! (the old inode stays readable while it is open), and a PostgreSQL store reads the
//! tables of its own version schema only (once that is dropped, its queries fail with
//! [`StoreError::VersionGone`] and the request is answered again from the new version),
//! so no answer mixes two versions.
//!
//! The PostgreSQL stores of one database share a bounded number of connections
//! ([`Database`]): a store is one connection, and when all are open an idle store of
//! another pyramid (or version) of the database is closed to make room, else the request
//! waits for one to come back.

use cdp_store::{BlockCache, Location, PgLocation, Store, StoreError, StoredInfo};
use std::path::Path;
use std::sync::{Arc, Condvar, Mutex, MutexGuard, Weak};
use std::time::{Duration, Instant};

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

/// One version of a served pyramid: a version of its file, or a published version of a
/// PostgreSQL pyramid (its `cdp.versions` number). Shown (the `X-Cdp-Version` header of
/// every answer, docs/API.md) as `file-DEV.INODE.MTIME_NS.SIZE` or `pg-VERSION`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum VersionId {
    File(FileId),
    Pg(i64),
}

impl std::fmt::Display for VersionId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            VersionId::File(id) => {
                write!(f, "file-{}.{}.{}.{}", id.dev, id.ino, id.mtime_ns, id.size)
            }
            VersionId::Pg(v) => write!(f, "pg-{v}"),
        }
    }
}

/// The PostgreSQL connections of one database, shared by the pyramids served from it: at
/// most `limit` open at once.
pub struct Database {
    limit: usize,
    state: Mutex<DbState>,
    freed: Condvar,
}

struct DbState {
    open: usize,
    /// The pools of the database's stores, whose idle stores may be closed to make room.
    pools: Vec<Weak<Pool>>,
}

/// One of a [`Database`]'s connections, held by the store that uses it.
pub struct Permit(Arc<Database>);

impl Drop for Permit {
    fn drop(&mut self) {
        self.0.lock().open -= 1;
        self.0.freed.notify_one();
    }
}

impl Database {
    pub fn new(limit: usize) -> Arc<Database> {
        Arc::new(Database {
            limit: limit.max(1),
            state: Mutex::new(DbState {
                open: 0,
                pools: Vec::new(),
            }),
            freed: Condvar::new(),
        })
    }

    fn lock(&self) -> MutexGuard<'_, DbState> {
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The right to open one more connection: at once if fewer than `limit` are open, else
    /// after closing an idle store of the database, else when one is closed. Blocking.
    fn acquire(self: &Arc<Database>) -> Permit {
        loop {
            let pools: Vec<Arc<Pool>> = {
                let mut st = self.lock();
                if st.open < self.limit {
                    st.open += 1;
                    return Permit(self.clone());
                }
                st.pools.retain(|w| w.strong_count() > 0);
                st.pools.iter().filter_map(Weak::upgrade).collect()
            };
            // Closing an idle store drops its permit (outside the lock).
            if pools.iter().any(|p| p.take().is_some()) {
                continue;
            }
            let st = self.lock();
            if st.open >= self.limit {
                // A store given back (not closed) notifies too; the timeout covers one
                // given back between the scan above and this wait.
                drop(
                    self.freed
                        .wait_timeout(st, Duration::from_millis(20))
                        .unwrap_or_else(|e| e.into_inner()),
                );
            }
        }
    }

    fn register(&self, pool: &Arc<Pool>) {
        let mut st = self.lock();
        st.pools.retain(|w| w.strong_count() > 0);
        st.pools.push(Arc::downgrade(pool));
    }
}

/// A store and, for PostgreSQL, the connection permit it holds.
struct Pooled {
    store: Store,
    _permit: Option<Permit>,
}

/// The open `Store`s of one version of a pyramid.
pub struct Pool {
    pub id: VersionId,
    /// The version's summary, as read by the first `Store` of the pool.
    pub info: Arc<StoredInfo>,
    /// The `info --json` text of this version, built once.
    pub info_json: Arc<str>,
    /// Increases by one for each version of the pyramid opened while the server runs.
    pub generation: u64,
    /// The decoded blocks of this version, shared by its stores (`None`: no cache).
    pub blocks: Option<Arc<BlockCache>>,
    idle: Mutex<Vec<Pooled>>,
    max_idle: usize,
    db: Option<Arc<Database>>,
    /// When the catalog last named this version live (a PostgreSQL pool's store opened
    /// or checked out; `None` for a file).
    confirmed: Mutex<Option<Instant>>,
}

/// How long [`Pyramid::pool_if_current`] takes a PostgreSQL version for the live one after
/// the catalog last said so (the answer cache's lookups; every checkout still asks).
pub const LIVE_FOR: Duration = Duration::from_secs(1);

impl Pool {
    fn confirm(&self) {
        *self.confirmed.lock().unwrap_or_else(|e| e.into_inner()) = Some(Instant::now());
    }

    fn confirmed_within(&self, d: Duration) -> bool {
        self.confirmed
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .is_some_and(|t| t.elapsed() < d)
    }

    /// `store`, reading this pool's version, made to share its block cache.
    fn adopt(&self, mut p: Pooled) -> Pooled {
        if let Some(c) = &self.blocks {
            if let Err(e) = p.store.use_block_cache(c.clone()) {
                // Not reached: the pool's stores read one version. Served without the
                // cache rather than refused.
                eprintln!("cdp serve: {e}");
            }
        }
        p
    }

    fn give_back(&self, p: Pooled) {
        {
            let mut idle = self.idle.lock().unwrap_or_else(|e| e.into_inner());
            if idle.len() < self.max_idle {
                idle.push(p);
            }
        }
        if let Some(db) = &self.db {
            db.freed.notify_one();
        }
    }

    fn take(&self) -> Option<Pooled> {
        self.idle.lock().unwrap_or_else(|e| e.into_inner()).pop()
    }
}

impl Drop for Pool {
    /// Closes the idle stores; those of PostgreSQL on a thread of their own: closing a
    /// connection blocks (the synchronous client runs its own runtime), which must not
    /// happen on the async runtime's threads, where the last reference to a pool may go (a
    /// handler's, after a new version was installed; the server's state at shutdown).
    fn drop(&mut self) {
        let idle = std::mem::take(self.idle.get_mut().unwrap_or_else(|e| e.into_inner()));
        if self.db.is_some() && !idle.is_empty() {
            let _ = std::thread::Builder::new()
                .name("cdp-pg-close".into())
                .spawn(move || drop(idle));
        }
    }
}

/// A `Store` checked out of a pool; it goes back to its pool when dropped. The pool is the
/// one of the version the store reads, even if a newer version has replaced it since.
pub struct Lease {
    pool: Arc<Pool>,
    store: Option<Pooled>,
}

impl Lease {
    pub fn store(&self) -> &Store {
        &self.store.as_ref().expect("present until dropped").store
    }

    /// The pool of the version this store reads (its `info` describes this store).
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
    /// The pyramid cannot be opened (and no earlier version is open to answer from).
    Unavailable(String),
}

struct Current {
    pool: Arc<Pool>,
    /// A version of the file that failed to open, so that it is not retried on every
    /// request; the current pool goes on answering meanwhile.
    failed: Option<FileId>,
}

/// One served pyramid: its name, location and the pool of its current version.
pub struct Pyramid {
    pub name: String,
    pub location: Location,
    current: Mutex<Current>,
    max_idle: usize,
    block_cache_bytes: u64,
    /// The connections of the database of a PostgreSQL pyramid.
    db: Option<Arc<Database>>,
}

/// How often a checkout retries when the pyramid changes while a `Store` is being opened.
pub(crate) const RETRIES: usize = 8;

impl Pyramid {
    /// Opens the pyramid (a file must be a pyramid, a URL must name a pyramid of its
    /// database) and makes its first pool, whose stores share a cache of
    /// `block_cache_bytes` of decoded blocks (0: none). `db` bounds the connections of a
    /// PostgreSQL pyramid (shared with the other pyramids of its database; `None`: a bound
    /// of its own, `max_idle`); ignored for a file.
    pub fn open(
        name: String,
        location: Location,
        max_idle: usize,
        block_cache_bytes: u64,
        db: Option<Arc<Database>>,
    ) -> Result<Pyramid, String> {
        let db = match &location {
            Location::File(_) => None,
            Location::Pg(_) => Some(db.unwrap_or_else(|| Database::new(max_idle))),
        };
        let max_idle = max_idle.max(1);
        let (store, id) = open_store(&location, db.as_ref())?;
        let pool = new_pool(store, id, 1, max_idle, block_cache_bytes, db.as_ref())?;
        Ok(Pyramid {
            name,
            location,
            current: Mutex::new(Current { pool, failed: None }),
            max_idle,
            block_cache_bytes,
            db,
        })
    }

    /// The pool of the current version (after opening it if it is new); for a file, the
    /// last version that opened if the file is missing or does not open. Blocking: call it
    /// on a blocking thread (for PostgreSQL it asks the catalog).
    pub fn pool(&self) -> Arc<Pool> {
        let path = match &self.location {
            Location::File(path) => path,
            Location::Pg(_) => {
                return match self.checkout() {
                    Ok(lease) => lease.pool().clone(),
                    Err(CheckoutError::Unavailable(e)) => {
                        eprintln!("cdp serve: {}: {e}", self.location);
                        self.lock().pool.clone()
                    }
                }
            }
        };
        let on_disk = FileId::of(path).ok();
        let (pool, failed) = {
            let c = self.lock();
            (c.pool.clone(), c.failed)
        };
        let Some(id) = on_disk else { return pool };
        if VersionId::File(id) == pool.id || Some(id) == failed {
            return pool;
        }
        match open_store(&self.location, self.db.as_ref())
            .and_then(|(store, id)| self.install(store, id))
        {
            Ok(pool) => pool,
            Err(e) => {
                eprintln!(
                    "cdp serve: {}: keeping the version already open: {e}",
                    path.display()
                );
                let mut c = self.lock();
                c.failed = Some(id);
                c.pool.clone()
            }
        }
    }

    /// The pool [`Pyramid::pool`] would return, if that needs no open and no query: the
    /// file on disk is the version already open (or is missing, or is a version that
    /// failed to open, and the open one goes on answering). `None` if the file was
    /// replaced by a version not opened yet. For PostgreSQL (whose current version is
    /// known by a query only) the current pool if the catalog named it live within
    /// [`LIVE_FOR`], else `None`: a cached answer may be of the version published up to
    /// that long before, never of a mix. One `stat` of the file: quick enough for the
    /// async threads (the cache's hits do not go to a blocking thread).
    pub fn pool_if_current(&self) -> Option<Arc<Pool>> {
        let Location::File(path) = &self.location else {
            let c = self.lock();
            return c.pool.confirmed_within(LIVE_FOR).then(|| c.pool.clone());
        };
        let on_disk = FileId::of(path).ok();
        let c = self.lock();
        match on_disk {
            Some(id) if VersionId::File(id) != c.pool.id && Some(id) != c.failed => None,
            _ => Some(c.pool.clone()),
        }
    }

    /// A `Store` of the current version. Blocking. For PostgreSQL the current version is
    /// asked of the catalog on the store's connection (one query) before it is lent.
    pub fn checkout(&self) -> Result<Lease, CheckoutError> {
        let mut last_err = String::new();
        for _ in 0..RETRIES {
            // A file's current version is its version on disk (a `stat`, an open if it
            // was replaced); PostgreSQL's is asked of the catalog below.
            let pool = match self.db {
                None => self.pool(),
                Some(_) => self.lock().pool.clone(),
            };
            if let Some(p) = pool.take() {
                if self.db.is_none() {
                    return Ok(Lease {
                        pool,
                        store: Some(p),
                    });
                }
                match p.store.pg_live_version() {
                    Ok(Some(v)) if VersionId::Pg(v) == pool.id => {
                        pool.confirm();
                        return Ok(Lease {
                            pool,
                            store: Some(p),
                        });
                    }
                    // A newer version is live: open it below.
                    Ok(Some(_)) => {}
                    Ok(None) => {
                        return Err(CheckoutError::Unavailable(format!(
                            "{}: the pyramid is no longer in the database",
                            self.location
                        )))
                    }
                    // A broken connection: closed, and another one tried.
                    Err(e) => {
                        last_err = e.to_string();
                        continue;
                    }
                }
            }
            // No idle store of the current version: open one more, for this pool only if
            // it reads the same version.
            match open_store(&self.location, self.db.as_ref()) {
                Ok((store, id)) if id == pool.id => {
                    if self.db.is_some() {
                        pool.confirm();
                    }
                    let store = pool.adopt(store);
                    return Ok(Lease {
                        pool,
                        store: Some(store),
                    });
                }
                Ok((store, id)) => {
                    // A new version: this store starts its pool.
                    match self.install(store, id) {
                        Ok(pool) => {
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
                Err(e) => last_err = e,
            }
        }
        Err(CheckoutError::Unavailable(format!(
            "{} cannot be opened: {last_err}",
            self.location
        )))
    }

    /// Makes the pool of `store` (which reads version `id`) the current one, unless a pool
    /// of that version (or, in PostgreSQL, of a newer one) is already current; returns the
    /// current pool. Fails if the new version's summary cannot be read.
    fn install(&self, store: Pooled, id: VersionId) -> Result<Arc<Pool>, String> {
        let mut c = self.lock();
        if c.pool.id == id {
            let store = c.pool.adopt(store);
            c.pool.give_back(store);
            return Ok(c.pool.clone());
        }
        if let (VersionId::Pg(new), VersionId::Pg(cur)) = (id, c.pool.id) {
            if new < cur {
                // Opened just before a newer version was installed by another request.
                return Ok(c.pool.clone());
            }
        }
        let pool = new_pool(
            store,
            id,
            c.pool.generation + 1,
            self.max_idle,
            self.block_cache_bytes,
            self.db.as_ref(),
        )?;
        c.pool = pool.clone();
        c.failed = None;
        Ok(pool)
    }

    fn lock(&self) -> MutexGuard<'_, Current> {
        self.current.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// Opens a store of the pyramid and tells which version it reads.
fn open_store(
    location: &Location,
    db: Option<&Arc<Database>>,
) -> Result<(Pooled, VersionId), String> {
    match location {
        Location::File(path) => open_verified(path).map(|(store, id)| {
            (
                Pooled {
                    store,
                    _permit: None,
                },
                VersionId::File(id),
            )
        }),
        Location::Pg(at) => {
            let db = db.expect("a PostgreSQL pyramid has its database");
            let permit = db.acquire();
            let store = open_pg(at)?;
            let v = store
                .pg_version()
                .ok_or_else(|| format!("{at}: no version schema"))?;
            Ok((
                Pooled {
                    store,
                    _permit: Some(permit),
                },
                VersionId::Pg(v),
            ))
        }
    }
}

fn new_pool(
    store: Pooled,
    id: VersionId,
    generation: u64,
    max_idle: usize,
    block_cache_bytes: u64,
    db: Option<&Arc<Database>>,
) -> Result<Arc<Pool>, String> {
    let info = Arc::new(store.store.info().clone());
    // The replace areas' figures (a window per area and level), once per version.
    let flat = crate::info::flat_areas(&store.store)
        .map_err(|e| format!("{}: the replace areas: {e}", info.path.display()))?;
    let info_json: Arc<str> = crate::info::info_json_with(&info, None, &flat).into();
    let pool = Arc::new(Pool {
        id,
        info,
        info_json,
        generation,
        blocks: (block_cache_bytes > 0).then(|| Arc::new(BlockCache::new(block_cache_bytes))),
        idle: Mutex::new(Vec::new()),
        max_idle,
        db: db.cloned(),
        confirmed: Mutex::new(db.is_some().then(Instant::now)),
    });
    if let Some(db) = db {
        db.register(&pool);
    }
    let store = pool.adopt(store);
    pool.give_back(store);
    Ok(pool)
}

/// Opens the live version of a PostgreSQL pyramid; retried when the version is dropped
/// while it is being opened (a publish between reading the catalog and the tables).
fn open_pg(at: &PgLocation) -> Result<Store, String> {
    let mut last = String::new();
    for _ in 0..RETRIES {
        match Store::open_pg(at) {
            Ok(s) => return Ok(s),
            Err(e @ StoreError::VersionGone { .. }) => last = e.to_string(),
            Err(e) => return Err(e.to_string()),
        }
    }
    Err(last)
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
