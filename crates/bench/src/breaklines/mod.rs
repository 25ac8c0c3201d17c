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

use std::fmt::Write as _;
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Instant;

use anyhow::{Context, Result};
use cdp_pyramid::fidelity::{fidelity, FidelityOptions, LevelFidelity};
use cdp_pyramid::generalize::{
    DEFAULT_GAMMA, DEFAULT_LINE_TOLERANCE, DEFAULT_RADIUS, DEFAULT_RIVER_TOLERANCE,
};
use serde_json::json;

use crate::measure::round;
use crate::peers::repo_root;

mod builds;
mod format;
mod svg;

use builds::{build_one, read_sample, time_builds, Config, Sample};
use format::{count_ratio, count_ratio_json, g4, lf_json, pct, ratio, same_or_each};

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

/// One cell of a sweep: a sample built with one (radius, gamma, line tolerance), at the
/// sweep's levels.
#[derive(Clone, Debug)]
struct SweepCell {
    sample: usize,
    radius: f64,
    gamma: f64,
    line_tolerance: f64,
    levels: Vec<LevelFidelity>,
}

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

/// The head and rule of a sweep table: the `lead` columns, then `cols` for each of the
/// sweep's levels.
fn sweep_head(lead: &[&str], cols: &[&str]) -> String {
    let (mut head, mut rule) = (String::from("|"), String::from("|"));
    let per_level = SWEEP_LEVELS
        .iter()
        .flat_map(|k| cols.iter().map(move |c| format!("L{k} {c}")));
    for c in lead.iter().map(|c| c.to_string()).chain(per_level) {
        head.push_str(&format!(" {c} |"));
        rule.push_str("---:|");
    }
    format!("{head}\n{rule}")
}

/// The "off" row of a sweep table: `lead`, then `cells` of off's figures at each of the
/// sweep's levels.
fn off_row(lead: &str, off: &[LevelFidelity], cells: impl Fn(&LevelFidelity) -> String) -> String {
    let mut row = format!("| {lead} |");
    for k in SWEEP_LEVELS {
        row.push_str(&cells(&off[k]));
    }
    row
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

    // 1. Times.
    writeln!(md, "### Build and write times\n")?;
    writeln!(
        md,
        "| sample | build | build s | × no breaklines | write s | × no breaklines | \
         build + write s | × no breaklines | stored triangles | constraint edges | file MiB | \
         runs identical |"
    )?;
    writeln!(
        md,
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|:---:|"
    )?;
    let mut timed = Vec::new();
    for s in &samples {
        let t = time_builds(s, a.runs, tmp.path())?;
        let base = t
            .iter()
            .find(|x| x.config == Config::None)
            .expect("baseline");
        let (bb, bw) = (base.build_s, base.write_s);
        for x in &t {
            let total = x.build_s + x.write_s;
            println!(
                "{}",
                json!({
                    "case": "breaklines_time",
                    "sample": s.name,
                    "config": x.config.key(),
                    "points": s.points.len(),
                    "lines": s.lines.len(),
                    "levels": LEVELS,
                    "build_s": round(x.build_s, 4),
                    "write_s": round(x.write_s, 4),
                    "total_s": round(total, 4),
                    "build_ratio": round(x.build_s / bb, 3),
                    "write_ratio": round(x.write_s / bw, 3),
                    "total_ratio": round(total / (bb + bw), 3),
                    "stored_triangles": x.pyramid.triangles.len(),
                    "constraint_edges": x.pyramid.edges.len(),
                    "file_bytes": x.file_bytes,
                    "runs_identical": x.identical,
                    "runs": a.runs,
                })
            );
            writeln!(
                md,
                "| {} | {} | {:.3} | {:.2} | {:.3} | {:.2} | {:.3} | {:.2} | {} | {} | {:.1} | {} |",
                s.name,
                x.config.name(),
                x.build_s,
                x.build_s / bb,
                x.write_s,
                x.write_s / bw,
                total,
                total / (bb + bw),
                x.pyramid.triangles.len(),
                x.pyramid.edges.len(),
                x.file_bytes as f64 / (1024.0 * 1024.0),
                if x.identical { "yes" } else { "no" },
            )?;
        }
        timed.push(t);
    }
    let unstable: Vec<String> = samples
        .iter()
        .zip(&timed)
        .flat_map(|(s, t)| {
            t.iter()
                .filter(|x| !x.identical)
                .map(move |x| format!("{} ({})", s.name, x.config.name()))
        })
        .collect();
    if !unstable.is_empty() {
        writeln!(
            md,
            "\nNot reproducible: the {} runs of {} gave different pyramids (triangle, edge or \
             link counts), so figures of these builds can move slightly from one invocation \
             to the next.",
            a.runs,
            unstable.join(", ")
        )?;
    }

    // 2. Fidelity, defaults on and the paper only against off.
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
    let mut off_fid: Vec<Vec<LevelFidelity>> = Vec::new();
    let mut on_fid: Vec<Vec<LevelFidelity>> = Vec::new();
    let mut paper_fid: Vec<Vec<LevelFidelity>> = Vec::new();
    for (s, t) in samples.iter().zip(&timed) {
        let get = |c: Config| t.iter().find(|x| x.config == c).expect("timed");
        let (on_t, paper_t, off_t) = (
            get(Config::DEFAULT_ON),
            get(Config::PAPER),
            get(Config::Off),
        );
        let on = fidelity(&on_t.pyramid, &s.lines, &fopts);
        let paper = fidelity(&paper_t.pyramid, &s.lines, &fopts);
        let off = fidelity(&off_t.pyramid, &s.lines, &fopts);
        writeln!(md, "**{}** ({} lines)\n", s.name, s.lines.len())?;
        writeln!(
            md,
            "| level | ε | triangles on / paper / off | real + generalized edges on / paper | \
             max dev on / paper / off | RMS dev on / paper / off | covered on / paper / off | \
             uphill on / paper / off (falling lines) |"
        )?;
        writeln!(md, "|---:|---:|---:|---:|---:|---:|---:|---:|")?;
        for ((n, p), f) in on.iter().zip(&paper).zip(&off) {
            println!(
                "{}",
                json!({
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
                })
            );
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
                println!(
                    "{}",
                    json!({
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
                    })
                );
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
        // Triangles of all levels together, and those stored (each once over its levels).
        let level_sum = |f: &[LevelFidelity]| f.iter().map(|l| l.triangles).sum::<u64>();
        let (lon, lpaper, loff) = (level_sum(&on), level_sum(&paper), level_sum(&off));
        let (son, spaper, soff) = (
            on_t.pyramid.triangles.len() as u64,
            paper_t.pyramid.triangles.len() as u64,
            off_t.pyramid.triangles.len() as u64,
        );
        let change = |a: u64, b: u64| pct(a as f64 / b as f64 - 1.0);
        println!(
            "{}",
            json!({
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
            })
        );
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
        off_fid.push(off);
        on_fid.push(on);
        paper_fid.push(paper);
    }
    drop(timed);

    // 3. The radius × γ sweep, at the default line tolerance.
    let t_sweep = Instant::now();
    let jobs: Vec<(usize, f64, f64, f64)> = (0..samples.len())
        .flat_map(|i| {
            SWEEP.iter().flat_map(move |&r| {
                SWEEP
                    .iter()
                    .map(move |&g| (i, r, g, DEFAULT_LINE_TOLERANCE))
            })
        })
        .collect();
    let mut cells = sweep(&samples, &jobs, &fopts)?;
    let sweep_s = t_sweep.elapsed().as_secs_f64();
    let cell = |i: usize, r: f64, g: f64| {
        find_cell(&cells, i, r, g, DEFAULT_LINE_TOLERANCE).expect("every job ran")
    };
    // The sweep builds only the first levels: check that they are those of the full build.
    check_sweep(&mut md, &samples, &cells, DEFAULT_LINE_TOLERANCE, &on_fid)?;
    let mut verdicts = Vec::new();
    for &r in &SWEEP {
        for &g in &SWEEP {
            let (mut sum, mut n, mut max_extra, mut sum_extra) = (0.0, 0, f64::NEG_INFINITY, 0.0);
            for (i, offs) in off_fid.iter().enumerate() {
                let c = cell(i, r, g);
                for (j, &k) in SWEEP_LEVELS.iter().enumerate() {
                    let (on, off) = (&c.levels[j], &offs[k]);
                    sum += ratio(on.rms_deviation, off.rms_deviation);
                    let extra = on.triangles as f64 / off.triangles as f64 - 1.0;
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
    // Least score; ties (within 1e-9) to fewer extra triangles, then to the smaller radius
    // and γ.
    let best = verdicts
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
        .cloned();
    let is_best = |r: f64, g: f64| best.as_ref().is_some_and(|b| b.radius == r && b.gamma == g);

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
    for (i, s) in samples.iter().enumerate() {
        writeln!(md, "**{}**\n", s.name)?;
        writeln!(
            md,
            "{}",
            sweep_head(
                &["radius", "γ"],
                &["RMS", "max", "uphill", "triangles", "covered"]
            )
        )?;
        let row = off_row("off | –", &off_fid[i], |f| {
            format!(
                " {} | {} | {} | {} | {:.1}% |",
                g4(f.rms_deviation),
                g4(f.max_deviation),
                f.uphill_steps,
                f.triangles,
                100.0 * f.covered_share
            )
        });
        writeln!(md, "{row}")?;
        for &r in &SWEEP {
            for &g in &SWEEP {
                let c = cell(i, r, g);
                let mark = if is_best(r, g) { " ★" } else { "" };
                let mut row = format!("| {r}{mark} | {g} |");
                for (j, &k) in SWEEP_LEVELS.iter().enumerate() {
                    let (on, off) = (&c.levels[j], &off_fid[i][k]);
                    let extra = on.triangles as f64 / off.triangles as f64 - 1.0;
                    println!(
                        "{}",
                        json!({
                            "case": "breaklines_sweep",
                            "sample": s.name,
                            "radius": r,
                            "gamma": g,
                            "line_tolerance": DEFAULT_LINE_TOLERANCE,
                            "level": k,
                            "on": lf_json(on),
                            "off_rms_deviation": off.rms_deviation,
                            "off_triangles": off.triangles,
                            "rms_ratio": round(ratio(on.rms_deviation, off.rms_deviation), 4),
                            "triangles_extra": round(extra, 4),
                        })
                    );
                    write!(
                        row,
                        " {} | {} | {} | {} ({}) | {:.1}% |",
                        g4(on.rms_deviation),
                        g4(on.max_deviation),
                        on.uphill_steps,
                        on.triangles,
                        pct(extra),
                        100.0 * on.covered_share
                    )?;
                }
                writeln!(md, "{row}")?;
            }
        }
        writeln!(md)?;
    }
    writeln!(
        md,
        "**Both samples**: mean RMS_on / RMS_off over the two samples and levels 0, 1; the \
         largest triangle change against off.\n\n\
         | radius | γ | mean RMS on/off | max triangles | within {:.0}% |\n|---:|---:|---:|---:|:---:|",
        100.0 * MAX_EXTRA_TRIANGLES
    )?;
    for v in &verdicts {
        let mark = if is_best(v.radius, v.gamma) {
            " ★"
        } else {
            ""
        };
        writeln!(
            md,
            "| {}{mark} | {} | {:.4} | {} | {} |",
            v.radius,
            v.gamma,
            v.score,
            pct(v.max_extra),
            if v.feasible { "yes" } else { "no" }
        )?;
        println!(
            "{}",
            json!({
                "case": "breaklines_sweep_score",
                "radius": v.radius,
                "gamma": v.gamma,
                "line_tolerance": DEFAULT_LINE_TOLERANCE,
                "mean_rms_ratio": round(v.score, 5),
                "max_triangles_extra": round(v.max_extra, 4),
                "mean_triangles_extra": round(v.mean_extra, 4),
                "feasible": v.feasible,
                "recommended": is_best(v.radius, v.gamma),
            })
        );
    }
    let (rec_r, rec_g) = match &best {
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
    println!(
        "{}",
        json!({
            "case": "breaklines_recommended",
            "radius": rec_r,
            "gamma": rec_g,
            "found": best.is_some(),
            "current_radius": DEFAULT_RADIUS,
            "current_gamma": DEFAULT_GAMMA,
            "line_tolerance": DEFAULT_LINE_TOLERANCE,
            "sweep_s": round(sweep_s, 2),
        })
    );

    // 4. The line tolerance sweep, at the default radius and γ.
    let t_lt = Instant::now();
    let lt_jobs: Vec<(usize, f64, f64, f64)> = (0..samples.len())
        .flat_map(|i| {
            LINE_TOLERANCES
                .iter()
                .map(move |&t| (i, DEFAULT_RADIUS, DEFAULT_GAMMA, t))
        })
        .filter(|&(i, r, g, t)| find_cell(&cells, i, r, g, t).is_none())
        .collect();
    // Cells of the radius × γ sweep with the same parameters are reused, not rebuilt.
    let lt_reused = samples.len() * LINE_TOLERANCES.len() - lt_jobs.len();
    let default_checked = lt_reused > 0 || !LINE_TOLERANCES.contains(&DEFAULT_LINE_TOLERANCE);
    cells.extend(sweep(&samples, &lt_jobs, &fopts)?);
    let lt_s = t_lt.elapsed().as_secs_f64();
    check_sweep(&mut md, &samples, &cells, 1.0, &paper_fid)?;
    if !default_checked {
        check_sweep(&mut md, &samples, &cells, DEFAULT_LINE_TOLERANCE, &on_fid)?;
    }
    let lt_cell = |i: usize, t: f64| {
        find_cell(&cells, i, DEFAULT_RADIUS, DEFAULT_GAMMA, t).expect("every job ran")
    };
    let lt_verdicts: Vec<LtVerdict> = LINE_TOLERANCES
        .iter()
        .map(|&t| {
            let (mut worst_rms, mut worst_max, mut max_extra) =
                (f64::NEG_INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY);
            for (i, offs) in off_fid.iter().enumerate() {
                let c = lt_cell(i, t);
                for (j, &k) in SWEEP_LEVELS.iter().enumerate() {
                    let (on, off) = (&c.levels[j], &offs[k]);
                    worst_rms = worst_rms.max(ratio(on.rms_deviation, off.rms_deviation));
                    worst_max = worst_max.max(ratio(on.max_deviation, off.max_deviation));
                    max_extra = max_extra.max(on.triangles as f64 / off.triangles as f64 - 1.0);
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
        .collect();
    let best_lt = lt_verdicts
        .iter()
        .filter(|v| v.halves)
        .max_by(|a, b| a.line_tolerance.total_cmp(&b.line_tolerance))
        .cloned();
    let is_best_lt = |t: f64| best_lt.as_ref().is_some_and(|b| b.line_tolerance == t);
    let lt_label = |t: f64| {
        let tag = if t == 1.0 {
            " (paper)"
        } else if t == DEFAULT_LINE_TOLERANCE {
            " (default)"
        } else {
            ""
        };
        let mark = if is_best_lt(t) { " ★" } else { "" };
        format!("{t}{tag}{mark}")
    };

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
    for (i, s) in samples.iter().enumerate() {
        writeln!(md, "**{}**\n", s.name)?;
        writeln!(
            md,
            "{}",
            sweep_head(
                &["line tolerance"],
                &["RMS", "max", "uphill (falling lines)", "triangles"]
            )
        )?;
        let row = off_row("off", &off_fid[i], |f| {
            format!(
                " {} | {} | {} ({}) | {} |",
                g4(f.rms_deviation),
                g4(f.max_deviation),
                f.uphill_steps,
                f.falling_lines,
                f.triangles,
            )
        });
        writeln!(md, "{row}")?;
        for &t in &LINE_TOLERANCES {
            let c = lt_cell(i, t);
            let mut row = format!("| {} |", lt_label(t));
            for (j, &k) in SWEEP_LEVELS.iter().enumerate() {
                let (on, off) = (&c.levels[j], &off_fid[i][k]);
                let extra = on.triangles as f64 / off.triangles as f64 - 1.0;
                println!(
                    "{}",
                    json!({
                        "case": "breaklines_line_tolerance_sweep",
                        "sample": s.name,
                        "radius": DEFAULT_RADIUS,
                        "gamma": DEFAULT_GAMMA,
                        "line_tolerance": t,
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
                );
                write!(
                    row,
                    " {} | {} | {} ({}) | {} ({}) |",
                    g4(on.rms_deviation),
                    g4(on.max_deviation),
                    on.uphill_steps,
                    on.falling_lines,
                    on.triangles,
                    pct(extra),
                )?;
            }
            writeln!(md, "{row}")?;
        }
        writeln!(md)?;
    }
    writeln!(
        md,
        "**Both samples**: the worst (largest) RMS_on / RMS_off and max_on / max_off over the \
         two samples and levels 0, 1; the largest triangle change against off.\n\n\
         | line tolerance | worst RMS on/off | worst max on/off | max triangles | halves RMS \
         and max | within {:.0}% triangles |\n|---:|---:|---:|---:|:---:|:---:|",
        100.0 * MAX_EXTRA_TRIANGLES
    )?;
    for v in &lt_verdicts {
        writeln!(
            md,
            "| {} | {:.4} | {:.4} | {} | {} | {} |",
            lt_label(v.line_tolerance),
            v.worst_rms,
            v.worst_max,
            pct(v.max_extra),
            if v.halves { "yes" } else { "no" },
            if v.feasible { "yes" } else { "no" },
        )?;
        println!(
            "{}",
            json!({
                "case": "breaklines_line_tolerance_score",
                "radius": DEFAULT_RADIUS,
                "gamma": DEFAULT_GAMMA,
                "line_tolerance": v.line_tolerance,
                "worst_rms_ratio": round(v.worst_rms, 5),
                "worst_max_ratio": round(v.worst_max, 5),
                "max_triangles_extra": round(v.max_extra, 4),
                "halves": v.halves,
                "within_triangles": v.feasible,
                "recommended": is_best_lt(v.line_tolerance),
            })
        );
    }
    let same_default = if best_lt
        .as_ref()
        .is_some_and(|b| b.line_tolerance == DEFAULT_LINE_TOLERANCE)
    {
        " (the same)"
    } else {
        " (not changed here)"
    };
    match &best_lt {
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
    println!(
        "{}",
        json!({
            "case": "breaklines_line_tolerance_recommended",
            "line_tolerance": best_lt.as_ref().map(|b| b.line_tolerance),
            "found": best_lt.is_some(),
            "current_line_tolerance": DEFAULT_LINE_TOLERANCE,
            "radius": DEFAULT_RADIUS,
            "gamma": DEFAULT_GAMMA,
            "builds": lt_jobs.len(),
            "reused": lt_reused,
            "sweep_s": round(lt_s, 2),
        })
    );

    // 5. Pictures.
    writeln!(md, "### Pictures\n")?;
    for s in &samples {
        let k = s.picture_level;
        for (tag, c) in [("generalized", Config::DEFAULT_ON), ("plain", Config::Off)] {
            let p = build_one(s, c, LEVELS)?;
            let f = fidelity(&p, &s.lines, &fopts);
            let name = format!("{}-level{k}-{tag}.svg", s.name);
            let path = docs.join(&name);
            let svg = svg::level_picture(s, &p, k, c, &f[k]);
            std::fs::write(&path, &svg).with_context(|| format!("writing {}", path.display()))?;
            writeln!(
                md,
                "- `docs/{name}`: {}, level {k} (ε {}), {} triangles, {} real + {} generalized \
                 edges, RMS dev {}, max dev {}",
                c.name(),
                g4(f[k].epsilon),
                f[k].triangles,
                f[k].real_constraints,
                f[k].generalized_constraints,
                g4(f[k].rms_deviation),
                g4(f[k].max_deviation),
            )?;
            println!(
                "{}",
                json!({
                    "case": "breaklines_svg",
                    "file": path.display().to_string(),
                    "bytes": svg.len(),
                    "sample": s.name,
                    "level": k,
                    "config": c.key(),
                })
            );
        }
    }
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

/// Builds every job (sample, radius, gamma, line tolerance) on all cores and measures the sweep levels.
fn sweep(
    samples: &[Sample],
    jobs: &[(usize, f64, f64, f64)],
    fopts: &FidelityOptions,
) -> Result<Vec<SweepCell>> {
    let next = AtomicUsize::new(0);
    let out = Mutex::new(Vec::with_capacity(jobs.len()));
    let threads = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .min(jobs.len())
        .max(1);
    std::thread::scope(|scope| -> Result<()> {
        let workers: Vec<_> = (0..threads)
            .map(|_| {
                scope.spawn(|| -> Result<()> {
                    loop {
                        let j = next.fetch_add(1, Ordering::Relaxed);
                        let Some(&(i, radius, gamma, line_tolerance)) = jobs.get(j) else {
                            return Ok(());
                        };
                        let s = &samples[i];
                        let c = Config::On {
                            radius,
                            gamma,
                            line_tolerance,
                        };
                        let p = build_one(s, c, SWEEP_BUILD_LEVELS)?;
                        let f = fidelity(&p, &s.lines, fopts);
                        let levels = SWEEP_LEVELS.iter().map(|&k| f[k].clone()).collect();
                        out.lock().expect("no panics").push(SweepCell {
                            sample: i,
                            radius,
                            gamma,
                            line_tolerance,
                            levels,
                        });
                    }
                })
            })
            .collect();
        for w in workers {
            w.join().expect("a sweep worker panicked")?;
        }
        Ok(())
    })?;
    Ok(out.into_inner().expect("no panics"))
}

/// The cell of sample `i` built with (radius, gamma, line tolerance), if one was.
fn find_cell(
    cells: &[SweepCell],
    i: usize,
    radius: f64,
    gamma: f64,
    line_tolerance: f64,
) -> Option<&SweepCell> {
    cells.iter().find(|c| {
        c.sample == i
            && c.radius == radius
            && c.gamma == gamma
            && c.line_tolerance == line_tolerance
    })
}

/// Checks that the sweep's levels built alone ([`SWEEP_BUILD_LEVELS`]) at the default radius
/// and γ and the given line tolerance are those of the full build measured in `full` (per
/// sample), if the sweep has that cell; a JSON line per sample, and a warning where not.
fn check_sweep(
    md: &mut String,
    samples: &[Sample],
    cells: &[SweepCell],
    line_tolerance: f64,
    full: &[Vec<LevelFidelity>],
) -> Result<()> {
    for (i, s) in samples.iter().enumerate() {
        let Some(c) = find_cell(cells, i, DEFAULT_RADIUS, DEFAULT_GAMMA, line_tolerance) else {
            continue;
        };
        let same = SWEEP_LEVELS
            .iter()
            .enumerate()
            .all(|(j, &k)| same_fidelity(&c.levels[j], &full[i][k]));
        println!(
            "{}",
            json!({
                "case": "breaklines_sweep_check",
                "sample": s.name,
                "line_tolerance": line_tolerance,
                "same": same,
            })
        );
        if !same {
            eprintln!(
                "warning: {}: levels 0, 1 of the {SWEEP_BUILD_LEVELS} build (line tolerance \
                 {line_tolerance}) differ from the full build's (builds with generalization \
                 are not reproducible run to run)",
                s.name
            );
            writeln!(
                md,
                "**Warning**: on {}, levels 0 and 1 built alone ({SWEEP_BUILD_LEVELS}, line \
                 tolerance {line_tolerance}) differ from those of the full build (builds with \
                 generalization are not reproducible run to run).\n",
                s.name
            )?;
        }
    }
    Ok(())
}

/// Whether two measurements agree: counts exactly, figures to 1e-9 relative (the typical
/// edge length is a sum over the triangles in slot order, which may differ in the last bits).
fn same_fidelity(a: &LevelFidelity, b: &LevelFidelity) -> bool {
    let close = |x: f64, y: f64| (x - y).abs() <= 1e-9 * x.abs().max(y.abs()).max(1e-300);
    a.triangles == b.triangles
        && a.real_constraints == b.real_constraints
        && a.generalized_constraints == b.generalized_constraints
        && a.uphill_steps == b.uphill_steps
        && close(a.max_deviation, b.max_deviation)
        && close(a.rms_deviation, b.rms_deviation)
        && close(a.covered_share, b.covered_share)
        && close(a.gamma, b.gamma)
}
