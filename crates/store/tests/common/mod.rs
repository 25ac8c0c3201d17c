//! Hand-built and generated pyramids, and a brute-force window filter independent of the
//! crate's (separating axes with exact orientations).
#![allow(dead_code)]

use cdp_pyramid::geom::{height_in_triangle, Point};
use cdp_pyramid::{build, BuildOptions, Index};
use cdp_store::{
    Bounds, ConstraintEdge, EdgeKind, LevelInfo, Link, Meta, Point3, Pyramid, Segment, Triangle,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

pub fn pt(x: f64, y: f64, z: f64) -> Point3 {
    Point3 { x, y, z }
}

fn level(epsilon: f64, max_error: f64, vertices: u64, triangles: u64) -> LevelInfo {
    LevelInfo {
        epsilon,
        max_error,
        rmse: max_error / 3.0,
        vertices,
        triangles,
        real_constraints: 1,
        generalized_constraints: 1,
        radius: epsilon * 2.5,
        gamma: epsilon / 3.0,
        line_tolerance: 0.5,
        river_tolerance: 0.25,
    }
}

pub fn bounds_of(points: &[Point3]) -> Bounds {
    let lo = |f: fn(&Point3) -> f64| points.iter().map(f).fold(f64::INFINITY, f64::min);
    let hi = |f: fn(&Point3) -> f64| points.iter().map(f).fold(f64::NEG_INFINITY, f64::max);
    Bounds {
        min_x: lo(|p| p.x),
        min_y: lo(|p| p.y),
        min_z: lo(|p| p.z),
        max_x: hi(|p| p.x),
        max_y: hi(|p| p.y),
        max_z: hi(|p| p.z),
    }
}

/// A 2-level pyramid over the square [0,10]²: level 0 two triangles split by the diagonal
/// (0,0)-(10,10), level 1 four triangles around the centre (5,5). Point 5 is never a
/// vertex. Edges: the bottom side is real on both levels; the diagonal is generalized on
/// level 0 and two real halves on level 1. Segments (L): the two halves of the diagonal,
/// lines 8 and 9.
pub fn square() -> Pyramid {
    let points = vec![
        pt(0.0, 0.0, 1.0),
        pt(10.0, 0.0, 2.0),
        pt(10.0, 10.0, 3.0),
        pt(0.0, 10.0, 4.0),
        pt(5.0, 5.0, 9.5),
        pt(3.0, 1.0, 1.25),
    ];
    let tri = |a, b, c, f, l| Triangle {
        v: [a, b, c],
        first_level: f,
        last_level: l,
    };
    let edge = |a, b, kind, f, l, line_ids: Vec<i64>| ConstraintEdge {
        a,
        b,
        kind,
        first_level: f,
        last_level: l,
        line_ids,
        path: vec![],
    };
    Pyramid {
        levels: vec![level(4.0, 3.75, 4, 2), level(0.5, 0.0, 5, 4)],
        bounds: bounds_of(&points),
        meta: Meta {
            crs: Some("EPSG:2056".into()),
            sources: vec!["a.xyz".into(), "lines.geojson".into()],
            build_params: serde_json::json!({"levels": [4.0, 0.5], "duplicates": "first", "x": 0.1}),
        },
        point_first_level: vec![Some(0), Some(0), Some(0), Some(0), Some(1), None],
        points,
        triangles: vec![
            tri(0, 1, 2, 0, 0),
            tri(0, 2, 3, 0, 0),
            tri(0, 1, 4, 1, 1),
            tri(1, 2, 4, 1, 1),
            tri(2, 3, 4, 1, 1),
            tri(3, 0, 4, 1, 1),
        ],
        edges: vec![
            edge(0, 1, EdgeKind::Real, 0, 1, vec![7]),
            edge(0, 2, EdgeKind::Generalized, 0, 0, vec![8, 9]),
            edge(0, 4, EdgeKind::Real, 1, 1, vec![8]),
            edge(4, 2, EdgeKind::Real, 1, 1, vec![9]),
        ],
        links: vec![
            Link {
                parent: 0,
                child: 2,
            },
            Link {
                parent: 0,
                child: 3,
            },
            Link {
                parent: 1,
                child: 4,
            },
            Link {
                parent: 1,
                child: 5,
            },
        ],
        segments: vec![
            Segment {
                a: 0,
                b: 4,
                line_id: 8,
            },
            Segment {
                a: 4,
                b: 2,
                line_id: 9,
            },
        ],
        footprint: vec![],
        flat: vec![],
    }
}

/// A quadtree pyramid: `nb`×`nb` square cells at level 0, each cell of every next level
/// split in 4 with probability `split`; each cell is two triangles along its SW-NE
/// diagonal; unsplit cells' triangles live on. Coordinates are jittered around a large
/// offset, so the float32 R*Tree boxes are much coarser than the data.
pub fn quadtree(seed: u64, nb: u32, levels: u32, split: f64) -> Pyramid {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let unit = 0.37;
    let (ox, oy) = (2_600_000.0, 1_200_000.0);
    let mut points: Vec<Point3> = Vec::new();
    let mut pfl: Vec<Option<u32>> = Vec::new();
    let mut ids: HashMap<(u32, u32), u32> = HashMap::new();
    let mut vid = |gx: u32, gy: u32, lvl: u32, rng: &mut ChaCha8Rng| -> u32 {
        let id = *ids.entry((gx, gy)).or_insert_with(|| {
            points.push(pt(
                ox + gx as f64 * unit + rng.gen_range(-0.05..0.05) * unit,
                oy + gy as f64 * unit + rng.gen_range(-0.05..0.05) * unit,
                rng.gen_range(400.0..900.0),
            ));
            pfl.push(Some(lvl));
            (points.len() - 1) as u32
        });
        id
    };
    let mut triangles: Vec<Triangle> = Vec::new();
    let mut links: Vec<Link> = Vec::new();
    // alive cells: (x0, y0, size, lower triangle id, upper triangle id)
    let mut alive: Vec<(u32, u32, u32, u32, u32)> = Vec::new();
    let size0 = 1u32 << (levels - 1);
    let mut make_cell = |x0: u32,
                         y0: u32,
                         s: u32,
                         lvl: u32,
                         triangles: &mut Vec<Triangle>,
                         rng: &mut ChaCha8Rng| {
        let a = vid(x0, y0, lvl, rng);
        let b = vid(x0 + s, y0, lvl, rng);
        let c = vid(x0 + s, y0 + s, lvl, rng);
        let d = vid(x0, y0 + s, lvl, rng);
        triangles.push(Triangle {
            v: [a, b, c],
            first_level: lvl,
            last_level: lvl,
        });
        triangles.push(Triangle {
            v: [a, c, d],
            first_level: lvl,
            last_level: lvl,
        });
        let n = triangles.len() as u32;
        (x0, y0, s, n - 2, n - 1)
    };
    for i in 0..nb {
        for j in 0..nb {
            let c = make_cell(i * size0, j * size0, size0, 0, &mut triangles, &mut rng);
            alive.push(c);
        }
    }
    for lvl in 1..levels {
        let mut next = Vec::new();
        for &(x0, y0, s, lo, up) in &alive {
            if s > 1 && rng.gen_bool(split) {
                let h = s / 2;
                let sw = make_cell(x0, y0, h, lvl, &mut triangles, &mut rng);
                let se = make_cell(x0 + h, y0, h, lvl, &mut triangles, &mut rng);
                let ne = make_cell(x0 + h, y0 + h, h, lvl, &mut triangles, &mut rng);
                let nw = make_cell(x0, y0 + h, h, lvl, &mut triangles, &mut rng);
                for child in [sw.3, ne.3, se.3, se.4] {
                    links.push(Link { parent: lo, child });
                }
                for child in [sw.4, ne.4, nw.3, nw.4] {
                    links.push(Link { parent: up, child });
                }
                next.extend([sw, se, ne, nw]);
            } else {
                triangles[lo as usize].last_level = lvl;
                triangles[up as usize].last_level = lvl;
                next.push((x0, y0, s, lo, up));
            }
        }
        alive = next;
    }
    links.sort();
    // A few points that are never vertices.
    for _ in 0..(nb * nb) {
        let gx = rng.gen_range(0.0..(nb * size0) as f64);
        let gy = rng.gen_range(0.0..(nb * size0) as f64);
        points.push(pt(ox + gx * unit, oy + gy * unit, 500.0));
        pfl.push(None);
    }
    // Constraint edges: some triangle sides, with the triangle's lifetime.
    let mut edges = Vec::new();
    for t in triangles.iter().step_by(7) {
        let k = rng.gen_range(0..3);
        let kind = if rng.gen_bool(0.5) {
            EdgeKind::Real
        } else {
            EdgeKind::Generalized
        };
        edges.push(ConstraintEdge {
            a: t.v[k],
            b: t.v[(k + 1) % 3],
            kind,
            first_level: t.first_level,
            last_level: t.last_level,
            line_ids: (0..rng.gen_range(1..4))
                .map(|_| rng.gen_range(0..1000))
                .collect(),
            path: if kind == EdgeKind::Generalized {
                vec![t.v[(k + 2) % 3]]
            } else {
                vec![]
            },
        });
    }
    // Segments: random pairs of distinct points, vertices or not (drawn last, so that the
    // rest of the pyramid does not depend on them).
    let mut segments = Vec::new();
    for _ in 0..(nb * nb + 3) {
        let a = rng.gen_range(0..points.len() as u32);
        let b = (a + rng.gen_range(1..points.len() as u32)) % points.len() as u32;
        segments.push(Segment {
            a,
            b,
            line_id: rng.gen_range(-5..1_000_000_000_000),
        });
    }
    let levels_info = (0..levels)
        .map(|l| {
            let tris = triangles
                .iter()
                .filter(|t| t.first_level <= l && l <= t.last_level)
                .count() as u64;
            level(10.0 / (1 << l) as f64, 7.0 / (1 << l) as f64 + 0.1, 0, tris)
        })
        .collect();
    Pyramid {
        levels: levels_info,
        bounds: bounds_of(&points),
        meta: Meta {
            crs: None,
            sources: vec![],
            build_params: serde_json::json!({"seed": seed}),
        },
        points,
        point_first_level: pfl,
        triangles,
        edges,
        links,
        segments,
        footprint: vec![],
        flat: vec![],
    }
}

// ---- brute force, by separating axes ----

fn sign(a: Point3, b: Point3, x: f64, y: f64) -> i32 {
    let d = robust::orient2d(
        robust::Coord { x: a.x, y: a.y },
        robust::Coord { x: b.x, y: b.y },
        robust::Coord { x, y },
    );
    (d > 0.0) as i32 - (d < 0.0) as i32
}

fn axis_separated(pts: &[Point3], b: [f64; 4]) -> bool {
    pts.iter().all(|p| p.x < b[0])
        || pts.iter().all(|p| p.x > b[2])
        || pts.iter().all(|p| p.y < b[1])
        || pts.iter().all(|p| p.y > b[3])
}

fn corners(b: [f64; 4]) -> [(f64, f64); 4] {
    [(b[0], b[1]), (b[2], b[1]), (b[2], b[3]), (b[0], b[3])]
}

/// The box lies strictly on one side of line ab, the side opposite `other` (or either side
/// if `other` is on the line).
fn line_separates(a: Point3, b: Point3, other: i32, bx: [f64; 4]) -> bool {
    if a.x == b.x && a.y == b.y {
        return false;
    }
    let s: Vec<i32> = corners(bx).iter().map(|&(x, y)| sign(a, b, x, y)).collect();
    let all = |v: i32| s.iter().all(|&x| x == v);
    match other {
        0 => all(1) || all(-1),
        o => all(-o),
    }
}

pub fn brute_triangle(t: [Point3; 3], b: [f64; 4]) -> bool {
    if axis_separated(&t, b) {
        return false;
    }
    for i in 0..3 {
        let (p, q, r) = (t[i], t[(i + 1) % 3], t[(i + 2) % 3]);
        if line_separates(p, q, sign(p, q, r.x, r.y), b) {
            return false;
        }
    }
    true
}

pub fn brute_segment(p: Point3, q: Point3, b: [f64; 4]) -> bool {
    !axis_separated(&[p, q], b) && !line_separates(p, q, 0, b)
}

/// What `level_window` should return, computed over the pyramid in memory:
/// (triangle ids with vertices, vertex ids, constraints).
pub type Expected = (Vec<(u32, [u32; 3])>, Vec<u32>, Vec<(u32, u32, EdgeKind)>);

fn keep(b: Option<[f64; 4]>, f: impl Fn([f64; 4]) -> bool) -> bool {
    match b {
        None => true,
        Some(b) => f(b),
    }
}

pub fn brute_window(p: &Pyramid, k: u32, b: Option<[f64; 4]>) -> Expected {
    let at = |v: u32| p.points[v as usize];
    let tris: Vec<(u32, [u32; 3])> = p
        .level_triangles(k)
        .map(|t| (t, p.triangles[t as usize].v))
        .filter(|(_, v)| keep(b, |b| brute_triangle(v.map(at), b)))
        .collect();
    let edges: Vec<(u32, u32, EdgeKind)> = p
        .edges
        .iter()
        .filter(|e| e.first_level <= k && k <= e.last_level)
        .filter(|e| keep(b, |b| brute_segment(at(e.a), at(e.b), b)))
        .map(|e| (e.a, e.b, e.kind))
        .collect();
    let mut verts: Vec<u32> = tris
        .iter()
        .flat_map(|t| t.1)
        .chain(edges.iter().flat_map(|e| [e.0, e.1]))
        .collect();
    verts.sort_unstable();
    verts.dedup();
    (tris, verts, edges)
}

/// The triangles' corners and the edges' end points of a window as indices into its
/// vertices name the same points as its point ids.
pub fn assert_indices(m: &cdp_store::LevelMesh, what: &str) {
    let id = |i: u32| m.vertices[i as usize].0;
    let corners: Vec<[u32; 3]> = m.triangle_corners.iter().map(|c| c.map(id)).collect();
    let want: Vec<[u32; 3]> = m.triangles.iter().map(|t| t.1).collect();
    assert_eq!(corners, want, "{what}: corners");
    let ends: Vec<(u32, u32)> = m
        .constraint_ends
        .iter()
        .map(|e| (id(e[0]), id(e[1])))
        .collect();
    let want: Vec<(u32, u32)> = m.constraints.iter().map(|c| (c.0, c.1)).collect();
    assert_eq!(ends, want, "{what}: end points");
}

pub fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../data")
        .join(name)
}

/// The pyramid of `input` (and `breaklines`) at the default levels, as `cdp build` makes it.
pub fn pyramid_of(input: &str, breaklines: Option<&str>) -> Pyramid {
    let opts = cdp_io::ReadOptions {
        classes: None,
        duplicates: cdp_io::Duplicates::Mean,
    };
    let cloud = cdp_io::read_points(&data(input), &opts).unwrap();
    let lines = breaklines.map_or(Vec::new(), |b| {
        let set = cdp_io::read_breaklines(&data(b)).unwrap();
        set.lines.into_iter().map(Into::into).collect()
    });
    let opts = BuildOptions {
        breaklines: lines,
        grid: cloud.grid,
        ..Default::default()
    };
    build(&cloud.points, &opts, &mut |_| {}).unwrap()
}

/// Windows of every size over the data: random boxes from a few metres to half the extent,
/// boxes reduced to a vertex or to a horizontal or vertical line through one, and the whole
/// extent.
pub fn windows(p: &Pyramid, r: &mut ChaCha8Rng, n: usize) -> Vec<[f64; 4]> {
    let b = p.bounds;
    let (w, h) = (b.max_x - b.min_x, b.max_y - b.min_y);
    let mut out = vec![[b.min_x, b.min_y, b.max_x, b.max_y]];
    for i in 0..n {
        let f = 0.5f64.powf(1.0 + 9.0 * r.gen::<f64>());
        let (sw, sh) = (w * f, h * f * (0.5 + r.gen::<f64>()));
        let x = b.min_x - 0.05 * w + r.gen::<f64>() * 1.1 * w;
        let y = b.min_y - 0.05 * h + r.gen::<f64>() * 1.1 * h;
        out.push(match i % 8 {
            0 => {
                let q = p.points[r.gen_range(0..p.points.len())];
                [q.x, q.y, q.x, q.y]
            }
            1 => {
                let q = p.points[r.gen_range(0..p.points.len())];
                [q.x - sw, q.y, q.x + sw, q.y]
            }
            2 => {
                let q = p.points[r.gen_range(0..p.points.len())];
                [q.x, q.y - sh, q.x, q.y + sh]
            }
            _ => [x, y, x + sw, y + sh],
        });
    }
    out
}

/// Every query of the store `s` answers what the pyramid `p` in memory answers: all
/// levels whole and in many windows (triangles, vertices, constraints, counts), the edges
/// of each level, heights, the children of every triangle, triangles by id; and its index
/// check finds nothing, and it reads back as `p`.
pub fn assert_store_answers(name: &str, p: &Pyramid, s: &cdp_store::Store) {
    assert_eq!(s.check_index().unwrap(), Vec::<String>::new(), "{name}");
    assert_eq!(&s.read_pyramid().unwrap(), p, "{name}: read back");
    let index = Index::new(p);
    let mut r = ChaCha8Rng::seed_from_u64(12);
    let mut compared = 0usize;
    for k in 0..p.levels.len() as u32 {
        for b in std::iter::once(None).chain(windows(p, &mut r, 40).into_iter().map(Some)) {
            let m = s.level_window(k, b).unwrap();
            let (tris, verts, cons) = brute_window(p, k, b);
            assert_eq!(m.triangles, tris, "{name}: level {k} window {b:?}");
            if let Some(b) = b {
                let ids: Vec<u32> = m.triangles.iter().map(|t| t.0).collect();
                assert_eq!(ids, index.window(k, b), "{name}: level {k} window {b:?}");
                let count = s.count_window(k, b).unwrap();
                assert!(count >= ids.len() as u64);
                assert!(s.count_window_blocks(k, b).unwrap() >= count);
            }
            let ids: Vec<u32> = m.vertices.iter().map(|v| v.0).collect();
            assert_eq!(ids, verts, "{name}: level {k} window {b:?}");
            for (v, q) in &m.vertices {
                let want = p.points[*v as usize];
                assert_eq!(
                    [q.x, q.y, q.z].map(f64::to_bits),
                    [want.x, want.y, want.z].map(f64::to_bits),
                    "{name}: point {v}"
                );
            }
            assert_eq!(m.constraints, cons, "{name}: level {k} window {b:?}");
            assert_indices(&m, &format!("{name}: level {k} window {b:?}"));
            compared += m.triangles.len();
        }
        let edges: Vec<_> = p
            .edges
            .iter()
            .filter(|e| e.first_level <= k && k <= e.last_level)
            .cloned()
            .collect();
        assert_eq!(
            s.edges_of_level(k).unwrap(),
            edges,
            "{name}: edges of level {k}"
        );
        // Heights: random points, and points on vertices (exactly their z).
        let b = p.bounds;
        for i in 0..300 {
            let (x, y) = if i % 3 == 0 {
                let q = p.points[r.gen_range(0..p.points.len())];
                (q.x, q.y)
            } else {
                (
                    b.min_x + r.gen::<f64>() * (b.max_x - b.min_x),
                    b.min_y + r.gen::<f64>() * (b.max_y - b.min_y),
                )
            };
            let want = index.locate(k, x, y).and_then(|t| {
                let c = p.triangles[t as usize]
                    .v
                    .map(|v| p.points[v as usize])
                    .map(|q| [q.x, q.y, q.z]);
                height_in_triangle(c, Point::new(x, y))
            });
            let got = s.height(k, x, y).unwrap();
            assert_eq!(
                got.map(f64::to_bits),
                want.map(f64::to_bits),
                "{name}: height of level {k} at ({x}, {y})"
            );
        }
    }
    assert!(compared > 10_000, "{name}: {compared} triangles compared");
    for t in 0..p.triangles.len() as u32 {
        assert_eq!(
            s.children(t).unwrap(),
            index.children(t),
            "{name}: children of {t}"
        );
    }
    for t in (0..p.triangles.len() as u32).step_by(61) {
        let (tri, pts) = s.triangle(t).unwrap().unwrap();
        assert_eq!(tri, p.triangles[t as usize], "{name}: triangle {t}");
        assert_eq!(
            pts,
            tri.v.map(|v| p.points[v as usize]),
            "{name}: triangle {t}"
        );
    }
    assert!(s.triangle(p.triangles.len() as u32).unwrap().is_none());
}
