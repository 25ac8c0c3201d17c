//! The sample pyramids (built from data/valley.tif with its breaklines, through the
//! library as `cdp build` does), a server on 127.0.0.1:0 and a small HTTP client.
#![allow(dead_code)]

use bytes::Bytes;
use cdp_pyramid::{BuildOptions, Pyramid};
use cdp_server::{App, Config, Monitor};
use http_body_util::{BodyExt, Empty};
use hyper::{HeaderMap, StatusCode};
use hyper_util::client::legacy::{connect::HttpConnector, Client};
use hyper_util::rt::TokioExecutor;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The valley pyramid with these level tolerances.
pub fn valley(levels: &str) -> Pyramid {
    let cloud = cdp_io::read_points(
        &repo().join("data/valley.tif"),
        &cdp_io::ReadOptions::default(),
    )
    .expect("read valley.tif");
    let set = cdp_io::read_breaklines(&repo().join("data/valley-breaklines.geojson"))
        .expect("read the breaklines");
    let opts = BuildOptions {
        levels: levels.parse().expect("levels"),
        meta: cdp_pyramid::Meta {
            crs: cloud.crs.clone(),
            sources: vec![
                "data/valley.tif".into(),
                "data/valley-breaklines.geojson".into(),
            ],
            build_params: serde_json::json!({"levels": levels}),
        },
        breaklines: set
            .lines
            .into_iter()
            .map(cdp_pyramid::breaklines::Line::from)
            .collect(),
        grid: cloud.grid,
        ..Default::default()
    };
    cdp_pyramid::build(&cloud.points, &opts, &mut |_| {}).expect("build the pyramid")
}

/// The default six levels.
pub const LEVELS_A: &str = "5%,2.29%,1.05%,0.48%,0.22%,0.1%";
/// Three other levels (for the replacement test).
pub const LEVELS_B: &str = "4%,1%,0.3%";

pub fn write(path: &Path, p: &Pyramid) {
    cdp_store::write_pyramid(
        path,
        p,
        &cdp_store::WriteOptions {
            force: true,
            ..Default::default()
        },
        &mut |_, _, _| {},
    )
    .expect("write the pyramid");
}

/// A directory with `valley.cdp` (levels A), written once for all the tests of a binary.
pub fn sample() -> &'static Path {
    static DIR: OnceLock<tempfile::TempDir> = OnceLock::new();
    DIR.get_or_init(|| {
        let d = tempfile::tempdir().unwrap();
        write(&d.path().join("valley.cdp"), &valley(LEVELS_A));
        d
    })
    .path()
}

pub fn sample_file() -> PathBuf {
    sample().join("valley.cdp")
}

/// A running server and a client for it; stops the server when dropped.
pub struct Running {
    pub base: String,
    /// The server's counters (its answer cache).
    pub monitor: Monitor,
    pub client: Client<HttpConnector, Empty<Bytes>>,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
}

pub async fn start(config: Config) -> Running {
    let app = tokio::task::spawn_blocking(move || App::new(&config))
        .await
        .unwrap()
        .expect("the server starts");
    let monitor = app.monitor();
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    tokio::spawn(async move {
        app.serve(listener, async {
            let _ = rx.await;
        })
        .await
        .unwrap();
    });
    Running {
        base: format!("http://{addr}"),
        monitor,
        client: Client::builder(TokioExecutor::new()).build_http(),
        stop: Some(tx),
    }
}

impl Drop for Running {
    fn drop(&mut self) {
        if let Some(tx) = self.stop.take() {
            let _ = tx.send(());
        }
    }
}

pub struct Answer {
    pub status: StatusCode,
    pub headers: HeaderMap,
    pub body: Bytes,
}

impl Answer {
    pub fn json(&self) -> Value {
        serde_json::from_slice(&self.body).unwrap_or_else(|e| {
            panic!(
                "{} is not JSON ({e}): {}",
                self.status,
                String::from_utf8_lossy(&self.body)
            )
        })
    }

    pub fn content_type(&self) -> &str {
        self.headers
            .get("content-type")
            .and_then(|v| v.to_str().ok())
            .unwrap_or("")
    }

    /// The JSON error of a failed request, checking its status and content type.
    pub fn error(&self, status: u16) -> Value {
        assert_eq!(
            self.status.as_u16(),
            status,
            "{}",
            String::from_utf8_lossy(&self.body)
        );
        assert_eq!(self.content_type(), "application/json");
        let j = self.json();
        assert!(j["error"].as_str().is_some_and(|s| !s.is_empty()), "{j}");
        j
    }
}

impl Running {
    pub async fn request(&self, method: &str, path: &str, accept: Option<&str>) -> Answer {
        let accept: Vec<(&str, &str)> = accept.map(|a| ("accept", a)).into_iter().collect();
        self.request_with(method, path, &accept).await
    }

    /// `method` on `path` with the request headers `headers` (name, value).
    pub async fn request_with(&self, method: &str, path: &str, headers: &[(&str, &str)]) -> Answer {
        let mut b = hyper::Request::builder()
            .method(method)
            .uri(format!("{}{path}", self.base));
        for (k, v) in headers {
            b = b.header(*k, *v);
        }
        let r = self
            .client
            .request(b.body(Empty::new()).unwrap())
            .await
            .unwrap_or_else(|e| panic!("GET {path}: {e}"));
        let status = r.status();
        let headers = r.headers().clone();
        let body = r.into_body().collect().await.unwrap().to_bytes();
        Answer {
            status,
            headers,
            body,
        }
    }

    pub async fn get(&self, path: &str) -> Answer {
        self.request("GET", path, None).await
    }

    /// GET, expecting 200 and JSON.
    pub async fn get_json(&self, path: &str) -> Value {
        let a = self.get(path).await;
        assert_eq!(
            a.status,
            StatusCode::OK,
            "GET {path}: {}",
            String::from_utf8_lossy(&a.body)
        );
        assert_eq!(a.content_type(), "application/json", "GET {path}");
        a.json()
    }
}

/// The JSON of `Store::level_window` for the window, as the server must send it.
pub fn expected_mesh(store: &cdp_store::Store, level: u32, bbox: [f64; 4]) -> Value {
    let m = store.level_window(level, Some(bbox)).unwrap();
    serde_json::from_slice(&cdp_server::mesh_json(&m)).unwrap()
}

pub fn bbox_query(b: [f64; 4]) -> String {
    format!("{},{},{},{}", b[0], b[1], b[2], b[3])
}
