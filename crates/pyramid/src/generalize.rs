//! Constraint generalization (paper §2.2): at a coarse level, a chain of breakline segments
//! whose inner vertices are not in the level is represented by an edge between two
//! vertices that are.
//!
//! # Terminology (the paper's, as read in DESIGN.md)
//! * U(v): the disc of radius `radius` around a vertex v of S_i;
//! * G_c': the segments of L not in the level (an end point missing);
//! * SG, the search graph: G_c' transformed —
//!   step 2a, a breakline vertex in U(s) of a level vertex s is replaced by s;
//!   step 2b, a segment passing through U(s) with neither end near a level vertex is routed
//!   through s;
//!   step 1, a line end a within the radius of another segment cd bridges the gap
//!   (edges a–c and/or a–d, by which of c, d lie in U(a));
//! * marked vertices: the vertices of SG in S_i.
//!
//! A depth-first search from each marked vertex p walks SG through unmarked vertices; on
//! reaching a marked q ≠ p, the path is accepted when every vertex strictly inside it lies
//! within `gamma` of the segment pq (property 3). pq is then a generalized constraint.
//!
//! # Limitations
//! Property 2's convex polygon of triangles is read as "pq must not cross a real
//! constraint", which the kernel tells when the edge is inserted.

use std::collections::{HashMap, HashSet};

use cdp_cdt::{Cdt, Location, Point, VertexId};

use crate::geom;
use crate::grid::{bounds, CellGrid, Layout};
use crate::model::Segment;

/// Generalization settings, as multiples of the level's typical edge length
/// h = sqrt(4 A / (√3 T)) (the side of an equilateral triangle of the level's mean area).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GeneralizeOptions {
    pub enabled: bool,
    /// The radius of U(·), in units of h.
    pub radius: f64,
    /// γ, in units of h.
    pub gamma: f64,
    /// The line tolerance (ours, beyond the paper), as a fraction of ε_i in (0, 1]: every
    /// level keeps the breakline vertices within `line_tolerance × ε_i` of its surface
    /// (the greedy insertion sees their errors divided by it), so that the level has
    /// vertices on the lines wherever its surface would stray from them, and its real and
    /// generalized constraints run between them. 1 treats them like every other point.
    pub line_tolerance: f64,
    /// The river tolerance (ours), as a fraction of ε_i: vertices of the lines that are
    /// rivers at level i — open, drawn downstream (first vertex higher than the last) and
    /// with no uphill step of their own above ε_i / 10 — are kept within
    /// `river_tolerance × ε_i` of the level's surface, so that the surface along them cannot
    /// climb by more than ε_i / 10 between two of them either way it bends. At or above
    /// `line_tolerance` there is no river rule.
    pub river_tolerance: f64,
}

impl Default for GeneralizeOptions {
    fn default() -> Self {
        GeneralizeOptions {
            enabled: true,
            radius: DEFAULT_RADIUS,
            gamma: DEFAULT_GAMMA,
            line_tolerance: DEFAULT_LINE_TOLERANCE,
            river_tolerance: DEFAULT_RIVER_TOLERANCE,
        }
    }
}

/// Defaults chosen from the sweeps in BENCHMARKS.md ("Generalization parameters", "Line
/// tolerance", `cdp-bench breaklines`). Radius 0.25 h and γ = 1 h: at the default line
/// tolerance the valley's figures do not move with them and jacksboro's are best for
/// γ ≤ 1 (γ = 2 h lets a generalized edge cut across a meander: max deviation 22 against
/// 17 at level 0). Line tolerance 0.5: the largest of those tried that halves both the RMS
/// and the max deviation along the lines at the two coarsest levels of both samples (with
/// the river rule). River tolerance 0.1: with it no uphill step larger than ε/10 can appear
/// at two river vertices in a row; jacksboro's level 0 keeps 1 of its 32 (measured at line
/// tolerance 0.4: 0.05 left none there but cost the valley's level 0 another 20 triangles,
/// 206 against 186).
pub const DEFAULT_RADIUS: f64 = 0.25;
pub const DEFAULT_GAMMA: f64 = 1.0;
pub const DEFAULT_LINE_TOLERANCE: f64 = 0.5;
pub const DEFAULT_RIVER_TOLERANCE: f64 = 0.1;

/// A generalized constraint found: its ends (level vertices), the breakline vertices of
/// the path strictly between them, and the lines the path follows.
#[derive(Clone, Debug, PartialEq)]
pub struct Candidate {
    pub p: u32,
    pub q: u32,
    pub path: Vec<u32>,
    pub line_ids: Vec<i64>,
}

/// The typical edge length of a mesh: the side of an equilateral triangle of its mean area
/// ([`crate::geom::typical_edge_length`] of its triangles).
pub fn typical_edge_length(cdt: &Cdt) -> f64 {
    geom::typical_edge_length(cdt.triangles().map(|(_, t)| t.map(|v| cdt.point(v))))
}

fn dist2(a: Point, b: Point) -> f64 {
    (a.x - b.x).powi(2) + (a.y - b.y).powi(2)
}

/// The distance from `p` to the segment `ab`.
pub fn dist_to_segment(p: Point, a: Point, b: Point) -> f64 {
    let (dx, dy) = (b.x - a.x, b.y - a.y);
    let len2 = dx * dx + dy * dy;
    let t = if len2 > 0.0 {
        (((p.x - a.x) * dx + (p.y - a.y) * dy) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    dist2(p, Point::new(a.x + t * dx, a.y + t * dy)).sqrt()
}

/// Mesh vertices within `r` of `p`, nearest first.
fn near_vertices(cdt: &Cdt, p: Point, r: f64, out: &mut Vec<u32>) {
    out.clear();
    let start = match cdt.locate(p, None) {
        Location::InTriangle(t) => t,
        Location::OnEdge(e) => e.triangle(),
        Location::OnVertex(v) => match cdt.triangle_of_vertex(v) {
            Some(t) => t,
            None => return,
        },
        Location::Outside(e) => e.triangle(),
        Location::NoTriangle => return,
    };
    let mut seen = HashSet::new();
    let mut stack = vec![start];
    seen.insert(start);
    while let Some(t) = stack.pop() {
        let tri = cdt.triangle(t);
        let pts = tri.map(|v| cdt.point(v));
        let (min_x, max_x) = (
            pts[0].x.min(pts[1].x).min(pts[2].x),
            pts[0].x.max(pts[1].x).max(pts[2].x),
        );
        let (min_y, max_y) = (
            pts[0].y.min(pts[1].y).min(pts[2].y),
            pts[0].y.max(pts[1].y).max(pts[2].y),
        );
        let outside = p.x + r < min_x || p.x - r > max_x || p.y + r < min_y || p.y - r > max_y;
        if outside && t != start {
            continue;
        }
        for (k, v) in tri.iter().enumerate() {
            if dist2(pts[k], p) <= r * r && !out.contains(&v.0) {
                out.push(v.0);
            }
            if let Some(n) = cdt.neighbor(t, k) {
                if seen.insert(n) {
                    stack.push(n);
                }
            }
        }
    }
    out.sort_by(|&a, &b| {
        dist2(cdt.point(VertexId(a)), p).total_cmp(&dist2(cdt.point(VertexId(b)), p))
    });
}

/// Finds the generalized constraints of a level.
///
/// `in_level(v)` says whether point v is a vertex of the level; `segments` is L.
pub fn find(
    cdt: &Cdt,
    segments: &[Segment],
    in_level: &dyn Fn(u32) -> bool,
    radius: f64,
    gamma: f64,
) -> Vec<Candidate> {
    let pt = |v: u32| cdt.point(VertexId(v));
    // G_c': the segments not in the level.
    let open: Vec<Segment> = segments
        .iter()
        .copied()
        .filter(|s| !(in_level(s.a) && in_level(s.b)))
        .collect();
    if open.is_empty() {
        return Vec::new();
    }
    // Step 2a: representatives.
    let mut rep: HashMap<u32, u32> = HashMap::new();
    let mut near = Vec::new();
    for s in &open {
        for v in [s.a, s.b] {
            if rep.contains_key(&v) {
                continue;
            }
            let r = if in_level(v) {
                v
            } else {
                near_vertices(cdt, pt(v), radius, &mut near);
                near.first().copied().unwrap_or(v)
            };
            rep.insert(v, r);
        }
    }
    let marked = |v: u32| in_level(v);
    // The edges of SG, with the line each stands for.
    let mut adj: HashMap<u32, Vec<(u32, i64)>> = HashMap::new();
    let mut add = |a: u32, b: u32, line: i64| {
        if a != b {
            adj.entry(a).or_default().push((b, line));
            adj.entry(b).or_default().push((a, line));
        }
    };
    let mut degree: HashMap<u32, u32> = HashMap::new();
    for s in segments {
        *degree.entry(s.a).or_default() += 1;
        *degree.entry(s.b).or_default() += 1;
    }
    for s in &open {
        let (ra, rb) = (rep[&s.a], rep[&s.b]);
        if !marked(ra) && !marked(rb) {
            // Step 2b: route through a level vertex the segment passes near.
            let (a, b) = (pt(s.a), pt(s.b));
            let mid = Point::new((a.x + b.x) / 2.0, (a.y + b.y) / 2.0);
            let reach = radius + dist2(a, b).sqrt() / 2.0;
            near_vertices(cdt, mid, reach, &mut near);
            if let Some(&v) = near
                .iter()
                .find(|&&v| dist_to_segment(pt(v), a, b) <= radius)
            {
                add(ra, v, s.line_id);
                add(v, rb, s.line_id);
                continue;
            }
        }
        add(ra, rb, s.line_id);
    }
    // Step 1: bridge small gaps from line ends to nearby segments of other lines.
    let ends: Vec<u32> = degree
        .iter()
        .filter(|(&v, &d)| d == 1 && !in_level(v) && rep.get(&v) == Some(&v))
        .map(|(&v, _)| v)
        .collect();
    if !ends.is_empty() {
        let grid = Grid::new(&open, cdt);
        for a in ends {
            let pa = pt(a);
            for si in grid.near(pa, radius) {
                let s = open[si as usize];
                if s.a == a || s.b == a || dist_to_segment(pa, pt(s.a), pt(s.b)) > radius {
                    continue;
                }
                let (c_in, d_in) = (
                    dist2(pt(s.a), pa) <= radius * radius,
                    dist2(pt(s.b), pa) <= radius * radius,
                );
                let (rc, rd) = (rep[&s.a], rep[&s.b]);
                match (c_in, d_in) {
                    (true, false) => add(a, rc, s.line_id),
                    (false, true) => add(a, rd, s.line_id),
                    _ => {
                        add(a, rc, s.line_id);
                        add(a, rd, s.line_id);
                    }
                }
            }
        }
    }
    for list in adj.values_mut() {
        list.sort_unstable();
        list.dedup();
    }
    // Depth-first search from each marked vertex through unmarked ones.
    let mut found: HashMap<(u32, u32), Candidate> = HashMap::new();
    let mut starts: Vec<u32> = adj.keys().copied().filter(|&v| marked(v)).collect();
    starts.sort_unstable();
    for p in starts {
        let mut visited: HashSet<u32> = HashSet::new();
        visited.insert(p);
        // (vertex, next neighbour index); the path is the stack's vertices.
        let mut stack: Vec<(u32, usize)> = vec![(p, 0)];
        let mut lines: Vec<i64> = Vec::new();
        while let Some(&mut (v, ref mut i)) = stack.last_mut() {
            let nbrs = &adj[&v];
            if *i >= nbrs.len() {
                stack.pop();
                lines.pop();
                continue;
            }
            let (w, line) = nbrs[*i];
            *i += 1;
            if w == p || !visited.insert(w) && !marked(w) {
                continue;
            }
            if marked(w) {
                let path: Vec<u32> = stack[1..].iter().map(|&(u, _)| u).collect();
                let (pp, pq) = (pt(p), pt(w));
                if path
                    .iter()
                    .all(|&c| dist_to_segment(pt(c), pp, pq) <= gamma)
                {
                    let key = (p.min(w), p.max(w));
                    let mut ls = lines.clone();
                    ls.push(line);
                    ls.sort_unstable();
                    ls.dedup();
                    let cand = if p < w {
                        Candidate {
                            p,
                            q: w,
                            path,
                            line_ids: ls,
                        }
                    } else {
                        let mut path = path;
                        path.reverse();
                        Candidate {
                            p: w,
                            q: p,
                            path,
                            line_ids: ls,
                        }
                    };
                    let better = found
                        .get(&key)
                        .is_none_or(|c| c.path.len() < cand.path.len());
                    if better {
                        found.insert(key, cand);
                    }
                }
                continue;
            }
            stack.push((w, 0));
            lines.push(line);
        }
    }
    let mut out: Vec<Candidate> = found.into_values().collect();
    // Longer paths first: they represent more of the breaklines.
    out.sort_by(|a, b| {
        b.path
            .len()
            .cmp(&a.path.len())
            .then((a.p, a.q).cmp(&(b.p, b.q)))
    });
    out
}

/// The segments' bounding boxes in a [`CellGrid`] of square cells about a mean segment
/// long, for the gap-bridging step.
struct Grid {
    grid: CellGrid,
}

impl Grid {
    fn new(segs: &[Segment], cdt: &Cdt) -> Self {
        let pt = |v: u32| cdt.point(VertexId(v));
        let boxes: Vec<[f64; 4]> = segs
            .iter()
            .map(|s| {
                let (a, b) = (pt(s.a), pt(s.b));
                [a.x.min(b.x), a.y.min(b.y), a.x.max(b.x), a.y.max(b.y)]
            })
            .collect();
        let [min_x, min_y, max_x, max_y] = bounds(&boxes);
        let total: f64 = segs.iter().map(|s| dist2(pt(s.a), pt(s.b)).sqrt()).sum();
        let cell = (total / segs.len().max(1) as f64)
            .max((max_x - min_x).max(max_y - min_y) / 1024.0)
            .max(1e-300);
        let cols = (((max_x - min_x) / cell).ceil() as usize + 1).min(1024);
        let rows = (((max_y - min_y) / cell).ceil() as usize + 1).min(1024);
        let cell = ((max_x - min_x) / (cols as f64 - 0.5).max(1.0))
            .max((max_y - min_y) / (rows as f64 - 0.5).max(1.0))
            .max(cell);
        let layout = Layout::square(min_x, min_y, cell, cols, rows);
        Grid {
            grid: CellGrid::new(layout, &boxes),
        }
    }

    /// The segments whose boxes meet the cells of the square of half-side `r` around `p`,
    /// sorted, once each.
    fn near(&self, p: Point, r: f64) -> Vec<u32> {
        let mut out: Vec<u32> = self
            .grid
            .in_box([p.x - r, p.y - r, p.x + r, p.y + r])
            .collect();
        out.sort_unstable();
        out.dedup();
        out
    }
}
