mod common;

use cdp_store::{temp_path, write_pyramid, Pyramid, Store, StoreError, WriteOptions, WriteStage};
use common::{quadtree, square};
use std::path::{Path, PathBuf};

fn write(path: &Path, p: &Pyramid, force: bool) -> Result<(), StoreError> {
    write_pyramid(
        path,
        p,
        &WriteOptions {
            force,
            ..Default::default()
        },
        &mut |_, _, _| {},
    )
}

fn entries(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

/// A copy of the pyramid file `path` at `to`, changed by `sql`.
fn altered(path: &Path, to: &Path, sql: &str) -> PathBuf {
    std::fs::copy(path, to).unwrap();
    rusqlite::Connection::open(to)
        .unwrap()
        .execute_batch(sql)
        .unwrap();
    to.to_path_buf()
}

/// A tempdir holding `p.cdp`, the square pyramid, and that file's bytes.
fn square_file() -> (tempfile::TempDir, PathBuf, Vec<u8>) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("p.cdp");
    write(&path, &square(), false).unwrap();
    let before = std::fs::read(&path).unwrap();
    (dir, path, before)
}

/// `p.cdp` still holds `before` and is alone in `dir`.
fn assert_untouched(dir: &Path, path: &Path, before: &[u8]) {
    assert_eq!(std::fs::read(path).unwrap(), before);
    assert_eq!(entries(dir), vec!["p.cdp"]);
}

fn not_a_pyramid(r: Result<Store, StoreError>) -> String {
    match r {
        Err(e @ StoreError::NotAPyramid { .. }) => e.to_string(),
        other => panic!("expected NotAPyramid, got {other:?}"),
    }
}

#[test]
fn refuses_to_overwrite_without_force() {
    let (dir, path, before) = square_file();
    let q = quadtree(1, 3, 3, 0.5);
    let mut called = false;
    let r = write_pyramid(
        &path,
        &q,
        &WriteOptions {
            force: false,
            ..Default::default()
        },
        &mut |_, _, _| called = true,
    );
    assert!(
        matches!(r, Err(StoreError::Exists(ref p)) if p == &path),
        "{r:?}"
    );
    assert!(!called, "no work before the existence check");
    assert_untouched(dir.path(), &path, &before);

    write(&path, &q, true).unwrap();
    assert_eq!(Store::open(&path).unwrap().read_pyramid().unwrap(), q);
    assert_eq!(entries(dir.path()), vec!["p.cdp"]);
}

/// What the message names, the pyramid to start from, and how to spoil it.
type Spoiled = (&'static str, fn() -> Pyramid, fn(&mut Pyramid));

#[test]
fn invalid_data_leaves_destination_untouched() {
    let (dir, path, before) = square_file();

    let quad = || quadtree(2, 3, 3, 0.5);
    let cases: [Spoiled; 11] = [
        ("triangle 5 refers to point", quad, |p| {
            p.triangles[5].v[1] = p.points.len() as u32
        }),
        ("edge 1 refers to point 99", square, |p| p.edges[1].b = 99),
        ("link 2", square, |p| p.links[2].child = 6),
        ("not sorted", square, |p| p.links.swap(0, 1)),
        ("triangle 2: lifetime [1, 2]", square, |p| {
            p.triangles[2].last_level = 2
        }),
        ("edge 0: lifetime [1, 0]", square, |p| {
            p.edges[0].first_level = 1;
            p.edges[0].last_level = 0;
        }),
        ("point_first_level", square, |p| {
            p.point_first_level.pop();
        }),
        ("point 3 has a non-finite", square, |p| {
            p.points[3].z = f64::NAN
        }),
        ("segment 1 refers to point 6", square, |p| {
            p.segments[1].b = 6
        }),
        ("segment 4 refers to point 4294967295", quad, |p| {
            p.segments[4].a = u32::MAX
        }),
        ("segment 0 has both end points 0", square, |p| {
            p.segments[0].b = p.segments[0].a
        }),
    ];
    for (msg, base, spoil) in cases {
        let mut p = base();
        spoil(&mut p);
        let e = write(&path, &p, true).unwrap_err();
        assert!(matches!(e, StoreError::Invalid(_)), "{e:?}");
        assert!(e.to_string().contains(msg), "{e} should mention {msg:?}");
        assert_untouched(dir.path(), &path, &before);
    }
    // And a failed first write leaves nothing at all.
    let fresh = dir.path().join("fresh.cdp");
    let mut p = square();
    p.triangles[0].v[0] = 100;
    assert!(write(&fresh, &p, false).is_err());
    assert_eq!(entries(dir.path()), vec!["p.cdp"]);
}

#[test]
fn a_write_dying_midway_leaves_no_temp_and_the_old_file() {
    let (dir, path, before) = square_file();
    let q = quadtree(5, 4, 3, 0.5);
    let tmp = temp_path(&path);
    let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        write_pyramid(
            &path,
            &q,
            &WriteOptions {
                force: true,
                ..Default::default()
            },
            &mut |s, _, _| {
                if s == WriteStage::Edges {
                    assert!(tmp.exists(), "writing to the temporary file");
                    panic!("killed");
                }
            },
        )
    }));
    assert!(r.is_err());
    assert_untouched(dir.path(), &path, &before);
}

#[test]
fn open_refuses_what_is_not_a_complete_pyramid() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();

    // Not SQLite at all.
    let text = d.join("text.cdp");
    std::fs::write(&text, "x y z\n1 2 3\n".repeat(100)).unwrap();
    let e = not_a_pyramid(Store::open(&text));
    assert!(e.contains("not an SQLite database"), "{e}");

    // An empty file.
    let empty = d.join("empty.cdp");
    std::fs::write(&empty, "").unwrap();
    not_a_pyramid(Store::open(&empty));

    // Some other SQLite file.
    let other = d.join("other.sqlite");
    {
        let c = rusqlite::Connection::open(&other).unwrap();
        c.execute_batch("CREATE TABLE meta(key TEXT PRIMARY KEY, value TEXT); INSERT INTO meta VALUES ('format_version', '1');")
            .unwrap();
    }
    let e = not_a_pyramid(Store::open(&other));
    assert!(e.contains("application_id is 0x0"), "{e}");

    // Missing files and directories.
    assert!(matches!(
        Store::open(&d.join("nope.cdp")),
        Err(StoreError::Io { .. })
    ));
    not_a_pyramid(Store::open(d));

    // The temporary file of a write killed before the end: snapshot it midway.
    let path = d.join("p.cdp");
    let snap = d.join("snapshot.cdp");
    let q = quadtree(6, 4, 3, 0.5);
    write_pyramid(&path, &q, &WriteOptions::default(), &mut |s, done, _| {
        if s == WriteStage::Edges && done == 0 {
            std::fs::copy(temp_path(&path), &snap).unwrap();
        }
    })
    .unwrap();
    not_a_pyramid(Store::open(&snap));

    // A complete file whose meta is then emptied, or lacks one key.
    for (name, sql) in [
        ("nometa.cdp", "DELETE FROM meta"),
        ("nocounts.cdp", "DELETE FROM meta WHERE key = 'counts'"),
        ("nolevels.cdp", "DELETE FROM meta WHERE key = 'levels'"),
        ("noblocks.cdp", "DROP TABLE triangle_blocks"),
        ("nochunks.cdp", "DROP TABLE point_chunks"),
        ("nosegments.cdp", "DROP TABLE segments"),
    ] {
        let f = altered(&path, &d.join(name), sql);
        let e = not_a_pyramid(Store::open(&f));
        assert!(e.contains("incomplete"), "{e}");
    }

    // Another format version.
    let f = altered(&path, &d.join("v4.cdp"), "PRAGMA user_version = 4");
    assert!(matches!(
        Store::open(&f),
        Err(StoreError::UnsupportedVersion {
            found: 4,
            supported: 3,
            ..
        })
    ));
    let f = altered(
        &path,
        &d.join("fv4.cdp"),
        "UPDATE meta SET value = '4' WHERE key = 'format_version'",
    );
    assert!(matches!(
        Store::open(&f),
        Err(StoreError::UnsupportedVersion { found: 4, .. })
    ));

    // Counts that do not match the tables.
    let f = altered(
        &path,
        &d.join("badcounts.cdp"),
        "DELETE FROM triangle_blocks WHERE first_id = (SELECT max(first_id) FROM triangle_blocks)",
    );
    assert!(matches!(Store::open(&f), Err(StoreError::Corrupt(_))));
    for (name, sql, msg) in [
        (
            "badsegments.cdp",
            "DELETE FROM segments WHERE id = (SELECT max(id) FROM segments)",
            "segments",
        ),
        (
            "nosegmentcount.cdp",
            "UPDATE meta SET value = json_remove(value, '$.segments') WHERE key = 'counts'",
            "no integer \"segments\"",
        ),
    ] {
        let f = altered(&path, &d.join(name), sql);
        match Store::open(&f) {
            Err(e @ StoreError::Corrupt(_)) => assert!(e.to_string().contains(msg), "{e}"),
            other => panic!("{name}: expected Corrupt, got {other:?}"),
        }
    }
    // Segment ids that are not dense (the count and the largest id still agree).
    let f = altered(
        &path,
        &d.join("sparsesegments.cdp"),
        "DELETE FROM segments WHERE id = 1",
    );
    let s = Store::open(&f).unwrap();
    for e in [s.segments().unwrap_err(), s.read_pyramid().unwrap_err()] {
        assert!(matches!(e, StoreError::Corrupt(_)), "{e:?}");
        assert!(e.to_string().contains("segments: id 2 where 1"), "{e}");
    }

    // The complete file still opens.
    assert_eq!(Store::open(&path).unwrap().read_pyramid().unwrap(), q);
}

#[cfg(unix)]
#[test]
fn opens_a_read_only_file() {
    use std::os::unix::fs::PermissionsExt;
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("ro.cdp");
    let p = quadtree(8, 4, 3, 0.5);
    write(&path, &p, false).unwrap();
    std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o444)).unwrap();
    let s = Store::open(&path).unwrap();
    assert_eq!(s.read_pyramid().unwrap(), p);
    let b = p.bounds;
    let m = s
        .level_window(
            1,
            Some([b.min_x, b.min_y, (b.min_x + b.max_x) / 2.0, b.max_y]),
        )
        .unwrap();
    assert!(!m.triangles.is_empty());
    drop(s);
    // Also in a read-only directory.
    std::fs::set_permissions(dir.path(), std::fs::Permissions::from_mode(0o555)).unwrap();
    let s = Store::open(&path).unwrap();
    assert_eq!(
        s.level_window(2, None).unwrap().triangles.len() as u64,
        p.levels[2].triangles
    );
    std::fs::set_permissions(dir.path(), std::fs::Permissions::from_mode(0o755)).unwrap();
}

#[test]
fn a_file_of_format_1_is_refused_with_how_to_rebuild_it() {
    // Written by cdp at format version 1 (main before issue 12): `cdp build tiny.xyz
    // --levels 2,1` of a 6 × 6 grid.
    let v1 = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/format-1.cdp");
    let e = Store::open(&v1).unwrap_err();
    assert!(
        matches!(
            e,
            StoreError::UnsupportedVersion {
                found: 1,
                supported: 3,
                ..
            }
        ),
        "{e:?}"
    );
    let msg = e.to_string();
    assert!(msg.contains("format version 1"), "{msg}");
    assert!(
        msg.contains("cdp build") && msg.contains("--force"),
        "{msg}"
    );
    // Even with its version altered to this one, its tables are not taken for ours.
    let dir = tempfile::tempdir().unwrap();
    let f = altered(
        &v1,
        &dir.path().join("relabelled.cdp"),
        "PRAGMA user_version = 3; UPDATE meta SET value = '3' WHERE key = 'format_version'",
    );
    let e = not_a_pyramid(Store::open(&f));
    assert!(e.contains("incomplete"), "{e}");
}
