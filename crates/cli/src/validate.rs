//! `cdp validate`: check a pyramid file.

use crate::format::{self, int};
use anyhow::{Context, Result};
use clap::Args;
use serde_json::json;
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

/// Check everything a pyramid file promises; exit with status 1 if anything is wrong.
///
/// Reads the whole pyramid and checks it (each level a constrained Delaunay triangulation
/// within its tolerance, lifetimes, links, the per-level figures, ...), and checks the
/// blocks and spatial indexes (every triangle in exactly one block, every blob decoding to
/// the points' coordinates, one entry per block and constraint edge, boxes containing
/// their vertices, level ranges equal to the lifetimes, no entry without its block or
/// row): a file's R*Trees, whose messages name them (triangle_blocks_rtree, edges_rtree),
/// or for PostgreSQL the rows' own boxes that its GiST indexes index (named
/// triangle_blocks_window, edges_window). Prints every violation, one per line (`level K: ...` for a level's, `index: ...`
/// for the indexes'), then a summary line.
#[derive(Args, Debug)]
#[command(after_help = "\
JSON (--json):
  {\"file\", \"valid\": true|false, \"violations\": [{\"source\": \"pyramid\"|\"index\",
  \"level\": K|null, \"message\"}, ...], \"pyramid_violations\", \"index_violations\"}

Exit status: 0 if the file is valid, 1 if there is a violation or the file cannot be read.")]
pub struct ValidateArgs {
    /// The pyramid file. Or a PostgreSQL pyramid:
    /// `postgresql://USER@HOST:PORT/DB?pyramid=NAME`.
    #[arg(value_name = "FILE")]
    pub file: PathBuf,

    /// Print JSON instead of lines.
    #[arg(long)]
    pub json: bool,
}

pub fn run(a: ValidateArgs) -> Result<ExitCode> {
    let store = format::open_store(&a.file)?;
    // The file, or the URL without its password.
    let shown = store.info().path.display().to_string();
    let index = store
        .check_index()
        .with_context(|| format!("cannot check the indexes of {}", shown))?;
    let pyramid = store
        .read_pyramid()
        .with_context(|| format!("cannot read {}", shown))?;
    let violations = cdp_pyramid::check(&pyramid);
    let valid = violations.is_empty() && index.is_empty();
    let mut out = std::io::stdout().lock();
    if a.json {
        let list: Vec<_> = violations
            .iter()
            .map(|v| json!({"source": "pyramid", "level": v.level, "message": v.message}))
            .chain(
                index
                    .iter()
                    .map(|m| json!({"source": "index", "level": null, "message": m})),
            )
            .collect();
        let j = json!({
            "file": shown.clone(),
            "valid": valid,
            "violations": list,
            "pyramid_violations": violations.len(),
            "index_violations": index.len(),
        });
        writeln!(out, "{}", serde_json::to_string_pretty(&j)?)?;
    } else {
        for v in &violations {
            writeln!(out, "{v}")?;
        }
        for m in &index {
            writeln!(out, "index: {m}")?;
        }
        if valid {
            writeln!(
                out,
                "{}: valid ({} levels, {} points, {} triangles, {} constraint edges, {} links)",
                shown,
                pyramid.levels.len(),
                int(pyramid.points.len() as u64),
                int(pyramid.triangles.len() as u64),
                int(pyramid.edges.len() as u64),
                int(pyramid.links.len() as u64)
            )?;
        } else {
            writeln!(
                out,
                "{}: INVALID: {} violation(s) ({} in the pyramid, {} in the indexes)",
                shown,
                violations.len() + index.len(),
                violations.len(),
                index.len()
            )?;
        }
    }
    Ok(if valid {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}
