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

fn union(mut boxes: impl Iterator<Item = [f32; 6]>) -> [f32; 6] {
    let mut u = boxes.next().expect("a node has cells");
    for b in boxes {
        for d in 0..3 {
            u[2 * d] = u[2 * d].min(b[2 * d]);
            u[2 * d + 1] = u[2 * d + 1].max(b[2 * d + 1]);
        }
    }
    u
}

/// The ids `0..n` sorted by (min_level, max_level, Hilbert index of the box centre).
fn pack_order(n: usize, entry: &impl Fn(usize) -> Entry, bounds: [f64; 4]) -> Vec<u32> {
    let (x0, y0) = (bounds[0], bounds[1]);
    let (w, h) = (bounds[2] - bounds[0], bounds[3] - bounds[1]);
    let scale = |v: f64, lo: f64, len: f64| -> u32 {
        if len > 0.0 && len.is_finite() {
            (((v - lo) / len).clamp(0.0, 1.0) * 65535.0) as u32
        } else {
            0
        }
    };
    let mut keyed: Vec<(u64, u32)> = (0..n)
        .map(|i| {
            let b = entry(i).b;
            let cx = scale(0.5 * (b[0] as f64 + b[1] as f64), x0, w);
            let cy = scale(0.5 * (b[2] as f64 + b[3] as f64), y0, h);
            let key = ((b[4] as u64) << 48) | ((b[5] as u64) << 32) | hilbert_d(cx, cy) as u64;
            (key, i as u32)
        })
        .collect();
    keyed.sort_unstable();
    keyed.into_iter().map(|(_, i)| i).collect()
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
/// that it can be built on another thread while the tables are written. Only the order of
/// the entries and the levels above the leaves are held: leaf cells are made again from
/// the entries when written, so the tree never exists twice in memory.
pub(crate) struct Packed {
    size: usize,
    /// Cells per node.
    cap: usize,
    /// The entry ids in leaf order: leaf `j` holds `order[j * cap..][..cap]`.
    order: Vec<u32>,
    /// `upper[l]`: the cells of level `l + 1` (level 0 are the leaves), each the union of a
    /// node of the level below, whose index in that level is its id.
    upper: Vec<Vec<Entry>>,
    /// `first_no[l]`: the number of the first node holding level `l`'s cells (the root, 1,
    /// holds the top level's).
    first_no: Vec<i64>,
}

impl Packed {
    fn depth(&self) -> usize {
        self.upper.len()
    }

    fn level_len(&self, l: usize) -> usize {
        if l == 0 {
            self.order.len()
        } else {
            self.upper[l - 1].len()
        }
    }

    /// Nodes holding level `l`'s cells.
    fn nodes_of(&self, l: usize) -> usize {
        if l == self.depth() {
            1
        } else {
            self.level_len(l).div_ceil(self.cap)
        }
    }
}

fn node_blob(
    size: usize,
    depth: u16,
    cells: impl ExactSizeIterator<Item = (i64, [f32; 6])>,
) -> Vec<u8> {
    let mut z = Vec::with_capacity(size);
    z.extend_from_slice(&depth.to_be_bytes());
    z.extend_from_slice(&(cells.len() as u16).to_be_bytes());
    for (child, b) in cells {
        z.extend_from_slice(&child.to_be_bytes());
        for v in b {
            z.extend_from_slice(&v.to_bits().to_be_bytes());
        }
    }
    z.resize(size, 0);
    z
}

/// Packs the entries `entry(0..n)` (entry `i` must have id `i`) into nodes of `size`
/// bytes ([`node_size`]). `bounds` (`[min_x, min_y, max_x, max_y]` of the data) scales the
/// Hilbert curve.
pub(crate) fn pack(
    n: usize,
    entry: impl Fn(usize) -> Entry,
    bounds: [f64; 4],
    size: usize,
) -> Packed {
    let cap = (size - 4) / CELL_BYTES;
    assert!(cap >= 3, "R*Tree node of {size} bytes");
    let order = pack_order(n, &entry, bounds);
    // Levels bottom-up while one does not fit in the root.
    let mut upper: Vec<Vec<Entry>> = Vec::new();
    if n > cap {
        let cells: Vec<Entry> = order
            .chunks(cap)
            .enumerate()
            .map(|(j, ch)| Entry {
                id: j as i64,
                b: union(ch.iter().map(|&i| entry(i as usize).b)),
            })
            .collect();
        upper.push(cells);
        while upper.last().expect("a level").len() > cap {
            let below = upper.last().expect("a level");
            let up = below
                .chunks(cap)
                .enumerate()
                .map(|(j, ch)| Entry {
                    id: j as i64,
                    b: union(ch.iter().map(|c| c.b)),
                })
                .collect();
            upper.push(up);
        }
    }
    let mut t = Packed {
        size,
        cap,
        order,
        upper,
        first_no: Vec::new(),
    };
    // Node numbers, top-down: the root is 1, then each level's nodes in order.
    let depth = t.depth();
    t.first_no = vec![0i64; depth + 1];
    t.first_no[depth] = 1;
    let mut next = 2i64;
    for l in (0..depth).rev() {
        t.first_no[l] = next;
        next += t.nodes_of(l) as i64;
    }
    t
}

/// Fills the empty, just created R*Tree `table` with the tree `t` packed for it from the
/// same `entry`, in key order table by table. `progress(done, total)` is called every
/// 65536 entries written.
pub(crate) fn write(
    tx: &Transaction,
    table: &str,
    t: &Packed,
    entry: impl Fn(usize) -> Entry,
    progress: &mut dyn FnMut(u64, u64),
) -> rusqlite::Result<()> {
    let n = t.order.len();
    if n == 0 {
        return Ok(());
    }
    let depth = t.depth();
    let cap = t.cap;
    // The blob of node `j` of level `l` (the root when l == depth).
    let blob = |l: usize, j: usize| -> Vec<u8> {
        let d = if l == depth { depth as u16 } else { 0 };
        let (lo, hi) = if l == depth {
            (0, t.level_len(l))
        } else {
            (j * cap, ((j + 1) * cap).min(t.level_len(l)))
        };
        if l == 0 {
            let cells = t.order[lo..hi]
                .iter()
                .map(|&i| (i as i64, entry(i as usize).b));
            node_blob(t.size, d, cells)
        } else {
            let below = t.first_no[l - 1];
            let cells = t.upper[l - 1][lo..hi].iter().map(|c| (below + c.id, c.b));
            node_blob(t.size, d, cells)
        }
    };
    tx.execute(
        &format!("UPDATE \"{table}_node\" SET data = ?1 WHERE nodeno = 1"),
        [blob(depth, 0)],
    )?;
    // Nodes 2.. in number order: level depth - 1 first, the leaves last.
    let nodes: Vec<(usize, usize)> = (0..depth)
        .rev()
        .flat_map(|l| (0..t.nodes_of(l)).map(move |j| (l, j)))
        .collect();
    bulk::insert(
        tx,
        &format!("\"{table}_node\""),
        &["nodeno", "data"],
        Ids::Bound,
        nodes.len(),
        |r, i| {
            let (l, j) = nodes[i];
            r.bind(t.first_no[l] + j as i64)?;
            r.bind(blob(l, j))
        },
        |_| {},
    )?;
    // The parent of node j of level l holds cell j of level l + 1.
    let parent = |l: usize, j: usize| {
        if l + 1 == depth {
            1
        } else {
            t.first_no[l + 1] + (j / cap) as i64
        }
    };
    bulk::insert(
        tx,
        &format!("\"{table}_parent\""),
        &["nodeno", "parentnode"],
        Ids::Bound,
        nodes.len(),
        |r, i| {
            let (l, j) = nodes[i];
            r.bind(t.first_no[l] + j as i64)?;
            r.bind(parent(l, j))
        },
        |_| {},
    )?;
    drop(nodes);
    // Each entry's leaf, by id.
    let mut leaf = vec![0u32; n];
    for (k, &i) in t.order.iter().enumerate() {
        leaf[i as usize] = (k / cap) as u32;
    }
    let first_leaf = t.first_no[0];
    let total = n as u64;
    bulk::insert(
        tx,
        &format!("\"{table}_rowid\""),
        &["nodeno"],
        Ids::Dense("rowid"),
        n,
        |r, i| r.bind(first_leaf + leaf[i] as i64),
        |done| {
            if done & 0xffff == 0 {
                progress(done, total);
            }
        },
    )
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

    /// Packs and writes `n` entries with small boxes along a diagonal (and lifetimes that
    /// put neighbours in different leaves); checks the tree with SQLite and finds every
    /// entry in it.
    fn load(n: usize) {
        let mut c = rusqlite::Connection::open_in_memory().unwrap();
        let tx = c.transaction().unwrap();
        tx.execute_batch("CREATE VIRTUAL TABLE t USING rtree(id, x0, x1, y0, y1, l0, l1)")
            .unwrap();
        let at = |i: usize| {
            let x = i as f64;
            entry(i as i64, [x, -x, x + 0.5, -x + 0.5], (i % 3) as u32, 2)
        };
        let bounds = [0.0, -(n as f64), n as f64 + 0.5, 0.5];
        let size = node_size(&tx, "t").unwrap();
        let t = pack(n, at, bounds, size);
        let mut reports = Vec::new();
        write(&tx, "t", &t, at, &mut |d, total| reports.push((d, total))).unwrap();
        let want: Vec<(u64, u64)> = (1..=n as u64 / 65536)
            .map(|k| (k * 65536, n as u64))
            .collect();
        assert_eq!(reports, want);
        let check: String = tx
            .query_row("SELECT rtreecheck('t')", [], |r| r.get(0))
            .unwrap();
        assert_eq!(check, "ok", "{n} entries");
        for i in (0..n).step_by(97) {
            let x = i as f64 + 0.25;
            let found: Vec<i64> = tx
                .prepare("SELECT id FROM t WHERE x0 <= ?1 AND x1 >= ?1 AND y0 <= ?2 AND y1 >= ?2")
                .unwrap()
                .query_map([x, -x + 0.5], |r| r.get(0))
                .unwrap()
                .collect::<rusqlite::Result<_>>()
                .unwrap();
            assert_eq!(found, vec![i as i64]);
        }
        let count: i64 = tx
            .query_row("SELECT count(*) FROM t", [], |r| r.get(0))
            .unwrap();
        assert_eq!(count as usize, n);
    }

    #[test]
    fn trees_of_one_to_three_levels() {
        for n in [0, 1, 2, 30, 31, 32, 1000, 70_000] {
            load(n);
        }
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
