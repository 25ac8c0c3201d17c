//! The footprint of a surface: the rings that bound the area with data (outer rings and
//! holes), kept at every level as constraint rings; triangles outside them are not part of a
//! level.
//!
//! # The outline of a grid's valid cells ([`grid_outline`])
//! A grid's surface is the polygon through the centres of its valid cells (those that are not
//! no-data): the union, over every 2 × 2 block of neighbouring cell centres, of
//! * the block's square when its four cells are valid,
//! * the triangle of its three valid cells when exactly three are (the ring then runs along
//!   the block's diagonal, between the two valid cells that are not the corner);
//!
//! a block with two valid cells or fewer adds nothing (two diagonal neighbours alone are not
//! joined, and a line one cell wide has no area). The rings are the boundary of that union,
//! through every cell centre on it (unit steps along rows and columns, and diagonals), with
//! the surface on their left: outer rings counter-clockwise, holes clockwise. Where the
//! surface touches itself at one cell centre (two triangles meeting at a corner only), the
//! rings touch there and do not cross: a ring leaves a vertex by the first outline edge
//! clockwise from the one it came in by, so that each ring goes round one piece.
//!
//! A valid cell that is a corner of no square or triangle (a lone cell, a line or a spur one
//! cell wide) lies in no surface of positive area: it is dropped from the points, and
//! counted ([`GridOutline::dropped`]).
//!
//! # User polygons ([`clip`])
//! `--clip` and `--erase` polygons cut the outline (or the points' convex hull): see
//! [`clip::clip`] for the rule.
//!
//! Scattered points have no outline unless one is asked for: `--max-edge` gives the concave
//! outline of [`concave`].
//!
//! `--replace` polygons (flat water) make the surface flat inside them: see [`flat`].
//!
//! How much a level covers outside its footprint, and leaves uncovered: [`area`].
//!
//! # Complexity
//! O(cells) time; the edge table holds about one row of edges at a time plus the outline.

pub mod area;
pub mod clip;
pub mod concave;
pub mod flat;
pub(crate) mod outline;

use std::collections::HashMap;

use crate::build::GridLayout;

/// The footprint of a grid's points (see the module docs).
#[derive(Clone, Debug, PartialEq)]
pub struct GridOutline {
    /// The rings, as `[x, y, z]` of the points at their vertices, the surface on their left.
    pub rings: Vec<Vec<[f64; 3]>>,
    /// The points that lie in the surface (the input's points less the dropped ones), in
    /// their input order.
    pub points: Vec<[f64; 3]>,
    /// How many valid cells lie in no surface of positive area (dropped from the points).
    pub dropped: usize,
}

/// Why a grid has no outline.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum OutlineError {
    #[error("the valid-cell mask has {mask} cells but the grid {cols} x {rows} has {cells}")]
    MaskSize {
        mask: usize,
        cols: usize,
        rows: usize,
        cells: usize,
    },
    #[error("{valid} valid cells but {points} points: the points are not the grid's valid cells in row order")]
    Points { valid: usize, points: usize },
    #[error(
        "no three valid cells span an area (every valid cell is alone or on a line one cell wide)"
    )]
    NoArea,
}

/// A vertex of the outline: (col, row).
type Node = (u32, u32);

/// The outline of the valid cells of `layout` (`valid[row * cols + col]`), whose points are
/// `points`: one per valid cell, in row order (as the grid readers give them).
///
/// # Errors
/// A mask or point count that does not fit the grid; a grid without a surface of positive
/// area.
pub fn grid_outline(
    layout: &GridLayout,
    valid: &[bool],
    points: &[[f64; 3]],
) -> Result<GridOutline, OutlineError> {
    let (cols, rows) = (layout.cols, layout.rows);
    if valid.len() != cols * rows {
        return Err(OutlineError::MaskSize {
            mask: valid.len(),
            cols,
            rows,
            cells: cols * rows,
        });
    }
    let count = valid.iter().filter(|&&v| v).count();
    if count != points.len() {
        return Err(OutlineError::Points {
            valid: count,
            points: points.len(),
        });
    }
    let at = |c: u32, r: u32| valid[r as usize * cols + c as usize];
    // The boundary of the union of the pieces: directed edges with the surface on their
    // left (in (col, row) coordinates), an edge cancelled by its reverse.
    let mut edges: HashMap<Node, Vec<Node>> = HashMap::new();
    let mut covered = vec![false; valid.len()];
    let mut add = |a: Node, b: Node| {
        if let Some(out) = edges.get_mut(&b) {
            if let Some(i) = out.iter().position(|&x| x == a) {
                out.swap_remove(i);
                if out.is_empty() {
                    edges.remove(&b);
                }
                return;
            }
        }
        edges.entry(a).or_default().push(b);
    };
    for r in 0..rows.saturating_sub(1) as u32 {
        for c in 0..cols.saturating_sub(1) as u32 {
            // The block's corners in positive order in (col, row) coordinates.
            let corners = [(c, r), (c + 1, r), (c + 1, r + 1), (c, r + 1)];
            let ok: Vec<Node> = corners.into_iter().filter(|&(c, r)| at(c, r)).collect();
            if ok.len() < 3 {
                continue;
            }
            for k in 0..ok.len() {
                add(ok[k], ok[(k + 1) % ok.len()]);
                covered[ok[k].1 as usize * cols + ok[k].0 as usize] = true;
            }
        }
    }
    if edges.is_empty() {
        return Err(OutlineError::NoArea);
    }
    let rings_px = chain(edges);
    // Point ids: the rank of a valid cell in row order; the kept points.
    let mut id = vec![u32::MAX; valid.len()];
    let mut kept = Vec::with_capacity(points.len());
    let mut next = 0usize;
    for (cell, &v) in valid.iter().enumerate() {
        if v {
            if covered[cell] {
                id[cell] = kept.len() as u32;
                kept.push(points[next]);
            }
            next += 1;
        }
    }
    // (col, row) -> (x, y) reverses orientation when the geotransform's determinant is
    // negative (north-up grids: dy < 0).
    let g = &layout.geotransform;
    let flip = g[1] * g[5] - g[2] * g[4] < 0.0;
    let rings = rings_px
        .into_iter()
        .map(|ring| {
            let mut ring: Vec<[f64; 3]> = ring
                .into_iter()
                .map(|(c, r)| kept[id[r as usize * cols + c as usize] as usize])
                .collect();
            if flip {
                ring.reverse();
            }
            ring
        })
        .collect();
    Ok(GridOutline {
        rings,
        dropped: points.len() - kept.len(),
        points: kept,
    })
}

/// The signed area of a ring of `[x, y]` (positive counter-clockwise), taken about its first
/// vertex.
pub fn signed_area(r: &[[f64; 2]]) -> f64 {
    (0..r.len())
        .map(|i| {
            let (a, b) = (r[i], r[(i + 1) % r.len()]);
            (a[0] - r[0][0]) * (b[1] - r[0][1]) - (b[0] - r[0][0]) * (a[1] - r[0][1])
        })
        .sum::<f64>()
        / 2.0
}

/// The directed boundary edges linked into rings. At a vertex with more than one way out, a
/// ring takes the first clockwise from the reverse of the edge it came in by (in (col, row)
/// coordinates taken as (x, y)), so that rings touching at a vertex do not cross. Rings in
/// the order of their smallest (row, col) vertex, each starting there.
fn chain(mut edges: HashMap<Node, Vec<Node>>) -> Vec<Vec<Node>> {
    let angle = |from: Node, to: Node| {
        let (dx, dy) = (
            f64::from(to.0) - f64::from(from.0),
            f64::from(to.1) - f64::from(from.1),
        );
        dy.atan2(dx)
    };
    let mut starts: Vec<Node> = edges.keys().copied().collect();
    starts.sort_unstable_by_key(|&(c, r)| (r, c));
    let mut rings = Vec::new();
    for start in starts {
        while edges.contains_key(&start) {
            let mut ring = vec![start];
            let mut prev = start;
            let mut at = take(&mut edges, start, None, angle);
            while at != start {
                ring.push(at);
                let next = take(&mut edges, at, Some(prev), angle);
                prev = at;
                at = next;
            }
            rings.push(ring);
        }
    }
    rings
}

/// Removes and returns the edge out of `at` to follow after coming in from `from`.
fn take(
    edges: &mut HashMap<Node, Vec<Node>>,
    at: Node,
    from: Option<Node>,
    angle: impl Fn(Node, Node) -> f64,
) -> Node {
    let out = edges.get_mut(&at).expect("an outline is closed");
    let i = match from {
        Some(from) if out.len() > 1 => {
            let back = angle(at, from);
            let turn = |to: Node| (back - angle(at, to)).rem_euclid(std::f64::consts::TAU);
            // The smallest clockwise turn from the way back (never the way back itself:
            // an edge and its reverse cancelled).
            (0..out.len())
                .min_by(|&i, &j| turn(out[i]).total_cmp(&turn(out[j])))
                .expect("an edge out")
        }
        _ => 0,
    };
    let to = out.swap_remove(i);
    if out.is_empty() {
        edges.remove(&at);
    }
    to
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A north-up grid of `mask` rows ('#' valid, '.' no data), cells of 1 at x = col,
    /// y = -row (pixel-is-point), each point's z its id.
    fn grid(mask: &[&str]) -> (GridLayout, Vec<bool>, Vec<[f64; 3]>) {
        let layout = GridLayout {
            cols: mask[0].len(),
            rows: mask.len(),
            geotransform: [0.0, 1.0, 0.0, 0.0, 0.0, -1.0],
            pixel_is_point: true,
            origin: [0, 0],
        };
        let mut valid = Vec::new();
        let mut points = Vec::new();
        for (r, line) in mask.iter().enumerate() {
            for (c, ch) in line.chars().enumerate() {
                valid.push(ch == '#');
                if ch == '#' {
                    let [x, y] = layout.cell_point(c, r);
                    points.push([x, y, points.len() as f64]);
                }
            }
        }
        (layout, valid, points)
    }

    fn signed_area(ring: &[[f64; 3]]) -> f64 {
        (0..ring.len())
            .map(|i| {
                let (a, b) = (ring[i], ring[(i + 1) % ring.len()]);
                a[0] * b[1] - b[0] * a[1]
            })
            .sum::<f64>()
            / 2.0
    }

    fn xy(ring: &[[f64; 3]]) -> Vec<(i64, i64)> {
        ring.iter().map(|p| (p[0] as i64, p[1] as i64)).collect()
    }

    #[test]
    fn a_full_grid_is_one_counter_clockwise_ring_through_its_border_cells() {
        let (l, v, p) = grid(&["###", "###", "###"]);
        let o = grid_outline(&l, &v, &p).unwrap();
        assert_eq!(o.rings.len(), 1);
        assert_eq!(o.rings[0].len(), 8);
        assert_eq!(signed_area(&o.rings[0]), 4.0);
        assert_eq!((o.dropped, o.points.len()), (0, 9));
    }

    #[test]
    fn a_one_cell_hole_is_a_clockwise_diamond() {
        let (l, v, p) = grid(&["#####", "#####", "##.##", "#####", "#####"]);
        let o = grid_outline(&l, &v, &p).unwrap();
        assert_eq!(o.rings.len(), 2);
        let areas: Vec<f64> = o.rings.iter().map(|r| signed_area(r)).collect();
        assert_eq!(areas, vec![16.0, -2.0]);
        let mut hole = xy(&o.rings[1]);
        hole.sort();
        assert_eq!(hole, vec![(1, -2), (2, -3), (2, -1), (3, -2)]);
    }

    #[test]
    fn a_hole_touching_the_border_cells_leaves_triangles_touching_at_corners() {
        // In a 3 x 3 grid the hole's diamond runs through the border cells: the surface is
        // four triangles meeting at the middle of each side, four rings.
        let (l, v, p) = grid(&["###", "#.#", "###"]);
        let o = grid_outline(&l, &v, &p).unwrap();
        assert_eq!(o.rings.len(), 4);
        assert!(o
            .rings
            .iter()
            .all(|r| r.len() == 3 && signed_area(r) == 0.5));
    }

    #[test]
    fn a_staircase_runs_along_diagonals() {
        let (l, v, p) = grid(&["#..", "##.", "###"]);
        let o = grid_outline(&l, &v, &p).unwrap();
        assert_eq!(o.rings.len(), 1);
        // The triangle (0,0), (0,-2), (2,-2): half of the 2 x 2 square.
        assert_eq!(signed_area(&o.rings[0]), 2.0);
        assert_eq!(o.rings[0].len(), 6);
    }

    #[test]
    fn lone_cells_and_one_cell_lines_are_dropped() {
        let (l, v, p) = grid(&["##..#", "##...", ".....", "#####"]);
        let o = grid_outline(&l, &v, &p).unwrap();
        assert_eq!(o.rings.len(), 1);
        assert_eq!(signed_area(&o.rings[0]), 1.0);
        assert_eq!(o.dropped, 6);
        assert_eq!(o.points.len(), 4);
    }

    #[test]
    fn triangles_meeting_at_one_centre_give_two_rings_touching_there() {
        // Valid: NW, N, v (the centre), S, SE around the centre cell (1, 1).
        let (l, v, p) = grid(&["##.", ".#.", ".##"]);
        let o = grid_outline(&l, &v, &p).unwrap();
        assert_eq!(o.rings.len(), 2, "{:?}", o.rings);
        for r in &o.rings {
            assert_eq!(r.len(), 3);
            assert_eq!(signed_area(r), 0.5);
            assert!(xy(r).contains(&(1, -1)));
        }
    }

    #[test]
    fn diagonal_neighbours_alone_are_not_joined() {
        let (l, v, p) = grid(&["#.", ".#"]);
        assert_eq!(grid_outline(&l, &v, &p), Err(OutlineError::NoArea));
    }

    #[test]
    fn a_mask_that_does_not_fit_is_refused() {
        let (l, v, p) = grid(&["##", "##"]);
        assert!(matches!(
            grid_outline(&l, &v[..3], &p),
            Err(OutlineError::MaskSize { .. })
        ));
        assert!(matches!(
            grid_outline(&l, &v, &p[..3]),
            Err(OutlineError::Points { .. })
        ));
    }
}
