#![forbid(unsafe_code)]
//! `cdp-bench`: cdp against its peers, in the same run, as ratios.
//!
//! Every measurement runs in a fresh child process (this binary, hidden subcommand
//! `one`), so that each peak RSS belongs to one run of one implementation.

mod breaklines;
mod dask;
mod footprint;
mod fractal;
mod kernel;
mod measure;
mod memory;
mod peers;
mod pg;
mod pyramid;
mod serve;
mod terrain;
mod tiles;

use anyhow::Result;
use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(name = "cdp-bench", about = "Benchmarks of cdp against its peers")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// The CDT kernel against spade: bulk, incremental, constrained, grid.
    Kernel {
        /// Points per case.
        #[arg(long, default_value_t = 1_000_000)]
        points: usize,
        /// Constraints in the constrained case.
        #[arg(long, default_value_t = 10_000)]
        constraints: usize,
        /// Runs per implementation; the median is reported.
        #[arg(long, default_value_t = 3)]
        runs: usize,
        /// Only the cases whose name contains this.
        #[arg(long)]
        case: Option<String>,
    },
    /// Writes a seeded fractal DEM as STEM.tif (GeoTIFF in 256² tiles, EPSG:32633) and
    /// STEM.f32 (raw).
    #[command(hide = true)]
    Fractal {
        /// The grid is 2^SIZE_EXP + 1 cells square.
        #[arg(long, default_value_t = 11)]
        size_exp: u32,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Cell size in metres.
        #[arg(long, default_value_t = 10.0)]
        cell: f64,
        /// Output path without extension.
        #[arg(long, default_value = "bench-out/fractal")]
        out: std::path::PathBuf,
    },
    /// The whole pyramid (read, build, write) against pydelatin's finest level; scattered
    /// points and LAZ throughput; window queries through the file.
    Pyramid {
        /// Runs per implementation; the median is reported.
        #[arg(long, default_value_t = 3)]
        runs: usize,
        /// Only the cases whose name contains this (fractal_2049, jacksboro, scattered_1m,
        /// laz_autzen, window_query).
        #[arg(long)]
        case: Option<String>,
        /// Hurst exponent of the fractal (lower is rougher). 0.75 makes pydelatin take about
        /// the 6.5 s the issue quotes for its 0.2% level on this machine.
        #[arg(long, default_value_t = 0.75)]
        hurst: f64,
        /// Where the inputs and outputs go.
        #[arg(long, default_value = "bench-out")]
        out: std::path::PathBuf,
    },
    /// Breaklines in one process: build and write times with generalization on, the paper's
    /// alone, off and without breaklines; fidelity per level; sweeps of radius × γ and of
    /// the line tolerance; SVG pictures in docs/.
    Breaklines {
        /// Runs per timed build; the median is reported.
        #[arg(long, default_value_t = 3)]
        runs: usize,
        /// Where the temporary pyramid files go.
        #[arg(long, default_value = "bench-out")]
        out: std::path::PathBuf,
        /// Write the Markdown summary to this file instead of stderr.
        #[arg(long)]
        markdown: Option<std::path::PathBuf>,
        /// Where the SVG pictures go. [default: the repository's docs/]
        #[arg(long)]
        docs: Option<std::path::PathBuf>,
    },
    /// Divide & conquer (`--tile-size`) against the untiled build in the same run: jacksboro,
    /// the 2049² fractal and 1M scattered points, untiled and tiled on 1 and 2 threads; the
    /// 4097² fractal when named (its time over the 2049²'s).
    Tiles(tiles::Args),
    /// The divide & conquer build of the 4097² fractal through Dask (python -m cdp_dask) on
    /// 1 and 2 workers against the local build with the same tiling on 1 and 2 threads; the
    /// engine's overhead per task.
    Dask(dask::Args),
    /// Peak memory of `cdp build` (issue 11): the 4097² and 8193² fractals (tiled GeoTIFFs),
    /// untiled at 4097² and tiled at both, each a fresh process under GNU time; the 8193²
    /// peak over the 4097².
    Memory(memory::Args),
    /// Footprints (issue 13): jacksboro with no-data regions, its outline against the convex
    /// hull and the filled grid (no-data area covered, vertices, build time); the LAZ sample
    /// with --max-edge against its hull.
    Footprint(footprint::Args),
    /// The HTTP server under load: ~10,000-triangle windows at 1, 16 and 64 clients, cold (every window new) and warm (64 hot windows, cached), against the same queries on the store.
    Serve(serve::ServeArgs),
    /// A pyramid in PostgreSQL against its SQLite file (issue 16): write times and sizes of
    /// the fractal and jacksboro, cold windows direct and with 64 clients through the server.
    Pg(pg::Args),
    /// Cesium terrain: tiles per second served cold and warm (every tile of the set, 16
    /// clients), and the time of `cdp tiles` on the same pyramid (default the 2049² fractal).
    Terrain(terrain::TerrainArgs),
    /// One pyramid run in this process (used by `pyramid`).
    #[command(hide = true)]
    OnePyramid {
        input: String,
        #[arg(long)]
        levels: String,
        #[arg(long)]
        out: std::path::PathBuf,
        #[arg(long)]
        no_grid: bool,
        /// A tiled build (divide & conquer) with tiles of at most N² points.
        #[arg(long)]
        tile_size: Option<usize>,
        /// Threads for the tiles and the parallel parts of the build and the write
        /// [default: all cores, as `cdp build`].
        #[arg(long)]
        threads: Option<usize>,
        /// Breaklines (GeoJSON or Shapefile).
        #[arg(long)]
        breaklines: Option<std::path::PathBuf>,
    },
    /// One measurement in this process (used by the other commands).
    #[command(hide = true)]
    One {
        case: String,
        implementation: String,
        #[arg(long)]
        points: usize,
        #[arg(long, default_value_t = 0)]
        constraints: usize,
    },
}

fn main() -> Result<()> {
    match Cli::parse().command {
        Command::Kernel {
            points,
            constraints,
            runs,
            case,
        } => kernel::run(points, constraints, runs, case.as_deref()),
        Command::Fractal {
            size_exp,
            seed,
            cell,
            out,
        } => fractal::run(size_exp, seed, cell, &out),
        Command::Pyramid {
            runs,
            case,
            hurst,
            out,
        } => pyramid::run(&pyramid::Args {
            runs,
            case,
            hurst,
            out,
        }),
        Command::Breaklines {
            runs,
            out,
            markdown,
            docs,
        } => breaklines::run(&breaklines::Args {
            runs,
            out,
            markdown,
            docs,
        }),
        Command::Serve(a) => serve::run(&a),
        Command::Terrain(a) => terrain::run(&a),
        Command::Tiles(a) => tiles::run(&a),
        Command::Dask(a) => dask::run(&a),
        Command::Pg(a) => pg::run(&a),
        Command::Footprint(a) => footprint::run(&a),
        Command::Memory(a) => memory::run(&a),
        Command::OnePyramid {
            input,
            levels,
            out,
            no_grid,
            tile_size,
            threads,
            breaklines,
        } => {
            // As `cdp build --threads`: the parallel parts of the build and the write.
            let threads = threads.unwrap_or_else(|| {
                std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get)
            });
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build_global()?;
            let tiling = tile_size.map(|n| cdp_pyramid::Tiling::new(n, threads));
            let build = pyramid::OneBuild {
                grid: !no_grid,
                tiling,
                breaklines,
            };
            let m = pyramid::one(&input, &levels, &out, &build)?;
            println!("{}", serde_json::to_string(&m)?);
            Ok(())
        }
        Command::One {
            case,
            implementation,
            points,
            constraints,
        } => {
            let m = kernel::one(&case, &implementation, points, constraints)?;
            println!("{}", serde_json::to_string(&m)?);
            Ok(())
        }
    }
}
