//! Breakline fidelity: how closely each level of a pyramid follows the breaklines.
//!
//! The breaklines are sampled densely along their length; at each sample the line's own
//! height (linear between its vertices) is compared with the level's surface there. Per
//! level this gives:
//!
//! * the largest and the root mean square vertical deviation of the surface from the lines;
//! * the share of the lines' length lying within γ of a constraint edge of the level (real
//!   or generalized, paper §2.2) — how much of the lines the level's edges stand for;
//! * for lines whose z falls monotonically (rivers), the number of uphill steps of the
//!   surface along them in the downstream direction — the paper's "rivers flowing over
//!   little hills".
//!
//! # Definitions
//! * **Samples.** Each segment of a line gets `samples_per_segment` samples at
//!   `t = (j + 0.5) / n`, `j = 0..n`, strictly inside it; each vertex of the line is one
//!   more sample (once, also where two segments meet). A sample outside the level's hull
//!   has no surface height: it counts in `outside_samples`, not in the deviations.
//! * **Line heights.** A line's z, linear between consecutive vertices. A vertex without a
//!   z (NaN: a 2D line) takes the z of the pyramid point at exactly its (x, y); if there is
//!   none, the whole line is skipped (`skipped_lines`).
//! * **Coverage.** Each interior sample stands for `segment length / n` of the line; it is
//!   covered when it lies within γ of a constraint edge alive at the level. γ is the level's
//!   stored `gamma` when that is positive (generalization on), else `gamma_factor × h_k`
//!   with `h_k = sqrt(4 A / (√3 T))`, A the area and T the number of the level's triangles
//!   (as [`crate::generalize::typical_edge_length`]).
//! * **Falling lines.** Open lines whose first vertex is higher than their last one (the
//!   file order is the downstream direction) and whose own heights fall monotonically at
//!   the level's resolution: they have no uphill step (below) of their own. Which lines
//!   fall therefore depends on the level. Lines that fall overall but climb more than
//!   ε_k / 10 somewhere themselves (a stream traced on a raw DEM rises over its pits) are
//!   `rough_lines`: a surface that follows them climbs too, so they are left out of the
//!   count. Closed lines (rings) never fall.
//! * **Uphill steps.** Along a falling line, the surface heights at its samples, in order
//!   (samples outside the hull left out), are cut into maximal non-decreasing runs; a run
//!   whose total rise exceeds ε_k / 10 is one uphill step. Plateaus do not end a run: a
//!   climb broken by a flat stretch is one hill.

use std::collections::HashMap;

use cdp_cdt::Point;
use serde::{Deserialize, Serialize};

use crate::breaklines::Line;
use crate::generalize::{dist_to_segment, DEFAULT_GAMMA};
use crate::geom;
use crate::grid::{CellGrid, Layout};
use crate::model::Pyramid;
use crate::query::Index;

/// The default number of samples strictly inside each segment.
pub const DEFAULT_SAMPLES_PER_SEGMENT: usize = 16;
/// The fewest samples per segment [`fidelity`] takes (fewer are raised to this).
pub const MIN_SAMPLES_PER_SEGMENT: usize = 8;

/// How to measure.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FidelityOptions {
    /// Samples strictly inside each segment; at least [`MIN_SAMPLES_PER_SEGMENT`].
    pub samples_per_segment: usize,
    /// γ in units of the level's typical edge length, for levels that store no γ of their
    /// own (built without generalization).
    pub gamma_factor: f64,
}

impl Default for FidelityOptions {
    fn default() -> Self {
        FidelityOptions {
            samples_per_segment: DEFAULT_SAMPLES_PER_SEGMENT,
            gamma_factor: DEFAULT_GAMMA,
        }
    }
}

/// The fidelity figures of one level.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LevelFidelity {
    pub level: u32,
    /// The level's tolerance ε_k.
    pub epsilon: f64,
    pub triangles: u64,
    pub real_constraints: u64,
    pub generalized_constraints: u64,
    /// max |surface − line| over the samples inside the hull (0 when there are none).
    pub max_deviation: f64,
    /// Root mean square of surface − line over the same samples.
    pub rms_deviation: f64,
    /// Samples with a surface height (inside the hull).
    pub samples: u64,
    /// Samples outside the level's hull (no surface height).
    pub outside_samples: u64,
    /// The share (0..=1) of the lines' length within γ of a constraint edge of the level.
    pub covered_share: f64,
    /// The γ used for `covered_share`, in x/y units.
    pub gamma: f64,
    /// The lines measured, and those skipped (a 2D vertex with no pyramid point under it,
    /// a non-finite coordinate, fewer than two vertices).
    pub lines: u64,
    pub skipped_lines: u64,
    /// The total length of the lines measured, in x/y units.
    pub length: f64,
    /// Falling lines at this level (see the module documentation) and the uphill steps of
    /// the level's surface along them larger than ε_k / 10.
    pub falling_lines: u64,
    pub uphill_steps: u64,
    /// Lines that fall overall but have uphill steps of their own at this level's
    /// threshold: left out of `uphill_steps`.
    pub rough_lines: u64,
}

/// A sample along a line: its position, the line's height there, and the length of line it
/// stands for (0 for the vertices).
#[derive(Clone, Copy, Debug)]
struct Sample {
    x: f64,
    y: f64,
    z: f64,
    w: f64,
}

/// A line ready to measure: its samples in order, and whether it falls.
struct Sampled {
    samples: Vec<Sample>,
    falling: bool,
}

fn key(x: f64, y: f64) -> (u64, u64) {
    ((x + 0.0).to_bits(), (y + 0.0).to_bits())
}

/// The samples of `line`, or `None` if it cannot be measured.
fn sample_line(
    line: &Line,
    n: usize,
    point_z: &mut dyn FnMut(f64, f64) -> Option<f64>,
) -> Option<Sampled> {
    let m = line.vertices.len();
    if m < 2 {
        return None;
    }
    let mut vs = Vec::with_capacity(m);
    for v in &line.vertices {
        if !(v[0].is_finite() && v[1].is_finite()) || v[2].is_infinite() {
            return None;
        }
        let z = if v[2].is_nan() {
            point_z(v[0], v[1])?
        } else {
            v[2]
        };
        vs.push([v[0], v[1], z]);
    }
    let count = if line.closed && m > 2 { m } else { m - 1 };
    let mut samples = Vec::with_capacity(count * (n + 1) + 1);
    let vertex = |v: [f64; 3]| Sample {
        x: v[0],
        y: v[1],
        z: v[2],
        w: 0.0,
    };
    for s in 0..count {
        let (a, b) = (vs[s], vs[(s + 1) % m]);
        samples.push(vertex(a));
        let w = (b[0] - a[0]).hypot(b[1] - a[1]) / n as f64;
        for j in 0..n {
            let t = (j as f64 + 0.5) / n as f64;
            samples.push(Sample {
                x: a[0] + t * (b[0] - a[0]),
                y: a[1] + t * (b[1] - a[1]),
                z: a[2] + t * (b[2] - a[2]),
                w,
            });
        }
    }
    for &v in &vs[count..] {
        samples.push(vertex(v));
    }
    let falling = !(line.closed && m > 2) && vs[0][2] > vs[m - 1][2];
    Some(Sampled { samples, falling })
}

/// The uphill steps of `heights` (in order) with a total rise above `threshold`: maximal
/// non-decreasing runs.
pub fn uphill_steps(heights: impl IntoIterator<Item = f64>, threshold: f64) -> u64 {
    let mut it = heights.into_iter();
    let Some(first) = it.next() else {
        return 0;
    };
    let (mut start, mut prev, mut steps) = (first, first, 0);
    for h in it {
        if h < prev {
            if prev - start > threshold {
                steps += 1;
            }
            start = h;
        }
        prev = h;
    }
    if prev - start > threshold {
        steps += 1;
    }
    steps
}

/// Measures how closely every level of `p` follows `lines`. See the module documentation
/// for the definitions.
pub fn fidelity(p: &Pyramid, lines: &[Line], opts: &FidelityOptions) -> Vec<LevelFidelity> {
    let n = opts.samples_per_segment.max(MIN_SAMPLES_PER_SEGMENT);
    let mut positions: Option<HashMap<(u64, u64), f64>> = None;
    let mut point_z = |x: f64, y: f64| {
        positions
            .get_or_insert_with(|| p.points.iter().map(|q| (key(q.x, q.y), q.z)).collect())
            .get(&key(x, y))
            .copied()
    };
    let sampled: Vec<Sampled> = lines
        .iter()
        .filter_map(|l| sample_line(l, n, &mut point_z))
        .collect();
    let skipped_lines = (lines.len() - sampled.len()) as u64;
    let length: f64 = sampled
        .iter()
        .flat_map(|l| l.samples.iter().map(|s| s.w))
        .sum();
    let index = Index::new(p);
    let xy = |v: u32| {
        let q = p.points[v as usize];
        Point::new(q.x, q.y)
    };
    let mut out = Vec::with_capacity(p.levels.len());
    for (k, info) in p.levels.iter().enumerate() {
        let k = k as u32;
        let gamma = if info.gamma > 0.0 {
            info.gamma
        } else {
            opts.gamma_factor * typical_edge_length(p, k)
        };
        let edges: Vec<(Point, Point)> = p
            .edges
            .iter()
            .filter(|e| e.first_level <= k && k <= e.last_level)
            .map(|e| (xy(e.a), xy(e.b)))
            .collect();
        let grid = EdgeGrid::new(&edges, gamma);
        let threshold = info.epsilon / 10.0;
        let (mut max_dev, mut sum_sq, mut inside, mut outside) = (0.0f64, 0.0f64, 0u64, 0u64);
        let mut covered = 0.0;
        let (mut uphill, mut falling_lines, mut rough_lines) = (0u64, 0u64, 0u64);
        let mut surface = Vec::new();
        for line in &sampled {
            surface.clear();
            for s in &line.samples {
                match index.height(k, s.x, s.y, false) {
                    Some(h) => {
                        let d = h - s.z;
                        max_dev = max_dev.max(d.abs());
                        sum_sq += d * d;
                        inside += 1;
                        surface.push(h);
                    }
                    None => outside += 1,
                }
                if s.w > 0.0 && grid.within(&edges, Point::new(s.x, s.y)) {
                    covered += s.w;
                }
            }
            if line.falling {
                if uphill_steps(line.samples.iter().map(|s| s.z), threshold) == 0 {
                    falling_lines += 1;
                    uphill += uphill_steps(surface.iter().copied(), threshold);
                } else {
                    rough_lines += 1;
                }
            }
        }
        out.push(LevelFidelity {
            level: k,
            epsilon: info.epsilon,
            triangles: info.triangles,
            real_constraints: info.real_constraints,
            generalized_constraints: info.generalized_constraints,
            max_deviation: max_dev,
            rms_deviation: if inside > 0 {
                (sum_sq / inside as f64).sqrt()
            } else {
                0.0
            },
            samples: inside,
            outside_samples: outside,
            covered_share: if length > 0.0 {
                (covered / length).min(1.0)
            } else {
                0.0
            },
            gamma,
            lines: sampled.len() as u64,
            skipped_lines,
            length,
            falling_lines,
            uphill_steps: uphill,
            rough_lines,
        });
    }
    out
}

/// The typical edge length of level `k`: the side of an equilateral triangle of the level's
/// mean triangle area ([`crate::geom::typical_edge_length`] of its triangles).
pub fn typical_edge_length(p: &Pyramid, k: u32) -> f64 {
    geom::typical_edge_length(p.level_triangles(k).map(|t| {
        p.triangles[t as usize].v.map(|v| {
            let q = p.points[v as usize];
            Point::new(q.x, q.y)
        })
    }))
}

/// A [`CellGrid`] over segments, each entered in the cells its box grown by `reach` meets:
/// a point within `reach` of a segment finds it in the point's cell.
struct EdgeGrid {
    grid: CellGrid,
    reach: f64,
}

impl EdgeGrid {
    const MAX_SIDE: usize = 2048;

    fn new(segs: &[(Point, Point)], reach: f64) -> Self {
        let boxes: Vec<[f64; 4]> = segs
            .iter()
            .map(|(a, b)| {
                [
                    a.x.min(b.x) - reach,
                    a.y.min(b.y) - reach,
                    a.x.max(b.x) + reach,
                    a.y.max(b.y) + reach,
                ]
            })
            .collect();
        if segs.is_empty() {
            return EdgeGrid {
                grid: CellGrid::new(Layout::square(0.0, 0.0, 1.0, 1, 1), &[]),
                reach,
            };
        }
        let [min_x, min_y, max_x, max_y] = geom::bounds(boxes.iter().copied());
        let total: f64 = segs
            .iter()
            .map(|s| (s.1.x - s.0.x).hypot(s.1.y - s.0.y))
            .sum();
        let side = Self::MAX_SIDE as f64;
        let cell = (total / segs.len() as f64)
            .max(2.0 * reach)
            .max((max_x - min_x).max(max_y - min_y) / side)
            .max(f64::MIN_POSITIVE);
        let cols = (((max_x - min_x) / cell).floor() as usize + 1).min(Self::MAX_SIDE);
        let rows = (((max_y - min_y) / cell).floor() as usize + 1).min(Self::MAX_SIDE);
        EdgeGrid {
            grid: CellGrid::new(Layout::square(min_x, min_y, cell, cols, rows), &boxes),
            reach,
        }
    }

    /// Whether `q` lies within `reach` of one of `segs` (the segments the grid was made of).
    fn within(&self, segs: &[(Point, Point)], q: Point) -> bool {
        self.grid.at(q.x, q.y).iter().any(|&i| {
            let (a, b) = segs[i as usize];
            dist_to_segment(q, a, b) <= self.reach
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uphill_steps_are_maximal_non_decreasing_runs() {
        assert_eq!(uphill_steps([], 0.1), 0);
        assert_eq!(uphill_steps([5.0, 4.0, 3.0], 0.1), 0);
        // One hill of 0.3 made of two rises and a plateau.
        assert_eq!(uphill_steps([5.0, 5.1, 5.1, 5.3, 4.0], 0.2), 1);
        // Two hills of 0.15: neither exceeds 0.2.
        assert_eq!(uphill_steps([5.0, 5.15, 5.0, 5.15, 4.0], 0.2), 0);
        assert_eq!(uphill_steps([5.0, 5.15, 5.0, 5.15, 4.0], 0.1), 2);
        // A rise at the very end counts.
        assert_eq!(uphill_steps([5.0, 4.0, 4.5], 0.1), 1);
    }

    #[test]
    fn samples_cover_segments_and_vertices_once() {
        let line = Line {
            id: 1,
            vertices: vec![[0.0, 0.0, 3.0], [4.0, 0.0, 1.0], [4.0, 3.0, f64::NAN]],
            closed: false,
            place: None,
        };
        let s = sample_line(&line, 8, &mut |x, y| (x == 4.0 && y == 3.0).then_some(0.5)).unwrap();
        assert_eq!(s.samples.len(), 2 * 8 + 3);
        assert!(s.falling);
        let len: f64 = s.samples.iter().map(|q| q.w).sum();
        assert!((len - 7.0).abs() < 1e-12);
        assert_eq!(s.samples.last().unwrap().z, 0.5);
        // The first interior sample: t = 1/16 along the first segment.
        let q = s.samples[1];
        assert!((q.x - 0.25).abs() < 1e-12 && (q.z - (3.0 - 2.0 / 16.0)).abs() < 1e-12);
        // No point under the 2D vertex: skipped.
        assert!(sample_line(&line, 8, &mut |_, _| None).is_none());
        // A ring: every vertex once, never falling.
        let ring = Line {
            id: 2,
            vertices: vec![[0.0, 0.0, 3.0], [1.0, 0.0, 2.0], [0.0, 1.0, 1.0]],
            closed: true,
            place: None,
        };
        let s = sample_line(&ring, 8, &mut |_, _| None).unwrap();
        assert_eq!(s.samples.len(), 3 * 9);
        assert!(!s.falling);
    }
}
