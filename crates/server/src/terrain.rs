//! The Cesium terrain routes: `GET /tiles/{name}/layer.json` and
//! `GET /tiles/{name}/{z}/{x}/{y}.terrain` (quantized-mesh-1.0, `cdp-terrain`).
//!
//! A tile has the `octvertexnormals` extension when the request's `Accept` names it
//! (`application/vnd.quantized-mesh;extensions=octvertexnormals`, as `CesiumTerrainProvider`
//! sends it with `requestVertexNormals`), and is gzipped when `Accept-Encoding` allows gzip.
//! A pyramid without a CRS (or with one that does not reproject) is refused with 422 on
//! both routes. The [`Terrain`] of each file version is made once and kept.
//!
//! Every answer of these routes, errors included, has `Access-Control-Allow-Origin: *`
//! (CesiumJS runs on sites of their own and fetches the tiles cross-origin), and `OPTIONS`
//! answers a CORS preflight.

use crate::api::{blocking, find, path_error, read, store_error, VERSION_HEADER};
use crate::pool::Pool;
use crate::{ApiError, Shared};
use axum::body::Body;
use axum::extract::rejection::PathRejection;
use axum::extract::{Path, State};
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use cdp_terrain::{Encoding, Terrain, TerrainError};
use std::collections::HashMap;
use std::sync::{Arc, Mutex};

/// A file version's terrain, or why it has none.
type Made = Arc<Result<Terrain, String>>;

/// The [`Terrain`] of the current version of each served file, with that version's
/// generation.
#[derive(Default)]
pub(crate) struct Terrains {
    by_name: Mutex<HashMap<String, (u64, Made)>>,
}

impl Terrains {
    /// The terrain of pyramid `name` as read from `pool`'s version of its file.
    fn get(&self, name: &str, pool: &Pool) -> Made {
        let mut m = self.by_name.lock().unwrap_or_else(|e| e.into_inner());
        if let Some((generation, t)) = m.get(name) {
            if *generation == pool.generation {
                return t.clone();
            }
        }
        let t = Arc::new(Terrain::new(name, &pool.info).map_err(|e| e.to_string()));
        m.insert(name.to_string(), (pool.generation, t.clone()));
        t
    }
}

fn terrain_error(e: TerrainError) -> ApiError {
    match e {
        TerrainError::NoSuchTile { .. } => ApiError::not_found(e.to_string()),
        TerrainError::Store(e) => store_error(e),
        e => ApiError::new(StatusCode::UNPROCESSABLE_ENTITY, e.to_string()),
    }
}

/// Whether the `Accept` header asks for the `octvertexnormals` extension.
fn wants_normals(h: &HeaderMap) -> bool {
    h.get_all(header::ACCEPT)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(','))
        .flat_map(|m| m.split(';').skip(1))
        .filter_map(|p| p.trim().strip_prefix("extensions="))
        .any(|list| list.split('-').any(|e| e.trim() == "octvertexnormals"))
}

/// Whether `Accept-Encoding` allows gzip (named without `q=0`).
fn accepts_gzip(h: &HeaderMap) -> bool {
    h.get_all(header::ACCEPT_ENCODING)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(','))
        .any(|c| {
            let mut parts = c.split(';').map(str::trim);
            matches!(parts.next(), Some(e) if e.eq_ignore_ascii_case("gzip") || e == "*")
                && !parts.any(|p| {
                    p.strip_prefix("q=")
                        .and_then(|q| q.parse::<f64>().ok())
                        .is_some_and(|q| q == 0.0)
                })
        })
}

/// `f` with the terrain and a store of the pyramid's current version (read again from the
/// new version if that one is dropped meanwhile, as every route is), and the version's id
/// for the answer's version header.
fn with_terrain<T>(
    state: &Shared,
    name: &str,
    f: impl Fn(&Terrain, &cdp_store::Store) -> Result<T, ApiError>,
) -> Result<(T, String), ApiError> {
    let file = find(state, name)?;
    read(&file, |lease| {
        let terrain = state.terrains.get(name, lease.pool());
        let terrain = terrain
            .as_ref()
            .as_ref()
            .map_err(|e| ApiError::new(StatusCode::UNPROCESSABLE_ENTITY, e.clone()))?;
        Ok((f(terrain, lease.store())?, lease.pool().id.to_string()))
    })
}

/// `r` readable by a page of any origin, and its version header too.
fn cors(mut r: Response) -> Response {
    let h = r.headers_mut();
    h.insert(
        header::ACCESS_CONTROL_ALLOW_ORIGIN,
        HeaderValue::from_static("*"),
    );
    h.insert(
        header::ACCESS_CONTROL_EXPOSE_HEADERS,
        HeaderValue::from_static(VERSION_HEADER),
    );
    r
}

/// The answer to a CORS preflight (`OPTIONS`) of a terrain route: GET from any origin, with
/// the request headers the page asked for.
pub(crate) async fn preflight(h: HeaderMap) -> Response {
    let mut r = StatusCode::NO_CONTENT.into_response();
    let out = r.headers_mut();
    out.insert(
        header::ACCESS_CONTROL_ALLOW_METHODS,
        HeaderValue::from_static("GET, HEAD, OPTIONS"),
    );
    if let Some(asked) = h.get(header::ACCESS_CONTROL_REQUEST_HEADERS) {
        out.insert(header::ACCESS_CONTROL_ALLOW_HEADERS, asked.clone());
    }
    out.insert(
        header::ACCESS_CONTROL_MAX_AGE,
        HeaderValue::from_static("86400"),
    );
    cors(r)
}

pub(crate) async fn layer_json(
    state: State<Arc<Shared>>,
    p: Result<Path<String>, PathRejection>,
) -> Response {
    cors(layer_json_answer(state, p).await)
}

async fn layer_json_answer(
    State(state): State<Arc<Shared>>,
    p: Result<Path<String>, PathRejection>,
) -> Response {
    let name = match p {
        Ok(Path(n)) => n,
        Err(e) => return path_error(e).into_response(),
    };
    let st = state.clone();
    blocking(&state, move || {
        let (body, version) = with_terrain(&st, &name, |t, _| Ok(t.layer_json(&name)))?;
        Ok(Response::builder()
            .header(header::CONTENT_TYPE, "application/json")
            .header(VERSION_HEADER, version)
            .body(Body::from(serde_json::to_vec(&body).expect("serializable")))
            .expect("valid response"))
    })
    .await
}

fn parse_tile(z: &str, x: &str, file: &str) -> Result<(u32, u32, u32), ApiError> {
    let bad = |what: &str, s: &str| {
        ApiError::bad_request(format!(
            "{what} is {s:?}, not a tile number (the route is /tiles/NAME/Z/X/Y.terrain)"
        ))
    };
    let y = file.strip_suffix(".terrain").ok_or_else(|| {
        ApiError::not_found(format!(
            "no such tile file {file:?}: tiles are Y.terrain (the route is /tiles/NAME/Z/X/Y.terrain)"
        ))
    })?;
    Ok((
        z.parse().map_err(|_| bad("z", z))?,
        x.parse().map_err(|_| bad("x", x))?,
        y.parse().map_err(|_| bad("y", y))?,
    ))
}

pub(crate) async fn tile(
    state: State<Arc<Shared>>,
    p: Result<Path<(String, String, String, String)>, PathRejection>,
    h: HeaderMap,
) -> Response {
    cors(tile_answer(state, p, h).await)
}

async fn tile_answer(
    State(state): State<Arc<Shared>>,
    p: Result<Path<(String, String, String, String)>, PathRejection>,
    h: HeaderMap,
) -> Response {
    let (name, z, x, file) = match p {
        Ok(Path(v)) => v,
        Err(e) => return path_error(e).into_response(),
    };
    let (z, x, y) = match parse_tile(&z, &x, &file) {
        Ok(v) => v,
        Err(e) => return e.into_response(),
    };
    let how = Encoding {
        normals: wants_normals(&h),
        gzip: accepts_gzip(&h),
    };
    let st = state.clone();
    blocking(&state, move || {
        let (body, version) = with_terrain(&st, &name, |t, store| {
            let id = t.tile_id(z, x, y).map_err(terrain_error)?;
            t.tile(store, id, how).map_err(terrain_error)
        })?;
        let mut r = Response::builder()
            .header(
                header::CONTENT_TYPE,
                if how.normals {
                    "application/vnd.quantized-mesh;extensions=octvertexnormals"
                } else {
                    "application/vnd.quantized-mesh"
                },
            )
            .header(header::VARY, "Accept, Accept-Encoding")
            .header(VERSION_HEADER, version);
        if how.gzip {
            r = r.header(header::CONTENT_ENCODING, "gzip");
        }
        Ok(r.body(Body::from(body)).expect("valid response"))
    })
    .await
}

#[cfg(test)]
mod tests {
    use super::*;
    use axum::http::HeaderValue;

    fn headers(pairs: &[(header::HeaderName, &str)]) -> HeaderMap {
        let mut h = HeaderMap::new();
        for (k, v) in pairs {
            h.append(k.clone(), HeaderValue::from_str(v).unwrap());
        }
        h
    }

    #[test]
    fn normals_when_the_accept_header_names_them() {
        let cesium = "application/vnd.quantized-mesh;extensions=octvertexnormals-watermask,application/octet-stream;q=0.9,*/*;q=0.01";
        assert!(wants_normals(&headers(&[(header::ACCEPT, cesium)])));
        let plain = "application/vnd.quantized-mesh,application/octet-stream;q=0.9";
        assert!(!wants_normals(&headers(&[(header::ACCEPT, plain)])));
        let other = "application/vnd.quantized-mesh;extensions=watermask";
        assert!(!wants_normals(&headers(&[(header::ACCEPT, other)])));
        assert!(!wants_normals(&HeaderMap::new()));
    }

    #[test]
    fn gzip_when_accept_encoding_allows_it() {
        assert!(accepts_gzip(&headers(&[(
            header::ACCEPT_ENCODING,
            "gzip, deflate, br"
        )])));
        assert!(!accepts_gzip(&headers(&[(
            header::ACCEPT_ENCODING,
            "gzip;q=0, br"
        )])));
        assert!(!accepts_gzip(&headers(&[(header::ACCEPT_ENCODING, "br")])));
        assert!(!accepts_gzip(&HeaderMap::new()));
    }
}
