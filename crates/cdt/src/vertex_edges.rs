//! A half-edge leaving each vertex of the mesh, by vertex id: an array over the store (4 B a
//! stored point), or for a mesh that holds few of its store's points (the coarse levels of a
//! large grid, whose kernel stores every node) a map over its vertices alone.

use std::ops::{Index, IndexMut};

use rustc_hash::FxHashMap;

use crate::NONE;

/// `edges[v]`: a half-edge with origin `v`, or `NONE` if `v` is not in the mesh; one entry
/// for each stored point `0..len()`.
#[derive(Clone, Debug)]
pub(crate) enum VertexEdges {
    /// An entry a stored point.
    Dense(Vec<u32>),
    /// Entries for the points that have been mesh vertices; every other point's is `NONE`.
    Sparse {
        map: FxHashMap<u32, u32>,
        len: usize,
    },
}

/// What [`VertexEdges::Sparse`] reads for a point it has no entry for.
static NO_EDGE: u32 = NONE;

impl Default for VertexEdges {
    fn default() -> Self {
        VertexEdges::Dense(Vec::new())
    }
}

impl VertexEdges {
    /// `len` points, none in the mesh; a map if `sparse`.
    pub(crate) fn none(len: usize, sparse: bool) -> Self {
        if sparse {
            VertexEdges::Sparse {
                map: FxHashMap::default(),
                len,
            }
        } else {
            VertexEdges::Dense(vec![NONE; len])
        }
    }

    /// Point `v`'s entry, `None` past the store.
    #[inline]
    pub(crate) fn get(&self, v: usize) -> Option<&u32> {
        match self {
            VertexEdges::Dense(d) => d.get(v),
            VertexEdges::Sparse { len, .. } if v >= *len => None,
            s => Some(&s[v]),
        }
    }

    /// One more stored point, not in the mesh.
    pub(crate) fn push_none(&mut self) {
        match self {
            VertexEdges::Dense(d) => d.push(NONE),
            VertexEdges::Sparse { len, .. } => *len += 1,
        }
    }

    /// The last stored point dropped.
    pub(crate) fn pop(&mut self) {
        match self {
            VertexEdges::Dense(d) => {
                d.pop();
            }
            VertexEdges::Sparse { map, len } => {
                *len -= 1;
                map.remove(&(*len as u32));
            }
        }
    }

    /// The points in the mesh, ascending.
    pub(crate) fn vertices(&self) -> Vec<u32> {
        match self {
            VertexEdges::Dense(d) => (0..d.len() as u32)
                .filter(|&v| d[v as usize] != NONE)
                .collect(),
            VertexEdges::Sparse { map, .. } => {
                let mut v: Vec<u32> = map
                    .iter()
                    .filter(|&(_, &e)| e != NONE)
                    .map(|(&v, _)| v)
                    .collect();
                v.sort_unstable();
                v
            }
        }
    }
}

impl Index<usize> for VertexEdges {
    type Output = u32;

    #[inline]
    fn index(&self, v: usize) -> &u32 {
        match self {
            VertexEdges::Dense(d) => &d[v],
            VertexEdges::Sparse { map, len } => {
                assert!(v < *len, "vertex {v} past the store of {len}");
                map.get(&(v as u32)).unwrap_or(&NO_EDGE)
            }
        }
    }
}

impl IndexMut<usize> for VertexEdges {
    /// Point `v`'s entry to write (a map's made, `NONE`, if it has none).
    #[inline]
    fn index_mut(&mut self, v: usize) -> &mut u32 {
        match self {
            VertexEdges::Dense(d) => &mut d[v],
            VertexEdges::Sparse { map, len } => {
                assert!(v < *len, "vertex {v} past the store of {len}");
                map.entry(v as u32).or_insert(NONE)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_map_reads_as_the_array_does() {
        let mut dense = VertexEdges::none(10, false);
        let mut sparse = VertexEdges::none(10, true);
        for s in [&mut dense, &mut sparse] {
            s[3] = 7;
            s[9] = 2;
            s[3] = NONE;
            s[5] = 0;
            s.push_none();
            s[10] = 4;
            s.push_none();
            s.pop();
        }
        assert!(matches!(sparse, VertexEdges::Sparse { len: 11, .. }));
        for v in 0..12 {
            assert_eq!(dense.get(v), sparse.get(v), "point {v}");
        }
        assert_eq!(dense.vertices(), vec![5, 9, 10]);
        assert_eq!(sparse.vertices(), dense.vertices());
        // A dropped point's entry goes with it.
        sparse.pop();
        sparse.push_none();
        assert_eq!(sparse[10], NONE);
    }
}
