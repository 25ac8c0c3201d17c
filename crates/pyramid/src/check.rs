//! The pyramid's self-check: every violation, with exact predicates for all topology.
//!
//! Per level k: the level's triangles rebuilt as a mesh pass the kernel's check (twins,
//! orientation, Euler, convex hull, locally Delaunay except across constraints, all
//! constraints present); the mesh's corners are the corners of the data's convex hull
//! (the level tiles the hull); its vertices are the points with `first_level <= k`
//! (so levels nest); E(CDT_k), recomputed by locating every data point afresh, is at most
//! ε_k, matches the stored figures, and does not grow from level to level. Across levels:
//! lifetimes are consistent, identical triangles are stored once, and each replaced
//! triangle is linked to exactly the triangles of the next level that overlap it.
//!
//! Vertical errors are floating-point quantities; they are compared with a relative
//! tolerance of 1e-9 (a point on a shared edge may be interpolated from either triangle).

use std::collections::{HashMap, HashSet};

use cdp_cdt::{Cdt, Point};

use crate::geom::{bbox, convex_hull, in_closed_triangle, interpolate, overlap, TriangleGrid};
use crate::model::{EdgeKind, Pyramid};

/// One violation found by [`check`].
#[derive(Clone, Debug, PartialEq)]
pub struct Violation {
    /// The level it concerns, if one.
    pub level: Option<u32>,
    pub message: String,
}

impl std::fmt::Display for Violation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.level {
            Some(k) => write!(f, "level {k}: {}", self.message),
            None => write!(f, "{}", self.message),
        }
    }
}

/// Report at most this many violations of one kind per level, then a count.
const PER_KIND: usize = 20;

struct Out {
    list: Vec<Violation>,
    counts: HashMap<(Option<u32>, &'static str), usize>,
}

impl Out {
    fn push(&mut self, level: Option<u32>, kind: &'static str, message: String) {
        let c = self.counts.entry((level, kind)).or_insert(0);
        *c += 1;
        if *c <= PER_KIND {
            self.list.push(Violation { level, message });
        }
    }
    fn finish(mut self) -> Vec<Violation> {
        let mut extra: Vec<_> = self
            .counts
            .iter()
            .filter(|(_, &c)| c > PER_KIND)
            .map(|(k, &c)| (*k, c))
            .collect();
        extra.sort_by_key(|((l, k), _)| (*l, *k));
        for ((level, kind), c) in extra {
            self.list.push(Violation {
                level,
                message: format!("{} more violations of kind '{kind}'", c - PER_KIND),
            });
        }
        self.list
    }
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * a.abs().max(b.abs()).max(1.0)
}

/// Checks everything a pyramid promises and returns every violation found (empty when
/// the pyramid is valid). Long lists are cut at 20 per kind and level, with a count.
pub fn check(p: &Pyramid) -> Vec<Violation> {
    let mut out = Out {
        list: Vec::new(),
        counts: HashMap::new(),
    };
    let m = p.levels.len() as u32;
    let n = p.points.len();
    if m == 0 {
        out.push(None, "levels", "the pyramid has no levels".into());
        return out.finish();
    }
    if p.point_first_level.len() != n {
        out.push(
            None,
            "points",
            format!(
                "{} points but {} first levels",
                n,
                p.point_first_level.len()
            ),
        );
        return out.finish();
    }
    let mut sound = true;
    for (i, t) in p.triangles.iter().enumerate() {
        if t.v.iter().any(|&v| v as usize >= n) {
            out.push(
                None,
                "triangle ids",
                format!("triangle {i} refers to a point beyond the {n} points"),
            );
            sound = false;
        }
        if t.first_level > t.last_level || t.last_level >= m {
            out.push(
                None,
                "lifetimes",
                format!(
                    "triangle {i} has the lifetime [{}, {}] outside [0, {}]",
                    t.first_level,
                    t.last_level,
                    m - 1
                ),
            );
            sound = false;
        }
    }
    for (i, e) in p.edges.iter().enumerate() {
        if e.a as usize >= n
            || e.b as usize >= n
            || e.first_level > e.last_level
            || e.last_level >= m
        {
            out.push(
                None,
                "edges",
                format!("constraint edge {i} refers to missing points or has a bad lifetime"),
            );
            sound = false;
        }
    }
    for l in &p.links {
        if l.parent as usize >= p.triangles.len() || l.child as usize >= p.triangles.len() {
            out.push(
                None,
                "links",
                format!(
                    "link {}->{} refers to a missing triangle",
                    l.parent, l.child
                ),
            );
            sound = false;
        }
    }
    if !sound {
        return out.finish();
    }
    let xy: Vec<Point> = p.points.iter().map(|q| Point::new(q.x, q.y)).collect();
    let z: Vec<f64> = p.points.iter().map(|q| q.z).collect();
    let hull: HashSet<u32> = convex_hull(&xy).into_iter().collect();

    // Identical triangles are stored once.
    let mut by_shape: HashMap<[u32; 3], Vec<usize>> = HashMap::new();
    for (i, t) in p.triangles.iter().enumerate() {
        let k = (0..3).min_by_key(|&j| t.v[j]).unwrap();
        by_shape
            .entry([t.v[k], t.v[(k + 1) % 3], t.v[(k + 2) % 3]])
            .or_default()
            .push(i);
    }
    for (shape, ids) in &by_shape {
        for a in 0..ids.len() {
            for b in a + 1..ids.len() {
                let (s, t) = (&p.triangles[ids[a]], &p.triangles[ids[b]]);
                if s.first_level <= t.last_level + 1 && t.first_level <= s.last_level + 1 {
                    out.push(None, "stored twice", format!("triangle {shape:?} is stored twice ({} and {}) for adjacent or overlapping lifetimes", ids[a], ids[b]));
                }
            }
        }
    }

    let segments: HashSet<(u32, u32)> = p
        .segments
        .iter()
        .map(|s| (s.a.min(s.b), s.a.max(s.b)))
        .collect();
    for (i, e) in p.edges.iter().enumerate() {
        if e.kind != EdgeKind::Real {
            continue;
        }
        if !segments.contains(&(e.a.min(e.b), e.a.max(e.b))) {
            out.push(
                None,
                "breaklines",
                format!(
                    "real constraint edge {i} ({}-{}) is not a breakline segment",
                    e.a, e.b
                ),
            );
        }
        let born = p.point_first_level[e.a as usize].max(p.point_first_level[e.b as usize]);
        if p.point_first_level[e.a as usize].is_none()
            || p.point_first_level[e.b as usize].is_none()
            || born != Some(e.first_level)
        {
            out.push(None, "breaklines", format!("real constraint edge {i} ({}-{}) starts at level {} but its ends are in from level {born:?}", e.a, e.b, e.first_level));
        }
    }
    // §2.2, property 3: a generalized edge's path stays within γ of it (γ of the level it
    // was found at).
    for (i, e) in p.edges.iter().enumerate() {
        if e.kind != EdgeKind::Generalized {
            continue;
        }
        let gamma = p.levels[e.first_level as usize].gamma;
        let (a, b) = (p.points[e.a as usize], p.points[e.b as usize]);
        let (a, b) = (Point::new(a.x, a.y), Point::new(b.x, b.y));
        for &c in &e.path {
            let Some(q) = p.points.get(c as usize) else {
                out.push(
                    None,
                    "generalized",
                    format!("generalized edge {i}: path vertex {c} does not exist"),
                );
                continue;
            };
            let d = crate::generalize::dist_to_segment(Point::new(q.x, q.y), a, b);
            if d > gamma && !close(d, gamma) {
                out.push(Some(e.first_level), "generalized", format!("generalized edge {i} ({}-{}): path vertex {c} is {d} from it, beyond γ = {gamma}", e.a, e.b));
            }
        }
    }
    let mut previous_error = f64::INFINITY;
    let mut grids: Vec<Option<TriangleGrid>> = (0..m).map(|_| None).collect();
    let mut on_line = vec![false; n];
    let chains = crate::build::chains(&p.segments);
    for s in &p.segments {
        for v in [s.a, s.b] {
            if let Some(f) = on_line.get_mut(v as usize) {
                *f = true;
            }
        }
    }
    for k in 0..m {
        let ids: Vec<usize> = (0..p.triangles.len())
            .filter(|&i| p.triangles[i].first_level <= k && k <= p.triangles[i].last_level)
            .collect();
        let tris: Vec<[u32; 3]> = ids.iter().map(|&i| p.triangles[i].v).collect();
        let cons: Vec<(u32, u32)> = p
            .edges
            .iter()
            .filter(|e| e.first_level <= k && k <= e.last_level)
            .map(|e| (e.a, e.b))
            .collect();
        let info = &p.levels[k as usize];
        if info.triangles != tris.len() as u64 {
            out.push(
                Some(k),
                "counts",
                format!(
                    "{} triangles stored but the level info says {}",
                    tris.len(),
                    info.triangles
                ),
            );
        }
        // Vertices: exactly the points with first_level <= k.
        let mut is_vertex = vec![false; n];
        for t in &tris {
            for &v in t {
                is_vertex[v as usize] = true;
            }
        }
        let vertices = is_vertex.iter().filter(|&&b| b).count();
        if info.vertices != vertices as u64 {
            out.push(
                Some(k),
                "counts",
                format!(
                    "{vertices} vertices in the triangles but the level info says {}",
                    info.vertices
                ),
            );
        }
        for (v, (&fl, &vertex)) in p.point_first_level.iter().zip(&is_vertex).enumerate() {
            let should = fl.is_some_and(|f| f <= k);
            if should != vertex {
                out.push(
                    Some(k),
                    "nesting",
                    if should {
                        format!(
                            "point {v} became a vertex at level {} but is not in level {k}",
                            fl.unwrap()
                        )
                    } else {
                        format!("point {v} is a vertex of level {k} but its first level is {fl:?}")
                    },
                );
            }
        }
        // L_k: every segment with both ends in S_k is a real constraint edge of level k.
        let real: HashSet<(u32, u32)> = p
            .edges
            .iter()
            .filter(|e| e.kind == EdgeKind::Real && e.first_level <= k && k <= e.last_level)
            .map(|e| (e.a.min(e.b), e.a.max(e.b)))
            .collect();
        for s in &p.segments {
            let both = [s.a, s.b].iter().all(|&v| {
                p.point_first_level
                    .get(v as usize)
                    .copied()
                    .flatten()
                    .is_some_and(|f| f <= k)
            });
            if both && !real.contains(&(s.a.min(s.b), s.a.max(s.b))) {
                out.push(Some(k), "breaklines", format!("segment {}-{} of line {} has both ends in the level but is not a real constraint edge of it", s.a, s.b, s.line_id));
            }
        }
        // The kernel's check on the rebuilt mesh.
        match Cdt::from_triangles(xy.clone(), z.clone(), &tris, &cons) {
            Err(e) => out.push(Some(k), "mesh", e),
            Ok(mesh) => {
                for v in mesh.check() {
                    out.push(Some(k), "mesh", format!("{v}"));
                }
                // The level tiles the data's hull: its convex corners are the hull's.
                let ring = mesh.hull();
                let corners: HashSet<u32> = (0..ring.len())
                    .filter(|&i| {
                        let (a, b, c) = (
                            ring[(i + ring.len() - 1) % ring.len()],
                            ring[i],
                            ring[(i + 1) % ring.len()],
                        );
                        cdp_cdt::predicates::orient(xy[a.index()], xy[b.index()], xy[c.index()])
                            == cdp_cdt::predicates::Orientation::CounterClockwise
                    })
                    .map(|i| ring[i].0)
                    .collect();
                if corners != hull {
                    out.push(Some(k), "hull", format!("the level's boundary has {} corners, the data's convex hull {}: the level does not tile the hull", corners.len(), hull.len()));
                }
            }
        }
        // Vertical error, located afresh.
        let grid = TriangleGrid::new(&xy, &tris);
        let (mut max_error, mut sum_sq, mut uncovered, mut doubly) =
            (0.0f64, 0.0f64, 0usize, 0usize);
        // Breakline vertices further than the line (or river) tolerance allows, and the worst.
        let line_limit = info.line_tolerance * info.epsilon;
        let river_limit = info.river_tolerance * info.epsilon;
        let (mut over_line, mut worst_line) = (0usize, 0.0f64);
        let (mut over_river, mut worst_river) = (0usize, 0.0f64);
        let mut on_river = vec![false; if river_limit < line_limit { n } else { 0 }];
        if !on_river.is_empty() {
            for c in chains
                .iter()
                .filter(|c| crate::build::is_river(c, &z, info.epsilon))
            {
                for &v in c {
                    on_river[v as usize] = true;
                }
            }
        }
        for (v, &vertex) in is_vertex.iter().enumerate() {
            if vertex {
                continue;
            }
            let q = xy[v];
            let mut found = None;
            let mut strictly = 0;
            for &t in grid.candidates(q) {
                let tri = tris[t as usize].map(|i| xy[i as usize]);
                if in_closed_triangle(tri, q) {
                    if found.is_none() {
                        found = Some(t);
                    }
                    if strictly_inside(tri, q) {
                        strictly += 1;
                    }
                }
            }
            if strictly > 1 {
                doubly += 1;
            }
            match found {
                None => uncovered += 1,
                Some(t) => {
                    let c = tris[t as usize]
                        .map(|i| [xy[i as usize].x, xy[i as usize].y, z[i as usize]]);
                    let e = (z[v] - interpolate(c, q)).abs();
                    max_error = max_error.max(e);
                    sum_sq += e * e;
                    if on_line[v] && e > line_limit && !close(e, line_limit) {
                        over_line += 1;
                        worst_line = worst_line.max(e);
                    }
                    if on_river.get(v) == Some(&true) && e > river_limit && !close(e, river_limit) {
                        over_river += 1;
                        worst_river = worst_river.max(e);
                    }
                }
            }
        }
        if over_line > 0 {
            out.push(
                Some(k),
                "line tolerance",
                format!(
                    "{over_line} breakline vertices are further than {} × ε = {line_limit} from the level's surface (the worst {worst_line})",
                    info.line_tolerance
                ),
            );
        }
        if over_river > 0 {
            out.push(
                Some(k),
                "river tolerance",
                format!(
                    "{over_river} vertices of rivers are further than {} × ε = {river_limit} from the level's surface (the worst {worst_river})",
                    info.river_tolerance
                ),
            );
        }
        if uncovered > 0 {
            out.push(
                Some(k),
                "coverage",
                format!("{uncovered} data points lie in no triangle of the level"),
            );
        }
        if doubly > 0 {
            out.push(
                Some(k),
                "coverage",
                format!(
                    "{doubly} data points lie strictly inside two triangles: triangles overlap"
                ),
            );
        }
        let rmse = (sum_sq / n.max(1) as f64).sqrt();
        if max_error > info.epsilon && !close(max_error, info.epsilon) {
            out.push(
                Some(k),
                "error",
                format!("E = {max_error} exceeds ε = {}", info.epsilon),
            );
        }
        if !close(max_error, info.max_error) {
            out.push(
                Some(k),
                "error",
                format!("E recomputed is {max_error}, stored {}", info.max_error),
            );
        }
        if !close(rmse, info.rmse) {
            out.push(
                Some(k),
                "error",
                format!("RMSE recomputed is {rmse}, stored {}", info.rmse),
            );
        }
        if max_error > previous_error && !close(max_error, previous_error) {
            out.push(
                Some(k),
                "error",
                format!("E = {max_error} is larger than the previous level's {previous_error}"),
            );
        }
        previous_error = max_error;
        if k + 1 < m {
            if let Some(next) = p.levels.get(k as usize + 1) {
                if next.epsilon >= info.epsilon {
                    out.push(
                        Some(k + 1),
                        "levels",
                        format!(
                            "ε = {} is not below the previous level's {}",
                            next.epsilon, info.epsilon
                        ),
                    );
                }
            }
        }
        let mut grid = grid;
        grid.ids = ids.iter().map(|&i| i as u32).collect();
        grids[k as usize] = Some(grid);
    }

    // Links: each replaced triangle linked to exactly the next level's triangles that
    // overlap it; nothing else is linked.
    let mut children: HashMap<u32, Vec<u32>> = HashMap::new();
    for l in &p.links {
        let (par, ch) = (
            &p.triangles[l.parent as usize],
            &p.triangles[l.child as usize],
        );
        if par.last_level + 1 != ch.first_level {
            out.push(
                None,
                "links",
                format!(
                    "link {}->{}: the parent ends at level {} but the child starts at {}",
                    l.parent, l.child, par.last_level, ch.first_level
                ),
            );
        }
        children.entry(l.parent).or_default().push(l.child);
    }
    for (i, t) in p.triangles.iter().enumerate() {
        let linked = children.remove(&(i as u32)).unwrap_or_default();
        if t.last_level + 1 >= m {
            if !linked.is_empty() {
                out.push(
                    None,
                    "links",
                    format!("triangle {i} lives to the finest level but has children"),
                );
            }
            continue;
        }
        let k = t.last_level + 1;
        let grid = grids[k as usize].as_ref().expect("every level has a grid");
        let tri = t.v.map(|v| xy[v as usize]);
        let mut want: Vec<u32> = grid
            .candidates_in_box(bbox(tri))
            .filter(|&local| overlap(tri, grid_tri(p, &xy, grid, local)))
            .map(|local| grid.ids[local as usize])
            .collect();
        want.sort_unstable();
        want.dedup();
        let mut got = linked;
        got.sort_unstable();
        if want != got {
            out.push(None, "links", format!("triangle {i} (replaced after level {}) is linked to {got:?} but overlaps {want:?} at level {k}", t.last_level));
        }
    }
    out.finish()
}

fn strictly_inside(t: [Point; 3], p: Point) -> bool {
    use cdp_cdt::predicates::{orient, Orientation::CounterClockwise};
    orient(t[0], t[1], p) == CounterClockwise
        && orient(t[1], t[2], p) == CounterClockwise
        && orient(t[2], t[0], p) == CounterClockwise
}

fn grid_tri(p: &Pyramid, xy: &[Point], grid: &TriangleGrid, local: u32) -> [Point; 3] {
    p.triangles[grid.ids[local as usize] as usize]
        .v
        .map(|v| xy[v as usize])
}
