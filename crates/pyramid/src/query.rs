//! Queries on an in-memory pyramid: a level in a window, the children of a triangle, the
//! height at a point — by descending the links from level 0 (the paper's tree-like
//! traversal) or by locating directly in the level. Both must agree; the tests say so.

use cdp_cdt::Point;

use crate::geom::{in_closed_triangle, triangle_meets_box, Plane, TriangleGrid};
use crate::model::Pyramid;

/// Indexes over a pyramid for its queries.
pub struct Index<'a> {
    p: &'a Pyramid,
    xy: Vec<Point>,
    /// `children[child_start[t]..child_start[t + 1]]`: the children of triangle t.
    child_start: Vec<u32>,
    children: Vec<u32>,
    /// A grid over each level's triangles.
    levels: Vec<TriangleGrid>,
}

impl<'a> Index<'a> {
    pub fn new(p: &'a Pyramid) -> Self {
        let xy: Vec<Point> = p.points.iter().map(|q| Point::new(q.x, q.y)).collect();
        let n = p.triangles.len();
        let mut child_start = vec![0u32; n + 1];
        for l in &p.links {
            child_start[l.parent as usize + 1] += 1;
        }
        for i in 1..=n {
            child_start[i] += child_start[i - 1];
        }
        let mut fill = child_start.clone();
        let mut children = vec![0u32; p.links.len()];
        for l in &p.links {
            children[fill[l.parent as usize] as usize] = l.child;
            fill[l.parent as usize] += 1;
        }
        let levels = (0..p.levels.len() as u32)
            .map(|k| {
                let ids: Vec<u32> = p.level_triangles(k).collect();
                let tris: Vec<[u32; 3]> = ids.iter().map(|&t| p.triangles[t as usize].v).collect();
                let mut g = TriangleGrid::new(|v| xy[v as usize], &tris);
                g.ids = ids;
                g
            })
            .collect();
        Index {
            p,
            xy,
            child_start,
            children,
            levels,
        }
    }

    fn corners(&self, t: u32) -> [Point; 3] {
        self.p.triangles[t as usize].v.map(|v| self.xy[v as usize])
    }

    /// The triangles of level `k` that meet the closed box `[min_x, min_y, max_x, max_y]`,
    /// sorted by id.
    pub fn window(&self, k: u32, bbox: [f64; 4]) -> Vec<u32> {
        let Some(g) = self.levels.get(k as usize) else {
            return Vec::new();
        };
        let mut out: Vec<u32> = g
            .candidates_in_box(bbox)
            .map(|local| g.ids[local as usize])
            .filter(|&t| triangle_meets_box(self.corners(t), bbox))
            .collect();
        out.sort_unstable();
        out.dedup();
        out
    }

    /// The triangles of the next level that replace triangle `t` (empty if it lives on).
    pub fn children(&self, t: u32) -> &[u32] {
        let (a, b) = (
            self.child_start[t as usize] as usize,
            self.child_start[t as usize + 1] as usize,
        );
        &self.children[a..b]
    }

    /// The triangle of level `k` containing (x, y), located directly in the level.
    pub fn locate(&self, k: u32, x: f64, y: f64) -> Option<u32> {
        let g = self.levels.get(k as usize)?;
        let q = Point::new(x, y);
        g.candidates(q)
            .iter()
            .map(|&local| g.ids[local as usize])
            .filter(|&t| in_closed_triangle(self.corners(t), q))
            .min()
    }

    /// The triangle of level `k` containing (x, y), found by descending the links from the
    /// level-0 triangle that contains it: a triangle that lives through level k is the
    /// answer, else the descent continues into its child containing the point.
    pub fn descend(&self, k: u32, x: f64, y: f64) -> Option<u32> {
        let q = Point::new(x, y);
        let mut t = self.locate(0, x, y)?;
        loop {
            if self.p.triangles[t as usize].last_level >= k {
                return Some(t);
            }
            t = self
                .children(t)
                .iter()
                .copied()
                .filter(|&c| in_closed_triangle(self.corners(c), q))
                .min()?;
        }
    }

    /// The height of level `k` at (x, y), or `None` outside the hull.
    pub fn height(&self, k: u32, x: f64, y: f64, by_descent: bool) -> Option<f64> {
        let t = if by_descent {
            self.descend(k, x, y)?
        } else {
            self.locate(k, x, y)?
        };
        let c = self.p.triangles[t as usize].v.map(|v| {
            let q = self.p.points[v as usize];
            [q.x, q.y, q.z]
        });
        Some(Plane::new(c[0], c[1], c[2]).at(x, y))
    }
}
