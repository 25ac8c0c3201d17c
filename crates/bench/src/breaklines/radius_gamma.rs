//! Part 3 of `cdp-bench breaklines`: the sweep of [`GeneralizeOptions`] `radius` × `gamma`
//! at the two coarsest levels (default line tolerance), and the recommended radius and γ:
//! least mean RMS_on / RMS_off among the combinations adding at most
//! [`MAX_EXTRA_TRIANGLES`] triangles at levels 0 and 1.
//!
//! [`GeneralizeOptions`]: cdp_pyramid::generalize::GeneralizeOptions

use std::fmt::Write as _;
use std::time::Instant;

use anyhow::Result;
use cdp_pyramid::build::DEFAULT_LINE_TOLERANCE;
use cdp_pyramid::fidelity::{FidelityOptions, LevelFidelity};
use cdp_pyramid::generalize::{DEFAULT_GAMMA, DEFAULT_RADIUS};
use serde_json::json;

use super::builds::Sample;
use super::fidelity_tables::Fidelities;
use super::format::{g4, json_line, lf_json, pct, ratio, star, triangles_cell, yes_no};
use super::sweep::{check_sweep, extra_triangles, find_cell, sweep, Job, SweepCell, SweepTable};
use super::{MAX_EXTRA_TRIANGLES, SWEEP, SWEEP_LEVELS};
use crate::measure::round;

/// The sweep's verdict on one (radius, gamma).
#[derive(Clone, Debug)]
struct Verdict {
    radius: f64,
    gamma: f64,
    /// Mean over samples and sweep levels of RMS_on / RMS_off.
    score: f64,
    /// The largest and the mean triangle increase over off at the sweep levels (fractions).
    max_extra: f64,
    mean_extra: f64,
    feasible: bool,
}

/// Builds and measures every sample at every radius × γ of [`SWEEP`], checks the cells of
/// the defaults against the full builds, and writes the tables and the recommendation.
/// Returns the cells, for the line tolerance sweep to reuse.
pub fn radius_gamma_sweep(
    md: &mut String,
    samples: &[Sample],
    fid: &Fidelities,
    fopts: &FidelityOptions,
) -> Result<Vec<SweepCell>> {
    let t_sweep = Instant::now();
    let cells = sweep(samples, &jobs(samples.len()), fopts)?;
    let sweep_s = t_sweep.elapsed().as_secs_f64();
    // The sweep builds only the first levels: check that they are those of the full build.
    check_sweep(md, samples, &cells, DEFAULT_LINE_TOLERANCE, &fid.on)?;
    let verdicts = verdicts(&cells, &fid.off);
    let best = least_rms(&verdicts);
    let is_best = |r: f64, g: f64| best.as_ref().is_some_and(|b| b.radius == r && b.gamma == g);
    sample_tables(md, samples, &cells, &fid.off, &is_best)?;
    scores_table(md, &verdicts, &is_best)?;
    recommendation(md, best.as_ref(), sweep_s)?;
    Ok(cells)
}

/// Every sample at every radius × γ, at the default line tolerance.
fn jobs(samples: usize) -> Vec<Job> {
    (0..samples)
        .flat_map(|i| {
            SWEEP.iter().flat_map(move |&r| {
                SWEEP
                    .iter()
                    .map(move |&g| (i, r, g, DEFAULT_LINE_TOLERANCE))
            })
        })
        .collect()
}

/// The cell of sample `i` at (r, g).
fn cell(cells: &[SweepCell], i: usize, r: f64, g: f64) -> &SweepCell {
    find_cell(cells, i, r, g, DEFAULT_LINE_TOLERANCE).expect("every job ran")
}

/// The verdict on every radius × γ, over both samples and the sweep's levels.
fn verdicts(cells: &[SweepCell], off_fid: &[Vec<LevelFidelity>]) -> Vec<Verdict> {
    let mut verdicts = Vec::new();
    for &r in &SWEEP {
        for &g in &SWEEP {
            let (mut sum, mut n, mut max_extra, mut sum_extra) = (0.0, 0, f64::NEG_INFINITY, 0.0);
            for (i, offs) in off_fid.iter().enumerate() {
                let c = cell(cells, i, r, g);
                for (j, &k) in SWEEP_LEVELS.iter().enumerate() {
                    let (on, off) = (&c.levels[j], &offs[k]);
                    sum += ratio(on.rms_deviation, off.rms_deviation);
                    let extra = extra_triangles(on, off);
                    max_extra = max_extra.max(extra);
                    sum_extra += extra;
                    n += 1;
                }
            }
            verdicts.push(Verdict {
                radius: r,
                gamma: g,
                score: sum / n as f64,
                max_extra,
                mean_extra: sum_extra / n as f64,
                feasible: max_extra <= MAX_EXTRA_TRIANGLES + 1e-12,
            });
        }
    }
    verdicts
}

/// The recommendation: the least score among the feasible; ties (within 1e-9) to fewer
/// extra triangles, then to the smaller radius and γ.
fn least_rms(verdicts: &[Verdict]) -> Option<Verdict> {
    verdicts
        .iter()
        .filter(|v| v.feasible)
        .min_by(|a, b| {
            let s = if (a.score - b.score).abs() <= 1e-9 {
                std::cmp::Ordering::Equal
            } else {
                a.score.total_cmp(&b.score)
            };
            s.then(a.mean_extra.total_cmp(&b.mean_extra))
                .then(a.radius.total_cmp(&b.radius))
                .then(a.gamma.total_cmp(&b.gamma))
        })
        .cloned()
}

/// The heading, and a table per sample: off, then every radius × γ at each sweep level.
fn sample_tables(
    md: &mut String,
    samples: &[Sample],
    cells: &[SweepCell],
    off_fid: &[Vec<LevelFidelity>],
    is_best: &dyn Fn(f64, f64) -> bool,
) -> Result<()> {
    writeln!(
        md,
        "### Generalization parameters: radius × γ (multiples of the level's typical edge \
         length h), at the default line tolerance\n\nAt levels 0 and 1, line tolerance \
         {DEFAULT_LINE_TOLERANCE} (the default); off = generalization off. Triangles: count and change \
         against off. ★ = recommended: least mean RMS_on / RMS_off over both samples and both \
         levels among the combinations adding at most {:.0}% triangles at levels 0 and 1 on \
         both samples. Note that covered share is measured within each build's own γ, so it \
         grows with γ by definition.\n",
        100.0 * MAX_EXTRA_TRIANGLES
    )?;
    let table = SweepTable {
        lead: &["radius", "γ"],
        cols: &["RMS", "max", "uphill", "triangles", "covered"],
        off_lead: "off | –",
        cells: &|f, extra| {
            format!(
                " {} | {} | {} | {} | {:.1}% |",
                g4(f.rms_deviation),
                g4(f.max_deviation),
                f.uphill_steps,
                triangles_cell(f.triangles, extra),
                100.0 * f.covered_share
            )
        },
        json: &|c, k, on, off, extra| {
            json!({
                "case": "breaklines_sweep",
                "sample": samples[c.sample].name,
                "radius": c.radius,
                "gamma": c.gamma,
                "line_tolerance": DEFAULT_LINE_TOLERANCE,
                "level": k,
                "on": lf_json(on),
                "off_rms_deviation": off.rms_deviation,
                "off_triangles": off.triangles,
                "rms_ratio": round(ratio(on.rms_deviation, off.rms_deviation), 4),
                "triangles_extra": round(extra, 4),
            })
        },
    };
    for (i, s) in samples.iter().enumerate() {
        let rows = SWEEP.iter().flat_map(|&r| {
            SWEEP.iter().map(move |&g| {
                (
                    format!("{r}{} | {g}", star(is_best(r, g))),
                    cell(cells, i, r, g),
                )
            })
        });
        table.write(md, s.name, &off_fid[i], rows)?;
    }
    Ok(())
}

/// Both samples together: the score and the largest triangle change of every radius × γ.
fn scores_table(
    md: &mut String,
    verdicts: &[Verdict],
    is_best: &dyn Fn(f64, f64) -> bool,
) -> Result<()> {
    writeln!(
        md,
        "**Both samples**: mean RMS_on / RMS_off over the two samples and levels 0, 1; the \
         largest triangle change against off.\n\n\
         | radius | γ | mean RMS on/off | max triangles | within {:.0}% |\n|---:|---:|---:|---:|:---:|",
        100.0 * MAX_EXTRA_TRIANGLES
    )?;
    for v in verdicts {
        writeln!(
            md,
            "| {}{} | {} | {:.4} | {} | {} |",
            v.radius,
            star(is_best(v.radius, v.gamma)),
            v.gamma,
            v.score,
            pct(v.max_extra),
            yes_no(v.feasible)
        )?;
        json_line(json!({
            "case": "breaklines_sweep_score",
            "radius": v.radius,
            "gamma": v.gamma,
            "line_tolerance": DEFAULT_LINE_TOLERANCE,
            "mean_rms_ratio": round(v.score, 5),
            "max_triangles_extra": round(v.max_extra, 4),
            "mean_triangles_extra": round(v.mean_extra, 4),
            "feasible": v.feasible,
            "recommended": is_best(v.radius, v.gamma),
        }));
    }
    Ok(())
}

/// The recommended radius and γ against the code's defaults.
fn recommendation(md: &mut String, best: Option<&Verdict>, sweep_s: f64) -> Result<()> {
    let (rec_r, rec_g) = match best {
        Some(b) => {
            writeln!(
                md,
                "\nRecommended defaults: **radius {}, γ {}** (mean RMS on/off {:.4}, at most {} \
                 triangles). The code's defaults now: radius {DEFAULT_RADIUS}, γ {DEFAULT_GAMMA}{}.\n",
                b.radius,
                b.gamma,
                b.score,
                pct(b.max_extra),
                if b.radius == DEFAULT_RADIUS && b.gamma == DEFAULT_GAMMA {
                    " (the same)"
                } else {
                    " (not changed here)"
                }
            )?;
            (b.radius, b.gamma)
        }
        None => {
            writeln!(
                md,
                "\nNo combination stays within {:.0}% more triangles. The code's defaults now: \
                 radius {DEFAULT_RADIUS}, γ {DEFAULT_GAMMA}.\n",
                100.0 * MAX_EXTRA_TRIANGLES
            )?;
            (DEFAULT_RADIUS, DEFAULT_GAMMA)
        }
    };
    json_line(json!({
        "case": "breaklines_recommended",
        "radius": rec_r,
        "gamma": rec_g,
        "found": best.is_some(),
        "current_radius": DEFAULT_RADIUS,
        "current_gamma": DEFAULT_GAMMA,
        "line_tolerance": DEFAULT_LINE_TOLERANCE,
        "sweep_s": round(sweep_s, 2),
    }));
    Ok(())
}
