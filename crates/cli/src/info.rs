//! `cdp info`: what a pyramid file holds.

use crate::format;
use anyhow::Result;
use clap::Args;
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

/// Show what a pyramid file holds.
///
/// Per level: the tolerance ε, vertices, triangles, constraint edges (real and
/// generalized), the largest vertical error and the RMSE over all data points; then the
/// stored totals (each triangle and constraint edge is stored once for all the levels it
/// lives through), the bounds, the CRS and the file size. With a footprint, per level the
/// area it covers outside the footprint and the footprint's area it leaves uncovered,
/// measured from the stored triangles and rings (0 and 0 when the rings are kept exactly).
/// With replace areas (flat water), each one's height, area and rings, and the area each
/// level covers flat at its height.
#[derive(Args, Debug)]
#[command(after_help = "\
JSON (--json):
  {\"file\", \"levels\": [{\"level\", \"epsilon\", \"vertices\", \"triangles\", \"constraints\",
  \"real_constraints\", \"generalized_constraints\", \"max_error\", \"rmse\"[, \"outside_area\",
  \"uncovered_area\"]}, ...],
  \"totals\": {\"levels\", \"points\", \"vertices\", \"triangles\", \"level_triangles\",
  \"constraints\", \"links\", \"footprint_rings\", \"footprint_vertices\"}, \"bounds\": {\"min_x\", \"min_y\", \"min_z\", \"max_x\", \"max_y\",
  \"max_z\"}, \"crs\", \"file_size\", \"format_version\", \"generator\", \"created_at\",
  \"sources\", \"build_params\"[, \"flat_areas\": [{\"height\", \"area\", \"rings\": [{\"line_id\",
  \"coordinates\": [[x, y], ...]}, ...], \"levels\": [{\"level\", \"flat_area\", \"triangles\"},
  ...]}, ...]]}
  constraints = real_constraints + generalized_constraints. In totals, triangles and
  constraints count stored rows, level_triangles the sum over the levels, vertices the
  vertices of the finest level, points all data points (vertices or not). outside_area and
  uncovered_area (square x/y units) only with a footprint. flat_areas only with replace
  areas (--replace): each one's height, area (inside its rings) and rings, and per level
  the area and number of its triangles inside the rings with their three corners at the
  height (the whole area when the level is flat there).")]
pub struct InfoArgs {
    /// The pyramid file (written by `cdp build`). Or a PostgreSQL pyramid:
    /// `postgresql://USER@HOST:PORT/DB?pyramid=NAME`.
    #[arg(value_name = "FILE")]
    pub file: PathBuf,

    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

pub fn run(a: InfoArgs) -> Result<ExitCode> {
    let store = format::open_store(&a.file)?;
    let info = store.info();
    let areas = format::footprint_areas(&store)?;
    let flat = format::flat_areas(&store)?;
    let mut out = std::io::stdout().lock();
    if a.json {
        writeln!(out, "{}", format::info_json(info, areas.as_deref(), &flat))?;
    } else {
        write!(
            out,
            "{}\n{}",
            format::info_header(info),
            format::levels_table(info)
        )?;
        if let Some(areas) = &areas {
            write!(out, "\n{}", format::footprint_table(areas))?;
        }
        if !flat.is_empty() {
            write!(out, "\n{}", format::flat_table(&flat))?;
        }
    }
    Ok(ExitCode::SUCCESS)
}
