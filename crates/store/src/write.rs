//! Writing a pyramid file atomically.

use crate::json::{bounds_to_json, levels_to_json};
use crate::{rtree, StoreError, APPLICATION_ID, FORMAT_VERSION, SCHEMA_SQL};
use cdp_pyramid::{Point3, Pyramid};
use rusqlite::{params, Connection, OpenFlags};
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
    progress(WriteStage::Finish, 0, 1);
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
    let mut b = [
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    ];
    for q in pts {
        b[0] = b[0].min(q.x);
        b[1] = b[1].min(q.y);
        b[2] = b[2].max(q.x);
        b[3] = b[3].max(q.y);
    }
    b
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
         PRAGMA cache_size = -524288;
         PRAGMA application_id = {APPLICATION_ID};
         PRAGMA user_version = {FORMAT_VERSION};"
    ))?;
    let tx = conn.transaction()?;
    tx.execute_batch(SCHEMA_SQL)?;

    let total = p.points.len() as u64;
    progress(WriteStage::Points, 0, total);
    {
        let mut st =
            tx.prepare("INSERT INTO points(id, x, y, z, first_level) VALUES (?,?,?,?,?)")?;
        for (i, (q, l)) in p.points.iter().zip(&p.point_first_level).enumerate() {
            st.execute(params![i as i64, q.x, q.y, q.z, l])?;
            tick(progress, WriteStage::Points, i as u64 + 1, total);
        }
    }
    progress(WriteStage::Points, total, total);

    let total = p.triangles.len() as u64;
    progress(WriteStage::Triangles, 0, total);
    {
        let mut st = tx.prepare(
            "INSERT INTO triangles(id, a, b, c, first_level, last_level) VALUES (?,?,?,?,?,?)",
        )?;
        for (i, t) in p.triangles.iter().enumerate() {
            let [a, b, c] = t.v;
            st.execute(params![i as i64, a, b, c, t.first_level, t.last_level])?;
            tick(progress, WriteStage::Triangles, i as u64 + 1, total);
        }
    }
    progress(WriteStage::Triangles, total, total);

    let data_box = bbox(p.points.iter().copied());
    progress(WriteStage::TriangleIndex, 0, total);
    let entries = p
        .triangles
        .iter()
        .enumerate()
        .map(|(i, t)| {
            let bb = bbox(t.v.map(|v| p.points[v as usize]));
            rtree::entry(i as i64, bb, t.first_level, t.last_level)
        })
        .collect();
    rtree::bulk_load(&tx, "triangles_rtree", entries, data_box, &mut |d, n| {
        progress(WriteStage::TriangleIndex, d, n)
    })?;
    progress(WriteStage::TriangleIndex, total, total);

    let total = p.edges.len() as u64;
    progress(WriteStage::Edges, 0, total);
    {
        let mut st = tx.prepare(
            "INSERT INTO edges(id, a, b, kind, first_level, last_level, line_ids, path)
             VALUES (?,?,?,?,?,?,?,?)",
        )?;
        for (i, e) in p.edges.iter().enumerate() {
            let line_ids = serde_json::to_string(&e.line_ids).expect("a list of integers");
            let path = serde_json::to_string(&e.path).expect("a list of integers");
            st.execute(params![
                i as i64,
                e.a,
                e.b,
                e.kind.as_str(),
                e.first_level,
                e.last_level,
                line_ids,
                path
            ])?;
            tick(progress, WriteStage::Edges, i as u64 + 1, total);
        }
    }
    progress(WriteStage::Edges, total, total);

    progress(WriteStage::EdgeIndex, 0, total);
    let entries = p
        .edges
        .iter()
        .enumerate()
        .map(|(i, e)| {
            let bb = bbox([p.points[e.a as usize], p.points[e.b as usize]]);
            rtree::entry(i as i64, bb, e.first_level, e.last_level)
        })
        .collect();
    rtree::bulk_load(&tx, "edges_rtree", entries, data_box, &mut |d, n| {
        progress(WriteStage::EdgeIndex, d, n)
    })?;
    progress(WriteStage::EdgeIndex, total, total);

    let total = p.links.len() as u64;
    progress(WriteStage::Links, 0, total);
    {
        let mut st = tx.prepare("INSERT INTO links(parent, child) VALUES (?,?)")?;
        for (i, l) in p.links.iter().enumerate() {
            st.execute(params![l.parent, l.child])?;
            tick(progress, WriteStage::Links, i as u64 + 1, total);
        }
    }
    progress(WriteStage::Links, total, total);

    // The breakline segments (no stage of their own: they are few next to the points).
    {
        let mut st = tx.prepare("INSERT INTO segments(id, a, b, line_id) VALUES (?,?,?,?)")?;
        for (i, s) in p.segments.iter().enumerate() {
            st.execute(params![i as i64, s.a, s.b, s.line_id])?;
        }
    }

    // Meta last: a file without it is not a pyramid.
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
