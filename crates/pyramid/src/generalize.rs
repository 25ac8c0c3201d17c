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
//! [`SearchGraph`] is SG, with the steps as its methods (`SearchGraph::step_2a`,
//! `SearchGraph::step_2b`, `SearchGraph::step_1`, run in that order), the search
//! (`SearchGraph::dfs`) and property 3 (`SearchGraph::within_gamma`); [`find`] builds
//! and searches it.
//!
//! # Limitations
//! Property 2's convex polygon of triangles is read as "pq must not cross a real
//! constraint", which the kernel tells when the edge is inserted.

use std::collections::{HashMap, HashSet};

use cdp_cdt::{Cdt, Location, Point, TriangleId, VertexId};

use crate::geom;
use crate::grid::{CellGrid, Layout};
use crate::model::Segment;

/// Generalization settings, as multiples of the level's typical edge length
/// h = sqrt(4 A / (√3 T)) (the side of an equilateral triangle of the level's mean area).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GeneralizeOptions {
    pub enabled: bool,
    /// The radius of U(·), in units of h.
    pub radius: f64,
    /// γ, in units of h.
    pub gamma: f64,
}

impl Default for GeneralizeOptions {
    fn default() -> Self {
        GeneralizeOptions {
            enabled: true,
            radius: DEFAULT_RADIUS,
            gamma: DEFAULT_GAMMA,
        }
    }
}

/// Defaults chosen from the sweeps in BENCHMARKS.md ("Generalization parameters",
/// `cdp-bench breaklines`). Radius 0.25 h and γ = 1 h: at the default line tolerance the
/// valley's figures do not move with them and jacksboro's are best for γ ≤ 1 (γ = 2 h lets
/// a generalized edge cut across a meander: max deviation 22 against 17 at level 0).
pub const DEFAULT_RADIUS: f64 = 0.25;
pub const DEFAULT_GAMMA: f64 = 1.0;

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

/// Mesh vertices within `r` of `p`, nearest first. The walk that finds `p` starts from
/// `hint` (the triangle the previous call started from: the segments of G_c' come line by
/// line, so the last one is near; a walk from anywhere else crosses the mesh) and leaves
/// its own start there.
fn near_vertices(cdt: &Cdt, p: Point, r: f64, hint: &mut Option<TriangleId>, out: &mut Vec<u32>) {
    out.clear();
    let start = match cdt.locate(p, *hint) {
        Location::InTriangle(t) => t,
        Location::OnEdge(e) => e.triangle(),
        Location::OnVertex(v) => match cdt.triangle_of_vertex(v) {
            Some(t) => t,
            None => return,
        },
        Location::Outside(e) => e.triangle(),
        Location::NoTriangle => return,
    };
    *hint = Some(start);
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
    // Ties by id, so that the order does not depend on where the walk started.
    out.sort_by(|&a, &b| {
        dist2(cdt.point(VertexId(a)), p)
            .total_cmp(&dist2(cdt.point(VertexId(b)), p))
            .then(a.cmp(&b))
    });
}

/// Finds the generalized constraints of a level: builds its search graph SG and searches
/// it ([`SearchGraph::new`], [`SearchGraph::generalized_constraints`]).
///
/// `in_level(v)` says whether point v is a vertex of the level; `segments` is L.
pub fn find(
    cdt: &Cdt,
    segments: &[Segment],
    in_level: &dyn Fn(u32) -> bool,
    radius: f64,
    gamma: f64,
) -> Vec<Candidate> {
    SearchGraph::new(cdt, segments, in_level, radius).generalized_constraints(gamma)
}

/// The search graph SG of §2.2 for one level: G_c' (the segments of L not in the level)
/// transformed by step 2a (`step_2a`), step 2b (`step_2b`) and step 1 (`step_1`). Its
/// vertices in the level (S_i) are the marked ones; the depth-first search (`dfs`) from
/// each of them finds the paths that γ (`within_gamma`) lets an edge pq stand for.
pub struct SearchGraph<'a> {
    cdt: &'a Cdt,
    /// L, all the segments.
    segments: &'a [Segment],
    /// Whether a point is a vertex of the level (S_i): the marked vertices.
    in_level: &'a dyn Fn(u32) -> bool,
    /// The radius of U(·).
    radius: f64,
    /// G_c': the segments not in the level (an end missing).
    open: Vec<Segment>,
    /// Step 2a: the vertex of SG that each end of a segment of G_c' became.
    rep: HashMap<u32, u32>,
    /// The edges of SG, both ways, with the line each stands for.
    adj: HashMap<u32, Vec<(u32, i64)>>,
}

impl<'a> SearchGraph<'a> {
    /// SG for the level `in_level` of `cdt`, with U(·) of radius `radius`.
    pub fn new(
        cdt: &'a Cdt,
        segments: &'a [Segment],
        in_level: &'a dyn Fn(u32) -> bool,
        radius: f64,
    ) -> Self {
        // G_c': the segments not in the level.
        let open: Vec<Segment> = segments
            .iter()
            .copied()
            .filter(|s| !(in_level(s.a) && in_level(s.b)))
            .collect();
        let mut sg = SearchGraph {
            cdt,
            segments,
            in_level,
            radius,
            open,
            rep: HashMap::new(),
            adj: HashMap::new(),
        };
        if sg.open.is_empty() {
            return sg;
        }
        sg.step_2a();
        sg.step_2b();
        sg.step_1();
        for list in sg.adj.values_mut() {
            list.sort_unstable();
            list.dedup();
        }
        sg
    }

    fn pt(&self, v: u32) -> Point {
        self.cdt.point(VertexId(v))
    }

    /// Whether `v` is a marked vertex of SG: a vertex of the level.
    pub fn is_marked(&self, v: u32) -> bool {
        (self.in_level)(v)
    }

    /// Adds the edge ab of SG (none from a vertex to itself).
    fn add(&mut self, a: u32, b: u32, line: i64) {
        if a != b {
            self.adj.entry(a).or_default().push((b, line));
            self.adj.entry(b).or_default().push((a, line));
        }
    }

    /// Step 2a: each vertex a of G_c' in U(s) of a level vertex s is replaced by s (the
    /// nearest such s); level vertices and vertices far from every level vertex stay.
    fn step_2a(&mut self) {
        let (mut near, mut hint) = (Vec::new(), None);
        for i in 0..self.open.len() {
            let s = self.open[i];
            for v in [s.a, s.b] {
                if self.rep.contains_key(&v) {
                    continue;
                }
                let r = if self.is_marked(v) {
                    v
                } else {
                    near_vertices(self.cdt, self.pt(v), self.radius, &mut hint, &mut near);
                    near.first().copied().unwrap_or(v)
                };
                self.rep.insert(v, r);
            }
        }
    }

    /// Step 2b: each edge ab of G_c' with neither end replaced in step 2a that passes
    /// through U(s) of a level vertex s becomes the edges as and sb; every other edge of
    /// G_c' enters SG between the vertices its ends became.
    fn step_2b(&mut self) {
        let (mut near, mut hint) = (Vec::new(), None);
        for i in 0..self.open.len() {
            let s = self.open[i];
            let (ra, rb) = (self.rep[&s.a], self.rep[&s.b]);
            if !self.is_marked(ra) && !self.is_marked(rb) {
                // Route through a level vertex the segment passes near.
                let (a, b) = (self.pt(s.a), self.pt(s.b));
                let mid = Point::new((a.x + b.x) / 2.0, (a.y + b.y) / 2.0);
                let reach = self.radius + dist2(a, b).sqrt() / 2.0;
                near_vertices(self.cdt, mid, reach, &mut hint, &mut near);
                if let Some(&v) = near
                    .iter()
                    .find(|&&v| dist_to_segment(self.pt(v), a, b) <= self.radius)
                {
                    self.add(ra, v, s.line_id);
                    self.add(v, rb, s.line_id);
                    continue;
                }
            }
            self.add(ra, rb, s.line_id);
        }
    }

    /// Step 1: a line end a (not in the level, not replaced in step 2a) within the radius
    /// of a segment cd of G_c' bridges the gap: the edge ac if only c lies in U(a), ad if
    /// only d does, else both.
    fn step_1(&mut self) {
        let mut degree: HashMap<u32, u32> = HashMap::new();
        for s in self.segments {
            *degree.entry(s.a).or_default() += 1;
            *degree.entry(s.b).or_default() += 1;
        }
        let ends: Vec<u32> = degree
            .iter()
            .filter(|(&v, &d)| d == 1 && !self.is_marked(v) && self.rep.get(&v) == Some(&v))
            .map(|(&v, _)| v)
            .collect();
        if ends.is_empty() {
            return;
        }
        let radius = self.radius;
        let grid = Grid::new(&self.open, self.cdt);
        for a in ends {
            let pa = self.pt(a);
            for si in grid.near(pa, radius) {
                let s = self.open[si as usize];
                if s.a == a || s.b == a || dist_to_segment(pa, self.pt(s.a), self.pt(s.b)) > radius
                {
                    continue;
                }
                let (c_in, d_in) = (
                    dist2(self.pt(s.a), pa) <= radius * radius,
                    dist2(self.pt(s.b), pa) <= radius * radius,
                );
                let (rc, rd) = (self.rep[&s.a], self.rep[&s.b]);
                match (c_in, d_in) {
                    (true, false) => self.add(a, rc, s.line_id),
                    (false, true) => self.add(a, rd, s.line_id),
                    _ => {
                        self.add(a, rc, s.line_id);
                        self.add(a, rd, s.line_id);
                    }
                }
            }
        }
    }

    /// Property 3 with γ = `gamma`: every vertex strictly inside the path lies within γ of
    /// the segment pq.
    fn within_gamma(&self, p: u32, q: u32, path: &[u32], gamma: f64) -> bool {
        let (pp, pq) = (self.pt(p), self.pt(q));
        path.iter()
            .all(|&c| dist_to_segment(self.pt(c), pp, pq) <= gamma)
    }

    /// The generalized constraints SG holds: a depth-first search (`dfs`) from each
    /// marked vertex in increasing order; for each pair of ends the longest path found
    /// first. Longer paths first (they represent more of the breaklines), then by ends.
    pub fn generalized_constraints(&self, gamma: f64) -> Vec<Candidate> {
        let mut found: HashMap<(u32, u32), Candidate> = HashMap::new();
        let mut starts: Vec<u32> = self
            .adj
            .keys()
            .copied()
            .filter(|&v| self.is_marked(v))
            .collect();
        starts.sort_unstable();
        for p in starts {
            self.dfs(p, gamma, &mut found);
        }
        let mut out: Vec<Candidate> = found.into_values().collect();
        out.sort_by(|a, b| {
            b.path
                .len()
                .cmp(&a.path.len())
                .then((a.p, a.q).cmp(&(b.p, b.q)))
        });
        out
    }

    /// The depth-first search from the marked vertex p through unmarked vertices: on
    /// reaching a marked q ≠ p by a path within γ (`within_gamma`) of pq, pq is a
    /// candidate; `found` keeps, for each pair of ends, the longest path.
    fn dfs(&self, p: u32, gamma: f64, found: &mut HashMap<(u32, u32), Candidate>) {
        let mut visited: HashSet<u32> = HashSet::new();
        visited.insert(p);
        // (vertex, next neighbour index); the path is the stack's vertices.
        let mut stack: Vec<(u32, usize)> = vec![(p, 0)];
        let mut lines: Vec<i64> = Vec::new();
        while let Some(&mut (v, ref mut i)) = stack.last_mut() {
            let nbrs = &self.adj[&v];
            if *i >= nbrs.len() {
                stack.pop();
                lines.pop();
                continue;
            }
            let (w, line) = nbrs[*i];
            *i += 1;
            if w == p || !visited.insert(w) && !self.is_marked(w) {
                continue;
            }
            if self.is_marked(w) {
                let path: Vec<u32> = stack[1..].iter().map(|&(u, _)| u).collect();
                if self.within_gamma(p, w, &path, gamma) {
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
        let [min_x, min_y, max_x, max_y] = geom::bounds(boxes.iter().copied());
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
