mod common;

use cdp_store::{write_pyramid, Point3, Pyramid, Store, StoreError, WriteOptions};
use common::{quadtree, square};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::Path;

fn write(path: &Path, p: &Pyramid) -> Store {
    write_pyramid(path, p, &WriteOptions::default(), &mut |_, _, _| {}).unwrap();
    Store::open(path).unwrap()
}

fn orient(a: Point3, b: Point3, x: f64, y: f64) -> f64 {
    robust::orient2d(
        robust::Coord { x: a.x, y: a.y },
        robust::Coord { x: b.x, y: b.y },
        robust::Coord { x, y },
    )
}

/// Brute force over all triangles of level k: the heights on the triangles whose closed
/// area contains (x, y), by triangle id, computed with areas in f64.
fn brute_heights(p: &Pyramid, k: u32, x: f64, y: f64) -> Vec<(u32, f64)> {
    let mut out = Vec::new();
    for t in p.level_triangles(k) {
        let v = p.triangles[t as usize].v.map(|i| p.points[i as usize]);
        let s = orient(v[0], v[1], v[2].x, v[2].y).signum();
        let d = [
            s * orient(v[1], v[2], x, y),
            s * orient(v[2], v[0], x, y),
            s * orient(v[0], v[1], x, y),
        ];
        if s == 0.0 || d.iter().any(|&d| d < 0.0) {
            continue;
        }
        // Plane through the three vertices, evaluated at (x, y).
        let (ux, uy, uz) = (v[1].x - v[0].x, v[1].y - v[0].y, v[1].z - v[0].z);
        let (wx, wy, wz) = (v[2].x - v[0].x, v[2].y - v[0].y, v[2].z - v[0].z);
        let (nx, ny, nz) = (uy * wz - uz * wy, uz * wx - ux * wz, ux * wy - uy * wx);
        let z = v[0].z - (nx * (x - v[0].x) + ny * (y - v[0].y)) / nz;
        out.push((t, z));
    }
    out
}

fn check_point(s: &Store, p: &Pyramid, k: u32, x: f64, y: f64) -> bool {
    let got = s.height(k, x, y).unwrap();
    let want = brute_heights(p, k, x, y);
    match (got, want.first()) {
        (None, None) => false,
        (Some(z), Some(&(t, zb))) => {
            // The store uses the smallest id: compare with that triangle's plane.
            assert!(
                (z - zb).abs() <= 1e-6 * (1.0 + zb.abs()),
                "level {k} ({x}, {y}): store {z}, triangle {t} {zb}"
            );
            true
        }
        (got, want) => panic!("level {k} ({x}, {y}): store {got:?}, brute force {want:?}"),
    }
}

#[test]
fn square_heights() {
    let dir = tempfile::tempdir().unwrap();
    let p = square();
    let s = write(&dir.path().join("s.cdp"), &p);
    // Level 0: triangles (0,0,1) (10,0,2) (10,10,3) and (0,0,1) (10,10,3) (0,10,4).
    assert_eq!(s.height(0, 0.0, 0.0).unwrap(), Some(1.0));
    assert_eq!(s.height(0, 10.0, 0.0).unwrap(), Some(2.0));
    assert_eq!(s.height(0, 5.0, 5.0).unwrap(), Some(2.0)); // on the diagonal
    assert_eq!(s.height(0, 5.0, 0.0).unwrap(), Some(1.5));
    assert_eq!(s.height(0, 0.0, 5.0).unwrap(), Some(2.5));
    // Level 1: the centre vertex (5,5) has z 9.5.
    assert_eq!(s.height(1, 5.0, 5.0).unwrap(), Some(9.5));
    assert_eq!(s.height(1, 2.5, 2.5).unwrap(), Some((1.0 + 9.5) / 2.0));
    // Outside the hull, on and just off its boundary.
    assert_eq!(s.height(0, 10.0, 10.0 + 1e-9).unwrap(), None);
    assert_eq!(s.height(1, -1.0, 5.0).unwrap(), None);
    assert_eq!(s.height(1, 10.0, 10.0).unwrap(), Some(3.0));
    assert!(matches!(
        s.height(2, 1.0, 1.0),
        Err(StoreError::NoSuchLevel {
            level: 2,
            levels: 2
        })
    ));
    assert!(matches!(
        s.height(0, f64::NAN, 1.0),
        Err(StoreError::InvalidPoint { .. })
    ));
}

#[test]
fn heights_match_brute_force() {
    let dir = tempfile::tempdir().unwrap();
    let p = quadtree(3, 8, 4, 0.5);
    let s = write(&dir.path().join("q.cdp"), &p);
    let b = p.bounds;
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for k in 0..p.levels.len() as u32 {
        let mut inside = 0;
        // Random points over (a bit more than) the bounds.
        for _ in 0..400 {
            let x = rng.gen_range(b.min_x - 1.0..b.max_x + 1.0);
            let y = rng.gen_range(b.min_y - 1.0..b.max_y + 1.0);
            inside += check_point(&s, &p, k, x, y) as usize;
        }
        assert!(inside > 300, "level {k}: {inside}");
        // Vertices: exactly their height. Edge midpoints: on the boundary of triangles.
        for t in p.level_triangles(k).step_by(5) {
            let v = p.triangles[t as usize].v.map(|i| p.points[i as usize]);
            for (i, q) in v.into_iter().enumerate() {
                check_point(&s, &p, k, q.x, q.y);
                // The quadtree has hanging vertices: exact only where this triangle is
                // the first one containing the vertex.
                if brute_heights(&p, k, q.x, q.y)[0].0 == t {
                    assert_eq!(s.height(k, q.x, q.y).unwrap(), Some(q.z), "{t} {i}");
                }
            }
            let (m, n) = (v[0], v[1]);
            check_point(&s, &p, k, (m.x + n.x) / 2.0, (m.y + n.y) / 2.0);
        }
    }
}

fn corrupt(path: &Path, sql: &str) {
    let c = rusqlite::Connection::open(path).unwrap();
    c.execute_batch("PRAGMA foreign_keys = OFF;").unwrap();
    c.execute_batch(sql).unwrap();
}

#[test]
fn index_check_passes_on_written_files() {
    let dir = tempfile::tempdir().unwrap();
    for (name, p) in [("s.cdp", square()), ("q.cdp", quadtree(5, 8, 4, 0.5))] {
        let s = write(&dir.path().join(name), &p);
        assert_eq!(s.check_index().unwrap(), Vec::<String>::new(), "{name}");
    }
}

#[test]
fn index_check_finds_corruption() {
    let dir = tempfile::tempdir().unwrap();
    let p = quadtree(5, 8, 4, 0.5);
    let path = dir.path().join("q.cdp");
    drop(write(&path, &p));
    let blocks: Vec<i64> = {
        let c = rusqlite::Connection::open(&path).unwrap();
        let mut st = c
            .prepare("SELECT first_id FROM triangle_blocks ORDER BY first_id")
            .unwrap();
        let ids = st.query_map([], |r| r.get(0)).unwrap();
        ids.collect::<Result<_, _>>().unwrap()
    };
    assert!(blocks.len() >= 3 && p.edges.len() > 4, "{blocks:?}");
    let (b0, b1, b2) = (blocks[0], blocks[1], blocks[2]);
    let cases: Vec<(String, String)> = vec![
        (
            format!("DELETE FROM triangle_blocks_rtree WHERE id = {b1};"),
            format!("triangle block {b1}: no entry in triangle_blocks_rtree"),
        ),
        (
            format!("UPDATE triangle_blocks SET first_level = first_level + 1, last_level = last_level + 1 WHERE first_id = {b0};"),
            format!("triangle block {b0}: triangle_blocks_rtree level range"),
        ),
        (
            format!("UPDATE triangle_blocks_rtree SET min_x = max_x WHERE id = {b2};"),
            format!("triangle block {b2}: triangle_blocks_rtree box"),
        ),
        (
            "INSERT INTO triangle_blocks_rtree VALUES (1000000, 0, 1, 0, 1, 0, 0);".into(),
            "triangle_blocks_rtree: entry 1000000 has no block".into(),
        ),
        (
            format!("DELETE FROM triangle_blocks WHERE first_id = {b1};"),
            format!("triangle block {b2}: starts at {b2}, the blocks before end at {b1}"),
        ),
        (
            format!("UPDATE triangle_blocks SET mesh = x'00' WHERE first_id = {b0};"),
            format!("triangle block {b0}: mesh: not a zstd frame"),
        ),
        (
            format!("UPDATE triangle_blocks SET children = (SELECT children FROM triangle_blocks WHERE first_id = {b1}) WHERE first_id = {b0};"),
            "the blocks hold".into(),
        ),
        (
            "UPDATE point_chunks SET data = x'00' WHERE first_id = 0;".into(),
            "point chunk 0: not a zstd frame".into(),
        ),
        (
            "UPDATE edges SET first_level = first_level + 1, last_level = last_level + 1 WHERE id = 4;".into(),
            "edge 4: edges_rtree level range".into(),
        ),
        (
            "DELETE FROM edges_rtree WHERE id = 2;".into(),
            "edge 2: no entry in edges_rtree".into(),
        ),
        (
            "UPDATE edges SET ax = ax + 1000 WHERE id = 3;".into(),
            "edge 3: end point".into(),
        ),
    ];
    for (i, (sql, want)) in cases.iter().enumerate() {
        let path = dir.path().join(format!("c{i}.cdp"));
        drop(write(&path, &p));
        corrupt(&path, sql);
        let msgs = Store::open(&path).unwrap().check_index().unwrap();
        assert!(
            msgs.iter().any(|m| m.starts_with(want.as_str())),
            "{sql}: {msgs:#?}"
        );
    }
}
