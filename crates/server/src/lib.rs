#![forbid(unsafe_code)]
//! `cdp serve`: an HTTP server (axum on tokio) of constrained Delaunay pyramid files,
//! read-only.
//!
//! Every answer comes from the file through its R*Trees and blocks ([`cdp_store::Store`]), on a
//! blocking thread, from one open `Store` checked out of a small pool per file (`Store` is
//! `Send` but not `Sync`). A file replaced on disk (a rebuild renames a new file over it)
//! is picked up by the next request; requests in flight finish on the old file. The
//! encoded answers of the triangles route are kept in a bounded cache ([`cache`]), keyed
//! by the version of the file they were read from. The routes
//! and their answers are documented in `docs/API.md` and served at `/openapi.json`.

mod api;
pub mod cache;
pub mod encode;
pub mod info;
pub mod pool;
mod terrain;
pub mod web;

use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use pool::PyramidFile;
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::future::Future;
use std::path::PathBuf;
use std::sync::Arc;

pub use cache::CacheStats;
pub use encode::{decode_mesh_bin, mesh_bin, mesh_json, BinMesh};
pub use info::{info_json, info_json_with};

/// The default address: loopback only.
pub const DEFAULT_ADDR: &str = "127.0.0.1:8080";
/// The default largest window, in triangles ([`cdp_store::Store::count_window`]).
pub const DEFAULT_MAX_TRIANGLES: u64 = 200_000;
/// The default bound of the cache of encoded window answers, in MiB.
pub const DEFAULT_CACHE_MIB: u64 = 256;
/// The default bound of each file's cache of decoded triangle blocks, in MiB.
pub const DEFAULT_BLOCK_CACHE_MIB: u64 = 64;

/// What to serve, and the limits.
#[derive(Clone, Debug)]
pub struct Config {
    /// The pyramid files, served under their file stems.
    pub files: Vec<PathBuf>,
    /// The largest window a triangles request may ask for, counted by
    /// [`cdp_store::Store::count_window`] (an upper bound); more is answered 413.
    pub max_triangles: u64,
    /// The web viewer's directory (`None`: the viewer built into the binary).
    pub web_dir: Option<PathBuf>,
    /// How many queries run at once (on blocking threads); more wait their turn.
    pub query_threads: usize,
    /// How many idle `Store`s a file keeps open.
    pub max_idle_stores: usize,
    /// The bound of the cache of encoded answers of the triangles route, in bytes (0: no
    /// cache). See [`cache`].
    pub cache_bytes: u64,
    /// The bound of each file's cache of decoded triangle blocks, shared by its stores, in
    /// bytes (0: none). See [`cdp_store::BlockCache`].
    pub block_cache_bytes: u64,
}

impl Config {
    pub fn new(files: Vec<PathBuf>) -> Config {
        let cores = std::thread::available_parallelism().map_or(2, |n| n.get());
        Config {
            files,
            max_triangles: DEFAULT_MAX_TRIANGLES,
            web_dir: None,
            // The queries are CPU-bound (SQLite page reads from the OS cache): more at once
            // than cores only adds contention.
            query_threads: cores.max(2),
            max_idle_stores: (2 * cores).max(2),
            cache_bytes: DEFAULT_CACHE_MIB << 20,
            block_cache_bytes: DEFAULT_BLOCK_CACHE_MIB << 20,
        }
    }
}

/// The shared state of the routes.
pub(crate) struct Shared {
    pub pyramids: BTreeMap<String, Arc<PyramidFile>>,
    pub max_triangles: u64,
    pub web_dir: Option<PathBuf>,
    pub queries: tokio::sync::Semaphore,
    pub cache: Option<cache::BodyCache>,
    pub terrains: terrain::Terrains,
}

/// A server ready to be bound: the router and what it serves.
pub struct App {
    router: axum::Router,
    served: Vec<(String, PathBuf, usize)>,
    state: Arc<Shared>,
}

/// A handle on a server's counters, usable while it serves (from [`App::monitor`]).
#[derive(Clone)]
pub struct Monitor(Arc<Shared>);

impl Monitor {
    /// What the answer cache holds and has done (`None` when it is off).
    pub fn cache(&self) -> Option<CacheStats> {
        self.0.cache.as_ref().map(cache::BodyCache::stats)
    }

    /// What the block cache of the current version of each served file holds and has
    /// done, by pyramid name (`None` for a file without one). Blocking (a `stat` each).
    pub fn block_caches(&self) -> Vec<(String, Option<cdp_store::BlockCacheStats>)> {
        self.0
            .pyramids
            .iter()
            .map(|(name, f)| (name.clone(), f.pool().blocks.as_ref().map(|c| c.stats())))
            .collect()
    }
}

impl App {
    /// Opens every file of `config` (each must be a pyramid; two files with the same stem
    /// are an error) and builds the router. Blocking (it opens the files).
    pub fn new(config: &Config) -> anyhow::Result<App> {
        if config.files.is_empty() {
            anyhow::bail!("no pyramid file to serve");
        }
        let mut pyramids: BTreeMap<String, Arc<PyramidFile>> = BTreeMap::new();
        let mut served = Vec::new();
        for path in &config.files {
            let name = path
                .file_stem()
                .and_then(|s| s.to_str())
                .filter(|s| !s.is_empty())
                .ok_or_else(|| {
                    anyhow::anyhow!(
                        "{}: the file name has no UTF-8 stem to serve it under",
                        path.display()
                    )
                })?
                .to_string();
            if let Some(other) = pyramids.get(&name) {
                anyhow::bail!(
                    "{} and {} would both be served as {name:?}: rename one (pyramids are named by file stem)",
                    other.path.display(),
                    path.display()
                );
            }
            let file = PyramidFile::open(
                name.clone(),
                path.clone(),
                config.max_idle_stores,
                config.block_cache_bytes,
            )
            .map_err(|e| anyhow::anyhow!("cannot serve {}: {e}", path.display()))?;
            served.push((name.clone(), path.clone(), file.pool().info.levels.len()));
            pyramids.insert(name, Arc::new(file));
        }
        if let Some(d) = &config.web_dir {
            if !d.is_dir() {
                anyhow::bail!("--web {}: not a directory", d.display());
            }
            if !d.join("index.html").is_file() {
                anyhow::bail!("--web {}: no index.html in it", d.display());
            }
        }
        let state = Arc::new(Shared {
            pyramids,
            max_triangles: config.max_triangles,
            web_dir: config.web_dir.clone(),
            queries: tokio::sync::Semaphore::new(config.query_threads.max(1)),
            cache: cache::BodyCache::new(config.cache_bytes),
            terrains: terrain::Terrains::default(),
        });
        Ok(App {
            router: api::router(state.clone()),
            served,
            state,
        })
    }

    /// `(name, path, number of levels)` of each served pyramid, in the order given.
    pub fn served(&self) -> &[(String, PathBuf, usize)] {
        &self.served
    }

    /// A handle on the server's counters (the answer cache), to keep while it serves.
    pub fn monitor(&self) -> Monitor {
        Monitor(self.state.clone())
    }

    pub fn router(&self) -> axum::Router {
        self.router.clone()
    }

    /// Serves on `listener` until `shutdown` completes (then finishes the requests in
    /// flight).
    pub async fn serve(
        self,
        listener: tokio::net::TcpListener,
        shutdown: impl Future<Output = ()> + Send + 'static,
    ) -> std::io::Result<()> {
        axum::serve(listener, self.router)
            .with_graceful_shutdown(shutdown)
            .await
    }
}

/// An error answer: a status and a JSON body `{"error": "...", ...}`.
#[derive(Debug)]
pub struct ApiError {
    pub status: StatusCode,
    pub body: Value,
}

impl ApiError {
    pub fn new(status: StatusCode, msg: impl Into<String>) -> ApiError {
        ApiError {
            status,
            body: json!({ "error": msg.into() }),
        }
    }

    pub fn bad_request(msg: impl Into<String>) -> ApiError {
        ApiError::new(StatusCode::BAD_REQUEST, msg)
    }

    pub fn not_found(msg: impl Into<String>) -> ApiError {
        ApiError::new(StatusCode::NOT_FOUND, msg)
    }

    pub fn internal(msg: impl Into<String>) -> ApiError {
        ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, msg)
    }

    /// Adds a field to the body.
    pub fn with(mut self, key: &str, value: impl Into<Value>) -> ApiError {
        self.body[key] = value.into();
        self
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        Response::builder()
            .status(self.status)
            .header(axum::http::header::CONTENT_TYPE, "application/json")
            .header(axum::http::header::CACHE_CONTROL, "no-store")
            .body(axum::body::Body::from(
                serde_json::to_vec(&self.body).expect("serializable"),
            ))
            .expect("valid response")
    }
}

/// The hand-written OpenAPI 3 description of the routes (`GET /openapi.json`).
pub const OPENAPI_JSON: &str = include_str!("openapi.json");
