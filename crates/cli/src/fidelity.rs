//! `cdp fidelity`: how closely each level follows a set of breaklines.

use crate::format::{self, int, num};
use anyhow::{Context, Result};
use cdp_pyramid::breaklines::Line;
use cdp_pyramid::fidelity::{
    fidelity, FidelityOptions, LevelFidelity, DEFAULT_SAMPLES_PER_SEGMENT, MIN_SAMPLES_PER_SEGMENT,
};
use cdp_pyramid::footprint::area::LevelArea;
use clap::Args;
use serde::Serialize;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Measure how closely each level of a pyramid follows breaklines.
///
/// The breaklines are sampled densely (N samples inside each segment, plus the vertices);
/// at each sample the line's own height (linear between its vertices; a 2D vertex takes
/// the z of the pyramid point at its position) is compared with the level's surface. Per
/// level: the largest and the RMS vertical deviation; the share of the lines' length
/// within γ of a constraint edge of the level (real or generalized; γ is the level's own
/// if it was built with generalization, else a quarter of its typical edge length); and,
/// for falling lines (open lines drawn downstream whose own heights fall monotonically at
/// the level's resolution: rivers), the uphill steps of the surface along them — maximal
/// non-decreasing runs rising more than ε/10. Lines that fall overall but climb more than
/// that themselves are counted apart as rough lines.
#[derive(Args, Debug)]
#[command(after_help = "\
Examples:
  cdp fidelity valley.cdp --breaklines data/valley-breaklines.geojson
  cdp fidelity jb.cdp --breaklines streams.geojson --breaklines ridges.shp --json

JSON (--json):
  {\"file\", \"breaklines\": [FILE, ...], \"samples_per_segment\", \"levels\": [{\"level\",
  \"epsilon\", \"triangles\", \"real_constraints\", \"generalized_constraints\",
  \"max_deviation\", \"rms_deviation\", \"samples\", \"outside_samples\", \"covered_share\",
  \"gamma\", \"lines\", \"skipped_lines\", \"length\", \"falling_lines\", \"uphill_steps\",
  \"rough_lines\"}, ...], \"footprint\": null or [{\"outside\", \"uncovered\"}, ...]}
  covered_share is 0..1; gamma and length are in x/y units, deviations in z units.
  skipped_lines: lines with a 2D vertex where the pyramid has no point. footprint: per
  level the area covered outside the footprint and the footprint's area left uncovered
  (square x/y units), measured from the triangles and the rings.")]
pub struct FidelityArgs {
    /// The pyramid file. Or a PostgreSQL pyramid:
    /// `postgresql://USER@HOST:PORT/DB?pyramid=NAME`.
    #[arg(value_name = "FILE")]
    pub file: PathBuf,

    /// A breakline file (GeoJSON or ESRI shapefile); may be given several times.
    #[arg(long = "breaklines", value_name = "BL", required = true)]
    pub breaklines: Vec<PathBuf>,

    /// Samples strictly inside each segment (at least 8).
    #[arg(long, value_name = "N", default_value_t = DEFAULT_SAMPLES_PER_SEGMENT as u64,
          value_parser = clap::value_parser!(u64).range(MIN_SAMPLES_PER_SEGMENT as u64..))]
    pub samples: u64,

    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

#[derive(Serialize)]
struct FidelityJson<'a> {
    file: String,
    breaklines: Vec<String>,
    samples_per_segment: u64,
    levels: &'a [LevelFidelity],
    /// With a footprint: per level the area outside it and the area of it left uncovered.
    footprint: Option<&'a [LevelArea]>,
}

/// Reads the breaklines of one file, with the file name in the error.
fn read_lines(path: &Path) -> Result<Vec<Line>> {
    let set = cdp_io::read_breaklines(path).map_err(|e| {
        let shown = path.display().to_string();
        if e.to_string().contains(&shown) {
            anyhow::Error::new(e)
        } else {
            anyhow::Error::new(e).context(format!("cannot read breaklines {shown}"))
        }
    })?;
    Ok(set.lines.into_iter().map(Line::from).collect())
}

pub fn run(a: FidelityArgs) -> Result<ExitCode> {
    let store = format::open_store(&a.file)?;
    // The file, or the URL without its password.
    let shown = store.info().path.display().to_string();
    let mut lines = Vec::new();
    for path in &a.breaklines {
        lines.extend(read_lines(path)?);
    }
    let pyramid = store
        .read_pyramid()
        .with_context(|| format!("cannot read {}", shown))?;
    let opts = FidelityOptions {
        samples_per_segment: a.samples as usize,
        ..Default::default()
    };
    let levels = fidelity(&pyramid, &lines, &opts);
    let areas = cdp_pyramid::footprint::area::level_areas(&pyramid);
    let mut out = std::io::stdout().lock();
    if a.json {
        let j = FidelityJson {
            file: shown.clone(),
            breaklines: a
                .breaklines
                .iter()
                .map(|p| p.display().to_string())
                .collect(),
            samples_per_segment: a.samples,
            levels: &levels,
            footprint: areas.as_deref(),
        };
        writeln!(out, "{}", serde_json::to_string_pretty(&j)?)?;
        return Ok(ExitCode::SUCCESS);
    }
    write!(out, "{}", report(&a, &shown, &levels, lines.len()))?;
    if let Some(areas) = &areas {
        write!(out, "\nfootprint\n{}", format::footprint_table(areas))?;
    }
    Ok(ExitCode::SUCCESS)
}

/// The text report: a header and one table row per level.
fn report(a: &FidelityArgs, shown: &str, levels: &[LevelFidelity], read: usize) -> String {
    let mut s = String::new();
    let files: Vec<String> = a
        .breaklines
        .iter()
        .map(|p| p.display().to_string())
        .collect();
    s.push_str(&format!("file        {}\n", shown));
    s.push_str(&format!("breaklines  {}\n", files.join(", ")));
    if let Some(l) = levels.first() {
        s.push_str(&format!(
            "lines       {} read, {} measured ({} falling at level 0), {} skipped; length {}\n",
            int(read as u64),
            int(l.lines),
            int(l.falling_lines),
            int(l.skipped_lines),
            num(l.length)
        ));
        s.push_str(&format!(
            "samples     {} per segment + vertices: {} per level\n",
            a.samples,
            int(l.samples + l.outside_samples)
        ));
    }
    s.push('\n');
    let mut t = format::Table::new(&[
        "level",
        "ε",
        "triangles",
        "constraints real",
        "generalized",
        "max dev",
        "RMS dev",
        "covered %",
        "γ",
        "falling lines",
        "uphill steps",
        "rough lines",
    ]);
    for l in levels {
        t.row(vec![
            l.level.to_string(),
            num(l.epsilon),
            int(l.triangles),
            int(l.real_constraints),
            int(l.generalized_constraints),
            num(l.max_deviation),
            num(l.rms_deviation),
            format!("{:.1}", 100.0 * l.covered_share),
            num(l.gamma),
            int(l.falling_lines),
            int(l.uphill_steps),
            int(l.rough_lines),
        ]);
    }
    s.push_str(&t.render());
    let outside: u64 = levels.iter().map(|l| l.outside_samples).max().unwrap_or(0);
    if outside > 0 {
        s.push_str(&format!(
            "\n{} sample(s) lie outside a level's triangulation and are left out of its deviations\n",
            int(outside)
        ));
    }
    s
}
