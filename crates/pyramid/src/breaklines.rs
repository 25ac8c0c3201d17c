//! Breaklines into the point set S and the segment set L (paper §2.1).
//!
//! The paper assumes that breakline endpoints are data points and that no data point lies
//! in a segment's relative interior. [`prepare`] makes it so: every breakline vertex becomes
//! a point of S (shared with a data point at the same position), heights of 2D vertices
//! come from the full-resolution surface, and a point of S exactly inside a segment splits
//! it. Bad breaklines are refused with the feature and the place: non-finite coordinates,
//! zero-length segments, vertices outside the data's hull, crossing or overlapping lines.

use std::collections::HashMap;
use std::sync::Arc;

use cdp_cdt::predicates::{orient, Orientation};
use cdp_cdt::Point;

use crate::geom::{self, convex_hull, Tin};
use crate::grid::{CellGrid, Layout};
use crate::model::Segment;

/// A breakline as read: its feature id, vertices (z NaN when unknown) and whether it is
/// a ring (its last vertex joins its first; the first is not repeated).
#[derive(Clone, Debug, PartialEq)]
pub struct Line {
    pub id: i64,
    pub vertices: Vec<[f64; 3]>,
    pub closed: bool,
    /// Where it comes from, for messages (e.g. `streams.geojson, feature 3 (id 12), part
    /// 0`); `None`: it is named by its index and id.
    pub place: Option<String>,
}

/// Where breakline heights come from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum BreaklineZ {
    /// 3D vertices keep their z; 2D ones (z NaN) are interpolated from the surface.
    #[default]
    AsGiven,
    /// Every vertex is interpolated from the full-resolution surface of the data points.
    Surface,
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct BreaklineOptions {
    pub z: BreaklineZ,
    /// Split two crossing lines at their crossing (one new vertex, z from the first line)
    /// instead of refusing them.
    pub split_crossings: bool,
}

/// What [`prepare`] did, for the build summary.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PrepareReport {
    pub lines: usize,
    /// Breakline vertices that became new points of S.
    pub added_points: usize,
    /// Breakline vertices that coincide with a data point (they use the data point).
    pub shared_points: usize,
    /// Of those, how many had a z different from the data point's (the data point's z is kept).
    pub z_conflicts: usize,
    /// Heights interpolated from the surface.
    pub interpolated_z: usize,
    /// Segments split because a point of S lies exactly inside them.
    pub split_at_points: usize,
    /// Crossings split (with `split_crossings`), with the z difference between the lines there.
    pub crossings: Vec<Crossing>,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Crossing {
    pub lines: (i64, i64),
    pub x: f64,
    pub y: f64,
    /// z of the second line minus z of the first at the crossing.
    pub z_conflict: f64,
}

/// A place in the breakline input: line index in the input, its feature id, vertex index,
/// and the line's [`Line::place`].
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct At {
    pub line: usize,
    pub id: i64,
    pub vertex: usize,
    pub place: Option<Arc<str>>,
}

impl std::fmt::Display for At {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match &self.place {
            Some(place) => write!(f, "{place}, vertex {}", self.vertex),
            None => write!(
                f,
                "line {} (feature id {}), vertex {}",
                self.line, self.id, self.vertex
            ),
        }
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BreaklineError {
    #[error("breakline {0}: non-finite coordinate")]
    NonFinite(At),
    #[error("breakline {0}: zero-length segment (the next vertex is at the same position)")]
    ZeroLength(At),
    #[error(
        "breakline {at}: the vertex ({x}, {y}) lies outside the convex hull of the data points"
    )]
    Outside { at: At, x: f64, y: f64 },
    #[error("breaklines cross: {a} (segment from that vertex) and {b} at ({x}, {y}){more}")]
    Crossing {
        a: At,
        b: At,
        x: f64,
        y: f64,
        more: String,
    },
    #[error("breakline {line} (the segment from that vertex) crosses {ring} at ({x}, {y}): a breakline must lie in the surface and may not cross a replace area's ring (end it on the ring, or cut it there)")]
    RingCrossing { line: At, ring: At, x: f64, y: f64 },
    #[error("breaklines overlap along a segment: {a} and {b}")]
    Overlap { a: At, b: At },
    #[error(
        "crossing of {a} and {b} could not be split exactly: rounding leaves the pieces crossing"
    )]
    Unsplittable { a: At, b: At },
}

/// S and L, ready for the builder.
#[derive(Clone, Debug)]
pub struct Prepared {
    /// The data points followed by the breakline vertices that are not data points.
    pub points: Vec<[f64; 3]>,
    pub segments: Vec<Segment>,
    pub report: PrepareReport,
}

/// A segment during preparation, with where it came from.
#[derive(Clone, Debug)]
struct Seg {
    a: u32,
    b: u32,
    at: At,
}

fn key(x: f64, y: f64) -> (u64, u64) {
    ((x + 0.0).to_bits(), (y + 0.0).to_bits())
}

/// Merges the breaklines into the point set and cuts them into the segments L.
pub fn prepare(
    data: &[[f64; 3]],
    lines: &[Line],
    opts: &BreaklineOptions,
) -> Result<Prepared, BreaklineError> {
    prepare_with_rings(data, lines, opts, lines.len())
}

/// [`prepare`] of lines of which those from index `rings` on are rings of the footprint or
/// of replace areas: a crossing with one of them is [`BreaklineError::RingCrossing`], split
/// crossings or not.
pub(crate) fn prepare_with_rings(
    data: &[[f64; 3]],
    lines: &[Line],
    opts: &BreaklineOptions,
    rings: usize,
) -> Result<Prepared, BreaklineError> {
    let places: Vec<Option<Arc<str>>> = lines
        .iter()
        .map(|l| l.place.as_deref().map(Arc::from))
        .collect();
    let mut report = PrepareReport {
        lines: lines.len(),
        ..Default::default()
    };
    let xy: Vec<Point> = data.iter().map(|p| Point::new(p[0], p[1])).collect();
    let hull: Vec<Point> = convex_hull(&xy)
        .into_iter()
        .map(|i| xy[i as usize])
        .collect();

    // 1. Validate each vertex and segment on its own.
    for (li, line) in lines.iter().enumerate() {
        let n = line.vertices.len();
        for (vi, v) in line.vertices.iter().enumerate() {
            let at = At {
                line: li,
                id: line.id,
                vertex: vi,
                place: places[li].clone(),
            };
            if !(v[0].is_finite() && v[1].is_finite()) || v[2].is_infinite() {
                return Err(BreaklineError::NonFinite(at));
            }
            let p = Point::new(v[0], v[1]);
            if hull.len() >= 3
                && (0..hull.len()).any(|k| {
                    orient(hull[k], hull[(k + 1) % hull.len()], p) == Orientation::Clockwise
                })
            {
                return Err(BreaklineError::Outside {
                    at,
                    x: v[0],
                    y: v[1],
                });
            }
            let next = if vi + 1 < n {
                Some(vi + 1)
            } else if line.closed && n > 2 {
                Some(0)
            } else {
                None
            };
            if let Some(w) = next {
                let u = line.vertices[w];
                if u[0] == v[0] && u[1] == v[1] {
                    return Err(BreaklineError::ZeroLength(at));
                }
            }
        }
    }

    // 2. Breakline vertices become points of S.
    let mut points = data.to_vec();
    let mut index: HashMap<(u64, u64), u32> = HashMap::new();
    let mut wanted: HashMap<(u64, u64), ()> = HashMap::new();
    for line in lines {
        for v in &line.vertices {
            wanted.insert(key(v[0], v[1]), ());
        }
    }
    for (i, p) in data.iter().enumerate() {
        let k = key(p[0], p[1]);
        if wanted.contains_key(&k) {
            index.entry(k).or_insert(i as u32);
        }
    }
    let needs_surface = lines.iter().flat_map(|l| &l.vertices).any(|v| {
        (opts.z == BreaklineZ::Surface || v[2].is_nan()) && !index.contains_key(&key(v[0], v[1]))
    });
    let surface = if needs_surface { Tin::new(data) } else { None };
    let mut segs: Vec<Seg> = Vec::new();
    for (li, line) in lines.iter().enumerate() {
        let mut ids = Vec::with_capacity(line.vertices.len());
        for v in &line.vertices {
            let k = key(v[0], v[1]);
            let id = match index.get(&k) {
                Some(&i) if (i as usize) < data.len() => {
                    report.shared_points += 1;
                    if v[2].is_finite()
                        && opts.z == BreaklineZ::AsGiven
                        && v[2] != data[i as usize][2]
                    {
                        report.z_conflicts += 1;
                    }
                    i
                }
                Some(&i) => i, // a vertex shared by two lines (a confluence, a ring's start)
                None => {
                    let z = if v[2].is_nan() || opts.z == BreaklineZ::Surface {
                        report.interpolated_z += 1;
                        surface
                            .as_ref()
                            .map_or(f64::NAN, |s| s.height(Point::new(v[0], v[1])))
                    } else {
                        v[2]
                    };
                    let i = points.len() as u32;
                    points.push([v[0], v[1], z]);
                    index.insert(k, i);
                    report.added_points += 1;
                    i
                }
            };
            ids.push(id);
        }
        let n = ids.len();
        let count = if line.closed && n > 2 {
            n
        } else {
            n.saturating_sub(1)
        };
        for s in 0..count {
            segs.push(Seg {
                a: ids[s],
                b: ids[(s + 1) % n],
                at: At {
                    line: li,
                    id: line.id,
                    vertex: s,
                    place: places[li].clone(),
                },
            });
        }
    }

    // 3. Crossings and overlaps between segments.
    let grid = SegmentGrid::new(&segs, &points);
    let pts = |i: u32| Point::new(points[i as usize][0], points[i as usize][1]);
    let mut crossings: Vec<(usize, usize)> = Vec::new();
    for (i, j) in grid.candidate_pairs() {
        let (s, t) = (&segs[i], &segs[j]);
        match relate(
            pts(s.a),
            pts(s.b),
            pts(t.a),
            pts(t.b),
            [s.a, s.b],
            [t.a, t.b],
        ) {
            Relation::Disjoint | Relation::Touch => {}
            Relation::Overlap => {
                return Err(BreaklineError::Overlap {
                    a: s.at.clone(),
                    b: t.at.clone(),
                })
            }
            Relation::Cross => crossings.push((i, j)),
        }
    }
    // A ring is never split: a breakline crossing it would leave the surface (a footprint
    // ring) or be flat on one side only (a replace area's).
    if let Some(&(i, j)) = crossings
        .iter()
        .find(|&&(i, j)| segs[i].at.line >= rings || segs[j].at.line >= rings)
    {
        let (s, t) = match segs[i].at.line >= rings {
            true => (&segs[j], &segs[i]),
            false => (&segs[i], &segs[j]),
        };
        let x = intersection(pts(s.a), pts(s.b), pts(t.a), pts(t.b));
        return Err(BreaklineError::RingCrossing {
            line: s.at.clone(),
            ring: t.at.clone(),
            x: x.0.x,
            y: x.0.y,
        });
    }
    if !crossings.is_empty() && !opts.split_crossings {
        let (i, j) = crossings[0];
        let x = intersection(
            pts(segs[i].a),
            pts(segs[i].b),
            pts(segs[j].a),
            pts(segs[j].b),
        );
        let more = if crossings.len() > 1 {
            format!(
                " (and {} more crossings; --split-crossings splits them)",
                crossings.len() - 1
            )
        } else {
            " (--split-crossings splits it)".to_string()
        };
        return Err(BreaklineError::Crossing {
            a: segs[i].at.clone(),
            b: segs[j].at.clone(),
            x: x.0.x,
            y: x.0.y,
            more,
        });
    }
    // Split crossings: a new point on both segments (z from the first line).
    let mut cuts: Vec<Vec<(f64, u32)>> = vec![Vec::new(); segs.len()];
    for &(i, j) in &crossings {
        let (s, t) = (&segs[i], &segs[j]);
        let pt = |i: u32| Point::new(points[i as usize][0], points[i as usize][1]);
        let (p, u, w) = intersection(pt(s.a), pt(s.b), pt(t.a), pt(t.b));
        let z_s = lerp(points[s.a as usize][2], points[s.b as usize][2], u);
        let z_t = lerp(points[t.a as usize][2], points[t.b as usize][2], w);
        let id = points.len() as u32;
        points.push([p.x, p.y, z_s]);
        report.crossings.push(Crossing {
            lines: (s.at.id, t.at.id),
            x: p.x,
            y: p.y,
            z_conflict: z_t - z_s,
        });
        cuts[i].push((u, id));
        cuts[j].push((w, id));
    }

    // 4. Points of S exactly inside a segment split it.
    let grid = SegmentGrid::new(&segs, &points);
    let pts = |i: u32| Point::new(points[i as usize][0], points[i as usize][1]);
    for (pi, p) in points.iter().enumerate() {
        let q = Point::new(p[0], p[1]);
        for &si in grid.at_point(q) {
            let s = &segs[si as usize];
            if s.a == pi as u32 || s.b == pi as u32 {
                continue;
            }
            let (a, b) = (pts(s.a), pts(s.b));
            if orient(a, b, q) == Orientation::Collinear && strictly_between(a, b, q) {
                let t = param(a, b, q);
                if !cuts[si as usize].iter().any(|&(_, id)| id == pi as u32) {
                    cuts[si as usize].push((t, pi as u32));
                    report.split_at_points += 1;
                }
            }
        }
    }
    let mut out = Vec::with_capacity(segs.len());
    for (si, s) in segs.iter().enumerate() {
        let mut c = std::mem::take(&mut cuts[si]);
        c.sort_by(|x, y| x.0.total_cmp(&y.0));
        let mut prev = s.a;
        for (_, id) in c.into_iter().chain(std::iter::once((1.0, s.b))) {
            if id != prev {
                out.push(Segment {
                    a: prev,
                    b: id,
                    line_id: s.at.id,
                });
            }
            prev = id;
        }
    }
    // Rounding at split crossings can leave the pieces crossing: refuse rather than guess.
    if !crossings.is_empty() {
        let pieces: Vec<Seg> = out
            .iter()
            .map(|s| Seg {
                a: s.a,
                b: s.b,
                at: At {
                    line: 0,
                    id: s.line_id,
                    vertex: 0,
                    place: None,
                },
            })
            .collect();
        let grid = SegmentGrid::new(&pieces, &points);
        for (i, j) in grid.candidate_pairs() {
            let (s, t) = (&pieces[i], &pieces[j]);
            if matches!(
                relate(
                    pts(s.a),
                    pts(s.b),
                    pts(t.a),
                    pts(t.b),
                    [s.a, s.b],
                    [t.a, t.b]
                ),
                Relation::Cross | Relation::Overlap
            ) {
                return Err(BreaklineError::Unsplittable {
                    a: s.at.clone(),
                    b: t.at.clone(),
                });
            }
        }
    }
    Ok(Prepared {
        points,
        segments: out,
        report,
    })
}

fn lerp(a: f64, b: f64, t: f64) -> f64 {
    a + t * (b - a)
}

fn strictly_between(a: Point, b: Point, q: Point) -> bool {
    // q is collinear with a-b: compare along the dominant axis (exact comparisons).
    if a.x != b.x {
        (a.x < q.x && q.x < b.x) || (b.x < q.x && q.x < a.x)
    } else {
        (a.y < q.y && q.y < b.y) || (b.y < q.y && q.y < a.y)
    }
}

fn param(a: Point, b: Point, q: Point) -> f64 {
    if (b.x - a.x).abs() >= (b.y - a.y).abs() {
        (q.x - a.x) / (b.x - a.x)
    } else {
        (q.y - a.y) / (b.y - a.y)
    }
}

/// The crossing point of two properly crossing segments and its parameters on each.
fn intersection(a: Point, b: Point, c: Point, d: Point) -> (Point, f64, f64) {
    let (rx, ry, sx, sy) = (b.x - a.x, b.y - a.y, d.x - c.x, d.y - c.y);
    let den = rx * sy - ry * sx;
    let u = (((c.x - a.x) * sy - (c.y - a.y) * sx) / den).clamp(0.0, 1.0);
    let w = (((c.x - a.x) * ry - (c.y - a.y) * rx) / den).clamp(0.0, 1.0);
    (Point::new(a.x + u * rx, a.y + u * ry), u, w)
}

enum Relation {
    Disjoint,
    /// Meeting at a shared endpoint, or an endpoint on the other's interior (a T: the
    /// split step cuts it).
    Touch,
    Overlap,
    Cross,
}

fn relate(a: Point, b: Point, c: Point, d: Point, s: [u32; 2], t: [u32; 2]) -> Relation {
    use Orientation::*;
    let (o1, o2) = (orient(a, b, c), orient(a, b, d));
    let (o3, o4) = (orient(c, d, a), orient(c, d, b));
    if o1 == Collinear && o2 == Collinear {
        // Collinear: they overlap if their interiors share more than a point.
        let shared = s.iter().filter(|v| t.contains(v)).count();
        if shared == 2 {
            return Relation::Overlap;
        }
        let inside = |p: Point, q: Point, r: Point| strictly_between(p, q, r);
        if inside(a, b, c) || inside(a, b, d) || inside(c, d, a) || inside(c, d, b) {
            return Relation::Overlap;
        }
        return Relation::Disjoint;
    }
    let proper = o1 != Collinear
        && o2 != Collinear
        && o1 != o2
        && o3 != Collinear
        && o4 != Collinear
        && o3 != o4;
    if proper {
        return Relation::Cross;
    }
    if (o1 != o2 || o1 == Collinear || o2 == Collinear)
        && (o3 != o4 || o3 == Collinear || o4 == Collinear)
    {
        return Relation::Touch;
    }
    Relation::Disjoint
}

/// The segments' bounding boxes in a [`CellGrid`] of about one cell per segment.
struct SegmentGrid {
    grid: CellGrid,
    boxes: Vec<[f64; 4]>,
}

impl SegmentGrid {
    fn new(segs: &[Seg], points: &[[f64; 3]]) -> Self {
        let boxes: Vec<[f64; 4]> = segs
            .iter()
            .map(|s| {
                let (p, q) = (points[s.a as usize], points[s.b as usize]);
                [
                    p[0].min(q[0]),
                    p[1].min(q[1]),
                    p[0].max(q[0]),
                    p[1].max(q[1]),
                ]
            })
            .collect();
        let n = segs.len().max(1) as f64;
        let layout = Layout::by_count(geom::bounds(boxes.iter().copied()), n, 2048, 1e-300);
        SegmentGrid {
            grid: CellGrid::new(layout, &boxes),
            boxes,
        }
    }

    /// The pairs `(i, j)`, `i < j`, of segments whose boxes meet, sorted.
    fn candidate_pairs(&self) -> Vec<(usize, usize)> {
        let mut pairs = Vec::new();
        for cell in self.grid.buckets() {
            for (k, &i) in cell.iter().enumerate() {
                for &j in &cell[k + 1..] {
                    let (a, b) = (&self.boxes[i as usize], &self.boxes[j as usize]);
                    if a[0] <= b[2] && b[0] <= a[2] && a[1] <= b[3] && b[1] <= a[3] {
                        pairs.push((i.min(j) as usize, i.max(j) as usize));
                    }
                }
            }
        }
        pairs.sort_unstable();
        pairs.dedup();
        pairs
    }

    /// Segments whose box contains `p`.
    fn at_point(&self, p: Point) -> impl Iterator<Item = &u32> + '_ {
        self.grid.at(p.x, p.y).iter().filter(move |&&i| {
            let b = &self.boxes[i as usize];
            b[0] <= p.x && p.x <= b[2] && b[1] <= p.y && p.y <= b[3]
        })
    }
}
