//! A triangulation over a lattice's nodes held implicitly is the triangulation over the same
//! points listed: the same positions and heights, bit for bit, and the same mesh after the
//! same insertions and constraints (breakline vertices after the nodes).

use std::sync::Arc;

use cdp_cdt::{Cdt, Lattice, Point, VertexId};

/// What a caller placing node (col, row) computes (see [`Lattice`]).
fn node(g: &[f64; 6], origin: [usize; 2], offset: f64, col: usize, row: usize) -> Point {
    let c = (origin[0] + col) as f64 + offset;
    let r = (origin[1] + row) as f64 + offset;
    Point::new(g[0] + c * g[1] + r * g[2], g[3] + c * g[4] + r * g[5])
}

fn triangles(cdt: &Cdt) -> Vec<[u32; 3]> {
    let mut t: Vec<[u32; 3]> = cdt
        .triangles()
        .map(|(_, v)| {
            let v = v.map(|v| v.0);
            let k = (0..3).min_by_key(|&i| v[i]).unwrap();
            [v[k], v[(k + 1) % 3], v[(k + 2) % 3]]
        })
        .collect();
    t.sort_unstable();
    t
}

#[test]
fn a_lattice_store_triangulates_as_its_points_listed() {
    let (cols, rows) = (9usize, 7usize);
    for (g, origin, offset) in [
        ([1000.25, 0.1, 0.0, 2000.75, 0.0, -0.3], [0, 0], 0.5),
        ([-3.0, 2.0, 0.25, 5.0, 0.125, 1.5], [4, 11], 0.0),
    ] {
        let heights: Vec<f32> = (0..cols * rows)
            .map(|i| ((i * 37) % 101) as f32 * 0.37)
            .collect();
        let mut xy: Vec<Point> = (0..cols * rows)
            .map(|i| node(&g, origin, offset, i % cols, i / cols))
            .collect();
        let mut z: Vec<f64> = heights.iter().map(|&h| h as f64).collect();
        // Two points that are no nodes, inside.
        let extra = [
            node(&g, origin, offset + 0.31, 2, 3),
            node(&g, origin, offset + 0.77, 5, 1),
        ];
        xy.extend(extra);
        z.extend([1.5, -2.25]);
        let n = xy.len() as u32;
        let corners = [0, cols - 1, cols * rows - 1, cols * (rows - 1)].map(|i| VertexId(i as u32));
        // Counter-clockwise in the frame: the corners' order depends on the orientation.
        let ccw = cdp_cdt::predicates::orient(xy[0], xy[cols - 1], xy[cols * rows - 1])
            == cdp_cdt::predicates::Orientation::CounterClockwise;
        let hull: Vec<VertexId> = if ccw {
            corners.to_vec()
        } else {
            corners.iter().rev().copied().collect()
        };
        let heights: Arc<[f32]> = Arc::from(heights);
        let lattice = Lattice::new(cols, origin, offset, g, heights.clone());
        let mut implicit =
            Cdt::from_lattice_polygon(lattice, extra.to_vec(), vec![1.5, -2.25], &hull).unwrap();
        // The vertices' half-edges in a map instead of an array: the same mesh throughout.
        let lattice = Lattice::new(cols, origin, offset, g, heights);
        let mut few = Cdt::from_lattice_polygon_few_vertices(
            lattice,
            extra.to_vec(),
            vec![1.5, -2.25],
            &hull,
        )
        .unwrap();
        let mut listed = Cdt::from_convex_polygon(xy.clone(), z.clone(), &hull).unwrap();
        assert_eq!(implicit.num_points(), listed.num_points());
        assert_eq!(implicit.lattice_nodes(), cols * rows);
        for v in (0..n).map(VertexId) {
            assert_eq!(implicit.point(v), listed.point(v), "{v:?}");
            assert_eq!(implicit.height(v).to_bits(), listed.height(v).to_bits());
        }
        // Every point, in a scrambled order, then a constraint between the extra points.
        for k in 0..n {
            let v = VertexId((k * 17) % n);
            let a = implicit.insert_vertex(v, None).unwrap().vertex;
            let b = listed.insert_vertex(v, None).unwrap().vertex;
            assert_eq!(a, b);
            assert_eq!(few.insert_vertex(v, None).unwrap().vertex, a);
            if k == n / 2 {
                for u in (0..n).map(VertexId) {
                    assert_eq!(few.is_in_mesh(u), listed.is_in_mesh(u), "{u:?}");
                    assert_eq!(few.triangle_of_vertex(u), implicit.triangle_of_vertex(u));
                }
                assert!(few.check().is_empty(), "{:?}", few.check());
                assert_eq!(triangles(&few), triangles(&listed));
            }
        }
        few.insert_constraint(VertexId(n - 2), VertexId(n - 1))
            .unwrap();
        implicit
            .insert_constraint(VertexId(n - 2), VertexId(n - 1))
            .unwrap();
        listed
            .insert_constraint(VertexId(n - 2), VertexId(n - 1))
            .unwrap();
        assert!(implicit.check().is_empty(), "{:?}", implicit.check());
        assert_eq!(triangles(&implicit), triangles(&listed));
        assert!(few.check().is_empty(), "{:?}", few.check());
        assert_eq!(triangles(&few), triangles(&listed));
        assert!(!few.is_in_mesh(VertexId(n)));
        assert!(implicit.into_points().is_none());
        assert!(listed.into_points().is_some());
    }
}
