//! Error weights (ours, beyond the paper): the greedy insertion sees the errors of
//! breakline vertices multiplied by a weight, so that every level keeps them within a
//! fraction of its ε — the *line tolerance* for every breakline vertex, the tighter *river
//! tolerance* for the vertices of lines that are rivers at the level (open, drawn
//! downstream, with no uphill step of their own above ε/10). Rivers only drop out as ε
//! shrinks.

use crate::model::Segment;
use crate::tile_points::TilePoints;

/// Defaults chosen from the sweeps in BENCHMARKS.md ("Line tolerance", `cdp-bench
/// breaklines`). Line tolerance 0.5: the largest of those tried that halves both the RMS
/// and the max deviation along the lines at the two coarsest levels of both samples (with
/// the river rule). River tolerance 0.1: with it no uphill step larger than ε/10 can appear
/// at two river vertices in a row; jacksboro's level 0 keeps 1 of its 32 (measured at line
/// tolerance 0.4: 0.05 left none there but cost the valley's level 0 another 20 triangles,
/// 206 against 186).
pub const DEFAULT_LINE_TOLERANCE: f64 = 0.5;
pub const DEFAULT_RIVER_TOLERANCE: f64 = 0.1;

/// The weight on each point's error, and the rivers of the level being refined.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub(crate) struct ErrorWeights {
    /// 1 / the line tolerance (1 = none).
    line: f64,
    /// 1 / the river tolerance (0 = no river rule).
    river: f64,
    /// Bit p: point p is a breakline vertex (empty without weights).
    lines: Vec<u64>,
    /// The rivers at the level being refined (chains of point ids, in file order) with the
    /// first level each is a river no longer, and a bit per point on one of them.
    rivers: Vec<(Vec<u32>, usize)>,
    river_bits: Vec<u64>,
}

#[inline]
fn bit(bits: &[u64], p: u32) -> bool {
    bits[p as usize / 64] & (1 << (p % 64)) != 0
}

impl ErrorWeights {
    /// No weights: every error counts as it is.
    pub(crate) fn none() -> Self {
        ErrorWeights {
            line: 1.0,
            river: 0.0,
            lines: Vec::new(),
            rivers: Vec::new(),
            river_bits: Vec::new(),
        }
    }

    /// The weights of a build of `n` points with breakline `segments` (point ids; `z(p)` the
    /// height of point `p`): `line_tolerance` and `river_tolerance` as fractions of ε, the levels'
    /// tolerances `eps` deciding which lines are rivers at which levels (a line stops being
    /// one at the first level where it is not, and stays so). A river tolerance at or above
    /// the line tolerance means no river rule.
    pub(crate) fn new(
        n: usize,
        segments: &[Segment],
        z: &dyn Fn(u32) -> f64,
        line_tolerance: f64,
        river_tolerance: f64,
        eps: &[f64],
    ) -> Self {
        let mut w = ErrorWeights::none();
        if segments.is_empty() {
            return w;
        }
        w.line = 1.0 / line_tolerance;
        w.lines = vec![0; n.div_ceil(64)];
        for s in segments {
            for p in [s.a, s.b] {
                w.lines[p as usize / 64] |= 1 << (p % 64);
            }
        }
        if river_tolerance < line_tolerance {
            w.river = 1.0 / river_tolerance;
            w.rivers = chains(segments)
                .into_iter()
                .filter_map(|c| {
                    let until = eps
                        .iter()
                        .position(|&e| !is_river(&c, z, e))
                        .unwrap_or(eps.len());
                    (until > 0).then_some((c, until))
                })
                .collect();
            w.river_bits = vec![0; n.div_ceil(64)];
            w.mark_rivers();
        }
        w
    }

    /// The weights of the part of a build whose point `i` is point `ids.get(i)` of the whole
    /// (a tile's): every point keeps its weight at every level, a river its levels (a tile
    /// of a tiled build sees its lines as the whole build does, not only its pieces of them).
    pub(crate) fn restrict(&self, ids: &TilePoints) -> Self {
        let mut w = ErrorWeights {
            line: self.line,
            river: self.river,
            lines: Vec::new(),
            rivers: Vec::new(),
            river_bits: Vec::new(),
        };
        if self.lines.is_empty() {
            return w;
        }
        let local = |p: u32| ids.local(p);
        w.lines = vec![0; ids.len().div_ceil(64)];
        for (i, p) in ids.iter().enumerate() {
            if bit(&self.lines, p) {
                w.lines[i / 64] |= 1 << (i % 64);
            }
        }
        if self.river > 0.0 {
            w.rivers = self
                .rivers
                .iter()
                .map(|(c, until)| (c.iter().filter_map(|&p| local(p)).collect(), *until))
                .filter(|(c, _): &(Vec<u32>, usize)| !c.is_empty())
                .collect();
            w.river_bits = vec![0; ids.len().div_ceil(64)];
            w.mark_rivers();
        }
        w
    }

    /// Whether every weight is 1 (the errors are taken as they are).
    #[inline]
    pub(crate) fn uniform(&self) -> bool {
        self.line == 1.0 && self.river == 0.0
    }

    /// Whether the river rule is on.
    pub(crate) fn has_rivers(&self) -> bool {
        self.river > 0.0
    }

    /// The factor the greedy insertion puts on the error of point `p`: the river or line
    /// weight on breakline vertices, 1 elsewhere.
    #[inline]
    pub(crate) fn of(&self, p: u32) -> f64 {
        if self.lines.is_empty() || !bit(&self.lines, p) {
            1.0
        } else if self.river > 0.0 && bit(&self.river_bits, p) {
            self.river
        } else {
            self.line
        }
    }

    /// The line tolerance, as stored per level.
    pub(crate) fn line_tolerance(&self) -> f64 {
        1.0 / self.line
    }

    /// The river tolerance, as stored per level (the line tolerance without the rule).
    pub(crate) fn river_tolerance(&self) -> f64 {
        if self.river > 0.0 {
            1.0 / self.river
        } else {
            1.0 / self.line
        }
    }

    /// Sets the river bit of every vertex of the rivers.
    fn mark_rivers(&mut self) {
        for (c, _) in &self.rivers {
            for &v in c {
                self.river_bits[v as usize / 64] |= 1 << (v % 64);
            }
        }
    }

    /// At the start of level `level`: the rivers that are rivers no longer (they climbed more
    /// than ε/10 themselves; thresholds only shrink) go back to the line tolerance. Returns
    /// the chains that stopped being rivers, whose points' weights changed.
    pub(crate) fn update(&mut self, level: usize) -> Vec<Vec<u32>> {
        let (keep, gone): (Vec<_>, Vec<_>) = std::mem::take(&mut self.rivers)
            .into_iter()
            .partition(|(_, until)| level < *until);
        self.rivers = keep;
        let gone: Vec<Vec<u32>> = gone.into_iter().map(|(c, _)| c).collect();
        for c in &gone {
            for &v in c {
                self.river_bits[v as usize / 64] &= !(1 << (v % 64));
            }
        }
        // A vertex shared with a river that stays (a confluence) keeps its bit.
        self.mark_rivers();
        gone
    }
}

/// Whether `chain` (point ids in file order) is a river at tolerance `eps`: open, its first
/// vertex higher than its last, and no uphill step of its own above ε/10 (the rule of
/// [`crate::fidelity`]'s falling lines).
fn is_river(chain: &[u32], z: &dyn Fn(u32) -> f64, eps: f64) -> bool {
    let (first, last) = (chain[0], chain[chain.len() - 1]);
    first != last
        && z(first) > z(last)
        && crate::fidelity::uphill_steps(chain.iter().map(|&v| z(v)), eps / 10.0) == 0
}

/// The breaklines as chains of point ids: maximal runs of consecutive segments of one line.
fn chains(segments: &[Segment]) -> Vec<Vec<u32>> {
    let mut out: Vec<Vec<u32>> = Vec::new();
    let mut prev: Option<Segment> = None;
    for &s in segments {
        match (prev, out.last_mut()) {
            (Some(p), Some(chain)) if p.line_id == s.line_id && p.b == s.a => chain.push(s.b),
            _ => out.push(vec![s.a, s.b]),
        }
        prev = Some(s);
    }
    out
}
