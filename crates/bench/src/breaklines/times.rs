//! Part 1 of `cdp-bench breaklines`: the table of build and write times of the four builds
//! of each sample, as ratios to the build without breaklines.

use std::fmt::Write as _;

use anyhow::Result;
use serde_json::json;

use super::builds::{Config, Sample, Timed};
use super::format::{json_line, yes_no};
use super::LEVELS;
use crate::measure::round;

/// The times table of the timed builds (`timed[i]`: those of `samples[i]`), a JSON line per
/// build, and a note naming the builds whose runs gave different pyramids.
pub fn times_table(
    md: &mut String,
    samples: &[Sample],
    timed: &[Vec<Timed>],
    runs: usize,
) -> Result<()> {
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
    for (s, t) in samples.iter().zip(timed) {
        let base = t
            .iter()
            .find(|x| x.config == Config::None)
            .expect("baseline");
        for x in t {
            time_row(md, s, x, base, runs)?;
        }
    }
    not_reproducible(md, samples, timed, runs)
}

/// The row and the JSON line of one timed build, against `base` (no breaklines).
fn time_row(md: &mut String, s: &Sample, x: &Timed, base: &Timed, runs: usize) -> Result<()> {
    let (bb, bw) = (base.build_s, base.write_s);
    let total = x.build_s + x.write_s;
    json_line(json!({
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
        "runs": runs,
    }));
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
        yes_no(x.identical),
    )?;
    Ok(())
}

/// A note naming the builds whose runs gave different pyramids, if any did.
fn not_reproducible(
    md: &mut String,
    samples: &[Sample],
    timed: &[Vec<Timed>],
    runs: usize,
) -> Result<()> {
    let unstable: Vec<String> = samples
        .iter()
        .zip(timed)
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
            runs,
            unstable.join(", ")
        )?;
    }
    Ok(())
}
