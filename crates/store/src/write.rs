//! Writing a pyramid file atomically.

use crate::json::{bounds_to_json, levels_to_json};
use crate::{bulk, rtree, StoreError, APPLICATION_ID, FORMAT_VERSION, SCHEMA_SQL};
use cdp_pyramid::geom::bounds;
use cdp_pyramid::{Point3, Pyramid};
use rusqlite::{params, Connection, OpenFlags, Transaction};
use std::path::{Path, PathBuf};

/// How [`write_pyramid`] treats an existing destination.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct WriteOptions {
    /// Replace an existing destination (atomically, once the new file is complete).
    pub force: bool,
}

/// What [`write_pyramid`] is doing, as reported to its progress callback.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum WriteStage {
    /// Inserting the points (`done`/`total` count points).
    Points,
    /// Inserting the triangles.
    Triangles,
    /// Building the triangles' R*Tree (`done`/`total` count triangles).
    TriangleIndex,
    /// Inserting the constraint edges.
    Edges,
    /// Building the edges' R*Tree.
    EdgeIndex,
    /// Inserting the links.
    Links,
    /// Writing meta, committing, syncing and renaming into place (0/1, then 1/1).
    Finish,
}

/// How many rows between two progress reports (a power of 2).
const PROGRESS_EVERY: u64 = 1 << 16;

/// The temporary file [`write_pyramid`] writes before renaming it to `dest`:
/// `.NAME.tmp-PID` in the directory of `dest`.
pub fn temp_path(dest: &Path) -> PathBuf {
    let name = dest
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "pyramid".to_owned());
    let tmp = format!(".{name}.tmp-{}", std::process::id());
    match dest.parent() {
        Some(dir) => dir.join(tmp),
        None => PathBuf::from(tmp),
    }
}

/// Removes the temporary file unless disarmed: on an error return and on a panic.
struct TempGuard {
    path: PathBuf,
    armed: bool,
}

impl Drop for TempGuard {
    fn drop(&mut self) {
        if self.armed {
            let _ = std::fs::remove_file(&self.path);
        }
    }
}

/// Writes `p` to `path` as a cdp pyramid file.
///
/// The pyramid is validated first (every id it refers to exists, lifetimes are within the
/// levels, links sorted, each segment has two distinct end points); then it is written in
/// one transaction to a temporary file in the same directory ([`temp_path`]), meta last,
/// synced and renamed over `path`. On any error the temporary file is removed and `path`
/// is left as it was; a process killed midway leaves at most the temporary file, which
/// [`crate::Store::open`] refuses.
///
/// If `path` exists and `opts.force` is false, fails with [`StoreError::Exists`] before
/// doing any work. `progress(stage, done, total)` is called at the start and end of each
/// stage and every 65536 rows in between (the segments, written after the links, have no
/// stage of their own).
pub fn write_pyramid(
    path: &Path,
    p: &Pyramid,
    opts: &WriteOptions,
    progress: &mut dyn FnMut(WriteStage, u64, u64),
) -> Result<(), StoreError> {
    if !opts.force && std::fs::symlink_metadata(path).is_ok() {
        return Err(StoreError::Exists(path.to_owned()));
    }
    validate(p)?;
    let tmp = temp_path(path);
    match std::fs::remove_file(&tmp) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
            return Err(StoreError::io(&tmp, e));
        }
        _ => {}
    }
    let mut guard = TempGuard {
        path: tmp.clone(),
        armed: true,
    };
    write_file(&tmp, p, progress)?;
    std::fs::File::open(&tmp)
        .and_then(|f| f.sync_all())
        .map_err(|e| StoreError::io(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| StoreError::io(path, e))?;
    guard.armed = false;
    sync_dir(path);
    progress(WriteStage::Finish, 1, 1);
    Ok(())
}

/// Makes the rename durable where the platform allows opening a directory.
fn sync_dir(path: &Path) {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    if let Ok(d) = std::fs::File::open(dir) {
        let _ = d.sync_all();
    }
}

fn invalid(msg: String) -> StoreError {
    StoreError::Invalid(msg)
}

/// Checks everything the file relies on before a byte is written.
fn validate(p: &Pyramid) -> Result<(), StoreError> {
    let levels = p.levels.len() as u64;
    let max_ids = u32::MAX as u64 + 1;
    let n = p.points.len() as u64;
    let nt = p.triangles.len() as u64;
    for (what, count) in [
        ("points", n),
        ("triangles", nt),
        ("edges", p.edges.len() as u64),
    ] {
        if count > max_ids {
            return Err(invalid(format!("{count} {what}: ids must fit in 32 bits")));
        }
    }
    if p.point_first_level.len() != p.points.len() {
        return Err(invalid(format!(
            "{} points but {} point_first_level entries",
            p.points.len(),
            p.point_first_level.len()
        )));
    }
    for (i, q) in p.points.iter().enumerate() {
        if !(q.x.is_finite() && q.y.is_finite() && q.z.is_finite()) {
            return Err(invalid(format!(
                "point {i} has a non-finite coordinate {q:?}"
            )));
        }
    }
    for (i, l) in p.point_first_level.iter().enumerate() {
        if let Some(l) = *l {
            if l as u64 >= levels {
                return Err(invalid(format!(
                    "point {i}: first level {l} but only {levels} level(s)"
                )));
            }
        }
    }
    let lifetime = |what: &str, i: usize, first: u32, last: u32| {
        if first > last || last as u64 >= levels {
            Err(invalid(format!(
                "{what} {i}: lifetime [{first}, {last}] not within levels 0..{levels}"
            )))
        } else {
            Ok(())
        }
    };
    for (i, t) in p.triangles.iter().enumerate() {
        if let Some(v) = t.v.iter().find(|&&v| v as u64 >= n) {
            return Err(invalid(format!(
                "triangle {i} refers to point {v}, there are {n} points"
            )));
        }
        lifetime("triangle", i, t.first_level, t.last_level)?;
    }
    for (i, e) in p.edges.iter().enumerate() {
        if let Some(v) = [e.a, e.b].iter().find(|&&v| v as u64 >= n) {
            return Err(invalid(format!(
                "edge {i} refers to point {v}, there are {n} points"
            )));
        }
        lifetime("edge", i, e.first_level, e.last_level)?;
    }
    for (i, s) in p.segments.iter().enumerate() {
        if let Some(v) = [s.a, s.b].iter().find(|&&v| v as u64 >= n) {
            return Err(invalid(format!(
                "segment {i} refers to point {v}, there are {n} points"
            )));
        }
        if s.a == s.b {
            return Err(invalid(format!(
                "segment {i} has both end points {} (line {})",
                s.a, s.line_id
            )));
        }
    }
    for (i, l) in p.links.iter().enumerate() {
        if l.parent as u64 >= nt || l.child as u64 >= nt {
            return Err(invalid(format!(
                "link {i} ({} -> {}) refers to a missing triangle, there are {nt}",
                l.parent, l.child
            )));
        }
        if i > 0 && p.links[i - 1] >= *l {
            return Err(invalid(format!(
                "links not sorted by (parent, child) without duplicates at link {i}"
            )));
        }
    }
    Ok(())
}

/// `[min_x, min_y, max_x, max_y]` of the points (an empty box if there are none).
fn bbox(pts: impl IntoIterator<Item = Point3>) -> [f64; 4] {
    bounds(pts.into_iter().map(|q| [q.x, q.y, q.x, q.y]))
}

fn write_file(
    tmp: &Path,
    p: &Pyramid,
    progress: &mut dyn FnMut(WriteStage, u64, u64),
) -> Result<(), StoreError> {
    let mut conn = Connection::open_with_flags(
        tmp,
        OpenFlags::SQLITE_OPEN_READ_WRITE
            | OpenFlags::SQLITE_OPEN_CREATE
            | OpenFlags::SQLITE_OPEN_NO_MUTEX,
    )?;
    // The temporary file is renamed only once complete: no journal, no syncs.
    let _: String = conn.query_row("PRAGMA journal_mode = OFF", [], |r| r.get(0))?;
    conn.execute_batch(&format!(
        "PRAGMA synchronous = OFF;
         PRAGMA foreign_keys = OFF;
         PRAGMA locking_mode = EXCLUSIVE;
         PRAGMA temp_store = MEMORY;
         PRAGMA cache_size = -65536;
         PRAGMA application_id = {APPLICATION_ID};
         PRAGMA user_version = {FORMAT_VERSION};"
    ))?;
    let tx = conn.transaction()?;
    tx.execute_batch(SCHEMA_SQL)?;
    // The R*Trees are packed on other threads (no SQLite there) while the tables are
    // written on this one.
    let node_sizes = (
        rtree::node_size(&tx, "triangles_rtree")?,
        rtree::node_size(&tx, "edges_rtree")?,
    );
    let data_box = bbox(p.points.iter().copied());
    let triangle_entry = |i: usize| {
        let t = &p.triangles[i];
        let bb = bbox(t.v.map(|v| p.points[v as usize]));
        rtree::entry(i as i64, bb, t.first_level, t.last_level)
    };
    let edge_entry = |i: usize| {
        let e = &p.edges[i];
        let bb = bbox([p.points[e.a as usize], p.points[e.b as usize]]);
        rtree::entry(i as i64, bb, e.first_level, e.last_level)
    };
    std::thread::scope(|sc| {
        let triangles_tree = sc
            .spawn(move || rtree::pack(p.triangles.len(), triangle_entry, data_box, node_sizes.0));
        let edges_tree =
            sc.spawn(move || rtree::pack(p.edges.len(), edge_entry, data_box, node_sizes.1));
        write_rows(
            &tx,
            p,
            progress,
            (|| joined(triangles_tree), triangle_entry),
            (|| joined(edges_tree), edge_entry),
        )
    })?;
    tx.commit()?;
    conn.close().map_err(|(_, e)| e)?;
    Ok(())
}

#[inline]
fn tick(progress: &mut dyn FnMut(WriteStage, u64, u64), stage: WriteStage, done: u64, total: u64) {
    if done & (PROGRESS_EVERY - 1) == 0 && done != total {
        progress(stage, done, total);
    }
}

/// The result of a thread, or its panic resumed.
fn joined<T>(h: std::thread::ScopedJoinHandle<'_, T>) -> T {
    h.join().unwrap_or_else(|e| std::panic::resume_unwind(e))
}

/// Writes the rows of every table, meta last; the R*Trees come packed from the first
/// closures of `triangles_tree` and `edges_tree`, called when their stage begins, with the
/// entries their second closures make again.
fn write_rows(
    tx: &Transaction,
    p: &Pyramid,
    progress: &mut dyn FnMut(WriteStage, u64, u64),
    triangles_tree: (
        impl FnOnce() -> rtree::Packed,
        impl Fn(usize) -> rtree::Entry,
    ),
    edges_tree: (
        impl FnOnce() -> rtree::Packed,
        impl Fn(usize) -> rtree::Entry,
    ),
) -> Result<(), StoreError> {
    let total = p.points.len() as u64;
    progress(WriteStage::Points, 0, total);
    bulk::insert(
        tx,
        "points",
        &["x", "y", "z", "first_level"],
        bulk::Ids::Dense("id"),
        p.points.len(),
        |r, i| {
            let q = p.points[i];
            r.bind(q.x)?;
            r.bind(q.y)?;
            r.bind(q.z)?;
            r.bind(p.point_first_level[i])
        },
        |done| tick(progress, WriteStage::Points, done, total),
    )?;
    progress(WriteStage::Points, total, total);

    let total = p.triangles.len() as u64;
    progress(WriteStage::Triangles, 0, total);
    bulk::insert(
        tx,
        "triangles",
        &["a", "b", "c", "first_level", "last_level"],
        bulk::Ids::Dense("id"),
        p.triangles.len(),
        |r, i| {
            let t = &p.triangles[i];
            for v in t.v {
                r.bind(v)?;
            }
            r.bind(t.first_level)?;
            r.bind(t.last_level)
        },
        |done| tick(progress, WriteStage::Triangles, done, total),
    )?;
    progress(WriteStage::Triangles, total, total);

    progress(WriteStage::TriangleIndex, 0, total);
    let (tree, entry) = triangles_tree;
    rtree::write(tx, "triangles_rtree", &tree(), entry, &mut |d, n| {
        progress(WriteStage::TriangleIndex, d, n)
    })?;
    progress(WriteStage::TriangleIndex, total, total);

    let total = p.edges.len() as u64;
    progress(WriteStage::Edges, 0, total);
    bulk::insert(
        tx,
        "edges",
        &[
            "a",
            "b",
            "kind",
            "first_level",
            "last_level",
            "line_ids",
            "path",
        ],
        bulk::Ids::Dense("id"),
        p.edges.len(),
        |r, i| {
            let e = &p.edges[i];
            r.bind(e.a)?;
            r.bind(e.b)?;
            r.bind(e.kind.as_str())?;
            r.bind(e.first_level)?;
            r.bind(e.last_level)?;
            r.bind(serde_json::to_string(&e.line_ids).expect("a list of integers"))?;
            r.bind(serde_json::to_string(&e.path).expect("a list of integers"))
        },
        |done| tick(progress, WriteStage::Edges, done, total),
    )?;
    progress(WriteStage::Edges, total, total);

    progress(WriteStage::EdgeIndex, 0, total);
    let (tree, entry) = edges_tree;
    rtree::write(tx, "edges_rtree", &tree(), entry, &mut |d, n| {
        progress(WriteStage::EdgeIndex, d, n)
    })?;
    progress(WriteStage::EdgeIndex, total, total);

    let total = p.links.len() as u64;
    progress(WriteStage::Links, 0, total);
    // In key order (validated sorted), so the WITHOUT ROWID b-tree is appended to.
    bulk::insert(
        tx,
        "links",
        &["parent", "child"],
        bulk::Ids::Bound,
        p.links.len(),
        |r, i| {
            r.bind(p.links[i].parent)?;
            r.bind(p.links[i].child)
        },
        |done| tick(progress, WriteStage::Links, done, total),
    )?;
    progress(WriteStage::Links, total, total);

    // The breakline segments (no stage of their own: they are few next to the points).
    bulk::insert(
        tx,
        "segments",
        &["a", "b", "line_id"],
        bulk::Ids::Dense("id"),
        p.segments.len(),
        |r, i| {
            let sg = &p.segments[i];
            r.bind(sg.a)?;
            r.bind(sg.b)?;
            r.bind(sg.line_id)
        },
        |_| {},
    )?;

    // Meta last: a file without it is not a pyramid.
    progress(WriteStage::Finish, 0, 1);
    {
        let counts = serde_json::json!({
            "points": p.points.len(),
            "triangles": p.triangles.len(),
            "edges": p.edges.len(),
            "links": p.links.len(),
            "segments": p.segments.len(),
        })
        .to_string();
        let mut st = tx.prepare("INSERT INTO meta(key, value) VALUES (?, ?)")?;
        let rows: Vec<(&str, Option<String>)> = vec![
            ("format_version", Some(FORMAT_VERSION.to_string())),
            ("application_id", Some(APPLICATION_ID.to_string())),
            (
                "generator",
                Some(format!("cdp-store {}", env!("CARGO_PKG_VERSION"))),
            ),
            ("levels", Some(levels_to_json(&p.levels))),
            ("bounds", Some(bounds_to_json(&p.bounds))),
            ("crs", p.meta.crs.clone()),
            (
                "sources",
                Some(serde_json::to_string(&p.meta.sources).expect("strings")),
            ),
            ("build_params", Some(p.meta.build_params.to_string())),
            ("counts", Some(counts)),
        ];
        for (k, v) in rows {
            if let Some(v) = v {
                st.execute(params![k, v])?;
            }
        }
        tx.execute(
            "INSERT INTO meta(key, value) VALUES ('created_at', strftime('%Y-%m-%dT%H:%M:%SZ', 'now'))",
            [],
        )?;
    }
    Ok(())
}
