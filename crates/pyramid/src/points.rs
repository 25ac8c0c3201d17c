//! The data points S of a build by id, as a list `[x, y, z]` or, for a grid, implicit: a
//! node's id is its index among the grid's nodes in row order (as the readers number the
//! valid cells), its x, y from [`GridLayout::cell_point`] and its z from a raster of `f32`
//! (4 bytes a node instead of 24). The grid form is taken only where it gives every point
//! back bit for bit: nodes whose heights are all exactly `f32` values (a float32 raster's),
//! the points after the last node (breakline vertices) as a list.
//!
//! A reader that knows its grid's heights are `f32` values can give the grid form directly
//! ([`GridPoints::new`]), without the list ever existing whole; the tiled build takes either.
//! The heights of a grid are held in memory or read on demand ([`NodeHeights`]: a float32
//! GeoTIFF's through a cache bounded by bytes, [`GridPoints::read`]); reads of many
//! consecutive ids go through [`Points::heights`] and [`Points::point3s`], a run at a time.

use std::sync::Arc;

use cdp_cdt::{Cdt, CdtError, HeightReader, Lattice, NodeHeights, Point, VertexId};

use crate::build::GridLayout;
use crate::geom::convex_hull;
use crate::model::Point3;

/// The data points S of a build, by id (see the module docs).
#[derive(Clone, Debug, PartialEq)]
pub enum Points {
    /// Every point as given.
    List(Vec<[f64; 3]>),
    /// The nodes of a grid, then the other points as a list.
    Grid(GridPoints),
}

/// The points of a grid: nodes `0..z.len()`, then `extra`.
#[derive(Clone, Debug, PartialEq)]
pub struct GridPoints {
    layout: GridLayout,
    /// The cell (`row * cols + col`) of every node, when some cells give none (no-data
    /// cells); `None` when node `i` is cell `i`.
    cells: Option<Vec<u32>>,
    /// The nodes' heights (shared with the kernel's [`Lattice`] of a build over them).
    z: NodeHeights,
    /// The points after the nodes.
    extra: Vec<[f64; 3]>,
}

impl Points {
    /// The points `points`, implicit for the nodes of `grid` if they are its first points
    /// (its cells in row order, some maybe missing) with heights that are `f32` values and
    /// at least half the points are nodes; the list otherwise.
    pub(crate) fn new(points: Vec<[f64; 3]>, grid: Option<GridLayout>) -> Points {
        let Some(layout) = grid else {
            return Points::List(points);
        };
        let cells = layout.cols.saturating_mul(layout.rows);
        if cells == 0 || cells > u32::MAX as usize {
            return Points::List(points);
        }
        let exact = |z: f64| (z as f32 as f64).to_bits() == z.to_bits();
        let same = |a: [f64; 2], q: &[f64; 3]| {
            a[0].to_bits() == q[0].to_bits() && a[1].to_bits() == q[1].to_bits()
        };
        // The nodes: the longest run of points at cells in row order, each the next cell
        // at its place (no-data cells skipped), with an f32 height.
        let mut nodes = 0;
        let mut next = 0usize;
        let mut gaps = false;
        let at = |c: usize| layout.cell_point(c % layout.cols, c / layout.cols);
        for q in &points {
            if !exact(q[2]) {
                break;
            }
            let Some(c) = (next..cells).find(|&c| same(at(c), q)) else {
                break;
            };
            gaps |= c != next;
            next = c + 1;
            nodes += 1;
        }
        if nodes == 0 || nodes < points.len() / 2 {
            return Points::List(points);
        }
        let cells = gaps.then(|| {
            let mut cells = Vec::with_capacity(nodes);
            let mut next = 0usize;
            for q in &points[..nodes] {
                while !same(at(next), q) {
                    next += 1;
                }
                cells.push(next as u32);
                next += 1;
            }
            cells
        });
        let z: Arc<[f32]> = points[..nodes].iter().map(|q| q[2] as f32).collect();
        let extra = points[nodes..].to_vec();
        drop(points);
        Points::Grid(GridPoints {
            layout,
            cells,
            z: NodeHeights::Held(z),
            extra,
        })
    }

    /// The number of points.
    pub fn len(&self) -> usize {
        match self {
            Points::List(v) => v.len(),
            Points::Grid(g) => g.z.len() + g.extra.len(),
        }
    }

    /// Whether there are no points.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Point `p`.
    #[inline]
    pub fn get(&self, p: u32) -> [f64; 3] {
        match self {
            Points::List(v) => v[p as usize],
            Points::Grid(g) => g.get(p),
        }
    }

    /// The position of point `p`.
    #[inline]
    pub(crate) fn xy(&self, p: u32) -> Point {
        let [x, y] = match self {
            Points::List(v) => {
                let [x, y, _] = v[p as usize];
                [x, y]
            }
            Points::Grid(g) => g.xy(p),
        };
        Point::new(x, y)
    }

    /// The height of point `p`.
    #[inline]
    pub(crate) fn z(&self, p: u32) -> f64 {
        match self {
            Points::List(v) => v[p as usize][2],
            Points::Grid(g) => match (p as usize).checked_sub(g.z.len()) {
                None => g.z.get(p as usize),
                Some(i) => g.extra[i][2],
            },
        }
    }

    /// The heights of points `first..first + out.len()`: a grid's nodes read as one run.
    pub(crate) fn heights(&self, first: usize, out: &mut [f64]) {
        match self {
            Points::List(v) => {
                let n = out.len();
                for (o, q) in out.iter_mut().zip(&v[first..first + n]) {
                    *o = q[2];
                }
            }
            Points::Grid(g) => {
                let k = g.z.len().saturating_sub(first).min(out.len());
                let (nodes, extra) = out.split_at_mut(k);
                if !nodes.is_empty() {
                    g.z.read(first, nodes);
                }
                for (j, o) in extra.iter_mut().enumerate() {
                    *o = g.extra[first + k + j - g.z.len()][2];
                }
            }
        }
    }

    /// Points `first..first + count` as a pyramid holds them, their heights read as one
    /// run ([`Points::heights`]).
    pub(crate) fn point3s(&self, first: usize, count: usize) -> Vec<Point3> {
        let mut z = vec![0.0; count];
        self.heights(first, &mut z);
        (first as u32..)
            .zip(z)
            .map(|(p, z)| {
                let q = self.xy(p);
                Point3 { x: q.x, y: q.y, z }
            })
            .collect()
    }

    /// The first failed read of heights read on demand, naming the file
    /// ([`HeightReader::failure`]); `None` for points held in memory.
    pub fn read_failure(&self) -> Option<String> {
        match self {
            Points::List(_) => None,
            Points::Grid(g) => g.z.failure(),
        }
    }

    /// The grid whose nodes are all the points, every cell a node in row order, if the
    /// points are one.
    pub(crate) fn whole_grid(&self) -> Option<&GridLayout> {
        match self {
            Points::Grid(g)
                if g.cells.is_none()
                    && g.extra.is_empty()
                    && g.z.len() == g.layout.cols * g.layout.rows =>
            {
                Some(&g.layout)
            }
            _ => None,
        }
    }

    /// The points in id order (their heights read a run at a time).
    pub fn iter(&self) -> impl Iterator<Item = [f64; 3]> + '_ {
        const RUN: usize = 1 << 12;
        let n = self.len();
        (0..n).step_by(RUN).flat_map(move |first| {
            self.point3s(first, RUN.min(n - first))
                .into_iter()
                .map(|q| [q.x, q.y, q.z])
        })
    }

    /// The points as a list (a list's taken over).
    pub fn into_list(self) -> Vec<[f64; 3]> {
        match self {
            Points::List(v) => v,
            g => g.iter().collect(),
        }
    }

    /// The convex hull of the points ([`convex_hull`]: ids, counter-clockwise, no collinear
    /// ones): of a grid's nodes (every cell a node) only the ends of its rows are looked at,
    /// the others lie between two of their row.
    pub(crate) fn hull(&self) -> Vec<u32> {
        let ids: Vec<u32> = match self {
            Points::Grid(g) if g.cells.is_none() => {
                let (n, cols) = (g.z.len(), g.layout.cols);
                let mut ids: Vec<u32> = (0..n)
                    .step_by(cols)
                    .flat_map(|s| [s, (s + cols).min(n) - 1])
                    .map(|i| i as u32)
                    .collect();
                ids.dedup();
                ids.extend(n as u32..self.len() as u32);
                ids
            }
            _ => {
                let xy: Vec<Point> = self.iter().map(|p| Point::new(p[0], p[1])).collect();
                return convex_hull(&xy);
            }
        };
        let xy: Vec<Point> = ids.iter().map(|&p| self.xy(p)).collect();
        convex_hull(&xy)
            .into_iter()
            .map(|i| ids[i as usize])
            .collect()
    }

    /// The kernel's triangulation of the convex polygon `polygon` over the points as its
    /// store (point `p` is vertex `p`): a grid's nodes (every cell a node) held implicitly,
    /// as a [`Lattice`] sharing their heights, the other points listed. `few_vertices`: the
    /// mesh will hold few of the points (a build that stops at a coarse level), and a
    /// lattice's kernel keeps its vertices' half-edges in a map, not 4 B a node
    /// ([`Cdt::from_lattice_polygon_few_vertices`]).
    ///
    /// # Errors
    /// Those of [`Cdt::from_convex_polygon`].
    pub(crate) fn kernel(&self, polygon: &[VertexId], few_vertices: bool) -> Result<Cdt, CdtError> {
        let list = |v: &[[f64; 3]]| -> (Vec<Point>, Vec<f64>) {
            (
                v.iter().map(|p| Point::new(p[0], p[1])).collect(),
                v.iter().map(|p| p[2]).collect(),
            )
        };
        match self {
            Points::Grid(g) if g.cells.is_none() => {
                let l = &g.layout;
                let offset = if l.pixel_is_point { 0.0 } else { 0.5 };
                let lattice =
                    Lattice::with_heights(l.cols, l.origin, offset, l.geotransform, g.z.clone());
                let (xy, z) = list(&g.extra);
                if few_vertices {
                    Cdt::from_lattice_polygon_few_vertices(lattice, xy, z, polygon)
                } else {
                    Cdt::from_lattice_polygon(lattice, xy, z, polygon)
                }
            }
            Points::List(v) => {
                let (xy, z) = list(v);
                Cdt::from_convex_polygon(xy, z, polygon)
            }
            g => {
                let xy = g.iter().map(|p| Point::new(p[0], p[1])).collect();
                let z = g.iter().map(|p| p[2]).collect();
                Cdt::from_convex_polygon(xy, z, polygon)
            }
        }
    }

    /// The points as a pyramid holds them (a list's collected in place).
    pub(crate) fn into_point3s(self) -> Vec<Point3> {
        let point = |[x, y, z]: [f64; 3]| Point3 { x, y, z };
        match self {
            Points::List(v) => v.into_iter().map(point).collect(),
            g => g.iter().map(point).collect(),
        }
    }
}

impl GridPoints {
    /// The nodes of `layout` with heights `z`: node `i` at cell `cells[i]` (`row * cols +
    /// col`, ascending: the cells that are not no data, in row order), or at cell `i` when
    /// `cells` is `None`.
    ///
    /// # Panics
    /// `cells` not as long as `z`, not ascending or not inside the grid; with `cells` `None`,
    /// more nodes than cells; more than `u32::MAX` cells.
    pub fn new(layout: GridLayout, cells: Option<Vec<u32>>, z: Vec<f32>) -> GridPoints {
        let n = layout.cols.saturating_mul(layout.rows);
        assert!(n <= u32::MAX as usize, "a grid of {n} cells");
        match &cells {
            Some(c) => {
                assert_eq!(c.len(), z.len(), "a cell for every node");
                assert!(
                    c.windows(2).all(|w| w[0] < w[1]) && c.last().is_none_or(|&l| (l as usize) < n),
                    "the nodes' cells ascending, inside the grid"
                );
            }
            None => assert!(z.len() <= n, "{} nodes in {n} cells", z.len()),
        }
        GridPoints {
            layout,
            cells,
            z: NodeHeights::Held(Arc::from(z)),
            extra: Vec::new(),
        }
    }

    /// The nodes of `layout`, every cell a node (node `i` at cell `i`), with heights read on
    /// demand from `heights` (as many as the cells).
    ///
    /// # Panics
    /// `heights` not one a cell; more than `u32::MAX` cells.
    pub fn read(layout: GridLayout, heights: Arc<dyn HeightReader>) -> GridPoints {
        let n = layout.cols.saturating_mul(layout.rows);
        assert!(n <= u32::MAX as usize, "a grid of {n} cells");
        assert_eq!(heights.len(), n, "a height for every cell");
        GridPoints {
            layout,
            cells: None,
            z: NodeHeights::Read(heights),
            extra: Vec::new(),
        }
    }

    /// The grid.
    pub fn layout(&self) -> &GridLayout {
        &self.layout
    }

    /// The number of nodes (the points at the grid's cells, before the others).
    pub fn nodes(&self) -> usize {
        self.z.len()
    }

    #[inline]
    fn get(&self, p: u32) -> [f64; 3] {
        let i = p as usize;
        if i < self.z.len() {
            let [x, y] = self.node_xy(i);
            [x, y, self.z.get(i)]
        } else {
            self.extra[i - self.z.len()]
        }
    }

    /// The position of point `p`, its height not read (the heights are a list apart: a
    /// position alone is computed from the id, without a read of memory for a node of a
    /// grid without no-data cells).
    #[inline]
    fn xy(&self, p: u32) -> [f64; 2] {
        let i = p as usize;
        if i < self.z.len() {
            self.node_xy(i)
        } else {
            let [x, y, _] = self.extra[i - self.z.len()];
            [x, y]
        }
    }

    /// The position of node `i`.
    #[inline]
    fn node_xy(&self, i: usize) -> [f64; 2] {
        let c = self.cells.as_ref().map_or(i, |c| c[i] as usize);
        self.layout
            .cell_point(c % self.layout.cols, c / self.layout.cols)
    }
}

impl From<Vec<[f64; 3]>> for Points {
    fn from(points: Vec<[f64; 3]>) -> Points {
        Points::List(points)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn layout(cols: usize, rows: usize, pixel_is_point: bool) -> GridLayout {
        GridLayout {
            cols,
            rows,
            geotransform: [1000.25, 0.1, 0.0, 2000.75, 0.0, -0.3],
            pixel_is_point,
            origin: [0, 0],
        }
    }

    /// The grid's cells in row order without `missing`, f32 heights, then `extra`.
    fn points_of(g: &GridLayout, missing: &[usize], extra: &[[f64; 3]]) -> Vec<[f64; 3]> {
        let mut v = Vec::new();
        for c in 0..g.cols * g.rows {
            if !missing.contains(&c) {
                let [x, y] = g.cell_point(c % g.cols, c / g.cols);
                v.push([x, y, (((c * 37) % 101) as f32 * 0.37f32) as f64]);
            }
        }
        v.extend_from_slice(extra);
        v
    }

    fn same_as_list(p: &Points, list: &[[f64; 3]]) {
        assert_eq!(p.len(), list.len());
        for (i, q) in list.iter().enumerate() {
            let i = i as u32;
            assert_eq!(p.get(i).map(f64::to_bits), q.map(f64::to_bits), "point {i}");
            let xy = p.xy(i);
            assert_eq!(
                (xy.x.to_bits(), xy.y.to_bits()),
                (q[0].to_bits(), q[1].to_bits())
            );
            assert_eq!(p.z(i).to_bits(), q[2].to_bits(), "point {i}");
        }
        assert_eq!(p.iter().collect::<Vec<_>>(), list);
        let point3s: Vec<[f64; 3]> = p
            .clone()
            .into_point3s()
            .iter()
            .map(|q| [q.x, q.y, q.z])
            .collect();
        assert_eq!(point3s, list);
    }

    /// An implicit grid gives every point of the list back bit for bit, by id: with and
    /// without no-data cells (the first, inner and last cells), with extra points (a
    /// breakline vertex at a no-data cell's place among them), pixel-is-point or -area.
    #[test]
    fn an_implicit_grid_gives_the_points_of_the_list() {
        let extra = [
            [1000.31, 2000.1, 3.3],
            [1000.25, 2000.75, 1.0 / 3.0],
            [1000.3, 2000.6, 0.5],
        ];
        for pixel_is_point in [false, true] {
            let g = layout(7, 5, pixel_is_point);
            for missing in [&[][..], &[0][..], &[3, 4, 12, 20][..], &[34][..]] {
                for extra in [&[][..], &extra[..]] {
                    let list = points_of(&g, missing, extra);
                    let p = Points::new(list.clone(), Some(g));
                    let Points::Grid(grid) = &p else {
                        panic!("a grid of f32 heights is implicit ({missing:?})");
                    };
                    assert_eq!(grid.z.len(), 35 - missing.len());
                    assert_eq!(grid.cells.is_some(), !missing.is_empty() && missing != [34]);
                    same_as_list(&p, &list);
                }
            }
        }
    }

    /// Heights that are no f32 values, points that are not the grid's, or no grid: the list.
    #[test]
    fn points_that_are_not_an_exact_grid_stay_a_list() {
        let g = layout(6, 6, false);
        let mut list = points_of(&g, &[], &[]);
        list[0][2] = 0.1;
        let p = Points::new(list.clone(), Some(g));
        assert!(matches!(p, Points::List(_)));
        same_as_list(&p, &list);
        // Rows and columns swapped.
        let mut list = points_of(&g, &[], &[]);
        list.swap(1, 6);
        assert!(matches!(
            Points::new(list.clone(), Some(g)),
            Points::List(_)
        ));
        let list = points_of(&g, &[], &[]);
        assert!(matches!(Points::new(list.clone(), None), Points::List(_)));
        // A grid with the heights of the first half f32 values: nodes, the rest a list.
        let mut list = points_of(&g, &[], &[]);
        list[20][2] = 0.1;
        let p = Points::new(list.clone(), Some(g));
        assert!(matches!(&p, Points::Grid(grid) if grid.z.len() == 20 && grid.extra.len() == 16));
        same_as_list(&p, &list);
    }
}
