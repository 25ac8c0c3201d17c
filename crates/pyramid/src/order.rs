//! The storage order of a pyramid: triangles and constraint edges renumbered by lifetime,
//! then along a Hilbert curve through their centres; links renumbered with them.
//!
//! The builder numbers triangles in creation order: grouped by first level, scattered in
//! space within a level. In storage order the triangles of one lifetime
//! `(first_level, last_level)` that are near each other have nearby ids, so a run of
//! consecutive ids is a compact patch of one lifetime: the store cuts such runs into its
//! blocks (`docs/FORMAT.md`), and the in-memory pyramid, the file and every query share the
//! same ids. Points keep their ids (they are the input's tuple identifiers).
//!
//! The order is a pure renumbering: the same triangles, edges and links, so every property
//! of the pyramid (`crate::check`) is untouched.
//!
//! The renumbering is in place and on the rayon pool: the triangles' keys sorted with their
//! ids give each its rank, the links are renumbered where they are and sorted again, and
//! the triangles are sorted by their ranks where they are (no second list of them).

use rayon::prelude::*;

use crate::geom::bounds;
use crate::model::{ConstraintEdge, Link, Pyramid, Triangle};

/// Renumbers `p`'s triangles and constraint edges into storage order (sorted by
/// `(first_level, last_level, Hilbert index of the centre of the bounding box, old id)`)
/// and its links with them (sorted by `(parent, child)` again). Idempotent.
pub fn into_storage_order(mut p: Pyramid) -> Pyramid {
    let points = &p.points;
    in_storage_order(
        &|v| {
            let q = points[v as usize];
            [q.x, q.y]
        },
        points.len(),
        &mut p.triangles,
        &mut p.edges,
        &mut p.links,
    );
    p
}

/// [`into_storage_order`] of the triangles, edges and links over `n` points whose
/// positions are `xy`, in place and on the rayon pool: the triangles sorted where they are
/// (no second list of them), the links renumbered where they are, sorted again and their
/// repeats dropped (they may come in any order, some more than once).
pub(crate) fn in_storage_order(
    xy: &(dyn Fn(u32) -> [f64; 2] + Sync),
    n: usize,
    triangles: &mut [Triangle],
    edges: &mut Vec<ConstraintEdge>,
    links: &mut Vec<Link>,
) {
    let frame = Frame::of_points(xy, n);
    let key = |lifetime: (u32, u32), corners: &mut dyn Iterator<Item = u32>| -> u64 {
        let b = point_box(corners.map(xy));
        let d = frame.hilbert(0.5 * (b[0] + b[2]), 0.5 * (b[1] + b[3]));
        ((lifetime.0 as u64) << 48) | ((lifetime.1 as u64) << 32) | d as u64
    };

    // The triangles' (key, old id), sorted: the storage order; new_id[old] from it.
    let mut order: Vec<(u64, u32)> = triangles
        .par_iter()
        .zip(0..triangles.len() as u32)
        .map(|(t, i)| (key((t.first_level, t.last_level), &mut t.v.into_iter()), i))
        .collect();
    order.par_sort_unstable();
    let new_id = ranks(&order);
    // The storage order's runs of one first level, (first level, end): all it is needed for
    // once the ranks are known.
    let mut runs: Vec<(u32, usize)> = Vec::new();
    for (i, &(k, _)) in order.iter().enumerate() {
        let first = (k >> 48) as u32;
        match runs.last_mut() {
            Some((f, end)) if *f == first => *end = i + 1,
            _ => runs.push((first, i + 1)),
        }
    }
    drop(order);
    let edge_order = sorted_by_key(
        &edges
            .par_iter()
            .map(|e| key((e.first_level, e.last_level), &mut [e.a, e.b].into_iter()))
            .collect::<Vec<u64>>(),
    );
    let mut old = std::mem::take(edges);
    *edges = edge_order
        .iter()
        .map(|&i| std::mem::replace(&mut old[i as usize], empty_edge()))
        .collect();
    links.par_iter_mut().for_each(|l| {
        *l = Link {
            parent: new_id[l.parent as usize],
            child: new_id[l.child as usize],
        }
    });
    links.par_sort_unstable_by_key(|l| (u64::from(l.parent) << 32) | u64::from(l.child));
    links.dedup();
    // The triangles sorted by their new ids where they are: each one's new id stands in its
    // first level while they are sorted (the ids are distinct: the sort is the
    // permutation), and the first levels come back from the runs.
    triangles
        .par_iter_mut()
        .zip(new_id.into_par_iter())
        .for_each(|(t, new)| t.first_level = new);
    triangles.par_sort_unstable_by_key(|t| t.first_level);
    let mut start = 0;
    for (first, end) in runs {
        triangles[start..end]
            .par_iter_mut()
            .for_each(|t| t.first_level = first);
        start = end;
    }
}

fn empty_edge() -> ConstraintEdge {
    ConstraintEdge {
        a: 0,
        b: 0,
        kind: crate::model::EdgeKind::Real,
        first_level: 0,
        last_level: 0,
        line_ids: Vec::new(),
        path: Vec::new(),
    }
}

/// `[min_x, min_y, max_x, max_y]` of the points.
fn point_box(points: impl Iterator<Item = [f64; 2]>) -> [f64; 4] {
    bounds(points.map(|[x, y]| [x, y, x, y]))
}

/// The indices `0..keys.len()` sorted by `(keys[i], i)`.
fn sorted_by_key(keys: &[u64]) -> Vec<u32> {
    // The pairs themselves sorted (not indices compared through `keys`: no cache misses).
    let mut pairs: Vec<(u64, u32)> = keys.iter().zip(0..).map(|(&k, i)| (k, i)).collect();
    pairs.par_sort_unstable();
    pairs.into_par_iter().map(|(_, i)| i).collect()
}

/// The rank of each `i` of the sorted pairs `(key, i)`, `i` in `0..pairs.len()`: its place
/// in them.
fn ranks(pairs: &[(u64, u32)]) -> Vec<u32> {
    let mut rank = vec![0u32; pairs.len()];
    for (new, &(_, old)) in pairs.iter().enumerate() {
        rank[old as usize] = new as u32;
    }
    rank
}

/// The points' bounding box, mapped onto the 2^16 × 2^16 cells of the Hilbert curve.
struct Frame {
    x0: f64,
    y0: f64,
    w: f64,
    h: f64,
}

impl Frame {
    /// The frame of the `n` points whose positions are `xy`, found on the rayon pool.
    fn of_points(xy: &(dyn Fn(u32) -> [f64; 2] + Sync), n: usize) -> Frame {
        let b = (0..n as u32)
            .into_par_iter()
            .map(|p| point_box(std::iter::once(xy(p))))
            .reduce(|| point_box(std::iter::empty()), |a, b| bounds([a, b]));
        Frame {
            x0: b[0],
            y0: b[1],
            w: b[2] - b[0],
            h: b[3] - b[1],
        }
    }

    /// The Hilbert index of the cell of `(x, y)` (clamped into the box).
    fn hilbert(&self, x: f64, y: f64) -> u32 {
        let scale = |v: f64, lo: f64, len: f64| -> u32 {
            if len > 0.0 && len.is_finite() {
                (((v - lo) / len).clamp(0.0, 1.0) * 65535.0) as u32
            } else {
                0
            }
        };
        hilbert_d(scale(x, self.x0, self.w), scale(y, self.y0, self.h))
    }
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{build, check, BuildOptions};

    /// A bumpy 40 × 40 grid's pyramid of three levels (the builder returns it in storage
    /// order), and the same pyramid with its triangles and edges numbered backwards.
    fn built_and_scrambled() -> (Pyramid, Pyramid) {
        let pts: Vec<[f64; 3]> = (0..1600)
            .map(|i| {
                let (x, y) = ((i % 40) as f64, (i / 40) as f64);
                [
                    x,
                    y,
                    (x * 0.3).sin() * 5.0 + (y * 0.2).cos() * 3.0 + 0.01 * x * y,
                ]
            })
            .collect();
        let opts = BuildOptions {
            levels: "10%,3%,1%".parse().unwrap(),
            ..Default::default()
        };
        let p = build(&pts, &opts, &mut |_| {}).unwrap();
        let mut q = p.clone();
        let n = q.triangles.len() as u32;
        q.triangles.reverse();
        q.edges.reverse();
        for l in &mut q.links {
            *l = Link {
                parent: n - 1 - l.parent,
                child: n - 1 - l.child,
            };
        }
        q.links.sort_unstable();
        (p, q)
    }

    fn sorted<T: Ord + Clone>(v: &[T]) -> Vec<T> {
        let mut v = v.to_vec();
        v.sort();
        v
    }

    #[test]
    fn storage_order_renumbers_and_keeps_everything() {
        let (p, scrambled) = built_and_scrambled();
        let o = into_storage_order(scrambled.clone());
        // Idempotent, and the builder's output is in storage order already.
        assert_eq!(into_storage_order(o.clone()), o);
        assert_eq!(into_storage_order(p.clone()), p);
        // The same triangles (with their lifetimes), now grouped by lifetime.
        let key = |t: &crate::Triangle| (t.first_level, t.last_level, t.v);
        let keys: Vec<_> = o.triangles.iter().map(key).collect();
        assert_eq!(
            sorted(&keys),
            sorted(&scrambled.triangles.iter().map(key).collect::<Vec<_>>())
        );
        assert!(o
            .triangles
            .windows(2)
            .all(|w| (w[0].first_level, w[0].last_level) <= (w[1].first_level, w[1].last_level)));
        // The links join the same triangles as before.
        let joined = |p: &Pyramid| {
            let v: Vec<_> = p
                .links
                .iter()
                .map(|l| {
                    (
                        p.triangles[l.parent as usize].v,
                        p.triangles[l.child as usize].v,
                    )
                })
                .collect();
            sorted(&v)
        };
        assert_eq!(joined(&o), joined(&scrambled));
        assert!(o.links.windows(2).all(|w| w[0] < w[1]));
        assert_eq!(o.edges.len(), scrambled.edges.len());
        let violations = check(&o);
        assert!(violations.is_empty(), "{violations:?}");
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
