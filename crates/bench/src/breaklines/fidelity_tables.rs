//! Part 2 of `cdp-bench breaklines`: the breakline fidelity of every level with
//! generalization on, the paper's only and off; at the two coarsest levels the ratios against
//! off; the triangles of all levels together and those stored.

use std::fmt::Write as _;

use anyhow::Result;
use cdp_pyramid::build::{DEFAULT_LINE_TOLERANCE, DEFAULT_RIVER_TOLERANCE};
use cdp_pyramid::fidelity::{fidelity, FidelityOptions, LevelFidelity};
use cdp_pyramid::generalize::{DEFAULT_GAMMA, DEFAULT_RADIUS};
use serde_json::json;

use super::builds::{Config, Sample, Timed};
use super::format::{
    count_ratio, count_ratio_json, g4, json_line, lf_json, pct, ratio, same_or_each,
};
use super::SWEEP_LEVELS;
use crate::measure::round;

/// The fidelity of every level of the timed builds on, paper and off, per sample.
pub struct Fidelities {
    pub on: Vec<Vec<LevelFidelity>>,
    pub paper: Vec<Vec<LevelFidelity>>,
    pub off: Vec<Vec<LevelFidelity>>,
}

/// The fidelity of one sample's builds on, paper and off.
struct OnPaperOff<'a> {
    on: &'a [LevelFidelity],
    paper: &'a [LevelFidelity],
    off: &'a [LevelFidelity],
}

/// The timed build of `c`.
fn timed_build(t: &[Timed], c: Config) -> &Timed {
    t.iter().find(|x| x.config == c).expect("timed")
}

/// Measures the fidelity of the timed builds on, paper and off (`timed[i]`: those of
/// `samples[i]`).
pub fn measure_fidelity(
    samples: &[Sample],
    timed: &[Vec<Timed>],
    fopts: &FidelityOptions,
) -> Fidelities {
    let of = |c: Config| -> Vec<Vec<LevelFidelity>> {
        samples
            .iter()
            .zip(timed)
            .map(|(s, t)| fidelity(&timed_build(t, c).pyramid, &s.lines, fopts))
            .collect()
    };
    Fidelities {
        on: of(Config::DEFAULT_ON),
        paper: of(Config::PAPER),
        off: of(Config::Off),
    }
}

/// The fidelity tables of every sample, after a paragraph on what they show.
pub fn fidelity_tables(
    md: &mut String,
    samples: &[Sample],
    timed: &[Vec<Timed>],
    fid: &Fidelities,
    fopts: &FidelityOptions,
) -> Result<()> {
    writeln!(
        md,
        "\n### Breakline fidelity per level: generalization on / paper only / off\n\n\
         On = the code's defaults (radius {DEFAULT_RADIUS}, γ {DEFAULT_GAMMA}, line tolerance \
         {DEFAULT_LINE_TOLERANCE}, river tolerance {DEFAULT_RIVER_TOLERANCE}); paper = the \
         paper's generalization only (the same radius and γ, line and river tolerance 1: \
         breakline vertices treated like any other point); off = \
         breaklines without generalization. Deviations are of the level's surface from the \
         lines' own heights along densely sampled lines; covered = share of the lines' length \
         within γ of a constraint edge (γ as stored with generalization on, {} h without); \
         uphill = uphill steps of the surface larger than ε/10 along the falling lines (lines \
         whose own heights fall monotonically at that threshold: their number in brackets).\n",
        fopts.gamma_factor
    )?;
    for (i, (s, t)) in samples.iter().zip(timed).enumerate() {
        let builds = OnPaperOff {
            on: &fid.on[i],
            paper: &fid.paper[i],
            off: &fid.off[i],
        };
        writeln!(md, "**{}** ({} lines)\n", s.name, s.lines.len())?;
        per_level_table(md, s, &builds)?;
        coarse_ratios_table(md, s, &builds)?;
        triangle_totals(md, s, t, &builds)?;
    }
    Ok(())
}

/// The figures of every level on / paper / off, a JSON line per level.
fn per_level_table(md: &mut String, s: &Sample, builds: &OnPaperOff) -> Result<()> {
    let (on, paper, off) = (builds.on, builds.paper, builds.off);
    writeln!(
        md,
        "| level | ε | triangles on / paper / off | real + generalized edges on / paper | \
         max dev on / paper / off | RMS dev on / paper / off | covered on / paper / off | \
         uphill on / paper / off (falling lines) |"
    )?;
    writeln!(md, "|---:|---:|---:|---:|---:|---:|---:|---:|")?;
    for ((n, p), f) in on.iter().zip(paper).zip(off) {
        json_line(json!({
            "case": "breaklines_fidelity",
            "sample": s.name,
            "level": n.level,
            "epsilon": n.epsilon,
            "on": lf_json(n),
            "paper": lf_json(p),
            "off": lf_json(f),
            "radius": DEFAULT_RADIUS,
            "gamma": DEFAULT_GAMMA,
            "line_tolerance": DEFAULT_LINE_TOLERANCE,
        }));
        writeln!(
            md,
            "| {} | {} | {} / {} / {} | {} + {} / {} + {} | {} / {} / {} | {} / {} / {} | \
             {:.1}% / {:.1}% / {:.1}% | {} / {} / {} ({}) |",
            n.level,
            g4(n.epsilon),
            n.triangles,
            p.triangles,
            f.triangles,
            n.real_constraints,
            n.generalized_constraints,
            p.real_constraints,
            p.generalized_constraints,
            g4(n.max_deviation),
            g4(p.max_deviation),
            g4(f.max_deviation),
            g4(n.rms_deviation),
            g4(p.rms_deviation),
            g4(f.rms_deviation),
            100.0 * n.covered_share,
            100.0 * p.covered_share,
            100.0 * f.covered_share,
            n.uphill_steps,
            p.uphill_steps,
            f.uphill_steps,
            same_or_each(&[n.falling_lines, p.falling_lines, f.falling_lines]),
        )?;
    }
    Ok(())
}

/// At the two coarsest levels, on / off and paper / off of the deviations, uphill steps and
/// triangles, a JSON line per row.
fn coarse_ratios_table(md: &mut String, s: &Sample, builds: &OnPaperOff) -> Result<()> {
    let (on, paper, off) = (builds.on, builds.paper, builds.off);
    writeln!(
        md,
        "\nAt the two coarsest levels, against off (uphill steps: the ratio of the counts, \
         or the counts when off has none):\n\n\
         | level | builds | max dev | RMS dev | uphill steps | triangles |\n\
         |---:|---|---:|---:|---:|---:|"
    )?;
    for k in SWEEP_LEVELS {
        for (vs, n) in [("on / off", &on[k]), ("paper / off", &paper[k])] {
            let f = &off[k];
            let tri = n.triangles as f64 / f.triangles as f64;
            json_line(json!({
                "case": "breaklines_fidelity_ratio",
                "sample": s.name,
                "level": k,
                "builds": vs.replace(" / ", "_"),
                "max_deviation_ratio": round(ratio(n.max_deviation, f.max_deviation), 4),
                "rms_deviation_ratio": round(ratio(n.rms_deviation, f.rms_deviation), 4),
                "uphill_steps": n.uphill_steps,
                "off_uphill_steps": f.uphill_steps,
                "uphill_steps_ratio": count_ratio_json(n.uphill_steps, f.uphill_steps),
                "triangles_ratio": round(tri, 4),
            }));
            writeln!(
                md,
                "| {k} | {vs} | {:.3} | {:.3} | {} | {:.3} ({}) |",
                ratio(n.max_deviation, f.max_deviation),
                ratio(n.rms_deviation, f.rms_deviation),
                count_ratio(n.uphill_steps, f.uphill_steps),
                tri,
                pct(tri - 1.0),
            )?;
        }
    }
    Ok(())
}

/// The triangles of all levels together and those stored (each once over its levels), on,
/// paper and off, and their change against off.
fn triangle_totals(md: &mut String, s: &Sample, t: &[Timed], builds: &OnPaperOff) -> Result<()> {
    let (on, paper, off) = (builds.on, builds.paper, builds.off);
    let level_sum = |f: &[LevelFidelity]| f.iter().map(|l| l.triangles).sum::<u64>();
    let (lon, lpaper, loff) = (level_sum(on), level_sum(paper), level_sum(off));
    let stored = |c: Config| timed_build(t, c).pyramid.triangles.len() as u64;
    let (son, spaper, soff) = (
        stored(Config::DEFAULT_ON),
        stored(Config::PAPER),
        stored(Config::Off),
    );
    let change = |a: u64, b: u64| pct(a as f64 / b as f64 - 1.0);
    json_line(json!({
        "case": "breaklines_triangle_totals",
        "sample": s.name,
        "levels": on.len(),
        "level_triangles": { "on": lon, "paper": lpaper, "off": loff },
        "stored_triangles": { "on": son, "paper": spaper, "off": soff },
        "level_triangles_ratio": {
            "on_off": round(lon as f64 / loff as f64, 4),
            "paper_off": round(lpaper as f64 / loff as f64, 4),
        },
        "stored_triangles_ratio": {
            "on_off": round(son as f64 / soff as f64, 4),
            "paper_off": round(spaper as f64 / soff as f64, 4),
        },
    }));
    writeln!(
        md,
        "\nTriangles of all {} levels together: on {lon} ({} against off), paper {lpaper} \
         ({}), off {loff}. Stored triangles (each once, over the levels it lives in): on \
         {son} ({}), paper {spaper} ({}), off {soff}.\n",
        on.len(),
        change(lon, loff),
        change(lpaper, loff),
        change(son, soff),
        change(spaper, soff),
    )?;
    Ok(())
}
