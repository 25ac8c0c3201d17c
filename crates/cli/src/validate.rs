//! `cdp validate`: check a pyramid file.

use crate::format::{self, int};
use anyhow::{Context, Result};
use cdp_pyramid::check::Stage;
use clap::Args;
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
use serde_json::json;
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

/// Check everything a pyramid file promises; exit with status 1 if anything is wrong.
///
/// Checks the pyramid (each level a constrained Delaunay triangulation within its
/// tolerance, lifetimes, links, the per-level figures, ...) level by level, streaming the
/// data points chunk by chunk, so that its memory is about that of the largest level and
/// not of the points (a file larger than memory validates too), and checks the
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

    /// Show no progress bars (they are also hidden with --json and when stderr is not a
    /// terminal).
    #[arg(long, short)]
    pub quiet: bool,
}

pub fn run(a: ValidateArgs) -> Result<ExitCode> {
    let store = format::open_store(&a.file)?;
    // The file, or the URL without its password.
    let shown = store.info().path.display().to_string();
    let mp = format::progress(a.quiet || a.json);
    let index = store
        .check_index()
        .with_context(|| format!("cannot check the indexes of {}", shown))?;
    let mut bars = Bars { mp: &mp, bar: None };
    let violations =
        cdp_pyramid::check_parts(&store, &mut |s, done, total| bars.show(s, done, total))
            .with_context(|| format!("cannot read {}", shown))?;
    if let Some((_, b)) = bars.bar.take() {
        b.finish_and_clear();
    }
    let c = store.info().counts;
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
                store.info().levels.len(),
                int(c.points),
                int(c.triangles),
                int(c.edges),
                int(c.links)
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

/// One progress bar per pass of the check: the triangles, the points, then each level's.
struct Bars<'a> {
    mp: &'a MultiProgress,
    bar: Option<(Stage, ProgressBar)>,
}

impl Bars<'_> {
    fn show(&mut self, stage: Stage, done: u64, total: u64) {
        if self.bar.as_ref().is_none_or(|(s, _)| *s != stage) {
            if let Some((_, b)) = self.bar.take() {
                b.finish();
            }
            let b = self.mp.add(ProgressBar::new(total));
            b.set_style(
                ProgressStyle::with_template(
                    "{prefix:>9} [{bar:30}] {pos}/{len} {msg} ({elapsed})",
                )
                .expect("a valid template")
                .progress_chars("=> "),
            );
            let (prefix, msg) = match stage {
                Stage::Triangles => ("triangles".to_string(), "read".to_string()),
                Stage::Points => ("points".to_string(), "read".to_string()),
                Stage::ReplaceAreas => ("points".to_string(), "in replace areas".to_string()),
                Stage::Level(k) => (format!("level {k}"), "points located".to_string()),
            };
            b.set_prefix(prefix);
            b.set_message(msg);
            self.bar = Some((stage, b));
        }
        if let Some((_, b)) = &self.bar {
            b.set_length(total);
            b.set_position(done);
        }
    }
}
