//! The writer reads a pyramid through `PyramidSource`: a tiled build's pyramid as the build
//! holds it (`MergedPyramid`: a grid's nodes implicit, the first levels a byte a point)
//! written as it is gives the file its whole `Pyramid` gives, row for row.

use cdp_pyramid::{build_tiled_merged, BuildOptions, GridLayout, PyramidSource, Tiling};
use cdp_store::{write_pyramid, WriteOptions};
use rusqlite::types::Value;
use rusqlite::Connection;
use std::path::Path;

/// A bumpy `cols × rows` grid, pixel-is-area, without the cells `missing`; the heights
/// f32 values (as a float32 raster's) when `f32_heights`.
fn grid(
    cols: usize,
    rows: usize,
    missing: &[usize],
    f32_heights: bool,
) -> (Vec<[f64; 3]>, GridLayout) {
    let g = GridLayout {
        cols,
        rows,
        geotransform: [5000.5, 2.0, 0.0, 9000.25, 0.0, -2.0],
        pixel_is_point: false,
        origin: [0, 0],
    };
    let mut points = Vec::new();
    for c in (0..cols * rows).filter(|c| !missing.contains(c)) {
        let (col, row) = ((c % cols) as f64, (c / cols) as f64);
        let z = (col * 0.21).sin() * 7.0 + (row * 0.13).cos() * 5.0 + 0.003 * col * row;
        let z = if f32_heights { z as f32 as f64 } else { z };
        let [x, y] = g.cell_point(c % cols, c / cols);
        points.push([x, y, z]);
    }
    (points, g)
}

/// Every row of every table of the file at `path` (meta's `created_at` left out), by table.
fn rows(path: &Path) -> Vec<(String, Vec<Vec<Value>>)> {
    let c = Connection::open(path).unwrap();
    let tables: Vec<String> = c
        .prepare("SELECT name FROM sqlite_master WHERE type = 'table' ORDER BY name")
        .unwrap()
        .query_map([], |r| r.get(0))
        .unwrap()
        .map(Result::unwrap)
        .collect();
    tables
        .into_iter()
        .map(|t| {
            let mut st = c
                .prepare(&format!("SELECT * FROM \"{t}\" ORDER BY 1, 2"))
                .unwrap();
            let n = st.column_count();
            let rows: Vec<Vec<Value>> = st
                .query_map([], |r| (0..n).map(|i| r.get::<_, Value>(i)).collect())
                .unwrap()
                .map(Result::unwrap)
                .filter(|r: &Vec<Value>| r[0] != Value::Text("created_at".into()))
                .collect();
            (t, rows)
        })
        .collect()
}

fn write(path: &Path, p: &dyn PyramidSource) {
    write_pyramid(path, p, &WriteOptions::default(), &mut |_, _, _| {}).unwrap();
}

/// The merged pyramid of a tiled build written through the source, then made whole and
/// written again: the same rows. Implicit nodes (with and without no-data cells) and a list
/// (heights that are no f32 values).
#[test]
fn a_merged_pyramid_writes_the_file_of_its_whole_pyramid() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        grid(70, 60, &[], true),
        grid(70, 60, &[0, 71, 500, 4199], true),
        grid(70, 60, &[], false),
    ];
    // Every level merged from the tiles (no coarse levels of all the data).
    let merged_only = Tiling {
        coarse_vertices_per_tile: 0,
        ..Tiling::new(24, 2)
    };
    for (k, (points, g)) in cases.into_iter().enumerate() {
        let opts = BuildOptions {
            levels: "4,1,0.3".parse().unwrap(),
            grid: Some(g),
            meta: cdp_pyramid::Meta {
                build_params: serde_json::json!({}),
                ..Default::default()
            },
            ..Default::default()
        };
        let merged = build_tiled_merged(points, &opts, merged_only, &mut |_| {}).unwrap();
        assert!(
            merged.levels().len() == 3 && merged.triangles().len() > 1000,
            "case {k}: a pyramid of three levels"
        );
        let (a, b) = (
            dir.path().join(format!("source-{k}.cdp")),
            dir.path().join(format!("whole-{k}.cdp")),
        );
        write(&a, &merged);
        let whole = merged.into_pyramid();
        assert!(
            whole.meta.build_params["tiles"].as_u64().unwrap() > 1,
            "case {k}: tiled"
        );
        write(&b, &whole);
        let (ra, rb) = (rows(&a), rows(&b));
        assert!(ra.iter().any(|(t, r)| t == "point_chunks" && !r.is_empty()));
        assert_eq!(ra, rb, "case {k}");
    }
}
