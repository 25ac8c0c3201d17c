//! The routes.

use crate::encode::{mesh_bin, mesh_json, xyz};
use crate::pool::{CheckoutError, Lease, Pool, Pyramid, RETRIES};
use crate::{web, ApiError, Shared, OPENAPI_JSON};
use axum::body::{Body, Bytes};
use axum::extract::rejection::{PathRejection, QueryRejection};
use axum::extract::{Path, Query, State};
use axum::http::{header, HeaderMap, HeaderValue, Method, StatusCode, Uri};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use axum::Router;
use cdp_store::{StoreError, StoredInfo};
use serde_json::{json, Value};
use std::collections::HashMap;
use std::sync::Arc;

type Params = Result<Query<HashMap<String, String>>, QueryRejection>;

pub(crate) fn router(state: Arc<Shared>) -> Router {
    Router::new()
        .route("/api/pyramids", get(list_pyramids))
        .route("/api/pyramids/{name}", get(pyramid_info))
        .route(
            "/api/pyramids/{name}/levels/{level}/triangles",
            get(level_triangles),
        )
        .route("/api/pyramids/{name}/height", get(height))
        .route("/api/pyramids/{name}/level-for", get(level_for))
        .route(
            "/api/pyramids/{name}/triangles/{id}/children",
            get(children),
        )
        .route(
            "/tiles/{name}/layer.json",
            get(crate::terrain::layer_json).options(crate::terrain::preflight),
        )
        .route(
            "/tiles/{name}/{z}/{x}/{file}",
            get(crate::terrain::tile).options(crate::terrain::preflight),
        )
        .route("/openapi.json", get(openapi))
        .route("/", get(index))
        .route("/static/{*path}", get(static_file))
        .fallback(no_route)
        .method_not_allowed_fallback(method_not_allowed)
        .with_state(state)
}

type St = State<Arc<Shared>>;

async fn index(State(s): St) -> Response {
    web::serve_index(s.web_dir.as_deref()).await
}

async fn static_file(State(s): St, p: Result<Path<String>, PathRejection>) -> Response {
    match p {
        Ok(Path(rel)) => web::serve_file(s.web_dir.as_deref(), &rel).await,
        Err(e) => path_error(e).into_response(),
    }
}

async fn no_route(method: Method, uri: Uri) -> ApiError {
    ApiError::not_found(format!(
        "no such route: {method} {} (the routes are described at /openapi.json)",
        uri.path()
    ))
}

async fn method_not_allowed(method: Method, uri: Uri) -> ApiError {
    ApiError::new(
        StatusCode::METHOD_NOT_ALLOWED,
        format!(
            "method {method} is not allowed on {}: the server is read-only, use GET",
            uri.path()
        ),
    )
}

async fn openapi() -> Response {
    json_response(OPENAPI_JSON.as_bytes().to_vec())
}

fn json_response(body: impl Into<Body>) -> Response {
    Response::builder()
        .header(header::CONTENT_TYPE, "application/json")
        .body(body.into())
        .expect("valid response")
}

fn json_value(v: Value) -> Response {
    json_response(serde_json::to_vec(&v).expect("serializable"))
}

pub(crate) fn path_error(e: PathRejection) -> ApiError {
    ApiError::bad_request(format!("bad path: {}", e.body_text()))
}

fn query_error(e: QueryRejection) -> ApiError {
    ApiError::bad_request(format!("bad query string: {}", e.body_text()))
}

/// Runs `f` on a blocking thread, at most `query_threads` at once; a panic becomes a 500.
pub(crate) async fn blocking<F>(state: &Shared, f: F) -> Response
where
    F: FnOnce() -> Result<Response, ApiError> + Send + 'static,
{
    match blocking_value(state, f).await {
        Ok(r) | Err(r) => r,
    }
}

/// [`blocking`] for a value other than a response; an error is its answer.
pub(crate) async fn blocking_value<T, F>(state: &Shared, f: F) -> Result<T, Response>
where
    T: Send + 'static,
    F: FnOnce() -> Result<T, ApiError> + Send + 'static,
{
    let _permit = match state.queries.acquire().await {
        Ok(p) => p,
        Err(_) => return Err(ApiError::internal("the server is shutting down").into_response()),
    };
    match tokio::task::spawn_blocking(f).await {
        Ok(Ok(v)) => Ok(v),
        Ok(Err(e)) => Err(e.into_response()),
        Err(e) => Err(ApiError::internal(format!("internal error: {e}")).into_response()),
    }
}

/// The header naming the version of the pyramid an answer was read from (docs/API.md).
pub(crate) const VERSION_HEADER: &str = "x-cdp-version";

/// `r` with the [`VERSION_HEADER`] of `pool`'s version.
fn versioned(mut r: Response, pool: &Pool) -> Response {
    let v = HeaderValue::from_str(&pool.id.to_string()).expect("a version id is ASCII");
    r.headers_mut().insert(VERSION_HEADER, v);
    r
}

/// `f` with a store of the pyramid's current version, and again with one of the new
/// version if the version it read was dropped meanwhile (a PostgreSQL pyramid republished
/// while it was read), up to [`RETRIES`] times: every answer is wholly from one version.
/// Blocking.
pub(crate) fn read<T>(
    file: &Pyramid,
    f: impl Fn(&Lease) -> Result<T, ApiError>,
) -> Result<T, ApiError> {
    let mut tries = 0;
    loop {
        let lease = checkout(file)?;
        match f(&lease) {
            Err(e) if e.body["replaced"] == json!(true) && tries < RETRIES => tries += 1,
            r => return r,
        }
    }
}

/// [`read`] of an answer, which gets the version header of the store's version.
fn read_response(
    file: &Pyramid,
    f: impl Fn(&Lease) -> Result<Response, ApiError>,
) -> Result<Response, ApiError> {
    read(file, |lease| Ok(versioned(f(lease)?, lease.pool())))
}

pub(crate) fn find(state: &Shared, name: &str) -> Result<Arc<Pyramid>, ApiError> {
    state.pyramids.get(name).cloned().ok_or_else(|| {
        let known: Vec<&str> = state.pyramids.keys().map(String::as_str).collect();
        ApiError::not_found(format!(
            "no pyramid named {name:?}; this server has {}",
            if known.is_empty() {
                "none".to_string()
            } else {
                known.join(", ")
            }
        ))
    })
}

pub(crate) fn checkout(file: &Pyramid) -> Result<Lease, ApiError> {
    file.checkout().map_err(|e| match e {
        CheckoutError::Unavailable(msg) => {
            ApiError::new(StatusCode::SERVICE_UNAVAILABLE, msg).with("pyramid", file.name.clone())
        }
    })
}

pub(crate) fn store_error(e: StoreError) -> ApiError {
    match e {
        StoreError::NoSuchLevel { .. }
        | StoreError::InvalidWindow(_)
        | StoreError::InvalidPoint { .. } => ApiError::bad_request(e.to_string()),
        StoreError::NoSuchTriangle { .. } => ApiError::not_found(e.to_string()),
        // Answered again from the new version by `read`.
        StoreError::VersionGone { .. } => {
            ApiError::new(StatusCode::SERVICE_UNAVAILABLE, e.to_string()).with("replaced", true)
        }
        e => ApiError::internal(format!("cannot read the pyramid: {e}")),
    }
}

/// A required query parameter.
fn required<'a>(
    q: &'a HashMap<String, String>,
    key: &str,
    what: &str,
) -> Result<&'a str, ApiError> {
    q.get(key)
        .map(String::as_str)
        .ok_or_else(|| ApiError::bad_request(format!("missing parameter {key}={what}")))
}

/// A finite number.
fn number(key: &str, s: &str) -> Result<f64, ApiError> {
    let v: f64 = s
        .trim()
        .parse()
        .map_err(|_| ApiError::bad_request(format!("{key} is {s:?}, not a number")))?;
    if !v.is_finite() {
        return Err(ApiError::bad_request(format!(
            "{key} is {s:?}, not a finite number"
        )));
    }
    Ok(v)
}

/// `MINX,MINY,MAXX,MAXY`: four finite numbers with min <= max.
pub(crate) fn parse_bbox(s: &str) -> Result<[f64; 4], ApiError> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    if parts.len() != 4 {
        return Err(ApiError::bad_request(format!(
            "bbox: expected 4 comma-separated numbers MINX,MINY,MAXX,MAXY, got {}",
            parts.len()
        )));
    }
    let names = ["MINX", "MINY", "MAXX", "MAXY"];
    let mut b = [0.0; 4];
    for (i, p) in parts.iter().enumerate() {
        b[i] = number(&format!("bbox {}", names[i]), p)?;
    }
    if b[0] > b[2] {
        return Err(ApiError::bad_request(format!(
            "bbox: MINX {} is greater than MAXX {}",
            b[0], b[2]
        )));
    }
    if b[1] > b[3] {
        return Err(ApiError::bad_request(format!(
            "bbox: MINY {} is greater than MAXY {}",
            b[1], b[3]
        )));
    }
    Ok(b)
}

fn bbox_param(q: &HashMap<String, String>) -> Result<[f64; 4], ApiError> {
    parse_bbox(required(q, "bbox", "MINX,MINY,MAXX,MAXY")?)
}

/// A level number as written by the client (checked against the file later).
fn parse_level(s: &str) -> Result<u32, ApiError> {
    s.trim().parse().map_err(|_| {
        ApiError::bad_request(format!(
            "level is {s:?}, not a level number (0 is the coarsest)"
        ))
    })
}

/// Checks a level against the levels of the file version being read.
fn check_level(name: &str, info: &StoredInfo, level: u32) -> Result<(), ApiError> {
    let n = info.levels.len();
    if (level as usize) < n {
        return Ok(());
    }
    let msg = if n == 0 {
        format!("level {level} is out of range: pyramid {name:?} has no levels")
    } else {
        format!(
            "level {level} is out of range: pyramid {name:?} has {n} level(s), 0 to {} (0 is the coarsest)",
            n - 1
        )
    };
    Err(ApiError::bad_request(msg)
        .with("level", level)
        .with("levels", n))
}

fn bounds_json(info: &StoredInfo) -> Value {
    serde_json::to_value(info.bounds).expect("serializable")
}

async fn list_pyramids(State(state): St) -> Response {
    let st = state.clone();
    blocking(&state, move || {
        let list: Vec<Value> = st
            .pyramids
            .values()
            .map(|f| {
                let pool = f.pool();
                json!({
                    "name": f.name,
                    "version": pool.id.to_string(),
                    "levels": pool.info.levels.len(),
                    "bounds": bounds_json(&pool.info),
                    "crs": pool.info.meta.crs,
                })
            })
            .collect();
        Ok(json_value(Value::Array(list)))
    })
    .await
}

async fn pyramid_info(State(state): St, p: Result<Path<String>, PathRejection>) -> Response {
    let file = match p.map_err(path_error).and_then(|Path(n)| find(&state, &n)) {
        Ok(f) => f,
        Err(e) => return e.into_response(),
    };
    blocking(&state, move || {
        let pool = file.pool();
        Ok(versioned(
            json_response(pool.info_json.as_bytes().to_vec()),
            &pool,
        ))
    })
    .await
}

use crate::cache::{BodyFormat as Format, Key, Lookup};

fn format_of(q: &HashMap<String, String>, h: &HeaderMap) -> Result<Format, ApiError> {
    match q.get("format").map(String::as_str) {
        Some("json") => Ok(Format::Json),
        Some("bin") => Ok(Format::Bin),
        Some(other) => Err(ApiError::bad_request(format!(
            "format is {other:?}: expected json or bin"
        ))),
        None => {
            let wants_bin = h
                .get_all(header::ACCEPT)
                .iter()
                .filter_map(|v| v.to_str().ok())
                .flat_map(|v| v.split(','))
                .any(|m| m.split(';').next().map(str::trim) == Some("application/octet-stream"));
            Ok(if wants_bin { Format::Bin } else { Format::Json })
        }
    }
}

/// Whether an answer of the triangles route came from the cache (`X-Cache`).
#[derive(Clone, Copy)]
enum CacheUse {
    Off,
    Hit,
    Miss,
}

fn mesh_response(fmt: Format, body: Bytes, cached: CacheUse, version: &str) -> Response {
    let mut r = Response::builder().header(VERSION_HEADER, version).header(
        header::CONTENT_TYPE,
        match fmt {
            Format::Json => "application/json",
            Format::Bin => "application/octet-stream",
        },
    );
    match cached {
        CacheUse::Off => {}
        CacheUse::Hit => r = r.header("x-cache", "hit"),
        CacheUse::Miss => r = r.header("x-cache", "miss"),
    }
    r.body(Body::from(body)).expect("valid response")
}

async fn level_triangles(
    State(state): St,
    p: Result<Path<(String, String)>, PathRejection>,
    q: Params,
    h: HeaderMap,
) -> Response {
    let parsed = (|| {
        let Path((name, level)) = p.map_err(path_error)?;
        let file = find(&state, &name)?;
        let level = parse_level(&level)?;
        let Query(q) = q.map_err(query_error)?;
        let bbox = bbox_param(&q)?;
        let fmt = format_of(&q, &h)?;
        Ok::<_, ApiError>((file, level, bbox, fmt))
    })();
    let (file, level, bbox, fmt) = match parsed {
        Ok(v) => v,
        Err(e) => return e.into_response(),
    };
    let Some(cache) = &state.cache else {
        return match window_body(&state, file, level, bbox, fmt).await {
            Ok((_, version, body)) => mesh_response(fmt, body, CacheUse::Off, &version),
            Err(r) => r,
        };
    };
    // The version to answer from: found with one `stat` if it is a file open already, or
    // for PostgreSQL if the catalog named it live within `LIVE_FOR`; else on a blocking
    // thread (a file opened, or found not to open: the open one answers; a PostgreSQL
    // pyramid's catalog asked). No store is held while the cache is awaited.
    let pool = match file.pool_if_current() {
        Some(p) => p,
        None => {
            let f = file.clone();
            match blocking_value(&state, move || Ok(f.pool())).await {
                Ok(p) => p,
                Err(r) => return r,
            }
        }
    };
    if let Err(e) = check_level(&file.name, &pool.info, level) {
        return e.into_response();
    }
    let key = Key::new(&file.name, pool.generation, level, bbox, fmt);
    let version = pool.id.to_string();
    drop(pool);
    match cache.lookup(&key).await {
        Lookup::Found(body) => mesh_response(fmt, body, CacheUse::Hit, &version),
        Lookup::Compute(guard) => match window_body(&state, file, level, bbox, fmt).await {
            Ok((generation, version, body)) => {
                if generation == key.generation() {
                    cache.fill(guard, body.clone());
                } else {
                    // Replaced meanwhile: the answer is from the newer version.
                    drop(guard);
                    cache.put(key.with_generation(generation), body.clone());
                }
                mesh_response(fmt, body, CacheUse::Miss, &version)
            }
            // Not cached; a request waiting for this one computes its own.
            Err(r) => r,
        },
    }
}

/// The encoded answer of a window, from the current version of the pyramid, that
/// version's generation and id; or the error answer (413 for a window too big, ...).
async fn window_body(
    state: &Arc<Shared>,
    file: Arc<Pyramid>,
    level: u32,
    bbox: [f64; 4],
    fmt: Format,
) -> Result<(u64, String, Bytes), Response> {
    let max = state.max_triangles;
    blocking_value(state, move || {
        read(&file, |lease| {
            check_level(&file.name, lease.info(), level)?;
            let store = lease.store();
            // The window cannot meet more triangles than the level has, nor than its
            // blocks hold: count (decoding the blocks on the window's boundary) only when
            // both are larger than the limit.
            let count = if lease.info().levels[level as usize].triangles > max
                && store.count_window_blocks(level, bbox).map_err(store_error)? > max
            {
                store.count_window(level, bbox).map_err(store_error)?
            } else {
                0
            };
            if count > max {
                return Err(ApiError::new(
                    StatusCode::PAYLOAD_TOO_LARGE,
                    format!(
                        "the window meets {count} triangles of level {level}, more than the {max} this server answers at once: ask for a smaller window or a coarser level"
                    ),
                )
                .with("count", count)
                .with("max", max));
            }
            let mesh = store.level_window(level, Some(bbox)).map_err(store_error)?;
            Ok((mesh, lease.pool().generation, lease.pool().id.to_string()))
        })
        .map(|(mesh, generation, version)| {
            let body = match fmt {
                Format::Json => mesh_json(&mesh),
                Format::Bin => mesh_bin(&mesh),
            };
            (generation, version, Bytes::from(body))
        })
    })
    .await
}

async fn height(State(state): St, p: Result<Path<String>, PathRejection>, q: Params) -> Response {
    let parsed = (|| {
        let Path(name) = p.map_err(path_error)?;
        let file = find(&state, &name)?;
        let Query(q) = q.map_err(query_error)?;
        let x = number("x", required(&q, "x", "X")?)?;
        let y = number("y", required(&q, "y", "Y")?)?;
        let level = parse_level(required(&q, "level", "K")?)?;
        Ok::<_, ApiError>((file, x, y, level))
    })();
    let (file, x, y, level) = match parsed {
        Ok(v) => v,
        Err(e) => return e.into_response(),
    };
    blocking(&state, move || {
        read_response(&file, |lease| {
        check_level(&file.name, lease.info(), level)?;
        match lease.store().height(level, x, y).map_err(store_error)? {
            Some(z) => Ok(json_value(json!({"x": x, "y": y, "level": level, "z": z}))),
            None => Err(ApiError::not_found(format!(
                "({x}, {y}) is outside the surface of level {level} of pyramid {:?} (in no triangle: outside the hull of its data, or outside its footprint)",
                file.name
            ))
            .with("x", x)
            .with("y", y)
            .with("level", level)),
        }
        })
    })
    .await
}

/// The coarsest level with ε ≤ `max_epsilon`, else the finest: `(level, ε)`.
pub(crate) fn choose_level(info: &StoredInfo, max_epsilon: f64) -> Option<(usize, f64)> {
    let levels = &info.levels;
    levels
        .iter()
        .position(|l| l.epsilon <= max_epsilon)
        .or_else(|| levels.len().checked_sub(1))
        .map(|k| (k, levels[k].epsilon))
}

async fn level_for(
    State(state): St,
    p: Result<Path<String>, PathRejection>,
    q: Params,
) -> Response {
    let parsed = (|| {
        let Path(name) = p.map_err(path_error)?;
        let file = find(&state, &name)?;
        let Query(q) = q.map_err(query_error)?;
        let bbox = bbox_param(&q)?;
        let width = number("width", required(&q, "width", "PIXELS")?)?;
        if width <= 0.0 {
            return Err(ApiError::bad_request(format!(
                "width is {width}: the window's width in pixels must be positive"
            )));
        }
        let tolerance = match q.get("tolerance") {
            Some(t) => number("tolerance", t)?,
            None => 1.0,
        };
        if tolerance < 0.0 {
            return Err(ApiError::bad_request(format!(
                "tolerance is {tolerance}: the tolerance in pixels must not be negative"
            )));
        }
        Ok::<_, ApiError>((file, bbox, width, tolerance))
    })();
    let (file, bbox, width, tolerance) = match parsed {
        Ok(v) => v,
        Err(e) => return e.into_response(),
    };
    blocking(&state, move || {
        let pool = file.pool();
        let upp = (bbox[2] - bbox[0]) / width;
        let Some((level, epsilon)) = choose_level(&pool.info, tolerance * upp) else {
            return Err(ApiError::not_found(format!(
                "pyramid {:?} has no levels",
                file.name
            )));
        };
        Ok(versioned(
            json_value(json!({
                "level": level,
                "epsilon": epsilon,
                "units_per_pixel": upp,
            })),
            &pool,
        ))
    })
    .await
}

async fn children(State(state): St, p: Result<Path<(String, String)>, PathRejection>) -> Response {
    let parsed = (|| {
        let Path((name, id)) = p.map_err(path_error)?;
        let file = find(&state, &name)?;
        let id: u32 = id.trim().parse().map_err(|_| {
            ApiError::bad_request(format!("triangle id is {id:?}, not a triangle id"))
        })?;
        Ok::<_, ApiError>((file, id))
    })();
    let (file, id) = match parsed {
        Ok(v) => v,
        Err(e) => return e.into_response(),
    };
    blocking(&state, move || {
        read_response(&file, |lease| {
            let store = lease.store();
            let Some((t, _)) = store.triangle(id).map_err(store_error)? else {
                return Err(ApiError::not_found(format!(
                    "no triangle {id} in pyramid {:?}: it has {} triangle(s)",
                    file.name,
                    lease.info().counts.triangles
                )));
            };
            let mut out = Vec::new();
            for c in store.children(id).map_err(store_error)? {
                let (ct, pts) = store.triangle(c).map_err(store_error)?.ok_or_else(|| {
                    ApiError::internal(format!("corrupt pyramid: child {c} of {id} is missing"))
                })?;
                out.push(json!({
                    "id": c,
                    "vertices": pts.map(xyz),
                    "first_level": ct.first_level,
                    "last_level": ct.last_level,
                }));
            }
            Ok(json_value(json!({
                "triangle": id,
                "level_range": [t.first_level, t.last_level],
                "children": out,
            })))
        })
    })
    .await
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bbox_parsing() {
        assert_eq!(parse_bbox("1,2,3,4").unwrap(), [1.0, 2.0, 3.0, 4.0]);
        assert_eq!(parse_bbox(" -1, -2 ,3,4").unwrap(), [-1.0, -2.0, 3.0, 4.0]);
        let err = |s: &str| parse_bbox(s).unwrap_err().body["error"].to_string();
        assert!(err("1,2,3").contains("expected 4"));
        assert!(err("1,x,3,4").contains("MINY"));
        assert!(err("1,NaN,3,4").contains("finite"));
        assert!(err("1,2,3,inf").contains("finite"));
        assert!(err("3,2,1,4").contains("MINX 3 is greater"));
        assert!(err("1,4,3,2").contains("MINY 4 is greater"));
    }
}
