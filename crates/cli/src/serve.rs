//! `cdp serve`: the HTTP server of pyramid files and PostgreSQL pyramids (`cdp-server`).

use anyhow::{Context, Result};
use clap::Args;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::ExitCode;

/// Serve pyramid files and PostgreSQL pyramids over HTTP, read-only: windows of levels
/// (JSON or binary), heights, the level for a screen resolution, a triangle's children,
/// Cesium terrain tiles (quantized-mesh-1.0) and the web viewer.
///
/// Each file is served under its file stem (`valley.cdp` as `valley`), each
/// `postgresql://USER@HOST:PORT/DB?pyramid=NAME` under its pyramid name (the password as
/// for `cdp build`: PGPASSWORD or ~/.pgpass). Answers come from the pyramid through its
/// spatial index; a file replaced on disk (rebuilt with `cdp build --force`), or a new
/// version published in PostgreSQL, is served from the next request on, without a
/// restart. Every answer names the version it was read from in its X-Cdp-Version header.
/// Stop with Ctrl-C.
#[derive(Args, Debug)]
#[command(after_help = "\
Routes (docs/API.md; the OpenAPI description at /openapi.json):
  GET /api/pyramids
  GET /api/pyramids/{name}                                   as `cdp info --json`
  GET /api/pyramids/{name}/levels/{k}/triangles?bbox=MINX,MINY,MAXX,MAXY[&format=json|bin]
  GET /api/pyramids/{name}/height?x=X&y=Y&level=K
  GET /api/pyramids/{name}/level-for?bbox=...&width=PIXELS[&tolerance=PIXELS]
  GET /api/pyramids/{name}/triangles/{id}/children
  GET /tiles/{name}/layer.json                                Cesium terrain (quantized-mesh)
  GET /tiles/{name}/{z}/{x}/{y}.terrain                       (the pyramid needs a CRS)
  GET /  and  /static/*                                      the web viewer

Examples:
  cdp serve valley.cdp
  cdp serve valley.cdp jacksboro.cdp --addr 127.0.0.1:9000 --web web/
  cdp serve valley.cdp 'postgresql://reader@db.example:5432/terrain?pyramid=jacksboro'")]
pub struct ServeArgs {
    /// The pyramids to serve: files, and postgresql:// URLs with ?pyramid=NAME (two with the
    /// same name are an error).
    #[arg(value_name = "FILE|URL", required = true)]
    pub files: Vec<PathBuf>,

    /// The address to listen on. The default is loopback only; give e.g. 0.0.0.0:8080 to
    /// listen on every interface.
    #[arg(long, default_value = cdp_server::DEFAULT_ADDR, value_name = "IP:PORT")]
    pub addr: SocketAddr,

    /// The largest window answered, in triangles (an upper bound counted from the
    /// triangle blocks meeting the window); a larger one is refused with 413.
    #[arg(long, default_value_t = cdp_server::DEFAULT_MAX_TRIANGLES, value_name = "N")]
    pub max_triangles: u64,

    /// The web viewer's directory (index.html and its files), instead of the viewer built
    /// into cdp (e.g. `--web web/` in the repository to try edits without rebuilding).
    #[arg(long, value_name = "DIR")]
    pub web: Option<PathBuf>,

    /// The bound of the in-memory cache of encoded window answers (the triangles route),
    /// in MiB; 0 turns it off. The entries of a replaced version are never served.
    #[arg(long, default_value_t = cdp_server::DEFAULT_CACHE_MIB, value_name = "MIB")]
    pub cache_mib: u64,

    /// The bound of each served pyramid's in-memory cache of decoded triangle blocks, in
    /// MiB (shared by its window queries); 0 turns it off.
    #[arg(long, default_value_t = cdp_server::DEFAULT_BLOCK_CACHE_MIB, value_name = "MIB")]
    pub block_cache_mib: u64,

    /// The most connections open at once to one PostgreSQL database, shared by the
    /// pyramids served from it (default: twice the cores, at least 4).
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..))]
    pub pg_connections: Option<u32>,
}

pub fn run(a: ServeArgs) -> Result<ExitCode> {
    let mut config = cdp_server::Config::new(a.files.clone());
    config.max_triangles = a.max_triangles;
    config.cache_bytes = a.cache_mib.saturating_mul(1 << 20);
    config.block_cache_bytes = a.block_cache_mib.saturating_mul(1 << 20);
    config.web_dir = a.web.clone();
    if let Some(n) = a.pg_connections {
        config.pg_connections = n as usize;
    }
    let app = cdp_server::App::new(&config)?;
    let rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .context("cannot start the server's runtime")?;
    rt.block_on(async move {
        let listener = tokio::net::TcpListener::bind(a.addr)
            .await
            .with_context(|| format!("cannot listen on {}", a.addr))?;
        let addr = listener.local_addr()?;
        for (name, location, levels) in app.served() {
            eprintln!(
                "serving {name} ({location}, {levels} level(s)) at http://{addr}/api/pyramids/{name}"
            );
        }
        match &config.web_dir {
            Some(d) => eprintln!("web viewer from {} at http://{addr}/", d.display()),
            None => eprintln!("web viewer at http://{addr}/"),
        }
        app.serve(listener, async {
            let _ = tokio::signal::ctrl_c().await;
            eprintln!("stopping");
        })
        .await
        .context("the server failed")
    })?;
    Ok(ExitCode::SUCCESS)
}
