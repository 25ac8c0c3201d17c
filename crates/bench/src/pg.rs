//! `cdp-bench pg`: a pyramid in PostgreSQL against its SQLite file, in the same run (issue
//! 16): the write time of the same pyramid to each (with and without the triangle views),
//! the size of each, and cold windows (every window new) directly on a `Store` and with
//! 64 clients through the HTTP server, which serves both side by side.

use crate::measure::{median, round};
use crate::serve::{self, Ask, ServeArgs};
use anyhow::{bail, Context, Result};
use cdp_store::{write_pyramid_to, Location, PgLocation, Store, WriteOptions};
use serde_json::json;
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(clap::Args, Debug, Clone)]
pub struct Args {
    /// The database: postgresql://USER@HOST:PORT/DB (the password in it, or PGPASSWORD).
    /// The pyramids are written as bench_CASE.
    #[arg(long)]
    pub url: String,
    /// Writes per store and design; the median is reported.
    #[arg(long, default_value_t = 3)]
    pub runs: usize,
    /// The cases, comma-separated: fractal_2049 (and its windows), jacksboro.
    #[arg(long, value_delimiter = ',', default_value = "fractal_2049,jacksboro")]
    pub cases: Vec<String>,
    /// Hurst exponent of the fractal (as `cdp-bench pyramid`).
    #[arg(long, default_value_t = 0.75)]
    pub hurst: f64,
    /// Where the inputs and the files go.
    #[arg(long, default_value = "bench-out")]
    pub out: PathBuf,
    /// The triangles a window should return.
    #[arg(long, default_value_t = 10_000)]
    pub triangles: usize,
    /// Cold windows per store and setting.
    #[arg(long, default_value_t = 1_000)]
    pub requests: usize,
    /// Only the windows of the fractal (its pyramids already written by an earlier run).
    #[arg(long)]
    pub windows_only: bool,
    /// The longest a window setting runs, in seconds.
    #[arg(long, default_value_t = 10.0)]
    pub seconds: f64,
}

/// The pyramid of a case, built in this process (not timed).
fn pyramid(case: &str, a: &Args) -> Result<cdp_pyramid::Pyramid> {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let (input, levels) = match case {
        "fractal_2049" => {
            let tif = a.out.join("fractal.tif");
            let tif = if tif.exists() {
                tif
            } else {
                crate::pyramid::fractal_tif(&a.out, a.hurst)?
            };
            (tif, crate::pyramid::FRACTAL_LEVELS)
        }
        "jacksboro" => (
            repo.join("data/jacksboro.tif"),
            crate::pyramid::JACKSBORO_LEVELS,
        ),
        other => bail!("--cases: unknown case {other:?} (fractal_2049, jacksboro)"),
    };
    let cloud = cdp_io::read_points(
        &input,
        &cdp_io::ReadOptions {
            duplicates: cdp_io::Duplicates::Mean,
            ..Default::default()
        },
    )
    .with_context(|| format!("cannot read {}", input.display()))?;
    let breaklines = if case == "jacksboro" {
        cdp_io::read_breaklines(&repo.join("data/jacksboro-streams.geojson"))?
            .lines
            .into_iter()
            .map(cdp_pyramid::breaklines::Line::from)
            .collect()
    } else {
        Vec::new()
    };
    let opts = cdp_pyramid::BuildOptions {
        levels: levels.parse()?,
        grid: cloud.grid,
        breaklines,
        meta: cdp_pyramid::Meta {
            crs: cloud.crs.clone(),
            sources: vec![input.display().to_string()],
            ..Default::default()
        },
        ..Default::default()
    };
    Ok(cdp_pyramid::build_owned(cloud.points, &opts, &mut |_| {})?)
}

/// The seconds one write of `p` to `to` takes.
fn write_secs(to: &Location, p: &cdp_pyramid::Pyramid, triangle_views: bool) -> Result<f64> {
    let t = Instant::now();
    write_pyramid_to(
        to,
        p,
        &WriteOptions {
            force: true,
            triangle_views,
        },
        &mut |_, _, _| {},
    )
    .with_context(|| format!("cannot write {to}"))?;
    Ok(t.elapsed().as_secs_f64())
}

const MIB: f64 = 1048576.0;

/// The password of `postgresql://USER:PASSWORD@...`, if the URL has one.
fn password_of(url: &str) -> Option<&str> {
    let rest = url.split_once("://")?.1;
    let authority = &rest[..rest.find(['/', '?']).unwrap_or(rest.len())];
    let (user, _) = authority.rsplit_once('@')?;
    user.split_once(':').map(|(_, pw)| pw)
}

pub fn run(a: &Args) -> Result<()> {
    std::fs::create_dir_all(&a.out)?;
    let db = PgLocation::parse(&a.url)?;
    // The server of the window settings is given the URL without its password (as `cdp
    // serve` is): it finds the password where libpq would.
    if let Some(pw) = password_of(&a.url) {
        if std::env::var_os("PGPASSWORD").is_none() {
            std::env::set_var("PGPASSWORD", pw);
        }
    }
    let mut windows_of = None;
    if a.windows_only {
        let case = "fractal_2049";
        let file = a.out.join(format!("pg_bench_{case}.cdp"));
        return windows(a, &file, &db.with_pyramid(&format!("bench_{case}"))?);
    }
    for case in &a.cases {
        let p = pyramid(case, a)?;
        let file = a.out.join(format!("pg_bench_{case}.cdp"));
        let file_at = Location::File(file.clone());
        let pg = db.with_pyramid(&format!("bench_{case}"))?;
        let pg_at = Location::Pg(Box::new(pg.clone()));
        // The file and PostgreSQL in turn, so that both see the same load from the rest of
        // the machine, each PostgreSQL write replacing a version of its own kind; the writes
        // with the triangle views (ten times the data) afterwards, so that the checkpoint
        // their WAL sets off does not fall into a plain write.
        let (mut f, mut plain, mut views) = (Vec::new(), Vec::new(), Vec::new());
        let mut sizes = [0u64; 2];
        for _ in 0..a.runs.max(1) {
            f.push(write_secs(&file_at, &p, false)?);
            plain.push(write_secs(&pg_at, &p, false)?);
        }
        sizes[0] = Store::open_pg(&pg)?.info().file_size;
        for _ in 0..a.runs.max(1) {
            views.push(write_secs(&pg_at, &p, true)?);
        }
        sizes[1] = Store::open_pg(&pg)?.info().file_size;
        let file_bytes = std::fs::metadata(&file)?.len();
        let (f, plain, views) = (median(f), median(plain), median(views));
        println!(
            "{}",
            json!({
                "case": format!("pg_write_{case}"),
                "triangles_stored": p.triangles.len(),
                "runs": a.runs,
                "sqlite_write_s": round(f, 3),
                "pg_write_s": round(plain, 3),
                "pg_with_triangle_views_write_s": round(views, 3),
                "pg_over_sqlite": round(plain / f, 2),
                "pg_with_triangle_views_over_sqlite": round(views / f, 2),
                "target": 1.5,
                "met": plain / f <= 1.5,
                "sqlite_file_mib": round(file_bytes as f64 / MIB, 1),
                "pg_mib": round(sizes[0] as f64 / MIB, 1),
                "pg_with_triangle_views_mib": round(sizes[1] as f64 / MIB, 1),
            })
        );
        if case == "fractal_2049" {
            windows_of = Some((file, pg));
        }
    }
    if let Some((file, pg)) = windows_of {
        windows(a, &file, &pg)?;
    }
    Ok(())
}

/// Cold windows on the file and on PostgreSQL: directly on a `Store`, then with 64 clients
/// through one server serving both.
fn windows(a: &Args, file: &Path, pg: &PgLocation) -> Result<()> {
    let fs = Store::open(file)?;
    let ps = Store::open_pg(pg)?;
    let wins = serve::windows(&fs, a.triangles)?;
    let sa = ServeArgs {
        file: None,
        out: a.out.clone(),
        triangles: a.triangles,
        seconds: a.seconds,
        requests: a.requests,
        max_triangles: cdp_server::DEFAULT_MAX_TRIANGLES,
        query_threads: None,
        formats: vec!["json".into()],
        clients: vec![64],
        cache_mib: cdp_server::DEFAULT_CACHE_MIB,
        block_cache_mib: cdp_server::DEFAULT_BLOCK_CACHE_MIB,
        settings: vec!["cold".into()],
    };
    // Direct: each store its own cold windows, the stores in turn, twice.
    let mut direct = [Vec::new(), Vec::new()];
    for _ in 0..2 {
        for (i, s) in [&fs, &ps].into_iter().enumerate() {
            let half = ServeArgs {
                requests: a.requests / 2,
                ..sa.clone()
            };
            direct[i].push(serve::direct(
                s,
                &wins,
                serve::cold(half.requests),
                &half,
                false,
            )?);
        }
    }
    let served_file = tempfile::tempdir()?;
    let link = served_file.path().join("bench.cdp");
    #[cfg(unix)]
    std::os::unix::fs::symlink(std::fs::canonicalize(file)?, &link)?;
    #[cfg(not(unix))]
    std::fs::copy(file, &link)?;
    let pg_name = pg.required_pyramid()?.to_owned();
    let app = cdp_server::App::new(&cdp_server::Config::new(vec![
        link,
        PathBuf::from(pg.to_string()),
    ]))?;
    let rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?;
    let http = rt.block_on(async {
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
        let base = format!("http://{}", listener.local_addr()?);
        let (tx, rx) = tokio::sync::oneshot::channel::<()>();
        let server = tokio::spawn(app.serve(listener, async {
            let _ = rx.await;
        }));
        let mut out = [Vec::new(), Vec::new()];
        // A warm-up of each (connections, stores), then in turn, twice.
        for name in ["bench", pg_name.as_str()] {
            serve::http(
                &base,
                name,
                wins,
                serve::cold(64),
                &ServeArgs {
                    requests: 64,
                    ..sa.clone()
                },
                16,
                "json",
            )
            .await?;
        }
        for _ in 0..2 {
            for (i, name) in ["bench", pg_name.as_str()].into_iter().enumerate() {
                let half = ServeArgs {
                    requests: a.requests / 2,
                    ..sa.clone()
                };
                let ask: Ask = serve::cold(half.requests);
                let (s, _) = serve::http(&base, name, wins, ask, &half, 64, "json").await?;
                out[i].push(s);
            }
        }
        let _ = tx.send(());
        server.await??;
        Ok::<_, anyhow::Error>(out)
    })?;
    for (setting, stats) in [("direct", &direct), ("http_64_clients", &http)] {
        let p = |i: usize, f: fn(&serve::Stats) -> f64| median(stats[i].iter().map(f).collect());
        let (f50, f99) = (p(0, |s| s.p50_ms), p(0, |s| s.p99_ms));
        let (g50, g99) = (p(1, |s| s.p50_ms), p(1, |s| s.p99_ms));
        println!(
            "{}",
            json!({
                "case": format!("pg_windows_{setting}"),
                "cache": "cold",
                "level": wins.level,
                "window_side": round(wins.side, 1),
                "requests_each": stats[0].iter().map(|s| s.json()["requests"].clone()).collect::<Vec<_>>(),
                "sqlite_p50_ms": round(f50, 2),
                "sqlite_p99_ms": round(f99, 2),
                "pg_p50_ms": round(g50, 2),
                "pg_p99_ms": round(g99, 2),
                "pg_over_sqlite_p50": round(g50 / f50, 2),
                "pg_over_sqlite_p99": round(g99 / f99, 2),
                "target": 2.0,
                "met": g50 / f50 <= 2.0 && g99 / f99 <= 2.0,
            })
        );
    }
    Ok(())
}
