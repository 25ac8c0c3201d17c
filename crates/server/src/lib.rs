#![forbid(unsafe_code)]
//! `cdp serve`: an HTTP server (axum on tokio) of constrained Delaunay pyramids, read-only:
//! pyramid files and pyramids of PostgreSQL databases, side by side.
//!
//! Every answer comes from the pyramid through its spatial index and blocks
//! ([`cdp_store::Store`]), on a blocking thread, from one open `Store` checked out of a
//! small pool per version of each pyramid (`Store` is `Send` but not `Sync`; [`pool`]). A
//! file replaced on disk (a rebuild renames a new file over it), or a new version published
//! in PostgreSQL, is picked up by the next request; requests in flight finish on the old
//! version. Every answer names the version it was read from (`X-Cdp-Version`). The
//! encoded answers of the triangles route are kept in a bounded cache ([`cache`]), keyed by
//! that version. The routes and their answers are documented in `docs/API.md` and served
//! at `/openapi.json`.

mod api;
pub mod cache;
pub mod encode;
pub mod info;
pub mod pool;
mod terrain;
pub mod web;

use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use cdp_store::Location;
use pool::{Database, Pyramid};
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
    /// The pyramids: files, served under their file stems, and `postgresql://` URLs with
    /// `?pyramid=NAME`, served under their pyramid names.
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
    /// The bound of each pyramid's cache of decoded triangle blocks, shared by its stores,
    /// in bytes (0: none). See [`cdp_store::BlockCache`].
    pub block_cache_bytes: u64,
    /// The most connections open at once to one PostgreSQL database, shared by the
    /// pyramids served from it (each store is one connection).
    pub pg_connections: usize,
}

impl Config {
    pub fn new(files: Vec<PathBuf>) -> Config {
        let cores = std::thread::available_parallelism().map_or(2, |n| n.get());
        Config {
            files,
            max_triangles: DEFAULT_MAX_TRIANGLES,
            web_dir: None,
            // The queries are CPU-bound (SQLite page reads from the OS cache), but each
            // answer's encoding and sending happen outside them: one more than the cores
            // keeps the cores busy (64 cold JSON clients on 2 cores: p99 114.6 ms with 2,
            // 79.3 ms with 3, 90.7 ms with 4; BENCHMARKS.md, issue 12).
            query_threads: cores.max(2) + 1,
            max_idle_stores: (2 * cores).max(2),
            pg_connections: (2 * cores).max(4),
            cache_bytes: DEFAULT_CACHE_MIB << 20,
            block_cache_bytes: DEFAULT_BLOCK_CACHE_MIB << 20,
        }
    }
}

/// The shared state of the routes.
pub(crate) struct Shared {
    pub pyramids: BTreeMap<String, Arc<Pyramid>>,
    pub max_triangles: u64,
    pub web_dir: Option<PathBuf>,
    pub queries: tokio::sync::Semaphore,
    pub cache: Option<cache::BodyCache>,
    pub terrains: terrain::Terrains,
}

/// A server ready to be bound: the router and what it serves.
pub struct App {
    router: axum::Router,
    served: Vec<(String, String, usize)>,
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

    /// What the block cache of the current version of each served pyramid holds and has
    /// done, by pyramid name (`None` for one without). Blocking (a `stat` of each file, a
    /// query of each PostgreSQL pyramid's catalog).
    pub fn block_caches(&self) -> Vec<(String, Option<cdp_store::BlockCacheStats>)> {
        self.0
            .pyramids
            .iter()
            .map(|(name, f)| (name.clone(), f.pool().blocks.as_ref().map(|c| c.stats())))
            .collect()
    }
}

impl App {
    /// Opens every pyramid of `config` (each file must be a pyramid, each URL must name a
    /// pyramid of its database; two with the same name are an error) and builds the
    /// router. Blocking (it opens the files and connects to the databases).
    pub fn new(config: &Config) -> anyhow::Result<App> {
        if config.files.is_empty() {
            anyhow::bail!("no pyramid to serve");
        }
        let mut pyramids: BTreeMap<String, Arc<Pyramid>> = BTreeMap::new();
        let mut databases: BTreeMap<String, Arc<Database>> = BTreeMap::new();
        let mut served = Vec::new();
        for path in &config.files {
            let location = Location::from_path(path)?;
            let (name, db) = match &location {
                Location::File(path) => {
                    let stem = path
                        .file_stem()
                        .and_then(|s| s.to_str())
                        .filter(|s| !s.is_empty())
                        .ok_or_else(|| {
                            anyhow::anyhow!(
                                "{}: the file name has no UTF-8 stem to serve it under",
                                path.display()
                            )
                        })?;
                    (stem.to_string(), None)
                }
                Location::Pg(at) => {
                    let db = databases
                        .entry(at.database_url().to_owned())
                        .or_insert_with(|| Database::new(config.pg_connections))
                        .clone();
                    (at.required_pyramid()?.to_owned(), Some(db))
                }
            };
            if let Some(other) = pyramids.get(&name) {
                anyhow::bail!(
                    "{} and {location} would both be served as {name:?}: rename one (files are served under their stem, PostgreSQL pyramids under their name)",
                    other.location
                );
            }
            let shown = location.to_string();
            let pyramid = Pyramid::open(
                name.clone(),
                location,
                config.max_idle_stores,
                config.block_cache_bytes,
                db,
            )
            .map_err(|e| anyhow::anyhow!("cannot serve {shown}: {e}"))?;
            served.push((name.clone(), shown, pyramid.pool().info.levels.len()));
            pyramids.insert(name, Arc::new(pyramid));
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

    /// `(name, location, number of levels)` of each served pyramid, in the order given (the
    /// location a path, or a URL without its password).
    pub fn served(&self) -> &[(String, String, usize)] {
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
