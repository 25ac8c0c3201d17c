//! Every query of a stored pyramid answers what the pyramid in memory answers, on the
//! sample data of `data/`: jacksboro with its streams, the valley with its breaklines and
//! the LAZ sample, all levels, many windows. The windows' expected triangles and edges come
//! from the brute-force filter of `common` (its own predicates); ids and children from
//! `cdp_pyramid::query::Index`.

mod common;

use cdp_pyramid::geom::{height_in_triangle, Point};
use cdp_pyramid::{build, BuildOptions, Index, Pyramid};
use cdp_store::{write_pyramid, Store, WriteOptions};
use common::brute_window;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::{Path, PathBuf};

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../data")
        .join(name)
}

/// The pyramid of `input` (and `breaklines`) at the default levels, as `cdp build` makes it.
fn pyramid_of(input: &str, breaklines: Option<&str>) -> Pyramid {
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
fn windows(p: &Pyramid, r: &mut ChaCha8Rng, n: usize) -> Vec<[f64; 4]> {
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

fn assert_queries_match(name: &str, p: &Pyramid) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join(format!("{name}.cdp"));
    write_pyramid(&path, p, &WriteOptions::default(), &mut |_, _, _| {}).unwrap();
    let s = Store::open(&path).unwrap();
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
            common::assert_indices(&m, &format!("{name}: level {k} window {b:?}"));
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

#[test]
fn jacksboro_with_streams_answers_as_in_memory() {
    let p = pyramid_of("jacksboro.tif", Some("jacksboro-streams.geojson"));
    assert!(!p.edges.is_empty());
    assert_queries_match("jacksboro", &p);
}

#[test]
fn valley_with_breaklines_answers_as_in_memory() {
    let p = pyramid_of("valley.tif", Some("valley-breaklines.geojson"));
    assert!(!p.edges.is_empty());
    assert_queries_match("valley", &p);
}

#[test]
fn laz_sample_answers_as_in_memory() {
    let p = pyramid_of("autzen_trim.laz", None);
    assert_queries_match("autzen", &p);
}
