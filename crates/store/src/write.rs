//! Writing a pyramid file atomically.

use crate::json::{bounds_to_json, levels_to_json};
use crate::{bulk, encode, StoreError, APPLICATION_ID, FORMAT_VERSION, SCHEMA_SQL};
use cdp_pyramid::PyramidSource;
use rayon::prelude::*;
use rusqlite::{params, Connection, OpenFlags, Transaction};
use std::path::{Path, PathBuf};

/// How [`write_pyramid`] treats an existing destination, and what a PostgreSQL write adds.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct WriteOptions {
    /// Replace an existing destination (atomically, once the new file is complete).
    pub force: bool,
    /// PostgreSQL only: also write every triangle as a PostGIS `POLYGON Z` (the table
    /// `triangles`, with a GiST index) and the per-level views `level_K_triangles` over it
    /// (docs/POSTGIS.md). Off, a pyramid has the views of its edges only; on, its write
    /// takes several times longer and its size is many times the file's.
    pub triangle_views: bool,
}

/// What [`write_pyramid`] is doing, as reported to its progress callback.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum WriteStage {
    /// Encoding and inserting the point chunks (`done`/`total` count points).
    Points,
    /// Encoding and inserting the triangle blocks, with their links and R*Tree entries
    /// (`done`/`total` count triangles).
    Triangles,
    /// Inserting the constraint edges and their R*Tree entries.
    Edges,
    /// Writing meta, committing, syncing and renaming into place (0/1, then 1/1).
    Finish,
}

/// How many rows (points, triangles, edges) between two progress reports at least.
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
/// stage and at least every 65536 rows in between (the segments, written after the edges,
/// have no stage of their own).
pub fn write_pyramid(
    path: &Path,
    p: &dyn PyramidSource,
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

/// Writes `p` to a file ([`write_pyramid`]) or a PostgreSQL database
/// ([`crate::pg::write_pyramid_pg`]).
pub fn write_pyramid_to(
    at: &crate::Location,
    p: &dyn PyramidSource,
    opts: &WriteOptions,
    progress: &mut dyn FnMut(WriteStage, u64, u64),
) -> Result<(), StoreError> {
    match at {
        crate::Location::File(path) => write_pyramid(path, p, opts, progress),
        crate::Location::Pg(pg) => crate::pg::write_pyramid_pg(pg, p, opts, progress),
    }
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
pub(crate) fn validate(p: &dyn PyramidSource) -> Result<(), StoreError> {
    let levels = p.levels().len() as u64;
    let max_ids = u32::MAX as u64 + 1;
    let n = p.point_count() as u64;
    let nt = p.triangles().len() as u64;
    for (what, count) in [
        ("points", n),
        ("triangles", nt),
        ("edges", p.edges().len() as u64),
    ] {
        if count > max_ids {
            return Err(invalid(format!("{count} {what}: ids must fit in 32 bits")));
        }
    }
    if let Some(p) = p.as_pyramid() {
        if p.point_first_level.len() != p.points.len() {
            return Err(invalid(format!(
                "{} points but {} point_first_level entries",
                p.points.len(),
                p.point_first_level.len()
            )));
        }
    }
    // The points, triangles and links on the rayon pool, the first fault of each reported.
    let point_fault = (0..n as u32).into_par_iter().find_map_first(|i| {
        let q = p.point(i);
        if !(q.x.is_finite() && q.y.is_finite() && q.z.is_finite()) {
            return Some(invalid(format!(
                "point {i} has a non-finite coordinate {q:?}"
            )));
        }
        let l = p.first_level(i)?;
        (l as u64 >= levels).then(|| {
            invalid(format!(
                "point {i}: first level {l} but only {levels} level(s)"
            ))
        })
    });
    if let Some(e) = point_fault {
        return Err(e);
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
    let triangle_fault = p
        .triangles()
        .par_iter()
        .enumerate()
        .find_map_first(|(i, t)| {
            if let Some(v) = t.v.iter().find(|&&v| v as u64 >= n) {
                return Some(invalid(format!(
                    "triangle {i} refers to point {v}, there are {n} points"
                )));
            }
            lifetime("triangle", i, t.first_level, t.last_level).err()
        });
    if let Some(e) = triangle_fault {
        return Err(e);
    }
    for (i, e) in p.edges().iter().enumerate() {
        if let Some(v) = [e.a, e.b].iter().find(|&&v| v as u64 >= n) {
            return Err(invalid(format!(
                "edge {i} refers to point {v}, there are {n} points"
            )));
        }
        lifetime("edge", i, e.first_level, e.last_level)?;
    }
    for (i, s) in p.segments().iter().enumerate() {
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
    for (k, a) in p.flat().iter().enumerate() {
        if !a.height.is_finite() {
            return Err(invalid(format!(
                "replace area {k} has the height {}",
                a.height
            )));
        }
        if let Some(v) = a
            .rings
            .iter()
            .flat_map(|r| &r.points)
            .find(|&&v| v as u64 >= n)
        {
            return Err(invalid(format!(
                "replace area {k} refers to point {v}, there are {n} points"
            )));
        }
    }
    let links = p.links();
    let link_fault = links.par_iter().enumerate().find_map_first(|(i, l)| {
        if l.parent as u64 >= nt || l.child as u64 >= nt {
            return Some(invalid(format!(
                "link {i} ({} -> {}) refers to a missing triangle, there are {nt}",
                l.parent, l.child
            )));
        }
        (i > 0 && links[i - 1] >= *l).then(|| {
            invalid(format!(
                "links not sorted by (parent, child) without duplicates at link {i}"
            ))
        })
    });
    if let Some(e) = link_fault {
        return Err(e);
    }
    Ok(())
}

fn write_file(
    tmp: &Path,
    p: &dyn PyramidSource,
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
    write_points(&tx, p, progress)?;
    write_triangles(&tx, p, progress)?;
    write_edges(&tx, p, progress)?;
    write_segments(&tx, p)?;
    crate::footprint::write(&tx, p.footprint())?;
    write_meta(&tx, p, progress)?;
    tx.commit()?;
    conn.close().map_err(|(_, e)| e)?;
    Ok(())
}

/// Reports `done` of `total` when it passed a multiple of [`PROGRESS_EVERY`] since `last`.
fn tick(
    progress: &mut dyn FnMut(WriteStage, u64, u64),
    stage: WriteStage,
    last: &mut u64,
    done: u64,
    total: u64,
) {
    if done / PROGRESS_EVERY > *last / PROGRESS_EVERY && done != total {
        progress(stage, done, total);
    }
    *last = done;
}

/// The points in chunks of [`crate::block::CHUNK_POINTS`] consecutive ids.
fn write_points(
    tx: &Transaction,
    p: &dyn PyramidSource,
    progress: &mut dyn FnMut(WriteStage, u64, u64),
) -> Result<(), StoreError> {
    let total = p.point_count() as u64;
    progress(WriteStage::Points, 0, total);
    let mut st =
        tx.prepare("INSERT INTO point_chunks(first_id, count, data) VALUES (?1, ?2, ?3)")?;
    let mut last = 0;
    encode::point_chunks(p, &mut |first, count, data| {
        st.execute(params![first as i64, count as i64, data])?;
        let done = (first + count) as u64;
        tick(progress, WriteStage::Points, &mut last, done, total);
        Ok(())
    })?;
    progress(WriteStage::Points, total, total);
    Ok(())
}

/// The triangle blocks ([`crate::block::spans`]) with their meshes, children and R*Tree
/// entries.
fn write_triangles(
    tx: &Transaction,
    p: &dyn PyramidSource,
    progress: &mut dyn FnMut(WriteStage, u64, u64),
) -> Result<(), StoreError> {
    let total = p.triangles().len() as u64;
    progress(WriteStage::Triangles, 0, total);
    let mut row = tx.prepare(
        "INSERT INTO triangle_blocks(first_id, count, first_level, last_level, mesh, children)
         VALUES (?1, ?2, ?3, ?4, ?5, ?6)",
    )?;
    let mut entry =
        tx.prepare("INSERT INTO triangle_blocks_rtree VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7)")?;
    let mut last = 0;
    encode::triangle_blocks(p, &mut |e| {
        let s = e.span;
        row.execute(params![
            s.first_id,
            s.count,
            s.first_level,
            s.last_level,
            e.mesh,
            e.children
        ])?;
        let b = outward(e.bbox);
        entry.execute(params![
            s.first_id,
            b[0],
            b[1],
            b[2],
            b[3],
            s.first_level,
            s.last_level
        ])?;
        let done = (s.first_id + s.count) as u64;
        tick(progress, WriteStage::Triangles, &mut last, done, total);
        Ok(())
    })?;
    progress(WriteStage::Triangles, total, total);
    Ok(())
}

/// `[min_x, max_x, min_y, max_y]` of the box `[min_x, min_y, max_x, max_y]`, each rounded
/// outward to a float32 (an R*Tree entry holds float32s: so rounded, the stored box
/// contains the exact one).
fn outward(b: [f64; 4]) -> [f64; 4] {
    [
        f32_down(b[0]) as f64,
        f32_up(b[2]) as f64,
        f32_down(b[1]) as f64,
        f32_up(b[3]) as f64,
    ]
}

/// The largest f32 `<= d`.
fn f32_down(d: f64) -> f32 {
    let f = d as f32;
    if (f as f64) > d {
        next_down(f)
    } else {
        f
    }
}

/// The smallest f32 `>= d`.
fn f32_up(d: f64) -> f32 {
    let f = d as f32;
    if (f as f64) < d {
        -next_down(-f)
    } else {
        f
    }
}

/// The next f32 below `f` (`f32::next_down`, newer than the workspace's rust-version).
fn next_down(f: f32) -> f32 {
    if f.is_nan() || f == f32::NEG_INFINITY {
        f
    } else if f == 0.0 {
        -f32::from_bits(1)
    } else if f > 0.0 {
        f32::from_bits(f.to_bits() - 1)
    } else {
        f32::from_bits(f.to_bits() + 1)
    }
}

/// The constraint edges, with their end points' coordinates, and one R*Tree entry each.
fn write_edges(
    tx: &Transaction,
    p: &dyn PyramidSource,
    progress: &mut dyn FnMut(WriteStage, u64, u64),
) -> Result<(), StoreError> {
    let total = p.edges().len() as u64;
    progress(WriteStage::Edges, 0, total);
    let edges = p.edges();
    let mut last = 0;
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
            "ax",
            "ay",
            "az",
            "bx",
            "by",
            "bz",
        ],
        bulk::Ids::Dense("id"),
        edges.len(),
        |r, i| {
            let e = &edges[i];
            r.bind(e.a)?;
            r.bind(e.b)?;
            r.bind(e.kind.as_str())?;
            r.bind(e.first_level)?;
            r.bind(e.last_level)?;
            r.bind(serde_json::to_string(&e.line_ids).expect("a list of integers"))?;
            r.bind(serde_json::to_string(&e.path).expect("a list of integers"))?;
            for v in [e.a, e.b] {
                let q = p.point(v);
                r.bind(q.x)?;
                r.bind(q.y)?;
                r.bind(q.z)?;
            }
            Ok(())
        },
        |done| tick(progress, WriteStage::Edges, &mut last, done, total),
    )?;
    bulk::insert(
        tx,
        "edges_rtree",
        &[
            "id",
            "min_x",
            "max_x",
            "min_y",
            "max_y",
            "min_level",
            "max_level",
        ],
        bulk::Ids::Bound,
        edges.len(),
        |r, i| {
            let e = &edges[i];
            let (a, b) = (p.point(e.a), p.point(e.b));
            let bb = outward([a.x.min(b.x), a.y.min(b.y), a.x.max(b.x), a.y.max(b.y)]);
            r.bind(i as i64)?;
            for v in bb {
                r.bind(v)?;
            }
            r.bind(e.first_level)?;
            r.bind(e.last_level)
        },
        |_| {},
    )?;
    progress(WriteStage::Edges, total, total);
    Ok(())
}

/// The breakline segments (no stage of their own: they are few next to the points).
fn write_segments(tx: &Transaction, p: &dyn PyramidSource) -> Result<(), StoreError> {
    bulk::insert(
        tx,
        "segments",
        &["a", "b", "line_id"],
        bulk::Ids::Dense("id"),
        p.segments().len(),
        |r, i| {
            let sg = &p.segments()[i];
            r.bind(sg.a)?;
            r.bind(sg.b)?;
            r.bind(sg.line_id)
        },
        |_| {},
    )?;
    Ok(())
}

/// Meta last: a file without it is not a pyramid.
fn write_meta(
    tx: &Transaction,
    p: &dyn PyramidSource,
    progress: &mut dyn FnMut(WriteStage, u64, u64),
) -> Result<(), StoreError> {
    progress(WriteStage::Finish, 0, 1);
    let mut st = tx.prepare("INSERT INTO meta(key, value) VALUES (?, ?)")?;
    let rows = meta_rows(p);
    for (k, v) in rows {
        st.execute(params![k, v])?;
    }
    tx.execute(
        "INSERT INTO meta(key, value) VALUES ('created_at', strftime('%Y-%m-%dT%H:%M:%SZ', 'now'))",
        [],
    )?;
    Ok(())
}

/// The meta rows of `p` but `created_at` (which the backend's clock writes), the absent
/// `crs` left out.
pub(crate) fn meta_rows(p: &dyn PyramidSource) -> Vec<(&'static str, String)> {
    let counts = serde_json::json!({
        "points": p.point_count(),
        "triangles": p.triangles().len(),
        "edges": p.edges().len(),
        "links": p.links().len(),
        "segments": p.segments().len(),
    })
    .to_string();
    let rows: Vec<(&str, Option<String>)> = vec![
        ("format_version", Some(FORMAT_VERSION.to_string())),
        ("application_id", Some(APPLICATION_ID.to_string())),
        (
            "generator",
            Some(format!("cdp-store {}", env!("CARGO_PKG_VERSION"))),
        ),
        ("levels", Some(levels_to_json(p.levels()))),
        ("bounds", Some(bounds_to_json(&p.bounds()))),
        ("crs", p.meta().crs.clone()),
        (
            "sources",
            Some(serde_json::to_string(&p.meta().sources).expect("strings")),
        ),
        ("build_params", Some(p.meta().build_params.to_string())),
        ("counts", Some(counts)),
        (
            "flat_areas",
            (!p.flat().is_empty()).then(|| serde_json::to_string(p.flat()).expect("numbers")),
        ),
    ];
    rows.into_iter()
        .filter_map(|(k, v)| v.map(|v| (k, v)))
        .collect()
}
