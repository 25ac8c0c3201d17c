//! The outline of a coarse level (issue 13): the footprint's rings generalized like any
//! breakline (paper §2.2), with few vertices where the level is coarse.
//!
//! # The rule
//! The ring of level i is the footprint ring through those of its vertices that are
//! vertices of S_i, in the ring's order; a ring with none is not in the level (only a hole
//! can be left out: the level then covers it). Each edge of a level's ring stands for the
//! chain of ring vertices between its ends (none: a segment of the ring, a real
//! constraint; else a generalized constraint whose path is the chain). The builder keeps
//! every edge so that
//! * the chain lies in the closed left half-plane of the edge, no other ring (nor another
//!   edge of a level's ring) meets the edge, and no other ring lies in the pocket between
//!   the edge and its chain: so the level's rings contain the footprint (every data point
//!   stays in the surface of every level, and E ≤ ε_i holds over all of them), the extra
//!   area being no-data area ([`crate::footprint::area`] measures it per level);
//! * every vertex of the chain lies within the tolerance of the edge: γ of the level
//!   (§2.2, property 3), as for a breakline's generalized constraints;
//!
//! and a hole is left out of a level only while it holds no other ring and its vertices
//! lie within the tolerance of its bounding box's centre. A vertex of two rings (rings
//! touching at a cell centre) or of a replace area's ring is in every level's ring. The
//! finest level's rings are the footprint's, every vertex in.
//!
//! An edge is split (Douglas–Peucker: at the chain vertex farthest from it) until it
//! keeps these; a ring vertex that the refinement makes a vertex of the level joins its
//! ring the same way. [`Outline`] holds the state; the builder turns its changes into
//! vertices and constraints of the mesh.
//!
//! # Complexity
//! A test of an edge is linear in its chain and in the ring edges, level edges and ring
//! boxes near it: the fine ring edges are found in a uniform grid, the level's edges and
//! the rings' boxes in R*-trees (`rstar`; the level's edges inserted and removed as they
//! change). A ring of n vertices is generalized in about O(n log n) tests.

use std::collections::HashMap;

use cdp_cdt::predicates::{orient, Orientation};
use cdp_cdt::Point;
use rstar::primitives::{GeomWithData, Rectangle};
use rstar::{RTree, AABB};

use crate::generalize::dist_to_segment;
use crate::geom::segments_cross;
use crate::model::Ring;

/// The box of a level's ring edge, with its key (ring, first end).
type EdgeBox = GeomWithData<Rectangle<[f64; 2]>, (usize, usize)>;

/// An edge of a level's ring that stands for a chain of ring vertices (a generalized
/// constraint of the ring's line).
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct OutlineEdge {
    pub(crate) line_id: i64,
    pub(crate) a: u32,
    pub(crate) b: u32,
    pub(crate) path: Vec<u32>,
}

/// One footprint ring and which of its vertices are in the level's ring.
struct Loop {
    line_id: i64,
    points: Vec<u32>,
    xy: Vec<Point>,
    on: Vec<bool>,
    /// In every level's ring (a vertex of two rings, or of a replace area).
    fixed: Vec<bool>,
    /// A hole that may be left out of a level (no other ring inside, no fixed vertex).
    may_vanish: bool,
    present: bool,
    bbox: [f64; 4],
}

impl Loop {
    fn n(&self) -> usize {
        self.points.len()
    }

    /// The next vertex in the level's ring after `i`.
    fn next_on(&self, i: usize) -> usize {
        let mut j = (i + 1) % self.n();
        while !self.on[j] {
            j = (j + 1) % self.n();
        }
        j
    }

    fn prev_on(&self, i: usize) -> usize {
        let mut j = (i + self.n() - 1) % self.n();
        while !self.on[j] {
            j = (j + self.n() - 1) % self.n();
        }
        j
    }

    /// The indices strictly between `i` and `j` along the ring.
    fn chain(&self, i: usize, j: usize) -> impl Iterator<Item = usize> + '_ {
        let n = self.n();
        let len = (j + n - i) % n;
        let len = if len == 0 { n } else { len };
        (1..len).map(move |k| (i + k) % n)
    }
}

/// The level's rings as they change from level to level (see the module docs).
pub(crate) struct Outline {
    loops: Vec<Loop>,
    /// Ring vertex (not fixed) -> (ring, index).
    at: HashMap<u32, (usize, usize)>,
    /// The fine edges (ring, index of the first end) by grid cell.
    grid: EdgeGrid,
    /// The level's ring edges that stand for a chain: (ring, first end) -> second end.
    coarse: HashMap<(usize, usize), usize>,
    /// The boxes of the edges of `coarse`, with their keys.
    coarse_boxes: RTree<EdgeBox>,
    /// The rings' boxes, with their indices.
    ring_boxes: RTree<GeomWithData<Rectangle<[f64; 2]>, usize>>,
    tolerance: f64,
    /// Edges taken out and put in since the last [`Outline::take_changes`].
    log: Vec<(bool, usize, usize, usize)>,
    /// Vertices that joined since the last [`Outline::take_changes`].
    joined: Vec<u32>,
}

impl Outline {
    /// The outline of the footprint `rings` (point ids, positions `xy`), no ring in any
    /// level yet; `fixed` are points in every level (a replace area's ring vertices).
    pub(crate) fn new(rings: &[Ring], xy: &dyn Fn(u32) -> Point, fixed: &[u32]) -> Self {
        let mut count: HashMap<u32, u32> = HashMap::new();
        for &v in rings.iter().flat_map(|r| &r.points).chain(fixed) {
            *count.entry(v).or_default() += 1;
        }
        let mut loops: Vec<Loop> = rings
            .iter()
            .map(|r| {
                let xy: Vec<Point> = r.points.iter().map(|&v| xy(v)).collect();
                let fixed: Vec<bool> = r.points.iter().map(|v| count[v] > 1).collect();
                let area = signed_area(&xy);
                Loop {
                    line_id: r.line_id,
                    on: fixed.clone(),
                    may_vanish: area < 0.0 && !fixed.iter().any(|&f| f),
                    fixed,
                    bbox: bounds(&xy),
                    points: r.points.clone(),
                    xy,
                    present: false,
                }
            })
            .collect();
        let ring_boxes = RTree::bulk_load(
            loops
                .iter()
                .enumerate()
                .map(|(r, l)| GeomWithData::new(rectangle(l.bbox), r))
                .collect(),
        );
        // A hole with another ring inside stays.
        for h in 0..loops.len() {
            if !loops[h].may_vanish {
                continue;
            }
            let holds = ring_boxes
                .locate_in_envelope(&envelope(loops[h].bbox))
                .any(|o| o.data != h && winding(&loops[h].xy, loops[o.data].xy[0]) != 0);
            loops[h].may_vanish = !holds;
        }
        let mut at = HashMap::new();
        for (r, l) in loops.iter().enumerate() {
            for (i, &v) in l.points.iter().enumerate() {
                if !l.fixed[i] {
                    at.insert(v, (r, i));
                }
            }
        }
        let grid = EdgeGrid::new(&loops);
        Outline {
            loops,
            at,
            grid,
            coarse: HashMap::new(),
            coarse_boxes: RTree::new(),
            ring_boxes,
            tolerance: f64::INFINITY,
            log: Vec::new(),
            joined: Vec::new(),
        }
    }

    /// The line ids of the rings.
    pub(crate) fn has_line(&self, id: i64) -> bool {
        self.loops.iter().any(|l| l.line_id == id)
    }

    /// The first level's rings at tolerance `tolerance` (every vertex in when `exact`).
    pub(crate) fn start(&mut self, tolerance: f64, exact: bool) {
        if exact {
            self.all_in();
            return;
        }
        self.set_tolerance(tolerance);
    }

    /// Every ring vertex in the level's ring (the finest level).
    pub(crate) fn all_in(&mut self) {
        let keys: Vec<(usize, usize)> = self.coarse.keys().copied().collect();
        for (r, i) in keys {
            self.take_out(r, i);
        }
        for l in &mut self.loops {
            l.present = true;
            for i in 0..l.points.len() {
                if !l.on[i] {
                    l.on[i] = true;
                    self.joined.push(l.points[i]);
                }
            }
        }
    }

    /// Makes every edge keep the tolerance `tolerance` and brings in the holes that stray
    /// beyond it.
    pub(crate) fn set_tolerance(&mut self, tolerance: f64) {
        self.tolerance = tolerance;
        for r in 0..self.loops.len() {
            let l = &self.loops[r];
            if l.present {
                continue;
            }
            if !l.may_vanish || hole_radius(l) > tolerance {
                self.bring_in(r);
            }
        }
        let mut keys: Vec<(usize, usize)> = self.coarse.keys().copied().collect();
        keys.sort_unstable();
        self.repair(keys);
    }

    /// Point `p` became a vertex of the level: it joins its ring (with the vertices that
    /// its ring's edges then need).
    pub(crate) fn vertex(&mut self, p: u32) {
        let Some(&(r, m)) = self.at.get(&p) else {
            return;
        };
        if !self.loops[r].present {
            self.bring_in(r);
        }
        if self.loops[r].on[m] {
            self.joined.retain(|&v| v != p);
            return;
        }
        let i = self.loops[r].prev_on(m);
        self.split(r, i, m);
        let j = self.loops[r].next_on(m);
        let mut todo = Vec::new();
        for (a, b) in [(i, m), (m, j)] {
            if self.coarse.get(&(r, a)) == Some(&b) {
                todo.push((r, a));
            }
        }
        self.repair(todo);
        self.joined.retain(|&v| v != p);
    }

    /// The changes since the last call: the vertices that joined the rings (to insert),
    /// the edges gone (their ends) and the edges come (standing for chains).
    pub(crate) fn take_changes(&mut self) -> (Vec<u32>, Vec<(u32, u32)>, Vec<OutlineEdge>) {
        let mut net: HashMap<(usize, usize, usize), i32> = HashMap::new();
        for &(add, r, i, j) in &self.log {
            *net.entry((r, i, j)).or_default() += if add { 1 } else { -1 };
        }
        self.log.clear();
        let mut keys: Vec<((usize, usize, usize), i32)> =
            net.into_iter().filter(|&(_, n)| n != 0).collect();
        keys.sort_unstable();
        let mut gone = Vec::new();
        let mut come = Vec::new();
        for ((r, i, j), n) in keys {
            let l = &self.loops[r];
            if n < 0 {
                gone.push((l.points[i], l.points[j]));
            } else {
                come.push(OutlineEdge {
                    line_id: l.line_id,
                    a: l.points[i],
                    b: l.points[j],
                    path: l.chain(i, j).map(|k| l.points[k]).collect(),
                });
            }
        }
        (std::mem::take(&mut self.joined), gone, come)
    }

    /// The level's rings (those in the level).
    pub(crate) fn rings(&self) -> Vec<Ring> {
        self.loops
            .iter()
            .filter(|l| l.present)
            .map(|l| Ring {
                line_id: l.line_id,
                points: (0..l.n())
                    .filter(|&i| l.on[i])
                    .map(|i| l.points[i])
                    .collect(),
            })
            .collect()
    }

    /// The footprint's rings, every vertex in.
    pub(crate) fn fine_rings(&self) -> Vec<Ring> {
        self.loops
            .iter()
            .map(|l| Ring {
                line_id: l.line_id,
                points: l.points.clone(),
            })
            .collect()
    }

    /// Ring `r` enters the level: its fixed vertices, its first vertex and the one farthest
    /// from it, then whatever its edges need.
    fn bring_in(&mut self, r: usize) {
        let l = &mut self.loops[r];
        l.present = true;
        let first = (0..l.n())
            .min_by(|&a, &b| {
                (l.xy[a].x, l.xy[a].y)
                    .partial_cmp(&(l.xy[b].x, l.xy[b].y))
                    .expect("finite")
            })
            .expect("a ring has vertices");
        let d2 =
            |k: usize| (l.xy[k].x - l.xy[first].x).powi(2) + (l.xy[k].y - l.xy[first].y).powi(2);
        let far = (0..l.n())
            .max_by(|&a, &b| d2(a).total_cmp(&d2(b)))
            .expect("a ring has vertices");
        for k in [first, far] {
            if !l.on[k] {
                l.on[k] = true;
                self.joined.push(l.points[k]);
            }
        }
        let n = l.n();
        let ons: Vec<usize> = (0..n).filter(|&i| l.on[i]).collect();
        let mut todo = Vec::new();
        for (k, &i) in ons.iter().enumerate() {
            let j = ons[(k + 1) % ons.len()];
            if (i + 1) % n != j {
                todo.push((r, i));
                self.put_in(r, i, j);
            }
        }
        self.repair(todo);
    }

    fn put_in(&mut self, r: usize, i: usize, j: usize) {
        if let Some(old) = self.coarse.insert((r, i), j) {
            self.coarse_boxes
                .remove(&self.edge_box(r, i, old))
                .expect("a level edge has its box");
        }
        self.coarse_boxes.insert(self.edge_box(r, i, j));
        self.log.push((true, r, i, j));
    }

    fn take_out(&mut self, r: usize, i: usize) {
        if let Some(j) = self.coarse.remove(&(r, i)) {
            self.coarse_boxes
                .remove(&self.edge_box(r, i, j))
                .expect("a level edge has its box");
            self.log.push((false, r, i, j));
        }
    }

    /// The box of the level edge of ring `r` from `i` to `j`, with its key.
    fn edge_box(&self, r: usize, i: usize, j: usize) -> EdgeBox {
        let l = &self.loops[r];
        GeomWithData::new(rectangle(bounds(&[l.xy[i], l.xy[j]])), (r, i))
    }

    /// Vertex `m`, on the chain of the edge from `i`, joins ring `r`.
    fn split(&mut self, r: usize, i: usize, m: usize) {
        let l = &mut self.loops[r];
        let j = l.next_on(i);
        l.on[m] = true;
        self.joined.push(l.points[m]);
        self.take_out(r, i);
        let n = self.loops[r].n();
        if (i + 1) % n != m {
            self.put_in(r, i, m);
        }
        if (m + 1) % n != j {
            self.put_in(r, m, j);
        }
    }

    /// Splits the edges `todo` (ring, first end) and their parts until each keeps the rule.
    fn repair(&mut self, mut todo: Vec<(usize, usize)>) {
        while let Some((r, i)) = todo.pop() {
            let Some(&j) = self.coarse.get(&(r, i)) else {
                continue;
            };
            if let Some(m) = self.fault(r, i, j) {
                self.split(r, i, m);
                for key in [(r, i), (r, m)] {
                    if self.coarse.contains_key(&key) {
                        todo.push(key);
                    }
                }
            }
        }
    }

    /// Where the edge of ring `r` from `i` to `j` must be split (the chain vertex farthest
    /// from it), or `None` when it keeps the rule.
    fn fault(&self, r: usize, i: usize, j: usize) -> Option<usize> {
        let l = &self.loops[r];
        let (u, w) = (l.xy[i], l.xy[j]);
        let mut far = None;
        let mut far_d = -1.0;
        let mut bad = false;
        let mut bb = bounds(&[u, w]);
        for k in l.chain(i, j) {
            let c = l.xy[k];
            let d = dist_to_segment(c, u, w);
            if d > far_d {
                far_d = d;
                far = Some(k);
            }
            bb = [
                bb[0].min(c.x),
                bb[1].min(c.y),
                bb[2].max(c.x),
                bb[3].max(c.y),
            ];
            bad |= match orient(u, w, c) {
                Orientation::Clockwise => true,
                Orientation::CounterClockwise => false,
                Orientation::Collinear => {
                    let along = (c.x - u.x) * (w.x - u.x) + (c.y - u.y) * (w.y - u.y);
                    let back = (c.x - w.x) * (u.x - w.x) + (c.y - w.y) * (u.y - w.y);
                    along <= 0.0 || back <= 0.0
                }
            };
        }
        let far = far?;
        if bad || far_d > self.tolerance {
            return Some(far);
        }
        // No other ring edge meets the edge.
        let n = l.n();
        let span = match (j + n - i) % n {
            0 => n,
            s => s,
        };
        let chain_edge = |r2: usize, k: usize| r2 == r && (k + n - i) % n < span;
        for (r2, k) in self.grid.near(bounds(&[u, w])) {
            if chain_edge(r2, k) {
                continue;
            }
            let o = &self.loops[r2];
            if segments_cross(u, w, o.xy[k], o.xy[(k + 1) % o.n()]) {
                return Some(far);
            }
        }
        // No other edge of a level's ring meets it.
        for e in self
            .coarse_boxes
            .locate_in_envelope_intersecting(&envelope(bounds(&[u, w])))
        {
            let (r2, a) = e.data;
            if (r2, a) == (r, i) {
                continue;
            }
            let b = self.coarse[&(r2, a)];
            let o = &self.loops[r2];
            if segments_cross(u, w, o.xy[a], o.xy[b]) {
                return Some(far);
            }
        }
        // No other ring lies in the pocket between the edge and its chain.
        let pocket: Vec<Point> = std::iter::once(i)
            .chain(l.chain(i, j))
            .chain([j])
            .map(|k| l.xy[k])
            .collect();
        // Nor does the ring itself, which could only enter it at an end of the edge.
        for k in [(i + n - 1) % n, (j + 1) % n] {
            if (k + n - i) % n > span && winding(&pocket, l.xy[k]) != 0 {
                return Some(far);
            }
        }
        for e in self.ring_boxes.locate_in_envelope(&envelope(bb)) {
            let (r2, o) = (e.data, &self.loops[e.data]);
            if r2 != r {
                let q = o.xy.iter().find(|&&q| q != u && q != w);
                if q.is_some_and(|&q| winding(&pocket, q) != 0) {
                    return Some(far);
                }
            }
        }
        None
    }
}

/// How far a hole's vertices lie from the centre of its bounding box.
fn hole_radius(l: &Loop) -> f64 {
    let c = Point::new((l.bbox[0] + l.bbox[2]) / 2.0, (l.bbox[1] + l.bbox[3]) / 2.0);
    l.xy.iter()
        .map(|q| ((q.x - c.x).powi(2) + (q.y - c.y).powi(2)).sqrt())
        .fold(0.0, f64::max)
}

fn signed_area(r: &[Point]) -> f64 {
    let xy: Vec<[f64; 2]> = r.iter().map(|q| [q.x, q.y]).collect();
    super::signed_area(&xy)
}

fn bounds(pts: &[Point]) -> [f64; 4] {
    pts.iter().fold(
        [
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        ],
        |b, q| [b[0].min(q.x), b[1].min(q.y), b[2].max(q.x), b[3].max(q.y)],
    )
}

/// Box `b` (`[min_x, min_y, max_x, max_y]`) as an R*-tree's rectangle and envelope (closed:
/// a box in another one may share its sides, boxes that touch intersect).
fn rectangle(b: [f64; 4]) -> Rectangle<[f64; 2]> {
    Rectangle::from_corners([b[0], b[1]], [b[2], b[3]])
}

fn envelope(b: [f64; 4]) -> AABB<[f64; 2]> {
    AABB::from_corners([b[0], b[1]], [b[2], b[3]])
}

/// The winding number of the closed polygon `poly` about `q`, 1 (or -1) also on its
/// boundary: a point on the pocket's boundary counts as in it.
fn winding(poly: &[Point], q: Point) -> i64 {
    let mut w = 0;
    for k in 0..poly.len() {
        let (a, b) = (poly[k], poly[(k + 1) % poly.len()]);
        let o = orient(a, b, q);
        if o == Orientation::Collinear
            && q.x >= a.x.min(b.x)
            && q.x <= a.x.max(b.x)
            && q.y >= a.y.min(b.y)
            && q.y <= a.y.max(b.y)
        {
            return 1;
        }
        if a.y <= q.y {
            if b.y > q.y && o == Orientation::CounterClockwise {
                w += 1;
            }
        } else if b.y <= q.y && o == Orientation::Clockwise {
            w -= 1;
        }
    }
    w
}

/// The rings' edges by the grid cells their boxes meet.
struct EdgeGrid {
    origin: [f64; 2],
    cell: f64,
    cols: usize,
    rows: usize,
    cells: Vec<Vec<(usize, usize)>>,
}

impl EdgeGrid {
    fn new(loops: &[Loop]) -> Self {
        let b = loops.iter().fold(
            [
                f64::INFINITY,
                f64::INFINITY,
                f64::NEG_INFINITY,
                f64::NEG_INFINITY,
            ],
            |b, l| {
                [
                    b[0].min(l.bbox[0]),
                    b[1].min(l.bbox[1]),
                    b[2].max(l.bbox[2]),
                    b[3].max(l.bbox[3]),
                ]
            },
        );
        let n: usize = loops.iter().map(Loop::n).sum::<usize>().max(1);
        let (w, h) = (
            (b[2] - b[0]).max(f64::MIN_POSITIVE),
            (b[3] - b[1]).max(f64::MIN_POSITIVE),
        );
        let cell = ((w * h / n as f64).sqrt() * 2.0).max(w.max(h) / 4096.0);
        let cols = ((w / cell) as usize + 1).min(4096);
        let rows = ((h / cell) as usize + 1).min(4096);
        let mut g = EdgeGrid {
            origin: [b[0], b[1]],
            cell,
            cols,
            rows,
            cells: vec![Vec::new(); cols * rows],
        };
        for (r, l) in loops.iter().enumerate() {
            for k in 0..l.n() {
                let eb = bounds(&[l.xy[k], l.xy[(k + 1) % l.n()]]);
                let (c0, r0, c1, r1) = g.span(eb);
                for row in r0..=r1 {
                    for col in c0..=c1 {
                        g.cells[row * cols + col].push((r, k));
                    }
                }
            }
        }
        g
    }

    fn span(&self, b: [f64; 4]) -> (usize, usize, usize, usize) {
        let at =
            |v: f64, o: f64, m: usize| (((v - o) / self.cell).floor().max(0.0) as usize).min(m - 1);
        (
            at(b[0], self.origin[0], self.cols),
            at(b[1], self.origin[1], self.rows),
            at(b[2], self.origin[0], self.cols),
            at(b[3], self.origin[1], self.rows),
        )
    }

    /// The edges whose cells meet box `b`, each once.
    fn near(&self, b: [f64; 4]) -> Vec<(usize, usize)> {
        let (c0, r0, c1, r1) = self.span(b);
        let mut out: Vec<(usize, usize)> = (r0..=r1)
            .flat_map(|row| (c0..=c1).map(move |col| row * self.cols + col))
            .flat_map(|c| self.cells[c].iter().copied())
            .collect();
        out.sort_unstable();
        out.dedup();
        out
    }
}
