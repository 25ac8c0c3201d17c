//! What the two parameter sweeps of `cdp-bench breaklines` share: building the cells on all
//! cores, finding a cell, checking the sweep's short builds against the full ones, and the
//! per-sample table of a sweep.

use std::fmt::Write as _;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use anyhow::Result;
use cdp_pyramid::fidelity::{fidelity, FidelityOptions, LevelFidelity};
use cdp_pyramid::generalize::{DEFAULT_GAMMA, DEFAULT_RADIUS};
use serde_json::{json, Value};

use super::builds::{build_one, Config, Sample};
use super::format::json_line;
use super::{SWEEP_BUILD_LEVELS, SWEEP_LEVELS};

/// One build of a sweep: the sample's index, radius, gamma and line tolerance.
pub type Job = (usize, f64, f64, f64);

/// One cell of a sweep: a sample built with one (radius, gamma, line tolerance), at the
/// sweep's levels.
#[derive(Clone, Debug)]
pub struct SweepCell {
    pub sample: usize,
    pub radius: f64,
    pub gamma: f64,
    pub line_tolerance: f64,
    pub levels: Vec<LevelFidelity>,
}

/// Builds every job (sample, radius, gamma, line tolerance) on all cores and measures the sweep levels.
pub fn sweep(samples: &[Sample], jobs: &[Job], fopts: &FidelityOptions) -> Result<Vec<SweepCell>> {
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
pub fn find_cell(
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
pub fn check_sweep(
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
        json_line(json!({
            "case": "breaklines_sweep_check",
            "sample": s.name,
            "line_tolerance": line_tolerance,
            "same": same,
        }));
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

/// The triangle increase of `on` over `off` (a fraction).
pub fn extra_triangles(on: &LevelFidelity, off: &LevelFidelity) -> f64 {
    on.triangles as f64 / off.triangles as f64 - 1.0
}

/// How one sweep's per-sample table looks: its columns and its cells.
pub struct SweepTable<'a> {
    /// The columns before the levels' (the swept parameters).
    pub lead: &'a [&'a str],
    /// The columns of each of the sweep's levels.
    pub cols: &'a [&'a str],
    /// The lead cells of the off row.
    pub off_lead: &'a str,
    /// A level's cells: of a cell of the sweep with its triangle change against off, or of
    /// off itself (no change).
    pub cells: &'a dyn Fn(&LevelFidelity, Option<f64>) -> String,
    /// The JSON line of one cell at one level: the cell, the level, its figures, off's and
    /// the triangle change.
    pub json: &'a dyn Fn(&SweepCell, usize, &LevelFidelity, &LevelFidelity, f64) -> Value,
}

impl SweepTable<'_> {
    /// Writes the table of one sample: its name, the head, the off row, then a row for each
    /// of `rows` (lead cells, sweep cell) with a JSON line per level.
    pub fn write<'c>(
        &self,
        md: &mut String,
        sample: &str,
        off: &[LevelFidelity],
        rows: impl IntoIterator<Item = (String, &'c SweepCell)>,
    ) -> Result<()> {
        writeln!(md, "**{sample}**\n")?;
        writeln!(md, "{}", self.head())?;
        let mut row = format!("| {} |", self.off_lead);
        for k in SWEEP_LEVELS {
            row.push_str(&(self.cells)(&off[k], None));
        }
        writeln!(md, "{row}")?;
        for (lead, c) in rows {
            let mut row = format!("| {lead} |");
            for (j, &k) in SWEEP_LEVELS.iter().enumerate() {
                let (on, off) = (&c.levels[j], &off[k]);
                let extra = extra_triangles(on, off);
                json_line((self.json)(c, k, on, off, extra));
                row.push_str(&(self.cells)(on, Some(extra)));
            }
            writeln!(md, "{row}")?;
        }
        writeln!(md)?;
        Ok(())
    }

    /// The head and rule: the lead columns, then the columns for each of the sweep's levels.
    fn head(&self) -> String {
        let (mut head, mut rule) = (String::from("|"), String::from("|"));
        let per_level = SWEEP_LEVELS
            .iter()
            .flat_map(|k| self.cols.iter().map(move |c| format!("L{k} {c}")));
        for c in self.lead.iter().map(|c| c.to_string()).chain(per_level) {
            head.push_str(&format!(" {c} |"));
            rule.push_str("---:|");
        }
        format!("{head}\n{rule}")
    }
}
