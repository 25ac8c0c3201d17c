//! A regular lattice of points held implicitly: node `i` at column `i % cols`, row
//! `i / cols` of an affine frame, its height an `f32`, shared with whoever made it. A
//! triangulation over a lattice ([`crate::Cdt::from_lattice_polygon`]) stores no position
//! per point: a terrain grid of millions of nodes of which a few are ever vertices costs
//! its vertex table only.

use std::sync::Arc;

use crate::Point;

/// The nodes of a lattice (see the module docs): with `c = origin[0] + col + offset` and
/// `r = origin[1] + row + offset`, node (col, row) lies at `x = g[0] + c * g[1] + r * g[2]`,
/// `y = g[3] + c * g[4] + r * g[5]` (a GDAL geotransform `g`), computed in this order, so
/// that a caller computing the same gets the same bits.
#[derive(Clone, Debug)]
pub struct Lattice {
    cols: usize,
    origin: [usize; 2],
    offset: f64,
    geotransform: [f64; 6],
    /// `heights[i]`: the height of node `i`; the number of nodes.
    heights: Arc<[f32]>,
}

impl Default for Lattice {
    /// No nodes.
    fn default() -> Self {
        Lattice {
            cols: 1,
            origin: [0, 0],
            offset: 0.0,
            geotransform: [0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            heights: Arc::from(Vec::new()),
        }
    }
}

impl Lattice {
    /// `heights.len()` nodes in rows of `cols` (the last row may be short).
    ///
    /// # Panics
    /// `cols` is 0 while there are nodes.
    pub fn new(
        cols: usize,
        origin: [usize; 2],
        offset: f64,
        geotransform: [f64; 6],
        heights: Arc<[f32]>,
    ) -> Self {
        assert!(cols > 0 || heights.is_empty(), "a lattice of no columns");
        Lattice {
            cols: cols.max(1),
            origin,
            offset,
            geotransform,
            heights,
        }
    }

    /// The number of nodes.
    pub fn len(&self) -> usize {
        self.heights.len()
    }

    /// Whether there is no node.
    pub fn is_empty(&self) -> bool {
        self.heights.is_empty()
    }

    /// Whether every node's position is finite.
    pub(crate) fn is_finite(&self) -> bool {
        let n = self.len();
        n == 0
            || [
                0,
                self.cols.min(n) - 1,
                n - 1,
                (n - 1) / self.cols * self.cols,
            ]
            .into_iter()
            .all(|i| self.point(i).is_finite())
    }

    /// The position of node `i` (`i < len()`).
    #[inline]
    pub fn point(&self, i: usize) -> Point {
        let g = &self.geotransform;
        let c = (self.origin[0] + i % self.cols) as f64 + self.offset;
        let r = (self.origin[1] + i / self.cols) as f64 + self.offset;
        Point::new(g[0] + c * g[1] + r * g[2], g[3] + c * g[4] + r * g[5])
    }

    /// The height of node `i` (`i < len()`).
    #[inline]
    pub fn height(&self, i: usize) -> f64 {
        self.heights[i] as f64
    }
}
