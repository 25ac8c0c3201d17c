//! One uniform grid of buckets over a box, for finding items (triangles, segments, edges)
//! near a point or a box without looking at all of them.
//!
//! A [`Layout`] maps a point to its cell (column, row); a [`CellGrid`] holds the ids of
//! items entered in every cell their bounding box meets, cell by cell in id order. The
//! grids of the crate differ only in how they size their cells (the sizing stays with each
//! user); the cell arithmetic, the filling and the lookups are these.

use rayon::prelude::*;

/// How a coordinate becomes a column or a row.
#[derive(Clone, Copy, Debug)]
enum Step {
    /// Multiplied by the number of cells per unit length along x and along y.
    PerUnit { x: f64, y: f64 },
    /// Divided by the side of a square cell.
    Side(f64),
}

/// The cells of a grid: `cols × rows` cells from `(min_x, min_y)`. A point outside is
/// taken to the nearest cell (its column and row are clamped).
///
/// The two ways of sizing round differently (`x * (cols / w)` against `x / side`), so
/// each grid keeps the one it was tuned with: the candidates it returns, and with them the
/// builder's output, stay the same to the bit.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Layout {
    min_x: f64,
    min_y: f64,
    step: Step,
    cols: usize,
    rows: usize,
}

impl Layout {
    /// About `cells` cells over the box `b`, shaped like it (at most `max_side` along a
    /// side); the box's width and height are taken as at least `min_extent`.
    pub(crate) fn by_count(b: [f64; 4], cells: f64, max_side: usize, min_extent: f64) -> Self {
        let (w, h) = ((b[2] - b[0]).max(min_extent), (b[3] - b[1]).max(min_extent));
        let cols = ((cells * w / h).sqrt().ceil() as usize).clamp(1, max_side);
        let rows = ((cells / cols as f64).ceil() as usize).clamp(1, max_side);
        Layout {
            min_x: b[0],
            min_y: b[1],
            step: Step::PerUnit {
                x: cols as f64 / w,
                y: rows as f64 / h,
            },
            cols,
            rows,
        }
    }

    /// `cols × rows` square cells of side `side` from `(min_x, min_y)`.
    pub(crate) fn square(min_x: f64, min_y: f64, side: f64, cols: usize, rows: usize) -> Self {
        Layout {
            min_x,
            min_y,
            step: Step::Side(side),
            cols,
            rows,
        }
    }

    /// The column and row of the cell of `(x, y)`.
    pub(crate) fn cell_of(&self, x: f64, y: f64) -> (usize, usize) {
        let (u, v) = match self.step {
            Step::PerUnit { x: sx, y: sy } => ((x - self.min_x) * sx, (y - self.min_y) * sy),
            Step::Side(side) => ((x - self.min_x) / side, (y - self.min_y) / side),
        };
        let c = u.floor().clamp(0.0, (self.cols - 1) as f64) as usize;
        let r = v.floor().clamp(0.0, (self.rows - 1) as f64) as usize;
        (c, r)
    }

    /// The cells the box `b` meets, as the columns and rows `(c0, r0, c1, r1)`, inclusive.
    fn span(&self, b: [f64; 4]) -> (usize, usize, usize, usize) {
        let (c0, r0) = self.cell_of(b[0], b[1]);
        let (c1, r1) = self.cell_of(b[2], b[3]);
        (c0, r0, c1, r1)
    }

    /// The indices of the cells the box `b` meets, row by row.
    fn cells_of_box(&self, b: [f64; 4]) -> impl Iterator<Item = usize> {
        let (c0, r0, c1, r1) = self.span(b);
        let cols = self.cols;
        (r0..=r1).flat_map(move |r| (c0..=c1).map(move |c| r * cols + c))
    }

    fn len(&self) -> usize {
        self.cols * self.rows
    }
}

/// Item ids `0..n` in buckets: item `i` is in every cell its box `boxes[i]` meets.
pub(crate) struct CellGrid {
    layout: Layout,
    /// Cell `c` holds `items[start[c]..start[c + 1]]`, in increasing id order.
    start: Vec<u32>,
    items: Vec<u32>,
}

impl CellGrid {
    pub(crate) fn new(layout: Layout, boxes: &[[f64; 4]]) -> Self {
        Self::fill(layout, boxes.len(), |i| layout.cells_of_box(boxes[i]))
    }

    /// Points `0..n` in buckets: point `i` in the cell of `point(i)` (the grid
    /// [`CellGrid::new`] makes of their one-point boxes, without the boxes).
    pub(crate) fn of_points(
        layout: Layout,
        n: usize,
        point: impl Fn(usize) -> cdp_cdt::Point,
    ) -> Self {
        Self::fill(layout, n, |i| {
            let q = point(i);
            let (c, r) = layout.cell_of(q.x, q.y);
            std::iter::once(r * layout.cols + c)
        })
    }

    /// Items `0..n` in buckets, item `i` in the cells `cells(i)`.
    fn fill<C: Iterator<Item = usize>>(
        layout: Layout,
        n: usize,
        cells: impl Fn(usize) -> C,
    ) -> Self {
        let mut start = vec![0u32; layout.len() + 1];
        for i in 0..n {
            for cell in cells(i) {
                start[cell + 1] += 1;
            }
        }
        for i in 1..start.len() {
            start[i] += start[i - 1];
        }
        let mut fill = start.clone();
        let mut items = vec![0; *start.last().unwrap() as usize];
        for i in 0..n {
            for cell in cells(i) {
                items[fill[cell] as usize] = i as u32;
                fill[cell] += 1;
            }
        }
        CellGrid {
            layout,
            start,
            items,
        }
    }

    fn bucket(&self, cell: usize) -> &[u32] {
        &self.items[self.start[cell] as usize..self.start[cell + 1] as usize]
    }

    /// The items of the cell of `(x, y)` (none if the grid holds none).
    pub(crate) fn at(&self, x: f64, y: f64) -> &[u32] {
        if self.items.is_empty() {
            return &[];
        }
        let (c, r) = self.layout.cell_of(x, y);
        self.bucket(r * self.layout.cols + c)
    }

    /// The items of every cell the box `b` meets, cell by cell, row by row: an item that
    /// is in several of these cells comes once for each.
    pub(crate) fn in_box(&self, b: [f64; 4]) -> impl Iterator<Item = u32> + '_ {
        let cells = (!self.items.is_empty()).then(|| self.layout.cells_of_box(b));
        cells
            .into_iter()
            .flatten()
            .flat_map(move |cell| self.bucket(cell).iter().copied())
    }

    /// Every cell's items.
    pub(crate) fn buckets(&self) -> impl Iterator<Item = &[u32]> + '_ {
        (0..self.layout.len()).map(move |cell| self.bucket(cell))
    }
}

/// The points of a regular grid and a few others in the cells of a [`Layout`], found as a
/// [`CellGrid::of_points`] of them finds them (the same points in the same order) without a
/// list of them: points `0..cols × rows` are the grid's nodes, row by row, every column of
/// nodes at one x and every row at one y, so the nodes of a cell are a block of columns and
/// rows; the other points are listed by cell.
pub(crate) struct GridCells {
    layout: Layout,
    cols: u32,
    /// Per column of cells: the columns of nodes in it, `lo..hi`; per row of cells: the rows.
    col_range: Vec<(u32, u32)>,
    row_range: Vec<(u32, u32)>,
    /// The other points (from `cols × rows` on): (cell, point), ascending.
    others: Vec<(u32, u32)>,
}

impl GridCells {
    /// The points `0..n` at `point(i)` in the cells of `layout`, the first `cols × rows` the
    /// nodes of a `cols × rows` grid; `None` if they are not one (checked on every node, bit
    /// for bit) or its columns or rows do not fall into the cells in order.
    pub(crate) fn new(
        layout: Layout,
        cols: usize,
        rows: usize,
        n: usize,
        point: impl Fn(usize) -> cdp_cdt::Point + Sync,
    ) -> Option<Self> {
        let nodes = cols.checked_mul(rows).filter(|&m| m > 0 && m <= n)?;
        if n > u32::MAX as usize {
            return None;
        }
        let xs: Vec<f64> = (0..cols).map(|c| point(c).x).collect();
        let ys: Vec<f64> = (0..rows).map(|r| point(r * cols).y).collect();
        // Every node looked at on the rayon pool.
        let regular = (0..nodes).into_par_iter().all(|p| {
            let q = point(p);
            q.x == xs[p % cols] && q.y == ys[p / cols]
        });
        if !regular {
            return None;
        }
        // The nodes of each column (row) of cells, a run of columns (rows) of nodes.
        let ranges = |of: &[f64], cell: &dyn Fn(f64) -> usize, cells: usize| {
            let mut range: Vec<Option<(u32, u32)>> = vec![None; cells];
            for (i, &v) in of.iter().enumerate() {
                let i = i as u32;
                let slot = &mut range[cell(v)];
                match *slot {
                    Some((_, ref mut hi)) if *hi == i => *hi += 1,
                    Some(_) => return None,
                    None => *slot = Some((i, i + 1)),
                }
            }
            Some(range.into_iter().map(|r| r.unwrap_or((0, 0))).collect())
        };
        let col_range = ranges(&xs, &|x| layout.cell_of(x, ys[0]).0, layout.cols)?;
        let row_range = ranges(&ys, &|y| layout.cell_of(xs[0], y).1, layout.rows)?;
        let mut others: Vec<(u32, u32)> = (nodes..n)
            .map(|p| {
                let q = point(p);
                let (c, r) = layout.cell_of(q.x, q.y);
                ((r * layout.cols + c) as u32, p as u32)
            })
            .collect();
        others.sort_unstable();
        Some(GridCells {
            layout,
            cols: cols as u32,
            col_range,
            row_range,
            others,
        })
    }

    /// The points of every cell the box `b` meets, cell by cell, row by row, each cell's in
    /// increasing id order (as [`CellGrid::in_box`] gives them).
    pub(crate) fn in_box(&self, b: [f64; 4]) -> impl Iterator<Item = u32> + '_ {
        let cells = self.layout.cols;
        self.layout.cells_of_box(b).flat_map(move |cell| {
            let ((r0, r1), (c0, c1)) = (self.row_range[cell / cells], self.col_range[cell % cells]);
            let nodes = (r0..r1).flat_map(move |r| (c0..c1).map(move |c| r * self.cols + c));
            let lo = self.others.partition_point(|&(c, _)| (c as usize) < cell);
            let hi = self.others.partition_point(|&(c, _)| (c as usize) <= cell);
            nodes.chain(self.others[lo..hi].iter().map(|&(_, p)| p))
        })
    }
}

/// Points by position: in the lists of a [`CellGrid`], or in the cells of a [`GridCells`].
pub(crate) enum PointCells {
    Listed(CellGrid),
    Grid(GridCells),
}

impl PointCells {
    /// The points `0..n` at `point(i)` in the cells of `layout`; `grid`: the first
    /// `cols × rows` may be the nodes of a grid of that size (then they are not listed).
    pub(crate) fn new(
        layout: Layout,
        n: usize,
        grid: Option<(usize, usize)>,
        point: impl Fn(usize) -> cdp_cdt::Point + Sync,
    ) -> Self {
        let cells = grid.and_then(|(cols, rows)| GridCells::new(layout, cols, rows, n, &point));
        match cells {
            Some(g) => PointCells::Grid(g),
            None => PointCells::Listed(CellGrid::of_points(layout, n, point)),
        }
    }

    /// The points of every cell the box `b` meets, cell by cell, row by row, each cell's in
    /// increasing id order.
    pub(crate) fn in_box(&self, b: [f64; 4]) -> Box<dyn Iterator<Item = u32> + '_> {
        match self {
            PointCells::Listed(g) => Box::new(g.in_box(b)),
            PointCells::Grid(g) => Box::new(g.in_box(b)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::bounds;

    #[test]
    fn items_are_found_in_the_cells_their_boxes_meet() {
        let boxes = [
            [0.0, 0.0, 1.0, 1.0],
            [2.5, 2.5, 9.0, 3.0],
            [9.5, 9.5, 10.0, 10.0],
        ];
        for layout in [
            Layout::by_count(bounds(boxes), 25.0, 64, f64::MIN_POSITIVE),
            Layout::square(0.0, 0.0, 2.0, 5, 5),
        ] {
            let g = CellGrid::new(layout, &boxes);
            assert_eq!(g.at(0.5, 0.5), &[0]);
            assert_eq!(g.at(-7.0, -7.0), &[0]); // clamped to the first cell
            assert_eq!(g.at(5.0, 2.6), &[1]);
            assert_eq!(g.at(99.0, 99.0), &[2]);
            let mut near: Vec<u32> = g.in_box([0.0, 0.0, 3.0, 3.0]).collect();
            near.sort_unstable();
            near.dedup();
            assert_eq!(near, [0, 1]);
            assert_eq!(g.buckets().map(<[u32]>::len).sum::<usize>(), g.items.len());
        }
        let empty = CellGrid::new(
            Layout::by_count(bounds([]), 1.0, 64, f64::MIN_POSITIVE),
            &[],
        );
        assert!(empty.at(0.0, 0.0).is_empty() && empty.in_box([0.0, 0.0, 1.0, 1.0]).count() == 0);
    }

    #[test]
    fn a_grid_of_points_is_the_grid_of_their_one_point_boxes() {
        let pts: Vec<cdp_cdt::Point> = (0..200)
            .map(|i| cdp_cdt::Point::new((i * 37 % 101) as f64 * 0.1, (i * 53 % 97) as f64))
            .collect();
        let boxes: Vec<[f64; 4]> = pts.iter().map(|p| [p.x, p.y, p.x, p.y]).collect();
        let layout = Layout::by_count(bounds(boxes.iter().copied()), 100.0, 64, f64::MIN_POSITIVE);
        let (a, b) = (
            CellGrid::new(layout, &boxes),
            CellGrid::of_points(layout, pts.len(), |i| pts[i]),
        );
        assert_eq!((a.start, a.items), (b.start, b.items));
    }

    #[test]
    fn a_grid_of_nodes_finds_what_the_lists_find() {
        // A north-up grid (rows going south) of 37 × 23 nodes and a few other points.
        let (cols, rows) = (37, 23);
        let mut pts: Vec<cdp_cdt::Point> = (0..cols * rows)
            .map(|p| {
                let (c, r) = ((p % cols) as f64, (p / cols) as f64);
                cdp_cdt::Point::new(100.0 + 2.5 * c, 50.0 - 1.5 * r)
            })
            .collect();
        pts.extend(
            [(101.3, 44.4), (130.0, 20.1), (101.3, 44.5), (188.0, 49.0)]
                .map(|(x, y)| cdp_cdt::Point::new(x, y)),
        );
        let boxes: Vec<[f64; 4]> = pts.iter().map(|p| [p.x, p.y, p.x, p.y]).collect();
        for cells in [1.0, 40.0, (pts.len() / 2) as f64, 5000.0] {
            let layout = Layout::by_count(
                bounds(boxes.iter().copied()),
                cells,
                4096,
                f64::MIN_POSITIVE,
            );
            let listed = CellGrid::of_points(layout, pts.len(), |i| pts[i]);
            let grid = PointCells::new(layout, pts.len(), Some((cols, rows)), |i| pts[i]);
            assert!(matches!(grid, PointCells::Grid(_)));
            for b in [
                [99.0, 10.0, 200.0, 60.0],
                [101.0, 44.0, 102.0, 45.0],
                [120.0, 30.0, 121.0, 30.5],
                [-5.0, -5.0, -4.0, -4.0],
            ] {
                let a: Vec<u32> = listed.in_box(b).collect();
                assert_eq!(a, grid.in_box(b).collect::<Vec<u32>>(), "{cells} {b:?}");
            }
        }
        // Not a grid of that size: the points are listed.
        let layout = Layout::by_count(bounds(boxes.iter().copied()), 40.0, 4096, f64::MIN_POSITIVE);
        let other = PointCells::new(layout, pts.len(), Some((cols + 1, rows)), |i| pts[i]);
        assert!(matches!(other, PointCells::Listed(_)));
    }
}
