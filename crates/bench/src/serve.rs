//! `cdp-bench serve`: the HTTP server under load. Window queries returning about 10,000
//! triangles, at 1, 16 and 64 concurrent clients on loopback, against the same queries
//! made directly on a `Store` in the same run, in two settings of the server's answer
//! cache: **cold** (every request a window never asked before: no hits, the worst case)
//! and **warm** (the clients cycle over 64 hot windows, as many users browsing one
//! terrain do).

use crate::measure::round;
use anyhow::{bail, Context, Result};
use bytes::Bytes;
use cdp_store::Store;
use http_body_util::{BodyExt, Empty};
use hyper_util::client::legacy::Client;
use hyper_util::rt::TokioExecutor;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::json;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

#[derive(clap::Args, Debug, Clone)]
pub struct ServeArgs {
    /// The pyramid to serve. [default: OUT/fractal_2049.cdp if present, else
    /// OUT/serve_valley.cdp, built from data/valley.tif and its breaklines if missing]
    #[arg(long)]
    pub file: Option<PathBuf>,
    /// Where the pyramid is looked for and built.
    #[arg(long, default_value = "bench-out")]
    pub out: PathBuf,
    /// The triangles a window should return.
    #[arg(long, default_value_t = 10_000)]
    pub triangles: usize,
    /// The longest a setting runs, in seconds.
    #[arg(long, default_value_t = 5.0)]
    pub seconds: f64,
    /// The most requests a setting makes.
    #[arg(long, default_value_t = 2_000)]
    pub requests: usize,
    /// The server's --max-triangles (a level with more triangles than this has each window
    /// counted first, `Store::count_window`).
    #[arg(long, default_value_t = cdp_server::DEFAULT_MAX_TRIANGLES)]
    pub max_triangles: u64,
    /// Queries the server runs at once. [default: the server's, cores + 1]
    #[arg(long)]
    pub query_threads: Option<usize>,
    /// The answer formats to measure, comma-separated (json, bin).
    #[arg(long, value_delimiter = ',', default_value = "json,bin")]
    pub formats: Vec<String>,
    /// The numbers of concurrent clients, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "1,16,64")]
    pub clients: Vec<usize>,
    /// The server's answer cache, in MiB (0: off; then only the cold setting is run).
    #[arg(long, default_value_t = cdp_server::DEFAULT_CACHE_MIB)]
    pub cache_mib: u64,
    /// The server's cache of decoded triangle blocks, in MiB (0: off).
    #[arg(long, default_value_t = cdp_server::DEFAULT_BLOCK_CACHE_MIB)]
    pub block_cache_mib: u64,
    /// The cache settings to measure, comma-separated: cold (every window new), warm (the
    /// clients cycle over the 64 seeded windows, cached once asked).
    #[arg(long, value_delimiter = ',', default_value = "cold,warm")]
    pub settings: Vec<String>,
}

/// The valley sample with levels fine enough for 10,000-triangle windows (the finest
/// level has about 52,000 triangles).
const VALLEY_LEVELS: &str = "1%,0.1%,0.03%,0.01%";

fn pick_file(a: &ServeArgs) -> Result<PathBuf> {
    if let Some(f) = &a.file {
        return Ok(f.clone());
    }
    let fractal = a.out.join("fractal_2049.cdp");
    if fractal.exists() {
        return Ok(fractal);
    }
    eprintln!(
        "{} is missing (make it with `cargo run --release -p cdp-bench -- pyramid --case fractal_2049`); serving the smaller valley sample instead",
        fractal.display()
    );
    let valley = a.out.join("serve_valley.cdp");
    if Store::open(&valley).is_ok() {
        return Ok(valley);
    }
    std::fs::create_dir_all(&a.out)?;
    let repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let tif = repo.join("data/valley.tif");
    let bl = repo.join("data/valley-breaklines.geojson");
    eprintln!(
        "building {} from {} ({VALLEY_LEVELS})",
        valley.display(),
        tif.display()
    );
    let cloud = cdp_io::read_points(&tif, &cdp_io::ReadOptions::default())?;
    let lines = cdp_io::read_breaklines(&bl)?;
    let opts = cdp_pyramid::BuildOptions {
        levels: VALLEY_LEVELS.parse()?,
        meta: cdp_pyramid::Meta {
            crs: cloud.crs.clone(),
            sources: vec![tif.display().to_string(), bl.display().to_string()],
            build_params: json!({"levels": VALLEY_LEVELS}),
        },
        breaklines: lines
            .lines
            .into_iter()
            .map(cdp_pyramid::breaklines::Line::from)
            .collect(),
        grid: cloud.grid,
        ..Default::default()
    };
    let p = cdp_pyramid::build(&cloud.points, &opts, &mut |_| {})?;
    cdp_store::write_pyramid(
        &valley,
        &p,
        &cdp_store::WriteOptions {
            force: true,
            ..Default::default()
        },
        &mut |_, _, _| {},
    )?;
    Ok(valley)
}

/// Where the windows are taken: the level, the side of a window and the bounds.
#[derive(Clone, Copy)]
pub(crate) struct Windows {
    pub level: u32,
    pub side: f64,
    min: [f64; 2],
    size: [f64; 2],
}

impl Windows {
    /// The window of a seeded random position: `seed` 0..64 are the hot windows, every
    /// other seed a window asked once (the cold setting).
    pub fn at(&self, seed: u64) -> [f64; 4] {
        let mut r = ChaCha8Rng::seed_from_u64(seed);
        let x = self.min[0] + r.gen::<f64>() * (self.size[0] - self.side).max(0.0);
        let y = self.min[1] + r.gen::<f64>() * (self.size[1] - self.side).max(0.0);
        [x, y, x + self.side, y + self.side]
    }
}

/// The number of hot windows.
const HOT: u64 = 64;

/// The finest level with at least three times `want` triangles (else the finest), and
/// the side of a window returning about `want` triangles (the median of the 64 hot ones).
pub(crate) fn windows(store: &Store, want: usize) -> Result<Windows> {
    let info = store.info();
    let levels = &info.levels;
    if levels.is_empty() {
        bail!("the pyramid has no levels");
    }
    let level = (0..levels.len())
        .rev()
        .find(|&k| levels[k].triangles as usize >= 3 * want)
        .unwrap_or(levels.len() - 1) as u32;
    let b = info.bounds;
    let (w, h) = (b.max_x - b.min_x, b.max_y - b.min_y);
    let total = levels[level as usize].triangles as f64;
    let mut side = (w * h * want as f64 / total).sqrt().min(w.min(h));
    let mut wins = Windows {
        level,
        side,
        min: [b.min_x, b.min_y],
        size: [w, h],
    };
    // Calibrate the side once on the median count (the density is not uniform).
    for _ in 0..2 {
        let mut counts: Vec<usize> = (0..HOT)
            .map(|i| {
                store
                    .level_window(level, Some(wins.at(i)))
                    .map(|m| m.triangles.len())
            })
            .collect::<Result<_, _>>()?;
        counts.sort_unstable();
        let median = counts[counts.len() / 2].max(1);
        side = (side * (want as f64 / median as f64).sqrt()).min(w.min(h));
        wins.side = side;
    }
    Ok(wins)
}

pub(crate) fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() as f64 * p).ceil() as usize).clamp(1, sorted.len()) - 1;
    sorted[i]
}

/// The CPU time of this process so far (user + system, all threads), in seconds, from
/// `/proc/self/stat` (NaN where there is none). Less disturbed than wall time by other
/// processes on a busy machine.
fn cpu_secs() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/self/stat") else {
        return f64::NAN;
    };
    // Fields after the command name (which is in parentheses): utime and stime are the
    // 12th and 13th, in clock ticks (100 per second on Linux).
    let rest = stat.rsplit_once(')').map_or("", |r| r.1);
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks = |i: usize| {
        f.get(i)
            .and_then(|v| v.parse::<f64>().ok())
            .unwrap_or(f64::NAN)
    };
    (ticks(11) + ticks(12)) / 100.0
}

pub(crate) struct Stats {
    cpu_ms_per_request: f64,
    requests: usize,
    seconds: f64,
    pub p50_ms: f64,
    pub p99_ms: f64,
    mean_triangles: Option<f64>,
    mean_bytes: f64,
}

impl Stats {
    fn new(
        mut lat_ms: Vec<f64>,
        seconds: f64,
        cpu_seconds: f64,
        triangles: Option<usize>,
        bytes: usize,
    ) -> Stats {
        lat_ms.sort_by(f64::total_cmp);
        let n = lat_ms.len().max(1) as f64;
        Stats {
            cpu_ms_per_request: cpu_seconds * 1e3 / n,
            requests: lat_ms.len(),
            seconds,
            p50_ms: percentile(&lat_ms, 0.5),
            p99_ms: percentile(&lat_ms, 0.99),
            mean_triangles: triangles.map(|t| round(t as f64 / n, 0)),
            mean_bytes: bytes as f64 / n,
        }
    }

    pub fn json(&self) -> serde_json::Value {
        json!({
            "requests": self.requests,
            "cpu_ms_per_request": round(self.cpu_ms_per_request, 2),
            "seconds": round(self.seconds, 2),
            "throughput_rps": round(self.requests as f64 / self.seconds, 1),
            "p50_ms": round(self.p50_ms, 2),
            "p99_ms": round(self.p99_ms, 2),
            "mean_triangles": self.mean_triangles,
            "mean_bytes": round(self.mean_bytes, 0),
        })
    }
}

/// The same queries on a `Store` in this thread, one at a time (`ask`'s windows in turn):
/// `level_window` alone, and `level_window` plus the JSON encoding the server does.
pub(crate) fn direct(
    store: &Store,
    wins: &Windows,
    ask: Ask,
    a: &ServeArgs,
    encode: bool,
) -> Result<Stats> {
    let t0 = Instant::now();
    let c0 = cpu_secs();
    let limit = Duration::from_secs_f64(a.seconds);
    let (mut lat, mut tris, mut bytes) = (Vec::new(), 0, 0);
    while lat.len() < a.requests && t0.elapsed() < limit {
        let bb = wins.at(ask.seed(lat.len()));
        let t = Instant::now();
        let m = store.level_window(wins.level, Some(bb))?;
        if encode {
            bytes += std::hint::black_box(cdp_server::mesh_json(&m)).len();
        }
        lat.push(t.elapsed().as_secs_f64() * 1e3);
        tris += m.triangles.len();
    }
    Ok(Stats::new(
        lat,
        t0.elapsed().as_secs_f64(),
        cpu_secs() - c0,
        Some(tris),
        bytes,
    ))
}

/// Which windows a setting asks.
#[derive(Clone, Copy)]
pub(crate) enum Ask {
    /// The hot windows in turn.
    Hot,
    /// Windows never asked before: the seeds from this one on (each request its own).
    Cold(u64),
}

impl Ask {
    fn seed(self, i: usize) -> u64 {
        match self {
            Ask::Hot => i as u64 % HOT,
            Ask::Cold(from) => from + i as u64,
        }
    }
}

/// The first seed of cold windows not used yet (seeds below `HOT` are the hot windows).
static NEXT_COLD: AtomicU64 = AtomicU64::new(1_000_000);

pub(crate) fn cold(requests: usize) -> Ask {
    Ask::Cold(NEXT_COLD.fetch_add(requests as u64 + 1, Ordering::Relaxed))
}

fn uri(base: &str, name: &str, level: u32, bb: [f64; 4], format: &str) -> String {
    format!(
        "{base}/api/pyramids/{name}/levels/{level}/triangles?bbox={},{},{},{}&format={format}",
        bb[0], bb[1], bb[2], bb[3]
    )
}

/// `clients` concurrent clients asking windows of pyramid `name` over HTTP until the
/// setting's request count or time is used up; also the share of answers the server says
/// came from its cache.
pub(crate) async fn http(
    base: &str,
    name: &str,
    wins: Windows,
    ask: Ask,
    a: &ServeArgs,
    clients: usize,
    format: &str,
) -> Result<(Stats, f64)> {
    let client: Client<_, Empty<Bytes>> = Client::builder(TokioExecutor::new())
        .pool_max_idle_per_host(clients)
        .build_http();
    let next = Arc::new(AtomicUsize::new(0));
    let t0 = Instant::now();
    let c0 = cpu_secs();
    let deadline = t0 + Duration::from_secs_f64(a.seconds);
    let mut tasks = Vec::new();
    for _ in 0..clients {
        let (client, next) = (client.clone(), next.clone());
        let (base, requests, format) = (base.to_string(), a.requests, format.to_string());
        let name = name.to_string();
        tasks.push(tokio::spawn(async move {
            let (mut lat, mut tris, mut bytes, mut hits) = (Vec::new(), 0usize, 0usize, 0usize);
            loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                if i >= requests || Instant::now() >= deadline {
                    break;
                }
                let uri = uri(&base, &name, wins.level, wins.at(ask.seed(i)), &format);
                let t = Instant::now();
                let r = client.get(uri.parse()?).await?;
                let status = r.status();
                let hit = r.headers().get("x-cache").is_some_and(|v| v == "hit");
                let body = r.into_body().collect().await?.to_bytes();
                lat.push(t.elapsed().as_secs_f64() * 1e3);
                if status != 200 {
                    bail!("{uri}: {status}: {}", String::from_utf8_lossy(&body));
                }
                hits += hit as usize;
                bytes += body.len();
                tris += if format == "bin" {
                    u32::from_le_bytes(body[32..36].try_into()?) as usize
                } else {
                    0
                };
            }
            Ok::<_, anyhow::Error>((lat, tris, bytes, hits))
        }));
    }
    let (mut lat, mut tris, mut bytes, mut hits) = (Vec::new(), 0, 0, 0);
    for t in tasks {
        let (l, tr, b, h) = t.await??;
        lat.extend(l);
        tris += tr;
        bytes += b;
        hits += h;
    }
    let tris = (format == "bin").then_some(tris);
    let hit_rate = hits as f64 / lat.len().max(1) as f64;
    Ok((
        Stats::new(
            lat,
            t0.elapsed().as_secs_f64(),
            cpu_secs() - c0,
            tris,
            bytes,
        ),
        hit_rate,
    ))
}

/// `file` served as "bench", whatever it is called, through a symbolic link (a copy
/// elsewhere) in a temporary directory, so that the request paths are the same for every
/// file: the directory (keep it while serving) and the link.
pub(crate) fn served_as_bench(file: &Path) -> Result<(tempfile::TempDir, PathBuf)> {
    let dir = tempfile::tempdir()?;
    let served = dir.path().join("bench.cdp");
    #[cfg(unix)]
    std::os::unix::fs::symlink(std::fs::canonicalize(file)?, &served)?;
    #[cfg(not(unix))]
    std::fs::copy(file, &served)?;
    Ok((dir, served))
}

pub fn run(a: &ServeArgs) -> Result<()> {
    let file = pick_file(a)?;
    let store = Store::open(&file).with_context(|| format!("cannot open {}", file.display()))?;
    let wins = windows(&store, a.triangles)?;
    let level = wins.level;
    let (_dir, served) = served_as_bench(&file)?;

    // Warm the page cache, then the baseline.
    direct(&store, &wins, Ask::Hot, a, false)?;
    let d = direct(&store, &wins, Ask::Hot, a, false)?;
    let de = direct(&store, &wins, Ask::Hot, a, true)?;
    let mut line = json!({"case": "serve_direct", "file": file.display().to_string(),
        "level": level, "window_side": round(wins.side, 1), "encode": false});
    merge(&mut line, d.json());
    println!("{line}");
    let mut line = json!({"case": "serve_direct", "level": level, "encode": "json"});
    merge(&mut line, de.json());
    println!("{line}");

    let mut config = cdp_server::Config::new(vec![served]);
    config.max_triangles = a.max_triangles;
    config.cache_bytes = a.cache_mib.saturating_mul(1 << 20);
    config.block_cache_bytes = a.block_cache_mib.saturating_mul(1 << 20);
    if let Some(n) = a.query_threads {
        config.query_threads = n;
    }
    let app = cdp_server::App::new(&config)?;
    let monitor = app.monitor();
    let rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?;
    rt.block_on(async {
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
        let base = format!("http://{}", listener.local_addr()?);
        let (tx, rx) = tokio::sync::oneshot::channel::<()>();
        let server = tokio::spawn(app.serve(listener, async {
            let _ = rx.await;
        }));
        let warm_up = ServeArgs {
            requests: HOT as usize,
            ..a.clone()
        };
        let mut one_client = None;
        for format in a.formats.iter().map(String::as_str) {
            for setting in a.settings.iter().map(String::as_str) {
                let ask = match setting {
                    "cold" => None,
                    "warm" if a.cache_mib > 0 => Some(Ask::Hot),
                    "warm" => continue,
                    other => bail!("--settings: {other:?} is neither cold nor warm"),
                };
                // Warm-up: open the stores and connections; for the warm setting, ask every
                // hot window once (so they are cached).
                http(
                    &base,
                    "bench",
                    wins,
                    ask.unwrap_or_else(|| cold(HOT as usize)),
                    &warm_up,
                    16,
                    format,
                )
                .await?;
                for &clients in &a.clients {
                    let ask = ask.unwrap_or_else(|| cold(a.requests));
                    let (s, hit_rate) = http(&base, "bench", wins, ask, a, clients, format).await?;
                    let mut line = json!({"case": "serve_http", "cache": setting,
                        "format": format, "clients": clients, "level": level});
                    merge(&mut line, s.json());
                    line["hit_rate"] = json!(round(hit_rate, 3));
                    if clients == 64 {
                        line["p99_target_ms"] = json!(100);
                        line["p99_met"] = json!(s.p99_ms <= 100.0);
                    }
                    println!("{line}");
                    if clients == 1 && format == "json" && setting == "cold" {
                        one_client = Some(s);
                    }
                }
            }
        }
        // The ratio at one client, paired: each window (a new one each time, so the server
        // computes every answer: like with like) asked directly and then over HTTP, in
        // turn, so that both see the same load from the rest of the machine.
        let client: Client<_, Empty<Bytes>> = Client::builder(TokioExecutor::new()).build_http();
        let (mut dl, mut hl, mut hits) = (Vec::new(), Vec::new(), 0);
        let t0 = Instant::now();
        let limit = Duration::from_secs_f64(2.0 * a.seconds);
        let n = a.requests.min(500);
        let ask = cold(n);
        while dl.len() < n && t0.elapsed() < limit {
            let bb = wins.at(ask.seed(dl.len()));
            let t = Instant::now();
            let m = store.level_window(level, Some(bb))?;
            dl.push(t.elapsed().as_secs_f64() * 1e3);
            let uri = uri(&base, "bench", level, bb, "json");
            let t = Instant::now();
            let r = client.get(uri.parse()?).await?;
            hits += r.headers().get("x-cache").is_some_and(|v| v == "hit") as usize;
            let body = r.into_body().collect().await?.to_bytes();
            hl.push(t.elapsed().as_secs_f64() * 1e3);
            if body.len() < m.triangles.len() * 6 {
                bail!("{uri}: a short answer ({} bytes)", body.len());
            }
        }
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
        let (dm, hm) = (mean(&dl), mean(&hl));
        dl.sort_by(f64::total_cmp);
        hl.sort_by(f64::total_cmp);
        let (d50, h50) = (percentile(&dl, 0.5), percentile(&hl, 0.5));
        let mut line = json!({
            "case": "serve_ratio",
            "clients": 1,
            "format": "json",
            "cache": "cold",
            "paired_requests": dl.len(),
            "cache_hits": hits,
            "direct_p50_ms": round(d50, 2),
            "http_p50_ms": round(h50, 2),
            "http_over_direct_p50": round(h50 / d50, 2),
            "http_over_direct_mean": round(hm / dm, 2),
            "target": 1.5,
            "met": h50 / d50 <= 1.5,
        });
        if let Some(s) = one_client {
            line["unpaired_http_over_direct_p50"] = json!(round(s.p50_ms / d.p50_ms, 2));
            line["unpaired_http_over_direct_cpu"] =
                json!(round(s.cpu_ms_per_request / d.cpu_ms_per_request, 2));
            line["json_encoding_over_direct_p50"] = json!(round(de.p50_ms / d.p50_ms, 2));
        }
        println!("{line}");
        if let Some(c) = monitor.cache() {
            let counts = json!({"entries": c.entries, "hits": c.hits, "coalesced": c.coalesced,
                "misses": c.misses, "not_kept": c.not_kept});
            let hit = c.hits + c.coalesced;
            let line = cache_line(
                "serve_cache",
                [c.capacity_bytes, c.bytes],
                hit,
                c.misses,
                counts,
            );
            println!("{line}");
        }
        for (_, c) in monitor.block_caches() {
            if let Some(c) = c {
                let counts = json!({"blocks": c.blocks, "hits": c.hits, "misses": c.misses});
                let bytes = [c.capacity_bytes, c.bytes];
                let line = cache_line("serve_block_cache", bytes, c.hits, c.misses, counts);
                println!("{line}");
            }
        }
        let _ = tx.send(());
        server.await??;
        Ok::<_, anyhow::Error>(())
    })?;
    Ok(())
}

/// What a cache holds and did: its bound and weight (`bytes`) in MiB, its hit rate, and
/// its `counts`.
fn cache_line(
    case: &str,
    bytes: [u64; 2],
    hit: u64,
    missed: u64,
    counts: serde_json::Value,
) -> serde_json::Value {
    let mib = |b: u64| round(b as f64 / 1048576.0, 1);
    let mut line = json!({"case": case, "capacity_mib": mib(bytes[0]), "held_mib": mib(bytes[1]),
        "hit_rate": round(hit as f64 / (hit + missed).max(1) as f64, 3)});
    merge(&mut line, counts);
    line
}

pub(crate) fn merge(into: &mut serde_json::Value, from: serde_json::Value) {
    if let (Some(a), serde_json::Value::Object(b)) = (into.as_object_mut(), from) {
        a.extend(b);
    }
}
