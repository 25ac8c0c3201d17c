//! `cdp-bench terrain`: Cesium terrain tiles served by `cdp serve` (in this process, over
//! loopback) cold (a fresh server: no decoded block cached, every tile asked once) and warm
//! (the same tiles again from the same server), in tiles per second, and the time of
//! `cdp tiles` (the `cdp` binary beside this one) writing the whole tile set.

use crate::measure::round;
use anyhow::{bail, Context, Result};
use bytes::Bytes;
use cdp_store::Store;
use http_body_util::{BodyExt, Empty};
use hyper_util::client::legacy::Client;
use hyper_util::rt::TokioExecutor;
use serde_json::json;
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::Instant;

#[derive(clap::Args, Debug, Clone)]
pub struct TerrainArgs {
    /// The pyramid (it must have a CRS). [default: OUT/fractal_2049.cdp, as `cdp-bench
    /// pyramid --case fractal_2049` builds it: EPSG:32633]
    #[arg(long)]
    pub file: Option<PathBuf>,
    /// Where the pyramid is looked for and `cdp tiles` writes.
    #[arg(long, default_value = "bench-out")]
    pub out: PathBuf,
    /// Concurrent clients.
    #[arg(long, default_value_t = 16)]
    pub clients: usize,
}

/// Fetches every tile of `paths` once with `clients` concurrent clients: seconds and bytes.
async fn fetch_all(base: &str, paths: Arc<Vec<String>>, clients: usize) -> Result<(f64, usize)> {
    let client: Client<_, Empty<Bytes>> = Client::builder(TokioExecutor::new())
        .pool_max_idle_per_host(clients)
        .build_http();
    let next = Arc::new(AtomicUsize::new(0));
    let t0 = Instant::now();
    let mut tasks = Vec::new();
    for _ in 0..clients {
        let (client, next, paths, base) = (
            client.clone(),
            next.clone(),
            paths.clone(),
            base.to_string(),
        );
        tasks.push(tokio::spawn(async move {
            let mut bytes = 0;
            loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(p) = paths.get(i) else { break };
                let uri = format!("{base}{p}");
                let r = client.get(uri.parse()?).await?;
                let status = r.status();
                let body = r.into_body().collect().await?.to_bytes();
                if status != 200 {
                    bail!("{uri}: {status}: {}", String::from_utf8_lossy(&body));
                }
                bytes += body.len();
            }
            Ok::<_, anyhow::Error>(bytes)
        }));
    }
    let mut bytes = 0;
    for t in tasks {
        bytes += t.await??;
    }
    Ok((t0.elapsed().as_secs_f64(), bytes))
}

pub fn run(a: &TerrainArgs) -> Result<()> {
    let file = a
        .file
        .clone()
        .unwrap_or_else(|| a.out.join("fractal_2049.cdp"));
    let store = Store::open(&file).with_context(|| {
        format!(
            "cannot open {} (make it with `cdp-bench pyramid --case fractal_2049`)",
            file.display()
        )
    })?;
    let terrain = cdp_terrain::Terrain::new("bench", store.info())?;
    let tiles: Vec<_> = terrain.tiles().collect();
    drop(store);
    let paths: Arc<Vec<String>> = Arc::new(
        tiles
            .iter()
            .map(|t| format!("/tiles/bench/{}/{}/{}.terrain", t.z, t.x, t.y))
            .collect(),
    );
    let (_dir, served) = crate::serve::served_as_bench(&file)?;
    // Read the file once, so that cold means an empty block cache, not a cold disk.
    std::fs::read(&file)?;
    let app = cdp_server::App::new(&cdp_server::Config::new(vec![served]))?;
    let rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?;
    let (cold, warm, bytes) = rt.block_on(async {
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
        let base = format!("http://{}", listener.local_addr()?);
        let (tx, rx) = tokio::sync::oneshot::channel::<()>();
        let server = tokio::spawn(app.serve(listener, async {
            let _ = rx.await;
        }));
        let (cold, bytes) = fetch_all(&base, paths.clone(), a.clients).await?;
        let (warm, _) = fetch_all(&base, paths.clone(), a.clients).await?;
        let _ = tx.send(());
        server.await??;
        Ok::<_, anyhow::Error>((cold, warm, bytes))
    })?;
    let n = tiles.len() as f64;
    println!(
        "{}",
        json!({"case": "terrain_serve", "file": file.display().to_string(),
            "tiles": tiles.len(), "max_zoom": terrain.max_zoom(), "clients": a.clients,
            "bytes": bytes, "cold_s": round(cold, 3), "cold_tiles_per_s": round(n / cold, 1),
            "warm_s": round(warm, 3), "warm_tiles_per_s": round(n / warm, 1),
            "warm_over_cold": round(cold / warm, 2)})
    );

    let cdp = std::env::current_exe()?.with_file_name("cdp");
    if !cdp.exists() {
        bail!(
            "{} is missing: build it (cargo build --release -p cdp-cli)",
            cdp.display()
        );
    }
    let out = a.out.join("terrain_tiles");
    let _ = std::fs::remove_dir_all(&out);
    let t0 = Instant::now();
    let status = std::process::Command::new(&cdp)
        .args([
            "tiles",
            &file.display().to_string(),
            "-o",
            &out.display().to_string(),
            "--quiet",
        ])
        .status()?;
    let secs = t0.elapsed().as_secs_f64();
    if !status.success() {
        bail!("cdp tiles failed: {status}");
    }
    println!(
        "{}",
        json!({"case": "terrain_cdp_tiles", "file": file.display().to_string(),
            "tiles": tiles.len(), "threads": rayon::current_num_threads(),
            "seconds": round(secs, 2), "tiles_per_s": round(n / secs, 1)})
    );
    Ok(())
}
