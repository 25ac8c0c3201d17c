//! Divide & conquer (paper §3): pyramids built from tiles and merged level by level pass
//! the pyramid check, stay close to the untiled build, and do not depend on the threads.
mod common;

use cdp_pyramid::tiled::plan;
use cdp_pyramid::{build, build_tiled, BuildOptions, LevelSpec, Points, Pyramid, Tiling};
use common::{assert_checks, breaklines_of, data, scattered};

fn opts(levels: &str) -> BuildOptions {
    BuildOptions {
        levels: levels.parse::<LevelSpec>().unwrap(),
        ..Default::default()
    }
}

fn tiled(points: &[[f64; 3]], levels: &str, tile_size: usize, threads: usize) -> Pyramid {
    tiled_grid(points, None, levels, Tiling::new(tile_size, threads))
}

/// Every level merged from the tiles (no coarse levels of all the data).
fn merged_only(tile_size: usize, threads: usize) -> Tiling {
    Tiling {
        coarse_vertices_per_tile: 0,
        ..Tiling::new(tile_size, threads)
    }
}

/// A tiled build of a grid (its tiles scanned over their windows of it) or of scattered points.
fn tiled_grid(
    points: &[[f64; 3]],
    grid: Option<cdp_pyramid::GridLayout>,
    levels: &str,
    tiling: Tiling,
) -> Pyramid {
    let opts = BuildOptions {
        grid,
        ..opts(levels)
    };
    build_tiled(points.to_vec(), &opts, tiling, &mut |_| {}).unwrap()
}

/// Per level: the tiled build's vertices over the untiled build's.
fn vertex_ratios(tiled: &Pyramid, whole: &Pyramid) -> Vec<f64> {
    tiled
        .levels
        .iter()
        .zip(&whole.levels)
        .map(|(t, w)| t.vertices as f64 / w.vertices as f64)
        .collect()
}

#[test]
fn the_plan_divides_the_points_into_tiles_of_at_most_n_squared() {
    let pts = scattered(5000, 1);
    let tiles = plan(&pts, 900);
    assert!(tiles.len() >= 6, "{} tiles", tiles.len());
    let mut seen = vec![0u32; pts.len()];
    for t in &tiles {
        assert!(t.points.len() <= 900);
        for p in t.points.iter() {
            seen[p as usize] += 1;
            let q = pts[p as usize];
            assert!(t.rect[0] <= q[0] && q[0] < t.rect[2] && t.rect[1] <= q[1] && q[1] < t.rect[3]);
        }
    }
    assert!(
        seen.iter().all(|&c| c == 1),
        "every point in exactly one tile"
    );
    assert_eq!(
        plan(&pts, 5000).len(),
        1,
        "a size above the data is one tile"
    );
}

#[test]
fn tiled_scattered_points_pass_the_check() {
    let pts = scattered(20_000, 5);
    let levels = "20,10,5,2,1";
    let p = tiled_grid(&pts, None, levels, merged_only(50, 2));
    assert_checks(&p, "scattered, tiles of 2500 points, every level merged");
    let p = tiled(&pts, levels, 50, 2);
    assert_checks(&p, "scattered, tiles of 2500 points");
}

#[test]
fn tiled_jacksboro_passes_the_check_and_threads_do_not_matter() {
    let cloud = cdp_io::read_points(&data("jacksboro.tif"), &Default::default()).unwrap();
    let levels = "5%,2%,1%,0.5%,0.2%,0.1%";
    let whole = build(&cloud.points, &opts(levels), &mut |_| {}).unwrap();
    for (what, tiling) in [
        ("every level merged", merged_only(128, 2)),
        ("the coarse levels of all the data", Tiling::new(128, 2)),
    ] {
        let p = tiled_grid(&cloud.points, None, levels, tiling);
        assert_checks(&p, &format!("jacksboro, tiles of 128², {what}"));
        let one = tiled_grid(
            &cloud.points,
            None,
            levels,
            Tiling {
                threads: 1,
                ..tiling
            },
        );
        assert!(one == p, "{what}: --threads 1 and 2 give the same pyramid");
        let ratios = vertex_ratios(&p, &whole);
        eprintln!("{what}: vertices tiled / untiled: {ratios:?}");
        if tiling.coarse_vertices_per_tile > 0 {
            assert!(ratios.iter().all(|&r| r <= 1.03), "{ratios:?}");
            assert!(
                p.levels
                    .iter()
                    .zip(&whole.levels)
                    .skip(1)
                    .any(|(t, w)| t.vertices != w.vertices),
                "levels were merged"
            );
        }
    }
}

#[test]
fn very_small_tiles_pass_the_check() {
    // Tiles of 9² to 40² points, every level merged: seam regions that reach the hull of the
    // data, tile triangles replaced by their tile but made again by the seam region.
    for (name, size) in [("valley.tif", 9), ("valley.tif", 40), ("jacksboro.tif", 30)] {
        let cloud = cdp_io::read_points(&data(name), &Default::default()).unwrap();
        // The default levels (geometric from 5% to 0.1% of the z range), as `cdp build`'s.
        let levels = &cdp_pyramid::LevelSpec::default().to_string();
        for grid in [None, cloud.grid] {
            let p = tiled_grid(&cloud.points, grid, levels, merged_only(size, 2));
            assert_checks(&p, &format!("{name}, tiles of {size}², grid {grid:?}"));
        }
    }
}

/// The breakline segments of `p` whose ends lie in two tiles of the plan of `tile_points`
/// (the plan is made on the points with the breakline vertices merged in, as the build's),
/// and its generalized edges alive at a merged level whose ends and path are not all in one
/// tile. The coarse levels of all the data are those up to the first with at least
/// `coarse_vertices_per_tile` vertices a tile (as `build_tiled` makes them).
fn across_seams(p: &Pyramid, tiling: Tiling) -> (usize, usize) {
    let tile_points = tiling.tile_points;
    let pts: Vec<[f64; 3]> = p.points.iter().map(|q| [q.x, q.y, q.z]).collect();
    let mut tile_of = vec![0usize; pts.len()];
    for (k, t) in plan(&pts, tile_points).iter().enumerate() {
        for q in t.points.iter() {
            tile_of[q as usize] = k;
        }
    }
    let segments = p
        .segments
        .iter()
        .filter(|s| tile_of[s.a as usize] != tile_of[s.b as usize])
        .count();
    let tiles = plan(&pts, tile_points).len() as u64;
    let merged = match tiling.coarse_vertices_per_tile {
        0 => 0,
        per_tile => p
            .levels
            .iter()
            .position(|l| l.vertices >= per_tile as u64 * tiles)
            .map_or(p.levels.len(), |i| i + 1),
    };
    let generalized = p
        .edges
        .iter()
        .filter(|e| e.kind == cdp_pyramid::EdgeKind::Generalized && e.last_level as usize >= merged)
        .filter(|e| {
            let k = tile_of[e.a as usize];
            tile_of[e.b as usize] != k || e.path.iter().any(|&v| tile_of[v as usize] != k)
        })
        .count();
    (segments, generalized)
}

#[test]
fn tiled_breaklines_join_across_seams_and_pass_the_check() {
    // The check asks every segment of L to be a real constraint wherever both its ends are
    // vertices, the breakline vertices within their line and river tolerances, generalized
    // edges within γ, and each level a CDT of its vertices with its constraints.
    let levels = &cdp_pyramid::LevelSpec::default().to_string();
    // The valley is small: its coarse levels of all the data stop at 64 (16) vertices a
    // tile, so that its finest levels are merged, from tiles of about 150 (25) vertices at
    // level 5: there the seams cost +13% (+29%) of its vertices, see BENCHMARKS.md; the +3%
    // bound holds on jacksboro, with about 2,000 vertices a tile at its first merged level.
    for (name, lines, size, coarse, bound) in [
        (
            "jacksboro.tif",
            "jacksboro-streams.geojson",
            128,
            1024,
            1.03,
        ),
        ("valley.tif", "valley-breaklines.geojson", 64, 64, 1.2),
        ("valley.tif", "valley-breaklines.geojson", 24, 16, 1.4),
    ] {
        let cloud = cdp_io::read_points(&data(name), &Default::default()).unwrap();
        let o = BuildOptions {
            grid: cloud.grid,
            breaklines: breaklines_of(lines),
            ..opts(levels)
        };
        let whole = build(&cloud.points, &o, &mut |_| {}).unwrap();
        let with_coarse = Tiling {
            coarse_vertices_per_tile: coarse,
            ..Tiling::new(size, 2)
        };
        for tiling in [merged_only(size, 2), with_coarse] {
            let what = format!("{name} with {lines}, tiles of {size}², {tiling:?}");
            let p = build_tiled(cloud.points.clone(), &o, tiling, &mut |_| {}).unwrap();
            assert_checks(&p, &what);
            let (across, generalized) = across_seams(&p, tiling);
            assert!(across > 0, "{what}: no segment crosses a seam");
            // Every level merged: the coarse ones too, where most lines are generalized.
            assert!(
                generalized > 0 || tiling.coarse_vertices_per_tile > 0,
                "{what}: no generalized constraint across a seam"
            );
            let one = build_tiled(
                cloud.points.clone(),
                &o,
                Tiling {
                    threads: 1,
                    ..tiling
                },
                &mut |_| {},
            )
            .unwrap();
            assert!(one == p, "{what}: --threads 1 and 2 give the same pyramid");
            let ratios = vertex_ratios(&p, &whole);
            eprintln!(
                "{what}: {across} segments and {generalized} generalized edges across seams, vertices tiled / untiled {ratios:?}"
            );
            if tiling.coarse_vertices_per_tile > 0 {
                assert!(ratios.iter().all(|&r| r <= bound), "{what}: {ratios:?}");
                assert!(
                    ratios.last() != Some(&1.0),
                    "{what}: the finest level was merged"
                );
            }
        }
    }
}

/// A float32 GeoTIFF or an ASCII grid of integers read as its nodes (no list of points)
/// builds the pyramid its list builds.
#[test]
fn a_grid_read_as_its_nodes_builds_the_pyramid_of_its_list() {
    let levels = &LevelSpec::default().to_string();
    for (name, size) in [
        ("valley.tif", 40),
        ("jacksboro.tif", 128),
        ("jacksboro.asc", 128),
    ] {
        let path = data(name);
        let read = Default::default();
        let list = cdp_io::read_points(&path, &read).unwrap();
        let nodes =
            cdp_io::read_points_implicit_with_progress(&path, &read, &mut |_, _| {}).unwrap();
        assert!(matches!(nodes.points, Points::Grid(_)), "{name}: its nodes");
        let opts = BuildOptions {
            grid: list.grid,
            ..opts(levels)
        };
        let tiling = Tiling::new(size, 2);
        let from_list = build_tiled(list.points, &opts, tiling, &mut |_| {}).unwrap();
        let from_nodes = build_tiled(nodes.points, &opts, tiling, &mut |_| {}).unwrap();
        assert!(from_list == from_nodes, "{name}: the same pyramid");
    }
}
