mod common;

use cdp_store::{
    write_pyramid, Bounds, ConstraintEdge, Counts, EdgeKind, Meta, Pyramid, Store, StoreError,
    WriteOptions, WriteStage,
};
use common::{quadtree, square};
use std::path::Path;

fn write(path: &Path, p: &Pyramid) {
    write_pyramid(path, p, &WriteOptions::default(), &mut |_, _, _| {}).unwrap();
}

/// Writes `p` at `path` and opens the file.
fn write_open(path: &Path, p: &Pyramid) -> Store {
    write(path, p);
    Store::open(path).unwrap()
}

#[test]
fn square_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("square.cdp");
    let p = square();
    let s = write_open(&path, &p);
    assert_eq!(s.read_pyramid().unwrap(), p);
    let info = s.info();
    assert_eq!(info.levels, p.levels);
    assert_eq!(info.bounds, p.bounds);
    assert_eq!(info.meta, p.meta);
    assert_eq!(
        info.counts,
        Counts {
            points: 6,
            triangles: 6,
            edges: 4,
            links: 4,
            segments: 2,
            footprint_rings: 0,
            footprint_vertices: 0,
        }
    );
    assert_eq!(info.format_version, 3);
    assert_eq!(info.file_size, std::fs::metadata(&path).unwrap().len());
    assert_eq!(info.created_at.len(), "2026-01-01T00:00:00Z".len());
    assert!(info.generator.as_deref().unwrap().starts_with("cdp-store"));
}

#[test]
fn quadtree_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("q.cdp");
    let p = quadtree(1, 6, 4, 0.5);
    assert!(p.triangles.len() > 200 && !p.links.is_empty());
    let s = write_open(&path, &p);
    assert_eq!(s.read_pyramid().unwrap(), p);
    assert!(p.segments.len() > 10);
    assert_eq!(s.segments().unwrap(), p.segments);
    assert_eq!(s.info().counts.segments, p.segments.len() as u64);
}

#[test]
fn segments_and_edges_of_level() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("square.cdp");
    let p = square();
    let s = write_open(&path, &p);
    assert_eq!(s.segments().unwrap(), p.segments);
    assert_eq!(
        s.edges_of_level(0).unwrap(),
        vec![p.edges[0].clone(), p.edges[1].clone()]
    );
    assert_eq!(s.edges_of_level(0).unwrap()[1].line_ids, vec![8, 9]);
    assert_eq!(
        s.edges_of_level(1).unwrap(),
        vec![p.edges[0].clone(), p.edges[2].clone(), p.edges[3].clone()]
    );
    assert!(matches!(
        s.edges_of_level(2),
        Err(StoreError::NoSuchLevel {
            level: 2,
            levels: 2
        })
    ));

    // No segments at all.
    let path = dir.path().join("nosegments.cdp");
    let mut p = square();
    p.segments.clear();
    let s = write_open(&path, &p);
    assert_eq!(s.segments().unwrap(), vec![]);
    assert_eq!(s.info().counts.segments, 0);
    assert_eq!(s.read_pyramid().unwrap(), p);

    let q = quadtree(7, 5, 4, 0.6);
    let path = dir.path().join("q.cdp");
    let s = write_open(&path, &q);
    for k in 0..q.levels.len() as u32 {
        let want: Vec<ConstraintEdge> = q
            .edges
            .iter()
            .filter(|e| e.first_level <= k && k <= e.last_level)
            .cloned()
            .collect();
        assert!(!want.is_empty());
        let got = s.edges_of_level(k).unwrap();
        assert_eq!(got, want, "level {k}");
        // The same edges as the level's mesh, in the same order.
        let m = s.level_window(k, None).unwrap();
        let abk: Vec<_> = got.iter().map(|e| (e.a, e.b, e.kind)).collect();
        assert_eq!(abk, m.constraints, "level {k}");
    }
}

#[test]
fn empty_pyramid_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("empty.cdp");
    let p = Pyramid {
        levels: vec![],
        bounds: common::bounds_of(&[]),
        meta: Meta::default(),
        points: vec![],
        point_first_level: vec![],
        triangles: vec![],
        edges: vec![],
        links: vec![],
        segments: vec![],
        footprint: vec![],
        flat: vec![],
    };
    assert_eq!(p.bounds.min_x, f64::INFINITY);
    let s = write_open(&path, &p);
    assert_eq!(s.read_pyramid().unwrap(), p);
    assert!(matches!(
        s.level_window(0, None),
        Err(StoreError::NoSuchLevel {
            level: 0,
            levels: 0
        })
    ));
}

#[test]
fn footprint_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("fp.cdp");
    let mut p = square();
    p.footprint = vec![
        cdp_store::Ring {
            line_id: 7,
            points: vec![0, 1, 2],
        },
        cdp_store::Ring {
            line_id: -3,
            points: vec![3, 2, 1, 0],
        },
    ];
    let s = write_open(&path, &p);
    let mut want = p.footprint.clone();
    want.sort_by_key(|r| r.line_id);
    assert_eq!(s.footprint().unwrap(), want);
}

#[test]
fn replace_areas_round_trip_through_their_meta_key() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("flat.cdp");
    let mut p = square();
    p.flat = vec![cdp_pyramid::FlatArea {
        height: 187.25,
        rings: vec![cdp_store::Ring {
            line_id: 4,
            points: vec![0, 1, 2],
        }],
    }];
    let s = write_open(&path, &p);
    assert_eq!(s.info().flat, p.flat);
    assert_eq!(s.read_pyramid().unwrap().flat, p.flat);
    // Without replace areas the key is not written.
    let plain = dir.path().join("plain.cdp");
    let s = write_open(&plain, &square());
    assert!(s.info().flat.is_empty());
    let conn = rusqlite::Connection::open(&plain).unwrap();
    let n: i64 = conn
        .query_row(
            "SELECT count(*) FROM meta WHERE key = 'flat_areas'",
            [],
            |r| r.get(0),
        )
        .unwrap();
    assert_eq!(n, 0);
}

#[test]
fn awkward_floats_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("f.cdp");
    let mut p = square();
    p.points[0].x = 0.1 + 0.2;
    p.points[1].z = -0.0;
    p.points[2].y = 1e-300;
    p.levels[0].rmse = f64::INFINITY;
    p.levels[1].epsilon = 1.0 / 3.0;
    p.bounds = Bounds {
        max_z: f64::NEG_INFINITY,
        ..p.bounds
    };
    p.meta.build_params = serde_json::json!({"e": [0.1, 1e-7, 12345.678901234567], "n": u64::MAX});
    p.meta.crs = Some(String::new());
    write(&path, &p);
    let back = Store::open(&path).unwrap().read_pyramid().unwrap();
    assert_eq!(back, p);
    // Coordinates are stored as their bits: even -0.0 comes back as it was, from the
    // point chunks and from the blocks.
    assert_eq!(back.points[1].z.to_bits(), (-0.0f64).to_bits());
    let s = Store::open(&path).unwrap();
    let m = s.level_window(0, None).unwrap();
    let (_, q) = m.vertices.iter().find(|v| v.0 == 1).unwrap();
    assert_eq!(q.z.to_bits(), (-0.0f64).to_bits());
    assert_eq!(q.x.to_bits(), p.points[1].x.to_bits());
}

#[test]
fn children_and_triangle() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("square.cdp");
    let p = square();
    let s = write_open(&path, &p);
    assert_eq!(s.children(0).unwrap(), vec![2, 3]);
    assert_eq!(s.children(1).unwrap(), vec![4, 5]);
    assert_eq!(s.children(4).unwrap(), Vec::<u32>::new());
    assert!(matches!(
        s.children(6),
        Err(StoreError::NoSuchTriangle { id: 6, count: 6 })
    ));
    let (t, v) = s.triangle(3).unwrap().unwrap();
    assert_eq!(t, p.triangles[3]);
    assert_eq!(v, [p.points[1], p.points[2], p.points[4]]);
    assert_eq!(s.triangle(6).unwrap(), None);

    let q = quadtree(3, 4, 4, 0.6);
    let path = dir.path().join("q.cdp");
    let s = write_open(&path, &q);
    for t in 0..q.triangles.len() as u32 {
        let want: Vec<u32> = q
            .links
            .iter()
            .filter(|l| l.parent == t)
            .map(|l| l.child)
            .collect();
        assert_eq!(s.children(t).unwrap(), want);
        assert_eq!(s.triangle(t).unwrap().unwrap().0, q.triangles[t as usize]);
    }
}

#[test]
fn square_level_windows() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("square.cdp");
    let s = write_open(&path, &square());

    let m = s.level_window(0, None).unwrap();
    assert_eq!((m.level, m.epsilon, m.max_error), (0, 4.0, 3.75));
    assert_eq!(m.triangles, vec![(0, [0, 1, 2]), (1, [0, 2, 3])]);
    assert_eq!(
        m.vertices.iter().map(|v| v.0).collect::<Vec<_>>(),
        vec![0, 1, 2, 3]
    );
    assert_eq!(m.vertices[2].1, common::pt(10.0, 10.0, 3.0));
    assert_eq!(
        m.constraints,
        vec![(0, 1, EdgeKind::Real), (0, 2, EdgeKind::Generalized)]
    );

    let m = s.level_window(1, None).unwrap();
    assert_eq!(
        m.triangles.iter().map(|t| t.0).collect::<Vec<_>>(),
        vec![2, 3, 4, 5]
    );
    assert_eq!(m.vertices.len(), 5);
    assert_eq!(m.constraints.len(), 3);

    // A window in the lower-right corner only meets triangle 3 on level 1 ...
    let m = s.level_window(1, Some([8.0, 4.0, 9.0, 6.0])).unwrap();
    assert_eq!(m.triangles, vec![(3, [1, 2, 4])]);
    assert_eq!(
        m.vertices.iter().map(|v| v.0).collect::<Vec<_>>(),
        vec![1, 2, 4]
    );
    assert!(m.constraints.is_empty());
    // ... and triangle 0 on level 0.
    let m = s.level_window(0, Some([8.0, 4.0, 9.0, 6.0])).unwrap();
    assert_eq!(m.triangles, vec![(0, [0, 1, 2])]);
    // Touching the centre point: all four level-1 triangles (closed).
    let m = s.level_window(1, Some([5.0, 5.0, 5.0, 5.0])).unwrap();
    assert_eq!(m.triangles.len(), 4);
    assert_eq!(m.constraints.len(), 2);
    // Outside.
    let m = s.level_window(1, Some([10.5, 0.0, 11.0, 1.0])).unwrap();
    assert!(m.triangles.is_empty() && m.vertices.is_empty() && m.constraints.is_empty());
    // Box containing the whole square.
    let m = s.level_window(0, Some([-1.0, -1.0, 11.0, 11.0])).unwrap();
    assert_eq!(m, s.level_window(0, None).unwrap());

    assert!(s.count_window(1, [8.0, 4.0, 9.0, 6.0]).unwrap() >= 1);
    assert!(matches!(
        s.level_window(2, None),
        Err(StoreError::NoSuchLevel {
            level: 2,
            levels: 2
        })
    ));
    for bad in [
        [1.0, 0.0, 0.0, 1.0],
        [0.0, 0.0, f64::NAN, 1.0],
        [0.0, 0.0, f64::INFINITY, 1.0],
    ] {
        assert!(matches!(
            s.level_window(0, Some(bad)),
            Err(StoreError::InvalidWindow(_))
        ));
        assert!(matches!(
            s.count_window(0, bad),
            Err(StoreError::InvalidWindow(_))
        ));
    }
}

#[test]
fn progress_is_reported() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("q.cdp");
    let p = quadtree(2, 4, 3, 0.5);
    let mut seen: Vec<(WriteStage, u64, u64)> = Vec::new();
    write_pyramid(&path, &p, &WriteOptions::default(), &mut |s, d, t| {
        seen.push((s, d, t))
    })
    .unwrap();
    let stages = [
        (WriteStage::Points, p.points.len()),
        (WriteStage::Triangles, p.triangles.len()),
        (WriteStage::Edges, p.edges.len()),
        (WriteStage::Finish, 1),
    ];
    for (st, n) in stages {
        let n = n as u64;
        assert!(seen.contains(&(st, 0, n)), "{st:?} start");
        assert!(seen.contains(&(st, n, n)), "{st:?} end");
    }
    assert_eq!(seen.last(), Some(&(WriteStage::Finish, 1, 1)));
}

#[test]
fn progress_at_least_every_65536_rows() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("q.cdp");
    let mut p = quadtree(5, 20, 4, 1.0);
    while p.points.len() < 140_000 {
        let q = p.points[p.points.len() % 1000];
        p.points.push(q);
        p.point_first_level.push(None);
    }
    let mut seen: Vec<(WriteStage, u64, u64)> = Vec::new();
    write_pyramid(&path, &p, &WriteOptions::default(), &mut |s, d, t| {
        seen.push((s, d, t))
    })
    .unwrap();
    // Each stage: from 0 to its total, ascending, no step longer than 65536 rows (plus
    // the last block's), in the order of the stages.
    let order = [
        (WriteStage::Points, p.points.len()),
        (WriteStage::Triangles, p.triangles.len()),
        (WriteStage::Edges, p.edges.len()),
        (WriteStage::Finish, 1),
    ];
    let mut at = 0;
    for (st, n) in order {
        let n = n as u64;
        let mine: Vec<u64> = seen[at..]
            .iter()
            .take_while(|s| s.0 == st)
            .map(|s| {
                assert_eq!(s.2, n, "{st:?} total");
                s.1
            })
            .collect();
        at += mine.len();
        assert_eq!(mine.first(), Some(&0), "{st:?} starts at 0");
        assert_eq!(mine.last(), Some(&n), "{st:?} ends at its total");
        assert!(
            mine.windows(2)
                .all(|w| w[0] < w[1] && w[1] - w[0] <= 65536 + 1024),
            "{st:?}: {mine:?}"
        );
    }
    assert_eq!(at, seen.len());
    assert!(p.triangles.len() > 65536 && p.points.len() > 65536);
    assert_eq!(Store::open(&path).unwrap().read_pyramid().unwrap(), p);
}

#[test]
fn stores_are_send_and_work_from_threads() {
    fn assert_send<T: Send>() {}
    assert_send::<Store>();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("q.cdp");
    let p = quadtree(4, 5, 4, 0.5);
    write(&path, &p);
    let want = Store::open(&path).unwrap().level_window(3, None).unwrap();
    let handed = Store::open(&path).unwrap();
    std::thread::scope(|sc| {
        let hs: Vec<_> = (0..4)
            .map(|_| {
                sc.spawn(|| {
                    let s = Store::open(&path).unwrap();
                    for _ in 0..5 {
                        assert_eq!(s.level_window(3, None).unwrap(), want);
                    }
                })
            })
            .collect();
        let h = sc.spawn(move || handed.read_pyramid().unwrap());
        assert_eq!(h.join().unwrap(), p);
        for h in hs {
            h.join().unwrap();
        }
    });
}

#[test]
fn rtrees_are_valid_sqlite_rtrees_with_one_entry_per_block_and_edge() {
    let dir = tempfile::tempdir().unwrap();
    for (name, p) in [
        ("square", square()),
        ("small", quadtree(2, 2, 2, 0.5)),
        ("two_levels", quadtree(3, 12, 3, 0.5)),
        ("deep", quadtree(4, 24, 4, 0.7)),
    ] {
        let path = dir.path().join(format!("{name}.cdp"));
        write(&path, &p);
        let c = rusqlite::Connection::open(&path).unwrap();
        let count = |sql: &str| -> i64 { c.query_row(sql, [], |r| r.get(0)).unwrap() };
        for t in ["triangle_blocks_rtree", "edges_rtree"] {
            let check: String = c
                .query_row(&format!("SELECT rtreecheck('{t}')"), [], |r| r.get(0))
                .unwrap();
            assert_eq!(check, "ok", "{name} {t}");
        }
        assert_eq!(
            count("SELECT count(*) FROM triangle_blocks_rtree"),
            count("SELECT count(*) FROM triangle_blocks"),
            "{name}"
        );
        assert_eq!(
            count("SELECT count(*) FROM triangle_blocks_rtree AS r JOIN triangle_blocks AS b ON b.first_id = r.id"),
            count("SELECT count(*) FROM triangle_blocks"),
            "{name}"
        );
        assert_eq!(
            count("SELECT count(*) FROM edges_rtree") as usize,
            p.edges.len()
        );
        assert_eq!(
            count("SELECT coalesce(sum(count), 0) FROM triangle_blocks") as usize,
            p.triangles.len()
        );
    }
}
