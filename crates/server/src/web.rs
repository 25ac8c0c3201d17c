//! The web viewer's files: built into the binary (the repository's `web/index.html` and
//! `web/static/`, so that an installed `cdp serve` shows the viewer from any directory), or
//! served at run time from a directory given with `--web DIR` (so that the viewer can be
//! edited without rebuilding the server).

use axum::body::Body;
use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};
use include_dir::{include_dir, Dir};
use std::path::{Component, Path, PathBuf};

/// The viewer's page, built in.
pub const EMBEDDED_INDEX: &[u8] = include_bytes!("../../../web/index.html");

/// The viewer's assets (`/static/...`), built in.
pub static EMBEDDED_STATIC: Dir<'static> = include_dir!("$CARGO_MANIFEST_DIR/../../web/static");

/// The content type of a file, by its extension.
pub fn content_type(path: &Path) -> &'static str {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    match ext.as_str() {
        "html" | "htm" => "text/html; charset=utf-8",
        "js" | "mjs" => "text/javascript; charset=utf-8",
        "css" => "text/css; charset=utf-8",
        "json" | "map" => "application/json",
        "geojson" => "application/geo+json",
        "wasm" => "application/wasm",
        "svg" => "image/svg+xml",
        "png" => "image/png",
        "jpg" | "jpeg" => "image/jpeg",
        "gif" => "image/gif",
        "webp" => "image/webp",
        "ico" => "image/x-icon",
        "woff2" => "font/woff2",
        "woff" => "font/woff",
        "ttf" => "font/ttf",
        "txt" | "md" => "text/plain; charset=utf-8",
        _ => "application/octet-stream",
    }
}

/// The file `rel` (a `/`-separated relative path from a URL) under `root`, if it is a
/// regular file inside `root`. Refuses empty, `.` and `..` segments, hidden names
/// (starting with `.`), backslashes, NUL and anything that is not a plain relative path;
/// then resolves symbolic links and refuses a file that ends up outside `root`.
pub fn safe_join(root: &Path, rel: &str) -> Option<PathBuf> {
    if !plain_relative(rel) {
        return None;
    }
    let joined = root.join(rel);
    // Belt and braces: only normal components were added.
    if !Path::new(rel)
        .components()
        .all(|c| matches!(c, Component::Normal(_)))
    {
        return None;
    }
    let root = root.canonicalize().ok()?;
    let file = joined.canonicalize().ok()?;
    (file.starts_with(&root) && file.is_file()).then_some(file)
}

/// Whether `rel` is a plain relative path: not empty, `/`-separated names, none empty, `.`,
/// `..` or hidden (starting with `.`), no backslash, NUL or colon.
fn plain_relative(rel: &str) -> bool {
    let bad_char = rel.contains('\\') || rel.contains('\0') || rel.contains(':');
    let bad_name = rel
        .split('/')
        .any(|s| s.is_empty() || s.starts_with('.') || s == "..");
    !(rel.is_empty() || bad_char || bad_name)
}

fn no_cache(r: axum::http::response::Builder) -> axum::http::response::Builder {
    r.header(header::CACHE_CONTROL, "no-cache")
}

fn file_response(path: &Path, bytes: impl Into<Body>) -> Response {
    no_cache(Response::builder())
        .header(header::CONTENT_TYPE, content_type(path))
        .body(bytes.into())
        .expect("valid response")
}

/// Serves `rel` from `dir` (`None`: the built-in viewer).
pub async fn serve_file(dir: Option<&Path>, rel: &str) -> Response {
    let Some(dir) = dir else {
        return match EMBEDDED_STATIC
            .get_file(rel)
            .filter(|_| plain_relative(rel))
        {
            Some(f) => file_response(f.path(), f.contents()),
            None => {
                crate::ApiError::not_found(format!("no such file: /static/{rel}")).into_response()
            }
        };
    };
    // /static/P is DIR/P, or DIR/static/P if the viewer keeps its assets in a static/
    // folder.
    let found = safe_join(dir, rel).or_else(|| safe_join(&dir.join("static"), rel));
    let Some(path) = found else {
        return crate::ApiError::not_found(format!("no such file: /static/{rel}")).into_response();
    };
    match tokio::fs::read(&path).await {
        Ok(bytes) => file_response(&path, bytes),
        Err(e) => crate::ApiError::new(
            StatusCode::INTERNAL_SERVER_ERROR,
            format!("cannot read /static/{rel}: {e}"),
        )
        .into_response(),
    }
}

/// Serves the viewer's `index.html`: `dir`'s (`None`: the built-in one).
pub async fn serve_index(dir: Option<&Path>) -> Response {
    let page = Path::new("index.html");
    let Some(dir) = dir else {
        return file_response(page, EMBEDDED_INDEX);
    };
    let read = match safe_join(dir, "index.html") {
        Some(path) => tokio::fs::read(&path).await.ok(),
        None => None,
    };
    match read {
        Some(bytes) => file_response(page, bytes),
        None => crate::ApiError::not_found(format!("no index.html in {}", dir.display()))
            .into_response(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn joins_only_inside() {
        let d = tempfile::tempdir().unwrap();
        std::fs::create_dir(d.path().join("js")).unwrap();
        std::fs::write(d.path().join("js/app.js"), "x").unwrap();
        std::fs::write(d.path().join(".secret"), "x").unwrap();
        std::fs::write(d.path().parent().unwrap().join("outside.txt"), "x").ok();
        assert!(safe_join(d.path(), "js/app.js").is_some());
        for bad in [
            "",
            "..",
            "../outside.txt",
            "js/../js/app.js",
            "./js/app.js",
            "js//app.js",
            "/etc/passwd",
            ".secret",
            "js\\app.js",
            "C:/x",
            "js",
            "missing.js",
        ] {
            assert!(safe_join(d.path(), bad).is_none(), "{bad:?}");
        }
        #[cfg(unix)]
        {
            std::os::unix::fs::symlink("/etc/hostname", d.path().join("link")).unwrap();
            assert!(safe_join(d.path(), "link").is_none());
        }
    }
}
