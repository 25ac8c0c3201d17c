//! The points of a grid's cells as a grid reader collects them, cell by cell in row order:
//! as the grid's nodes ([`GridPoints`]: a height of 4 bytes a node, x and y from the
//! layout) while every height is an `f32` value and the readers' cell points are the
//! layout's bit for bit, as the list `[x, y, z]` otherwise (from the first height that is
//! not, the nodes so far made a list: the same points either way).

use cdp_pyramid::{GridPoints, Points};

use crate::{CellOrigins, GridLayout, Origins};

/// The points of a grid's cells, and which cells gave them (see the module docs).
pub(crate) struct CellPoints<'a> {
    layout: GridLayout,
    /// Per column x and per row y, as the reader places its cells.
    xs: &'a [f64],
    ys: &'a [f64],
    origins: CellOrigins,
    form: Form,
}

enum Form {
    /// The heights of the nodes so far; each node's cell once a cell gave none.
    Nodes {
        z: Vec<f32>,
        cells: Option<Vec<u32>>,
    },
    List(Vec<[f64; 3]>),
}

/// Whether the cells of `layout`, which a reader places at `(xs[col], ys[row])` (pairwise
/// distinct if `distinct_xy`), can be its nodes: distinct, at `GridLayout::cell_point` bit
/// for bit, unrotated, at most `u32::MAX` of them.
pub(crate) fn nodes_allowed(
    layout: &GridLayout,
    (xs, ys): (&[f64], &[f64]),
    distinct_xy: bool,
) -> bool {
    let same = |a: f64, b: f64| a.to_bits() == b.to_bits();
    distinct_xy
            && xs.len() == layout.cols
            && ys.len() == layout.rows
            && layout.cols.saturating_mul(layout.rows) <= u32::MAX as usize
            // Unrotated, so a column's x and a row's y do not depend on the other.
            && layout.geotransform[2] == 0.0
            && layout.geotransform[4] == 0.0
            && xs
                .iter()
                .enumerate()
                .all(|(c, &x)| same(layout.cell_point(c, 0)[0], x))
            && ys
                .iter()
                .enumerate()
                .all(|(r, &y)| same(layout.cell_point(0, r)[1], y))
}

impl<'a> CellPoints<'a> {
    /// For the grid `layout` whose cell (col, row) the reader places at `(xs[col],
    /// ys[row])`, pairwise distinct if `distinct_xy`; as nodes if `nodes` and the grid
    /// allows (distinct cell points, `GridLayout::cell_point`'s, at most `u32::MAX` cells);
    /// `capacity`: the points expected.
    pub(crate) fn new(
        layout: GridLayout,
        (xs, ys): (&'a [f64], &'a [f64]),
        distinct_xy: bool,
        nodes: bool,
        capacity: usize,
    ) -> CellPoints<'a> {
        let nodes = nodes && nodes_allowed(&layout, (xs, ys), distinct_xy);
        CellPoints {
            layout,
            xs,
            ys,
            origins: CellOrigins::new(distinct_xy, capacity),
            form: if nodes {
                Form::Nodes {
                    z: Vec::with_capacity(capacity),
                    cells: None,
                }
            } else {
                Form::List(Vec::with_capacity(capacity))
            },
        }
    }

    /// Cell (`col`, `row`) gave the point `[x, y, z]` (`x`, `y` the reader's, `xs[col]`
    /// and `ys[row]` unless rotated).
    #[inline]
    pub(crate) fn kept(&mut self, col: usize, row: usize, [x, y, z]: [f64; 3]) {
        let cell = row * self.layout.cols + col;
        if let Form::Nodes { z: heights, cells } = &mut self.form {
            let h = z as f32;
            if (h as f64).to_bits() == z.to_bits() {
                heights.push(h);
                if let Some(cells) = cells {
                    cells.push(cell as u32);
                }
                self.origins.kept(cell as u64);
                return;
            }
            self.form = Form::List(self.list());
        }
        if let Form::List(points) = &mut self.form {
            points.push([x, y, z]);
        }
        self.origins.kept(cell as u64);
    }

    /// Cell (`col`, `row`) is no data.
    #[inline]
    pub(crate) fn skipped(&mut self, col: usize, row: usize) {
        if let Form::Nodes { z, cells: None } = &mut self.form {
            // From here on each node names its cell; the nodes so far are cells 0..n.
            self.form = Form::Nodes {
                cells: Some((0..z.len() as u32).collect()),
                z: std::mem::take(z),
            };
        }
        self.origins
            .skipped(row as u64 * self.layout.cols as u64 + col as u64);
    }

    /// The nodes so far as a list of the reader's points.
    fn list(&mut self) -> Vec<[f64; 3]> {
        let Form::Nodes { z, cells } = &mut self.form else {
            return Vec::new();
        };
        let cols = self.layout.cols;
        let mut list = Vec::with_capacity(z.capacity());
        for (i, &h) in z.iter().enumerate() {
            let c = cells.as_ref().map_or(i, |c| c[i] as usize);
            list.push([self.xs[c % cols], self.ys[c / cols], h as f64]);
        }
        *z = Vec::new();
        *cells = None;
        list
    }

    /// The points, every cell reported, and which cells gave them.
    pub(crate) fn finish(self) -> (Points, Origins) {
        let origins = self.origins.finish(self.layout.cols);
        let points = match self.form {
            Form::Nodes { z, cells } => Points::Grid(GridPoints::new(self.layout, cells, z)),
            Form::List(points) => Points::List(points),
        };
        (points, origins)
    }
}
