//! `cdp-bench breaklines`: what breaklines and their generalization (paper §2.2) cost and
//! what they buy, on the two samples with breaklines (valley, jacksboro), in this process.
//!
//! 1. Build and write times (median of `runs`) of four builds, as ratios to the last:
//!    breaklines with generalization on (the code's defaults: radius, γ and line
//!    tolerance), breaklines with the paper's generalization only (line tolerance 1: the
//!    breakline vertices are treated like every other point), breaklines with
//!    generalization off, and no breaklines.
//! 2. The breakline fidelity of every level ([`cdp_pyramid::fidelity::fidelity`], default
//!    options) with generalization on, paper only and off; at the two coarsest levels the
//!    ratios on / off and paper / off of the deviations, uphill steps and triangles, and the
//!    change of the triangles of all levels together and of the stored triangles.
//! 3. A sweep of [`GeneralizeOptions`] `radius` × `gamma` at the two coarsest levels (at the
//!    default line tolerance), with the combination of least mean RMS_on / RMS_off among
//!    those adding at most 5% triangles at levels 0 and 1: the recommended radius and γ.
//! 4. A sweep of [`GeneralizeOptions`] `line_tolerance` ([`LINE_TOLERANCES`], default radius
//!    and γ) at the two coarsest levels, with the largest line tolerance that halves both
//!    the RMS and the max deviation of off at levels 0 and 1 on both samples: the
//!    recommended line tolerance.
//! 5. SVG pictures of one coarse level per sample, generalized (the code's defaults) and
//!    plain, in `docs/` (or `--docs`).
//!
//! JSON lines go to stdout; the Markdown summary goes to stderr or to `--markdown FILE`.
//!
//! [`run`] reads as the list of these parts. Where each lives:
//!
//! - `builds`: the samples, the configurations compared and the timed builds;
//! - `times`: part 1's table;
//! - `fidelity_tables`: part 2's measurements and tables;
//! - `sweep`: what the two sweeps share (building the cells on all cores, checking them
//!   against the full builds, the per-sample sweep table);
//! - `radius_gamma`, `line_tolerance`: parts 3 and 4;
//! - `pictures`: part 5, with the SVG writer in `svg`;
//! - `format`: how numbers are written in the tables and the JSON lines.
//!
//! [`GeneralizeOptions`]: cdp_pyramid::generalize::GeneralizeOptions

use std::fmt::Write as _;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};
use cdp_pyramid::fidelity::FidelityOptions;

use crate::peers::repo_root;

mod builds;
mod fidelity_tables;
mod format;
mod line_tolerance;
mod pictures;
mod radius_gamma;
mod svg;
pub(crate) use svg::footprint_picture;
mod sweep;
mod times;

use builds::{read_sample, time_builds, Timed};
use fidelity_tables::{fidelity_tables, measure_fidelity};
use line_tolerance::line_tolerance_sweep;
use pictures::write_pictures;
use radius_gamma::radius_gamma_sweep;
use times::times_table;

/// The levels of every build here (those of `cdp build`'s default, rounded).
pub const LEVELS: &str = "5%,2%,1%,0.5%,0.2%,0.1%";
/// The sweep's values of `radius` and `gamma` (multiples of the level's typical edge length).
pub const SWEEP: [f64; 4] = [0.25, 0.5, 1.0, 2.0];
/// The line tolerance sweep's values (fractions of the level's ε; 1 = the paper only).
pub const LINE_TOLERANCES: [f64; 7] = [1.0, 0.8, 0.6, 0.5, 0.4, 0.3, 0.2];
/// The sweep's levels, and the tolerances built for it: the first two of [`LEVELS`] (the
/// greedy insertion makes a level without looking at the finer ones, so levels 0 and 1 come
/// out the same; the run checks this on the defaults).
const SWEEP_LEVELS: [usize; 2] = [0, 1];
const SWEEP_BUILD_LEVELS: &str = "5%,2%";
/// The most triangles the recommended parameters may add at the sweep's levels, over off.
const MAX_EXTRA_TRIANGLES: f64 = 0.05;
/// The recommended line tolerance is the largest whose RMS and max deviation are at most
/// this share of off's at the sweep's levels on both samples.
const HALVES: f64 = 0.5;

pub struct Args {
    pub runs: usize,
    pub out: PathBuf,
    pub markdown: Option<PathBuf>,
    pub docs: Option<PathBuf>,
}

pub fn run(a: &Args) -> Result<()> {
    let t_all = Instant::now();
    std::fs::create_dir_all(&a.out)?;
    let docs = a.docs.clone().unwrap_or_else(|| repo_root().join("docs"));
    std::fs::create_dir_all(&docs)?;
    let tmp = tempfile::Builder::new()
        .prefix("breaklines-")
        .tempdir_in(&a.out)?;
    let samples = [
        read_sample(
            "valley",
            "data/valley.tif",
            "data/valley-breaklines.geojson",
            1,
        )?,
        read_sample(
            "jacksboro",
            "data/jacksboro.tif",
            "data/jacksboro-streams.geojson",
            0,
        )?,
    ];
    let fopts = FidelityOptions::default();
    let mut md = String::new();
    writeln!(
        md,
        "## Breaklines\n\n`cargo run --release -p cdp-bench -- breaklines` (levels {LEVELS}, \
         grid layout from the reader as `cdp build` does; times are medians of {} runs in one \
         process; write = `cdp_store::write_pyramid` to a temporary file).\n",
        a.runs
    )?;

    // 1. The four builds of each sample, timed, and their times.
    let timed: Vec<Vec<Timed>> = samples
        .iter()
        .map(|s| time_builds(s, a.runs, tmp.path()))
        .collect::<Result<_>>()?;
    times_table(&mut md, &samples, &timed, a.runs)?;

    // 2. The breakline fidelity of every level of the builds on, paper and off.
    let fid = measure_fidelity(&samples, &timed, &fopts);
    fidelity_tables(&mut md, &samples, &timed, &fid, &fopts)?;
    drop(timed);

    // 3. The radius × γ sweep, at the default line tolerance.
    let mut cells = radius_gamma_sweep(&mut md, &samples, &fid, &fopts)?;

    // 4. The line tolerance sweep, at the default radius and γ.
    line_tolerance_sweep(&mut md, &samples, &mut cells, &fid, &fopts)?;

    // 5. Pictures.
    write_pictures(&mut md, &samples, &docs, &fopts)?;

    writeln!(
        md,
        "\nTotal time of the benchmark: {:.1} s.",
        t_all.elapsed().as_secs_f64()
    )?;
    match &a.markdown {
        Some(path) => {
            std::fs::write(path, &md).with_context(|| format!("writing {}", path.display()))?
        }
        None => eprint!("{md}"),
    }
    Ok(())
}
