//! The points of a tile of a tiled build by data point id: a window of the build's grid (the
//! plan of a grid's nodes cuts on grid lines, so its tiles are windows and hold no id per
//! point) or a list of ids (scattered points, a grid with breaklines merged in).

/// A tile's data points, ascending ids; tile point `i` is data point [`TilePoints::get`]`(i)`.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum TilePoints {
    /// The nodes of columns `col..col + cols` and rows `row..row + rows` of a grid of
    /// `grid_cols` columns (node `r * grid_cols + c`), in row order.
    Window {
        grid_cols: usize,
        col: usize,
        row: usize,
        cols: usize,
        rows: usize,
    },
    /// The ids, ascending.
    List(Vec<u32>),
}

impl TilePoints {
    /// The number of points.
    pub fn len(&self) -> usize {
        match self {
            TilePoints::Window { cols, rows, .. } => cols * rows,
            TilePoints::List(ids) => ids.len(),
        }
    }

    /// Whether there are no points.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The data point id of tile point `i`.
    #[inline]
    pub fn get(&self, i: usize) -> u32 {
        match self {
            TilePoints::Window {
                grid_cols,
                col,
                row,
                cols,
                ..
            } => ((row + i / cols) * grid_cols + col + i % cols) as u32,
            TilePoints::List(ids) => ids[i],
        }
    }

    /// The tile point that data point `p` is, if it is one.
    pub fn local(&self, p: u32) -> Option<u32> {
        match self {
            TilePoints::Window {
                grid_cols,
                col,
                row,
                cols,
                rows,
            } => {
                let p = p as usize;
                let (c, r) = (p % grid_cols, p / grid_cols);
                let inside = (*col..col + cols).contains(&c) && (*row..row + rows).contains(&r);
                inside.then(|| ((r - row) * cols + c - col) as u32)
            }
            TilePoints::List(ids) => ids.binary_search(&p).ok().map(|i| i as u32),
        }
    }

    /// The data point ids, ascending.
    pub fn iter(&self) -> impl Iterator<Item = u32> + '_ {
        (0..self.len()).map(|i| self.get(i))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A window's ids are those of its cells in row order, each found back by `local`; the
    /// grid's other nodes are not its.
    #[test]
    fn a_window_is_its_cells_in_row_order() {
        let w = TilePoints::Window {
            grid_cols: 7,
            col: 2,
            row: 1,
            cols: 3,
            rows: 2,
        };
        let ids: Vec<u32> = w.iter().collect();
        assert_eq!(ids, [9, 10, 11, 16, 17, 18]);
        assert_eq!(w.len(), 6);
        for (i, &p) in ids.iter().enumerate() {
            assert_eq!(w.local(p), Some(i as u32));
        }
        for p in (0..35).filter(|p| !ids.contains(p)) {
            assert_eq!(w.local(p), None, "{p}");
        }
        let list = TilePoints::List(ids.clone());
        assert_eq!(list.iter().collect::<Vec<_>>(), ids);
        assert_eq!(list.local(17), Some(4));
        assert_eq!(list.local(12), None);
    }
}
