//! Part 4 of `cdp-bench breaklines`: the sweep of [`GeneralizeOptions`] `line_tolerance`
//! ([`LINE_TOLERANCES`], default radius and γ) at the two coarsest levels, and the
//! recommended line tolerance: the largest that halves ([`HALVES`]) both the RMS and the max
//! deviation of off at levels 0 and 1 on both samples.
//!
//! [`GeneralizeOptions`]: cdp_pyramid::generalize::GeneralizeOptions

use std::fmt::Write as _;
use std::time::Instant;

use anyhow::Result;
use cdp_pyramid::build::{DEFAULT_LINE_TOLERANCE, DEFAULT_RIVER_TOLERANCE};
use cdp_pyramid::fidelity::{FidelityOptions, LevelFidelity};
use cdp_pyramid::generalize::{DEFAULT_GAMMA, DEFAULT_RADIUS};
use serde_json::json;

use super::builds::Sample;
use super::fidelity_tables::Fidelities;
use super::format::{
    count_ratio_json, g4, json_line, lf_json, pct, ratio, star, triangles_cell, yes_no,
};
use super::sweep::{check_sweep, extra_triangles, find_cell, sweep, Job, SweepCell, SweepTable};
use super::{HALVES, LINE_TOLERANCES, MAX_EXTRA_TRIANGLES, SWEEP_BUILD_LEVELS, SWEEP_LEVELS};
use crate::measure::round;

/// The line tolerance sweep's verdict on one line tolerance.
#[derive(Clone, Debug)]
struct LtVerdict {
    line_tolerance: f64,
    /// The largest over samples and sweep levels of RMS_on / RMS_off and of max_on / max_off.
    worst_rms: f64,
    worst_max: f64,
    /// The largest triangle increase over off at the sweep levels (a fraction).
    max_extra: f64,
    /// Whether `worst_rms` and `worst_max` are at most [`HALVES`].
    halves: bool,
    /// Whether `max_extra` is at most [`MAX_EXTRA_TRIANGLES`].
    feasible: bool,
}

/// Builds and measures every sample at every line tolerance of [`LINE_TOLERANCES`] that
/// `cells` (the radius × γ sweep's) lacks, adding them to `cells`; checks the cells of the
/// paper's and the default line tolerance against the full builds, and writes the tables and
/// the recommendation.
pub fn line_tolerance_sweep(
    md: &mut String,
    samples: &[Sample],
    cells: &mut Vec<SweepCell>,
    fid: &Fidelities,
    fopts: &FidelityOptions,
) -> Result<()> {
    let t_lt = Instant::now();
    let jobs = missing_jobs(samples.len(), cells);
    // Cells of the radius × γ sweep with the same parameters are reused, not rebuilt.
    let reused = samples.len() * LINE_TOLERANCES.len() - jobs.len();
    let default_checked = reused > 0 || !LINE_TOLERANCES.contains(&DEFAULT_LINE_TOLERANCE);
    cells.extend(sweep(samples, &jobs, fopts)?);
    let lt_s = t_lt.elapsed().as_secs_f64();
    check_sweep(md, samples, cells, 1.0, &fid.paper)?;
    if !default_checked {
        check_sweep(md, samples, cells, DEFAULT_LINE_TOLERANCE, &fid.on)?;
    }
    let verdicts = verdicts(cells, &fid.off);
    let best = largest_halving(&verdicts);
    let is_best = |t: f64| best.as_ref().is_some_and(|b| b.line_tolerance == t);
    let label = |t: f64| label(t, is_best(t));
    sample_tables(md, samples, cells, &fid.off, &label)?;
    scores_table(md, &verdicts, &label, &is_best)?;
    recommendation(md, best.as_ref(), jobs.len(), reused, lt_s)
}

/// Every sample at every line tolerance (default radius and γ) that `cells` lacks.
fn missing_jobs(samples: usize, cells: &[SweepCell]) -> Vec<Job> {
    (0..samples)
        .flat_map(|i| {
            LINE_TOLERANCES
                .iter()
                .map(move |&t| (i, DEFAULT_RADIUS, DEFAULT_GAMMA, t))
        })
        .filter(|&(i, r, g, t)| find_cell(cells, i, r, g, t).is_none())
        .collect()
}

/// The cell of sample `i` at line tolerance `t`.
fn cell(cells: &[SweepCell], i: usize, t: f64) -> &SweepCell {
    find_cell(cells, i, DEFAULT_RADIUS, DEFAULT_GAMMA, t).expect("every job ran")
}

/// The verdict on every line tolerance, over both samples and the sweep's levels.
fn verdicts(cells: &[SweepCell], off_fid: &[Vec<LevelFidelity>]) -> Vec<LtVerdict> {
    LINE_TOLERANCES
        .iter()
        .map(|&t| {
            let (mut worst_rms, mut worst_max, mut max_extra) =
                (f64::NEG_INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY);
            for (i, offs) in off_fid.iter().enumerate() {
                let c = cell(cells, i, t);
                for (j, &k) in SWEEP_LEVELS.iter().enumerate() {
                    let (on, off) = (&c.levels[j], &offs[k]);
                    worst_rms = worst_rms.max(ratio(on.rms_deviation, off.rms_deviation));
                    worst_max = worst_max.max(ratio(on.max_deviation, off.max_deviation));
                    max_extra = max_extra.max(extra_triangles(on, off));
                }
            }
            LtVerdict {
                line_tolerance: t,
                worst_rms,
                worst_max,
                max_extra,
                halves: worst_rms <= HALVES + 1e-12 && worst_max <= HALVES + 1e-12,
                feasible: max_extra <= MAX_EXTRA_TRIANGLES + 1e-12,
            }
        })
        .collect()
}

/// The recommendation: the largest line tolerance that halves.
fn largest_halving(verdicts: &[LtVerdict]) -> Option<LtVerdict> {
    verdicts
        .iter()
        .filter(|v| v.halves)
        .max_by(|a, b| a.line_tolerance.total_cmp(&b.line_tolerance))
        .cloned()
}

/// A line tolerance as its tables name it: "1 (paper)", "0.5 (default) ★".
fn label(t: f64, recommended: bool) -> String {
    let tag = if t == 1.0 {
        " (paper)"
    } else if t == DEFAULT_LINE_TOLERANCE {
        " (default)"
    } else {
        ""
    };
    format!("{t}{tag}{}", star(recommended))
}

/// The heading, and a table per sample: off, then every line tolerance at each sweep level.
fn sample_tables(
    md: &mut String,
    samples: &[Sample],
    cells: &[SweepCell],
    off_fid: &[Vec<LevelFidelity>],
    label: &dyn Fn(f64) -> String,
) -> Result<()> {
    writeln!(
        md,
        "### Line tolerance (fractions of the level's ε)\n\n\
         At levels 0 and 1, radius {DEFAULT_RADIUS} and γ {DEFAULT_GAMMA} (the defaults), \
         river tolerance {DEFAULT_RIVER_TOLERANCE} (none at line tolerance 1), built as in \
         the sweep above ({SWEEP_BUILD_LEVELS}); line tolerance 1 = the paper's \
         generalization only, off = generalization off. Uphill = uphill steps along the \
         falling lines (their number in brackets). Triangles: count and change against off. \
         ★ = recommended: the largest line tolerance whose RMS and max deviation are both at \
         most {HALVES} × off's at levels 0 and 1 on both samples (the cheapest that halves \
         both).\n"
    )?;
    let table = SweepTable {
        lead: &["line tolerance"],
        cols: &["RMS", "max", "uphill (falling lines)", "triangles"],
        off_lead: "off",
        cells: &|f, extra| {
            format!(
                " {} | {} | {} ({}) | {} |",
                g4(f.rms_deviation),
                g4(f.max_deviation),
                f.uphill_steps,
                f.falling_lines,
                triangles_cell(f.triangles, extra),
            )
        },
        json: &|c, k, on, off, extra| {
            json!({
                "case": "breaklines_line_tolerance_sweep",
                "sample": samples[c.sample].name,
                "radius": DEFAULT_RADIUS,
                "gamma": DEFAULT_GAMMA,
                "line_tolerance": c.line_tolerance,
                "level": k,
                "on": lf_json(on),
                "off_rms_deviation": off.rms_deviation,
                "off_max_deviation": off.max_deviation,
                "off_uphill_steps": off.uphill_steps,
                "off_triangles": off.triangles,
                "rms_ratio": round(ratio(on.rms_deviation, off.rms_deviation), 4),
                "max_ratio": round(ratio(on.max_deviation, off.max_deviation), 4),
                "uphill_steps_ratio": count_ratio_json(on.uphill_steps, off.uphill_steps),
                "triangles_extra": round(extra, 4),
            })
        },
    };
    for (i, s) in samples.iter().enumerate() {
        let rows = LINE_TOLERANCES
            .iter()
            .map(|&t| (label(t), cell(cells, i, t)));
        table.write(md, s.name, &off_fid[i], rows)?;
    }
    Ok(())
}

/// Both samples together: the worst ratios and the largest triangle change of every line
/// tolerance.
fn scores_table(
    md: &mut String,
    verdicts: &[LtVerdict],
    label: &dyn Fn(f64) -> String,
    is_best: &dyn Fn(f64) -> bool,
) -> Result<()> {
    writeln!(
        md,
        "**Both samples**: the worst (largest) RMS_on / RMS_off and max_on / max_off over the \
         two samples and levels 0, 1; the largest triangle change against off.\n\n\
         | line tolerance | worst RMS on/off | worst max on/off | max triangles | halves RMS \
         and max | within {:.0}% triangles |\n|---:|---:|---:|---:|:---:|:---:|",
        100.0 * MAX_EXTRA_TRIANGLES
    )?;
    for v in verdicts {
        writeln!(
            md,
            "| {} | {:.4} | {:.4} | {} | {} | {} |",
            label(v.line_tolerance),
            v.worst_rms,
            v.worst_max,
            pct(v.max_extra),
            yes_no(v.halves),
            yes_no(v.feasible),
        )?;
        json_line(json!({
            "case": "breaklines_line_tolerance_score",
            "radius": DEFAULT_RADIUS,
            "gamma": DEFAULT_GAMMA,
            "line_tolerance": v.line_tolerance,
            "worst_rms_ratio": round(v.worst_rms, 5),
            "worst_max_ratio": round(v.worst_max, 5),
            "max_triangles_extra": round(v.max_extra, 4),
            "halves": v.halves,
            "within_triangles": v.feasible,
            "recommended": is_best(v.line_tolerance),
        }));
    }
    Ok(())
}

/// The recommended line tolerance against the code's default; `builds` and `reused` cells
/// of the sweep.
fn recommendation(
    md: &mut String,
    best: Option<&LtVerdict>,
    builds: usize,
    reused: usize,
    lt_s: f64,
) -> Result<()> {
    let same_default = if best.is_some_and(|b| b.line_tolerance == DEFAULT_LINE_TOLERANCE) {
        " (the same)"
    } else {
        " (not changed here)"
    };
    match best {
        Some(b) => writeln!(
            md,
            "\nRecommended line tolerance: **{}** (worst RMS on/off {:.4}, worst max on/off \
             {:.4}, at most {} triangles). The code's default now: line tolerance \
             {DEFAULT_LINE_TOLERANCE}{same_default}.\n",
            b.line_tolerance,
            b.worst_rms,
            b.worst_max,
            pct(b.max_extra),
        )?,
        None => writeln!(
            md,
            "\nNo line tolerance of those tried halves both the RMS and the max deviation of \
             off at levels 0 and 1 on both samples: no recommendation. The code's default \
             now: line tolerance {DEFAULT_LINE_TOLERANCE}.\n"
        )?,
    }
    json_line(json!({
        "case": "breaklines_line_tolerance_recommended",
        "line_tolerance": best.map(|b| b.line_tolerance),
        "found": best.is_some(),
        "current_line_tolerance": DEFAULT_LINE_TOLERANCE,
        "radius": DEFAULT_RADIUS,
        "gamma": DEFAULT_GAMMA,
        "builds": builds,
        "reused": reused,
        "sweep_s": round(lt_s, 2),
    }));
    Ok(())
}
