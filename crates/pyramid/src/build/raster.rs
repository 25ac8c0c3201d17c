//! The grid scan: a grid of data points is its own spatial index. A triangle's grid nodes
//! are enumerated by rasterizing it over the grid, row by row, instead of being kept in a
//! bucket; the scan finds its worst node and the squared errors of the nodes it owns.

use cdp_cdt::Point;

use crate::geom::Plane;
use crate::points::Points;

/// No point.
const NONE: u32 = u32::MAX;

/// The layout of a grid of points (the one definition: the readers of `cdp-io` return it
/// and the builder takes it): point `row * cols + col` is the node (col, row) at
/// [`GridLayout::cell_point`].
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GridLayout {
    /// Number of columns (west to east for a north-up grid).
    pub cols: usize,
    /// Number of rows; row 0 is the northern row for a north-up grid (`geotransform[5] < 0`).
    pub rows: usize,
    /// GDAL-style geotransform `(x0, dx, rx, y0, ry, dy)`.
    pub geotransform: [f64; 6],
    /// Whether the grid is pixel-is-point (`x0, y0` is the first cell's point, `o = 0`)
    /// rather than pixel-is-area (`x0, y0` is the outer corner of the first cell, `o = 0.5`).
    pub pixel_is_point: bool,
    /// The node of the geotransform's grid that is node (0, 0) here: `[0, 0]` for a whole
    /// grid, the first column and row of a window of it (a tile of a tiled build).
    pub origin: [usize; 2],
}

impl GridLayout {
    /// The point of node `(col, row)`: with `c = origin[0] + col + o`, `r = origin[1] + row + o`,
    /// `x = x0 + c * dx + r * rx`, `y = y0 + c * ry + r * dy`. The readers place grid
    /// points with it and the builder recognizes a grid by it, bit for bit.
    pub fn cell_point(&self, col: usize, row: usize) -> [f64; 2] {
        let o = if self.pixel_is_point { 0.0 } else { 0.5 };
        let g = &self.geotransform;
        let c = (self.origin[0] + col) as f64 + o;
        let r = (self.origin[1] + row) as f64 + o;
        [g[0] + c * g[1] + r * g[2], g[3] + c * g[4] + r * g[5]]
    }

    /// The window of `cols × rows` nodes whose node (0, 0) is node `(col, row)` here.
    pub fn window(&self, col: usize, row: usize, cols: usize, rows: usize) -> GridLayout {
        GridLayout {
            cols,
            rows,
            origin: [self.origin[0] + col, self.origin[1] + row],
            ..*self
        }
    }
}

/// A grid of points (see [`GridLayout`]) in pixel coordinates: node (col, row) is at
/// (col, row); other points map through the inverse geotransform.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Raster {
    cols: usize,
    rows: usize,
    /// Points `0..nodes` are the grid nodes.
    pub(crate) nodes: u32,
    x0: f64,
    y0: f64,
    dx: f64,
    dy: f64,
}

/// Slack of the raster inside test, in pixel units squared: a node this close outside an
/// edge is taken as inside, so that rounding never leaves a node out of every triangle
/// (counting a node near an edge in both triangles is harmless for maximum errors).
const RASTER_SLACK: f64 = 1e-4;

/// The nodes of a run whose heights [`Raster::worst_in`] reads at once.
pub(crate) const HEIGHT_BLOCK: usize = 256;

/// The buffer a run's heights are read into, a block at a time: it stays in the first-level
/// cache (a whole row's copy cost more than the scan of it). Kept by the caller, so that a
/// scan does not zero it first.
pub(crate) type HeightBlock = [f64; HEIGHT_BLOCK];

/// `x.ceil()` (the same value; maybe `0.0` where that gives `-0.0`), without the library call
/// that `f64::ceil` is on targets without a rounding instruction (x86-64's baseline): the
/// scan rounds twice a row.
#[inline]
fn ceil(x: f64) -> f64 {
    // Below 2^52 in magnitude the conversions are exact; NaN and beyond take `f64::ceil`.
    if x.abs() < 4503599627370496.0 {
        let t = x as i64 as f64;
        if t < x {
            t + 1.0
        } else {
            t
        }
    } else {
        x.ceil()
    }
}

/// `x.floor()` (the same value; maybe `0.0` where that gives `-0.0`), as [`ceil`].
#[inline]
fn floor(x: f64) -> f64 {
    if x.abs() < 4503599627370496.0 {
        let t = x as i64 as f64;
        if t > x {
            t - 1.0
        } else {
            t
        }
    } else {
        x.floor()
    }
}

/// Calls `f(k, |z_k - (zp0 + k gi)|)` for the nodes `k` of the run `first..first + count`
/// (the plane's height stepped by `gi` from `zp0`, as the scan and its rescan both see it),
/// reading their heights with `z` a block at a time into `block`.
#[inline]
fn run_errors(
    first: u32,
    count: u32,
    zp0: f64,
    gi: f64,
    z: &impl Fn(u32, &mut [f64]),
    block: &mut HeightBlock,
    mut f: impl FnMut(usize, f64),
) {
    let count = count as usize;
    let (mut zp, mut k) = (zp0, 0);
    while k < count {
        let n = HEIGHT_BLOCK.min(count - k);
        z(first + k as u32, &mut block[..n]);
        for &zz in &block[..n] {
            f(k, (zz - zp).abs());
            zp += gi;
            k += 1;
        }
    }
}

impl Raster {
    /// The raster of `layout` if the points really start with its nodes (checked on a
    /// sample against the geotransform, bit for bit).
    pub(crate) fn new(layout: GridLayout, points: &Points) -> Option<Raster> {
        let [x0, dx, rx, y0, ry, dy] = layout.geotransform;
        let nodes = layout.cols.checked_mul(layout.rows)?;
        if rx != 0.0 || ry != 0.0 || nodes > points.len() || nodes == 0 || nodes > u32::MAX as usize
        {
            return None;
        }
        let step = (nodes / 997).max(1);
        for id in (0..nodes).step_by(step).chain([nodes - 1]) {
            let [x, y] = layout.cell_point(id % layout.cols, id / layout.cols);
            let q = points.xy(id as u32);
            if q.x != x || q.y != y {
                return None;
            }
        }
        let o = if layout.pixel_is_point { 0.0 } else { 0.5 };
        Some(Raster {
            cols: layout.cols,
            rows: layout.rows,
            nodes: nodes as u32,
            x0: x0 + (layout.origin[0] as f64 + o) * dx,
            y0: y0 + (layout.origin[1] as f64 + o) * dy,
            dx,
            dy,
        })
    }

    /// The node of largest vertical error in the triangle that is not a vertex (not one of
    /// `corners`, and not a vertex (`vertex_bits`): rounding of world coordinates can put a
    /// vertex of a neighbour exactly on this triangle's edge in pixel space), its error, and
    /// the sum of the squared errors of the nodes the triangle owns (see [`Raster::scan`]).
    /// `weigh(id, error)` is the error the greedy insertion sees (the sum of squares takes
    /// the plain one). `z(first, out)` gives the heights of the run of nodes `first..first
    /// + out.len()`, read a block at a time into `block` (scratch).
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn worst_in(
        &self,
        pix: [(f64, f64); 3],
        hull: [bool; 3],
        zc: [f64; 3],
        corners: [u32; 3],
        z: impl Fn(u32, &mut [f64]),
        vertex_bits: &[u64],
        weigh: impl Fn(u32, f64) -> f64,
        block: &mut HeightBlock,
    ) -> (u32, f64, f64) {
        let excluded = |id: u32| {
            corners.contains(&id) || vertex_bits[id as usize / 64] & (1 << (id % 64)) != 0
        };
        let p = Plane::new(
            [pix[0].0, pix[0].1, zc[0]],
            [pix[1].0, pix[1].1, zc[1]],
            [pix[2].0, pix[2].1, zc[2]],
        );
        let (mut best, mut best_err, mut sse) = (NONE, -1.0f64, 0.0f64);
        self.scan(pix, hull, |first, count, i0, j, (o0, o1)| {
            let zp0 = p.at(i0 as f64, j as f64);
            let gi = p.at(i0 as f64 + 1.0, j as f64) - zp0;
            let (mut k_best, mut e_best) = (usize::MAX, best_err);
            // Owned columns relative to the run (none when the range is empty).
            let (o0, o1) = if o0 <= o1 { (o0 - i0, o1 - i0) } else { (1, 0) };
            run_errors(first, count, zp0, gi, &z, block, |k, raw| {
                let e = weigh(first + k as u32, raw);
                if e > e_best {
                    e_best = e;
                    k_best = k;
                }
                if k >= o0 && k <= o1 {
                    sse += raw * raw;
                }
            });
            if k_best != usize::MAX {
                let id = first + k_best as u32;
                if !excluded(id) {
                    best = id;
                    best_err = e_best;
                } else {
                    // A vertex won: look again without the vertices.
                    run_errors(first, count, zp0, gi, &z, block, |k, raw| {
                        let id = first + k as u32;
                        let e = weigh(id, raw);
                        if e > best_err && !excluded(id) {
                            best_err = e;
                            best = id;
                        }
                    });
                }
            }
        });
        (best, best_err, sse)
    }

    #[inline]
    pub(crate) fn pixel(&self, id: u32, p: Point) -> (f64, f64) {
        if id < self.nodes {
            (
                (id as usize % self.cols) as f64,
                (id as usize / self.cols) as f64,
            )
        } else {
            ((p.x - self.x0) / self.dx, (p.y - self.y0) / self.dy)
        }
    }

    /// Calls `f(first id, count, column, row, owned)` for every run of grid nodes of one row
    /// in the triangle (pixel coordinates `pix`), row by row, west to east. The run takes in
    /// nodes within [`RASTER_SLACK`] outside the triangle; `owned` is the part of it (a range
    /// of columns, maybe empty) that belongs to this triangle alone: inside, or on an edge
    /// that owns its nodes (those where the inside lies to the east, or to the north on a
    /// horizontal edge), or on an edge of the hull (`hull[k]` for the edge from corner k to
    /// corner k + 1). The triangle across an edge sees it the other way round, so a node on
    /// a shared edge is owned once — exactly so when the vertices are grid nodes.
    pub(crate) fn scan(
        &self,
        pix: [(f64, f64); 3],
        hull: [bool; 3],
        mut f: impl FnMut(u32, u32, usize, usize, (usize, usize)),
    ) {
        let area = (pix[1].0 - pix[0].0) * (pix[2].1 - pix[0].1)
            - (pix[2].0 - pix[0].0) * (pix[1].1 - pix[0].1);
        if area == 0.0 {
            return;
        }
        let s = area.signum();
        let ymin = pix[0].1.min(pix[1].1).min(pix[2].1);
        let ymax = pix[0].1.max(pix[1].1).max(pix[2].1);
        let xmin = pix[0].0.min(pix[1].0).min(pix[2].0);
        let xmax = pix[0].0.max(pix[1].0).max(pix[2].0);
        let j0 = ceil(ymin - 1e-6).max(0.0) as usize;
        let j1 = (floor(ymax + 1e-6) as i64).min(self.rows as i64 - 1);
        if j1 < j0 as i64 {
            return;
        }
        // Per edge k (from corner k to k + 1), the row's test is s * E(x) >= -slack with
        // E(x) = (b.x - a.x)(y - a.y) - (b.y - a.y)(x - a.x), that is aa x + bb >= -slack
        // with aa = -s (b.y - a.y), bb = s ((b.x - a.x)(y - a.y) + (b.y - a.y) a.x) and
        // cc = s (b.x - a.x): what does not depend on the row is worked out once.
        let fixed = [0, 1, 2].map(|k| {
            let (a, b) = (pix[k], pix[(k + 1) % 3]);
            let (ex, ey) = (b.0 - a.0, b.1 - a.1);
            (-s * ey, s * ex, ex, a.1, ey * a.0)
        });
        let mut edges = [(0.0f64, 0.0f64, 0.0f64); 3];
        for j in j0..=j1 as usize {
            let y = j as f64;
            let (mut lo, mut hi) = (xmin - 1e-6, xmax + 1e-6);
            let mut owns_row = true;
            for (k, &(aa, cc, ex, ay, eyax)) in fixed.iter().enumerate() {
                let bb = s * (ex * (y - ay) + eyax);
                edges[k] = (aa, bb, cc);
                if aa > 0.0 {
                    lo = lo.max((-RASTER_SLACK - bb) / aa);
                } else if aa < 0.0 {
                    hi = hi.min((-RASTER_SLACK - bb) / aa);
                } else if bb < -RASTER_SLACK {
                    hi = lo - 1.0;
                } else if bb < 0.0 || (bb == 0.0 && cc < 0.0 && !hull[k]) {
                    owns_row = false;
                }
            }
            let i0 = ceil(lo).max(0.0);
            let i1 = floor(hi).min(self.cols as f64 - 1.0);
            if i1 < i0 {
                continue;
            }
            let (i0, i1) = (i0 as usize, i1 as usize);
            // The owned part: trim the nodes that are outside (within the slack), and those
            // on an edge that does not own them (the inside to the west: aa < 0).
            let (mut o0, mut o1) = (i0 as i64, i1 as i64);
            if !owns_row {
                o1 = o0 - 1;
            }
            for (k, &(aa, bb, _)) in edges.iter().enumerate() {
                if aa > 0.0 {
                    while o0 <= o1 && aa * o0 as f64 + bb < 0.0 {
                        o0 += 1;
                    }
                } else if aa < 0.0 {
                    let on_edge_owned = hull[k];
                    while o0 <= o1 && {
                        let v = aa * o1 as f64 + bb;
                        v < 0.0 || (v == 0.0 && !on_edge_owned)
                    } {
                        o1 -= 1;
                    }
                }
            }
            let owned = if o0 <= o1 {
                (o0 as usize, o1 as usize)
            } else {
                (1, 0)
            };
            f(
                (j * self.cols + i0) as u32,
                (i1 - i0 + 1) as u32,
                i0,
                j,
                owned,
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::{ceil, floor};

    #[test]
    fn ceil_and_floor_give_the_values_of_f64s() {
        let mut xs = vec![
            0.0, -0.0, 0.5, -0.5, 1.0, -1.0, 1e-300, -1e-300, 2.5e15, -2.5e15,
        ];
        xs.extend([
            4503599627370495.5,
            -4503599627370495.5,
            9.1e15,
            -9.1e15,
            1e300,
            -1e300,
        ]);
        xs.extend([f64::INFINITY, f64::NEG_INFINITY, f64::MAX, f64::MIN]);
        // Pixel coordinates near integers, as the scan meets them.
        for k in -300..300 {
            let x = k as f64 * 0.37;
            xs.extend([
                x,
                x.next_up(),
                x.next_down(),
                k as f64,
                (k as f64).next_up(),
            ]);
            xs.extend([(k as f64).next_down(), k as f64 - 1e-6, k as f64 + 1e-6]);
        }
        for x in xs {
            assert_eq!(ceil(x), x.ceil(), "ceil({x:e})");
            assert_eq!(floor(x), x.floor(), "floor({x:e})");
        }
        assert!(ceil(f64::NAN).is_nan() && floor(f64::NAN).is_nan());
    }
}
