//! Bulk loading of an SQLite R*Tree virtual table with 3 dimensions (x, y, level).
//!
//! Inserting a million entries one by one through the virtual table costs seconds (each
//! insert walks and rewrites nodes through SQL). Instead the tree is packed in memory and
//! its shadow tables (`NAME_node`, `NAME_parent`, `NAME_rowid`) are written directly, in
//! the layout of SQLite's rtree module: node 1 is the root, whose first 2 bytes hold the
//! depth; every node blob is `[depth or 0: u16][cell count: u16]` then cells of
//! `[rowid or child node: i64][min_x max_x min_y max_y min_level max_level: f32]`, all
//! big-endian, zero-padded to the node size the module chose at CREATE time. Such a
//! tree is an ordinary R-tree to SQLite (`rtreecheck()` accepts it, later inserts work).
//!
//! Packing: entries sorted by lifetime (first, last level), then along a Hilbert curve
//! through their box centres; leaves filled in that order, upper levels likewise. Leaves
//! thus hold one lifetime each (mostly) and a level query prunes the other lifetimes.
//!
//! [`pack`] needs no SQLite (it runs on a thread of its own while the tables are written);
//! [`write`] then fills each shadow table in key order, many rows per statement.

use crate::bulk::{self, Ids};
use rusqlite::Transaction;

/// One entry: its id and box, already rounded outward to f32.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Entry {
    pub id: i64,
    /// min_x, max_x, min_y, max_y, min_level, max_level.
    pub b: [f32; 6],
}

const CELL_BYTES: usize = 8 + 6 * 4;

/// The largest f32 `<= d`.
pub(crate) fn f32_down(d: f64) -> f32 {
    let f = d as f32;
    if (f as f64) > d {
        next_down(f)
    } else {
        f
    }
}

/// The smallest f32 `>= d`.
pub(crate) fn f32_up(d: f64) -> f32 {
    let f = d as f32;
    if (f as f64) < d {
        -next_down(-f)
    } else {
        f
    }
}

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

/// An entry from an f64 box `[min_x, min_y, max_x, max_y]` and a lifetime.
pub(crate) fn entry(id: i64, bb: [f64; 4], first: u32, last: u32) -> Entry {
    Entry {
        id,
        b: [
            f32_down(bb[0]),
            f32_up(bb[2]),
            f32_down(bb[1]),
            f32_up(bb[3]),
            first as f32,
            last as f32,
        ],
    }
}

fn union(cells: &[Entry]) -> [f32; 6] {
    let mut u = cells[0].b;
    for c in &cells[1..] {
        for d in 0..3 {
            u[2 * d] = u[2 * d].min(c.b[2 * d]);
            u[2 * d + 1] = u[2 * d + 1].max(c.b[2 * d + 1]);
        }
    }
    u
}

/// Sorts entries by (min_level, max_level, Hilbert index of the centre).
fn pack_order(entries: &mut [Entry], bounds: [f64; 4]) {
    let (x0, y0) = (bounds[0], bounds[1]);
    let (w, h) = (bounds[2] - bounds[0], bounds[3] - bounds[1]);
    let scale = |v: f64, lo: f64, len: f64| -> u32 {
        if len > 0.0 && len.is_finite() {
            (((v - lo) / len).clamp(0.0, 1.0) * 65535.0) as u32
        } else {
            0
        }
    };
    let key = |e: &Entry| {
        let cx = scale(0.5 * (e.b[0] as f64 + e.b[1] as f64), x0, w);
        let cy = scale(0.5 * (e.b[2] as f64 + e.b[3] as f64), y0, h);
        ((e.b[4] as u64) << 48) | ((e.b[5] as u64) << 32) | hilbert_d(cx, cy) as u64
    };
    entries.sort_by_cached_key(key);
}

/// The distance along the order-16 Hilbert curve of the cell (x, y), both < 2^16.
fn hilbert_d(mut x: u32, mut y: u32) -> u32 {
    let mut d: u32 = 0;
    let mut s: u32 = 1 << 15;
    while s > 0 {
        let rx = u32::from(x & s != 0);
        let ry = u32::from(y & s != 0);
        d += s * s * ((3 * rx) ^ ry);
        if ry == 0 {
            if rx == 1 {
                x = 0xffff - x;
                y = 0xffff - y;
            }
            std::mem::swap(&mut x, &mut y);
        }
        s >>= 1;
    }
    d
}

/// The node size SQLite's rtree module chose for the empty, just created R*Tree `table`.
pub(crate) fn node_size(tx: &Transaction, table: &str) -> rusqlite::Result<usize> {
    let size: i64 = tx.query_row(
        &format!("SELECT length(data) FROM \"{table}_node\" WHERE nodeno = 1"),
        [],
        |r| r.get(0),
    )?;
    Ok(size as usize)
}

/// A packed tree, ready to be written by [`write`]; built by [`pack`] without SQLite, so
/// that it can be built on another thread while the tables are written.
pub(crate) struct Packed {
    /// Node `i + 1`'s blob.
    nodes: Vec<Vec<u8>>,
    /// The parent of node `i + 2` (node 1, the root, has none).
    parents: Vec<i64>,
    /// The leaf node of each entry.
    rowids: Rowids,
}

enum Rowids {
    /// The ids are 0..n: `v[id]` is the leaf node holding entry `id`.
    Dense(Vec<i64>),
    /// (id, leaf node) pairs, sorted by id.
    Sparse(Vec<(i64, i64)>),
}

fn node_blob(size: usize, depth: u16, cells: &[Entry], child: impl Fn(i64) -> i64) -> Vec<u8> {
    let mut z = Vec::with_capacity(size);
    z.extend_from_slice(&depth.to_be_bytes());
    z.extend_from_slice(&(cells.len() as u16).to_be_bytes());
    for c in cells {
        z.extend_from_slice(&child(c.id).to_be_bytes());
        for v in c.b {
            z.extend_from_slice(&v.to_bits().to_be_bytes());
        }
    }
    z.resize(size, 0);
    z
}

/// Packs `entries` (whose ids must be unique) into nodes of `size` bytes ([`node_size`]).
/// `bounds` (`[min_x, min_y, max_x, max_y]` of the data) scales the Hilbert curve.
pub(crate) fn pack(mut entries: Vec<Entry>, bounds: [f64; 4], size: usize) -> Packed {
    let cap = (size - 4) / CELL_BYTES;
    assert!(cap >= 3, "R*Tree node of {size} bytes");
    if entries.is_empty() {
        return Packed {
            nodes: vec![],
            parents: vec![],
            rowids: Rowids::Dense(vec![]),
        };
    }
    pack_order(&mut entries, bounds);

    // Tree levels bottom-up; a node is a range of the level below. Upper levels' cells
    // refer to nodes by their index in the level below until numbers are assigned.
    let mut levels: Vec<Vec<Entry>> = vec![entries];
    while levels.last().expect("a level").len() > cap {
        let below = levels.last().expect("a level");
        let up: Vec<Entry> = below
            .chunks(cap)
            .enumerate()
            .map(|(i, ch)| Entry {
                id: i as i64,
                b: union(ch),
            })
            .collect();
        levels.push(up);
    }
    // Node numbers, top-down: the root is 1, then each level's nodes in order.
    let depth = levels.len() - 1;
    let mut first_no = vec![0i64; levels.len()]; // number of the first node of the level's nodes
    let mut next = 2i64;
    for l in (0..depth).rev() {
        first_no[l] = next;
        next += levels[l].len().div_ceil(cap) as i64;
    }
    first_no[depth] = 1; // the root's cells are the top level
    let nodes_total = (next - 1) as usize;

    let mut nodes = Vec::with_capacity(nodes_total);
    let mut parents = Vec::with_capacity(nodes_total - 1);
    for l in (0..=depth).rev() {
        let cells = &levels[l];
        let chunks: Vec<&[Entry]> = if l == depth {
            vec![&cells[..]]
        } else {
            cells.chunks(cap).collect()
        };
        for (ci, ch) in chunks.into_iter().enumerate() {
            let no = first_no[l] + ci as i64;
            debug_assert_eq!(no as usize, nodes.len() + 1, "nodes in number order");
            let d = if l == depth { depth as u16 } else { 0 };
            if l > 0 {
                // Child references: level l's cell i is node i of level l - 1.
                let below = first_no[l - 1];
                nodes.push(node_blob(size, d, ch, |i| below + i));
                parents.extend(std::iter::repeat_n(no, ch.len()));
            } else {
                nodes.push(node_blob(size, d, ch, |id| id));
            }
        }
    }
    debug_assert_eq!(nodes.len(), nodes_total);
    debug_assert_eq!(parents.len(), nodes_total - 1);

    let leaves = &levels[0];
    let leaf_no = |k: usize| first_no[0] + (k / cap) as i64;
    let n = leaves.len();
    // Unique ids all within 0..n are a permutation of 0..n.
    let rowids = if leaves.iter().all(|e| (0..n as i64).contains(&e.id)) {
        let mut node = vec![0i64; n];
        for (k, e) in leaves.iter().enumerate() {
            node[e.id as usize] = leaf_no(k);
        }
        Rowids::Dense(node)
    } else {
        let mut pairs: Vec<(i64, i64)> = leaves
            .iter()
            .enumerate()
            .map(|(k, e)| (e.id, leaf_no(k)))
            .collect();
        pairs.sort_unstable();
        Rowids::Sparse(pairs)
    };
    Packed {
        nodes,
        parents,
        rowids,
    }
}

/// Fills the empty, just created R*Tree `table` with the tree `t` packed for it, in key
/// order table by table. `progress(done, total)` is called every 65536 entries written.
pub(crate) fn write(
    tx: &Transaction,
    table: &str,
    t: &Packed,
    progress: &mut dyn FnMut(u64, u64),
) -> rusqlite::Result<()> {
    let Some((root, nodes)) = t.nodes.split_first() else {
        return Ok(());
    };
    tx.execute(
        &format!("UPDATE \"{table}_node\" SET data = ?1 WHERE nodeno = 1"),
        [root],
    )?;
    bulk::insert(
        tx,
        &format!("\"{table}_node\""),
        &["nodeno", "data"],
        Ids::Bound,
        nodes.len(),
        |r, i| {
            r.bind(i as i64 + 2)?;
            r.bind(&nodes[i])
        },
        |_| {},
    )?;
    bulk::insert(
        tx,
        &format!("\"{table}_parent\""),
        &["nodeno", "parentnode"],
        Ids::Bound,
        t.parents.len(),
        |r, i| {
            r.bind(i as i64 + 2)?;
            r.bind(t.parents[i])
        },
        |_| {},
    )?;
    let rowid_table = format!("\"{table}_rowid\"");
    let report = |done: u64, total: u64, progress: &mut dyn FnMut(u64, u64)| {
        if done & 0xffff == 0 {
            progress(done, total);
        }
    };
    match &t.rowids {
        Rowids::Dense(node) => {
            let total = node.len() as u64;
            bulk::insert(
                tx,
                &rowid_table,
                &["nodeno"],
                Ids::Dense("rowid"),
                node.len(),
                |r, i| r.bind(node[i]),
                |done| report(done, total, progress),
            )
        }
        Rowids::Sparse(pairs) => {
            let total = pairs.len() as u64;
            bulk::insert(
                tx,
                &rowid_table,
                &["rowid", "nodeno"],
                Ids::Bound,
                pairs.len(),
                |r, i| {
                    r.bind(pairs[i].0)?;
                    r.bind(pairs[i].1)
                },
                |done| report(done, total, progress),
            )
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn outward_rounding() {
        for d in [
            0.1,
            -0.1,
            2_600_000.37,
            -1e-50,
            1e-50,
            0.0,
            3.0,
            1e39,
            -1e39,
        ] {
            let (lo, hi) = (f32_down(d), f32_up(d));
            assert!((lo as f64) <= d && d <= hi as f64, "{d}");
            assert!(lo == hi || next_down(hi) == lo, "{d}: tight");
        }
    }

    /// Packs and writes `ids` with small boxes along a diagonal; checks the tree with
    /// SQLite and finds every entry in it.
    fn load(ids: &[i64]) {
        let mut c = rusqlite::Connection::open_in_memory().unwrap();
        let tx = c.transaction().unwrap();
        tx.execute_batch("CREATE VIRTUAL TABLE t USING rtree(id, x0, x1, y0, y1, l0, l1)")
            .unwrap();
        let entries: Vec<Entry> = ids
            .iter()
            .enumerate()
            .map(|(k, &id)| {
                let x = k as f64;
                entry(id, [x, -x, x + 0.5, -x + 0.5], (k % 3) as u32, 2)
            })
            .collect();
        let n = ids.len() as f64;
        let t = pack(
            entries,
            [0.0, -n, n + 0.5, 0.5],
            node_size(&tx, "t").unwrap(),
        );
        let mut reports = Vec::new();
        write(&tx, "t", &t, &mut |d, total| reports.push((d, total))).unwrap();
        let want: Vec<(u64, u64)> = (1..=ids.len() as u64 / 65536)
            .map(|k| (k * 65536, ids.len() as u64))
            .collect();
        assert_eq!(reports, want);
        let check: String = tx
            .query_row("SELECT rtreecheck('t')", [], |r| r.get(0))
            .unwrap();
        assert_eq!(check, "ok", "{} entries", ids.len());
        for (k, &id) in ids.iter().enumerate().step_by(97) {
            let x = k as f64 + 0.25;
            let found: Vec<i64> = tx
                .prepare("SELECT id FROM t WHERE x0 <= ?1 AND x1 >= ?1 AND y0 <= ?2 AND y1 >= ?2")
                .unwrap()
                .query_map([x, -x + 0.5], |r| r.get(0))
                .unwrap()
                .collect::<rusqlite::Result<_>>()
                .unwrap();
            assert_eq!(found, vec![id]);
        }
        let count: i64 = tx
            .query_row("SELECT count(*) FROM t", [], |r| r.get(0))
            .unwrap();
        assert_eq!(count as usize, ids.len());
    }

    #[test]
    fn dense_and_sparse_ids() {
        load(&[]);
        load(&[0]);
        load(&[5]);
        load(&(0..70_000).rev().collect::<Vec<i64>>());
        load(
            &(0..3000)
                .map(|i| 1_000_000_007 - 13 * i)
                .collect::<Vec<i64>>(),
        );
        load(&(0..3000).map(|i| i - 1500).collect::<Vec<i64>>());
    }

    #[test]
    fn hilbert_is_a_bijection_on_a_small_grid() {
        // On the order-16 curve, the 4x4 corner block maps onto 16 consecutive indices.
        let mut ds: Vec<u32> = (0..4)
            .flat_map(|x| (0..4).map(move |y| hilbert_d(x, y)))
            .collect();
        ds.sort();
        assert_eq!(ds, (0..16).collect::<Vec<_>>());
    }
}
