//! A bucket grid of recently inserted vertices: where walks start when the caller gives
//! no hint. Rebuilt each time the mesh doubles, so its upkeep is O(1) amortized and a walk
//! starts a few triangles away from its goal.

use crate::{Cdt, Point, NONE};

#[derive(Clone, Debug, Default)]
pub(crate) struct HintGrid {
    min_x: f64,
    min_y: f64,
    /// Cells per unit length along x and y.
    scale_x: f64,
    scale_y: f64,
    cols: usize,
    rows: usize,
    /// `cells[row * cols + col]`: a mesh vertex in that cell, or `NONE`.
    cells: Vec<u32>,
    /// The mesh size the grid was built for.
    built_for: usize,
    /// Turned off by [`Cdt::set_hint_grid`]: no upkeep, no lookups.
    off: bool,
}

impl HintGrid {
    fn cell(&self, p: Point) -> usize {
        let c = ((p.x - self.min_x) * self.scale_x).clamp(0.0, (self.cols - 1) as f64) as usize;
        let r = ((p.y - self.min_y) * self.scale_y).clamp(0.0, (self.rows - 1) as f64) as usize;
        r * self.cols + c
    }

    pub(crate) fn lookup(&self, p: Point) -> Option<u32> {
        if self.cells.is_empty() {
            return None;
        }
        let v = self.cells[self.cell(p)];
        (v != NONE).then_some(v)
    }
}

impl Cdt {
    /// Keeps (the default) or drops the grid of recent vertices that unhinted walks start
    /// from. A caller that always passes a hint saves its upkeep by turning it off.
    pub fn set_hint_grid(&mut self, on: bool) {
        self.hints.off = !on;
        if !on {
            self.hints.cells = Vec::new();
        }
    }

    /// Records that vertex `v` joined the mesh.
    pub(crate) fn note_vertex(&mut self, v: u32) {
        if self.hints.off {
            return;
        }
        if self.mesh_vertices >= 2 * self.hints.built_for.max(32) {
            self.rebuild_hints();
        } else if !self.hints.cells.is_empty() {
            let i = self.hints.cell(self.pt(v));
            self.hints.cells[i] = v;
        }
    }

    fn rebuild_hints(&mut self) {
        let (mut min_x, mut min_y) = (f64::INFINITY, f64::INFINITY);
        let (mut max_x, mut max_y) = (f64::NEG_INFINITY, f64::NEG_INFINITY);
        let vertices = self.vertex_edge.vertices();
        for &v in &vertices {
            let p = self.pt(v);
            min_x = min_x.min(p.x);
            min_y = min_y.min(p.y);
            max_x = max_x.max(p.x);
            max_y = max_y.max(p.y);
        }
        let n = self.mesh_vertices;
        let (w, h) = (
            (max_x - min_x).max(f64::MIN_POSITIVE),
            (max_y - min_y).max(f64::MIN_POSITIVE),
        );
        let target = (n / 4).max(1) as f64;
        let aspect = (w / h).clamp(1.0 / target, target);
        let cols = ((target * aspect).sqrt().round() as usize).max(1);
        let rows = ((target / cols as f64).round() as usize).max(1);
        let mut grid = HintGrid {
            min_x,
            min_y,
            scale_x: cols as f64 / w,
            scale_y: rows as f64 / h,
            cols,
            rows,
            cells: vec![NONE; cols * rows],
            built_for: n,
            off: false,
        };
        for &v in &vertices {
            let i = grid.cell(self.pt(v));
            grid.cells[i] = v;
        }
        self.hints = grid;
    }
}
