//! The web viewer's files, served at run time from a directory (so that the viewer can be
//! edited without rebuilding the server), and a built-in page when there is none.

use axum::body::Body;
use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};
use std::path::{Component, Path, PathBuf};

/// The page served at `/` when no viewer is installed.
pub const NOT_INSTALLED_HTML: &str = "<!doctype html>
<html lang=\"en\"><head><meta charset=\"utf-8\"><title>cdp serve</title></head>
<body style=\"font-family: sans-serif; max-width: 40em; margin: 3em auto\">
<h1>cdp serve</h1>
<p>The web viewer is not installed: start the server with <code>--web DIR</code> (a
directory with the viewer's <code>index.html</code>), or from the repository's root, where
<code>web/</code> holds it.</p>
<p>The API is running: <a href=\"/api/pyramids\">/api/pyramids</a> lists the pyramids,
<a href=\"/openapi.json\">/openapi.json</a> describes every route.</p>
</body></html>
";

/// `web/` in the current directory, if it is a directory.
pub fn default_web_dir() -> Option<PathBuf> {
    let p = PathBuf::from("web");
    p.is_dir().then_some(p)
}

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
    if rel.is_empty() || rel.contains('\\') || rel.contains('\0') || rel.contains(':') {
        return None;
    }
    if rel
        .split('/')
        .any(|s| s.is_empty() || s.starts_with('.') || s == "..")
    {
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

fn no_cache(r: axum::http::response::Builder) -> axum::http::response::Builder {
    r.header(header::CACHE_CONTROL, "no-cache")
}

/// Serves `rel` from `dir` (`None`: no viewer installed).
pub async fn serve_file(dir: Option<&Path>, rel: &str) -> Response {
    let Some(dir) = dir else {
        return crate::ApiError::not_found(format!(
            "no such file: /static/{rel} (the web viewer is not installed)"
        ))
        .into_response();
    };
    // /static/P is DIR/P, or DIR/static/P if the viewer keeps its assets in a static/
    // folder.
    let found = safe_join(dir, rel).or_else(|| safe_join(&dir.join("static"), rel));
    let Some(path) = found else {
        return crate::ApiError::not_found(format!("no such file: /static/{rel}")).into_response();
    };
    match tokio::fs::read(&path).await {
        Ok(bytes) => no_cache(Response::builder())
            .header(header::CONTENT_TYPE, content_type(&path))
            .body(Body::from(bytes))
            .expect("valid response"),
        Err(e) => crate::ApiError::new(
            StatusCode::INTERNAL_SERVER_ERROR,
            format!("cannot read /static/{rel}: {e}"),
        )
        .into_response(),
    }
}

/// Serves the viewer's `index.html`, or the built-in page if there is none.
pub async fn serve_index(dir: Option<&Path>) -> Response {
    if let Some(path) = dir.and_then(|d| safe_join(d, "index.html")) {
        if let Ok(bytes) = tokio::fs::read(&path).await {
            return no_cache(Response::builder())
                .header(header::CONTENT_TYPE, "text/html; charset=utf-8")
                .body(Body::from(bytes))
                .expect("valid response");
        }
    }
    no_cache(Response::builder())
        .header(header::CONTENT_TYPE, "text/html; charset=utf-8")
        .body(Body::from(NOT_INSTALLED_HTML))
        .expect("valid response")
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
