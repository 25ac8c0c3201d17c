//! A regular lattice of points held implicitly: node `i` at column `i % cols`, row
//! `i / cols` of an affine frame, its height an `f32`, shared with whoever made it
//! ([`NodeHeights`]: held in memory, or read on demand from where they are stored, e.g. a
//! raster file through a bounded cache). A triangulation over a lattice
//! ([`crate::Cdt::from_lattice_polygon`]) stores no position per point: a terrain grid of
//! millions of nodes of which a few are ever vertices costs its vertex table only.

use std::fmt;
use std::sync::Arc;

use crate::Point;

/// Heights of nodes read on demand (from a file, through a cache of its own): node `i`'s
/// height is an `f32` value, the same at every read.
///
/// A read that fails gives NaN heights and keeps the failure, for the owner of the build
/// to report ([`HeightReader::failure`]) at the end of a phase: a triangulation has no
/// error path for a height.
pub trait HeightReader: Send + Sync + fmt::Debug {
    /// The number of nodes.
    fn len(&self) -> usize;

    /// Whether there is no node.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The heights of nodes `first..first + out.len()` (`first + out.len() <= len()`), as
    /// `f64` (exactly their `f32` values).
    fn read(&self, first: usize, out: &mut [f64]);

    /// The first read that failed, as a message naming its source; `None` while every
    /// read gave the stored heights.
    fn failure(&self) -> Option<String>;
}

/// The heights of a lattice's nodes, shared by whoever holds them: all in memory, or read
/// on demand ([`HeightReader`]). Cloning shares them.
#[derive(Clone)]
pub enum NodeHeights {
    /// `heights[i]`: the height of node `i`.
    Held(Arc<[f32]>),
    /// Read when asked for.
    Read(Arc<dyn HeightReader>),
}

impl NodeHeights {
    /// The number of nodes.
    pub fn len(&self) -> usize {
        match self {
            NodeHeights::Held(h) => h.len(),
            NodeHeights::Read(r) => r.len(),
        }
    }

    /// Whether there is no node.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The height of node `i` (`i < len()`).
    #[inline]
    pub fn get(&self, i: usize) -> f64 {
        match self {
            NodeHeights::Held(h) => h[i] as f64,
            NodeHeights::Read(r) => {
                let mut z = [0.0];
                r.read(i, &mut z);
                z[0]
            }
        }
    }

    /// The heights of nodes `first..first + out.len()` (`first + out.len() <= len()`).
    #[inline]
    pub fn read(&self, first: usize, out: &mut [f64]) {
        match self {
            NodeHeights::Held(h) => {
                let n = out.len();
                for (o, &z) in out.iter_mut().zip(&h[first..first + n]) {
                    *o = z as f64;
                }
            }
            NodeHeights::Read(r) => r.read(first, out),
        }
    }

    /// The first failed read of heights read on demand (see [`HeightReader::failure`]).
    pub fn failure(&self) -> Option<String> {
        match self {
            NodeHeights::Held(_) => None,
            NodeHeights::Read(r) => r.failure(),
        }
    }
}

impl fmt::Debug for NodeHeights {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            NodeHeights::Held(h) => write!(f, "NodeHeights::Held({} nodes)", h.len()),
            NodeHeights::Read(r) => f.debug_tuple("NodeHeights::Read").field(r).finish(),
        }
    }
}

impl PartialEq for NodeHeights {
    /// The same heights, node by node (`==` on each: as the slices of two held ones).
    fn eq(&self, other: &Self) -> bool {
        match (self, other) {
            (NodeHeights::Held(a), NodeHeights::Held(b)) => a == b,
            (NodeHeights::Read(a), NodeHeights::Read(b))
                if std::ptr::addr_eq(Arc::as_ptr(a), Arc::as_ptr(b)) =>
            {
                true
            }
            _ => {
                let n = self.len();
                if n != other.len() {
                    return false;
                }
                const BLOCK: usize = 1 << 12;
                let (mut a, mut b) = (vec![0.0; BLOCK], vec![0.0; BLOCK]);
                (0..n).step_by(BLOCK).all(|first| {
                    let k = BLOCK.min(n - first);
                    self.read(first, &mut a[..k]);
                    other.read(first, &mut b[..k]);
                    a[..k] == b[..k]
                })
            }
        }
    }
}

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
    /// The nodes' heights; the number of nodes.
    heights: NodeHeights,
}

impl Default for Lattice {
    /// No nodes.
    fn default() -> Self {
        Lattice {
            cols: 1,
            origin: [0, 0],
            offset: 0.0,
            geotransform: [0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            heights: NodeHeights::Held(Arc::from(Vec::new())),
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
        Lattice::with_heights(
            cols,
            origin,
            offset,
            geotransform,
            NodeHeights::Held(heights),
        )
    }

    /// [`Lattice::new`] with heights held or read on demand.
    ///
    /// # Panics
    /// `cols` is 0 while there are nodes.
    pub fn with_heights(
        cols: usize,
        origin: [usize; 2],
        offset: f64,
        geotransform: [f64; 6],
        heights: NodeHeights,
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
        self.heights.get(i)
    }

    /// The heights of nodes `first..first + out.len()` (all nodes).
    #[inline]
    pub fn heights(&self, first: usize, out: &mut [f64]) {
        self.heights.read(first, out)
    }
}
