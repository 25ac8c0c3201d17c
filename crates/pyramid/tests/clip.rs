//! Footprints cut by user polygons (`--clip`, `--erase`) and replace polygons (`--replace`,
//! flat water): the rings, the points kept or flattened, the levels built on them, and the
//! errors.

mod common;

use cdp_pyramid::footprint::clip::{clip, ClipError, Polygon};
use cdp_pyramid::footprint::flat::{flat_rings, FlatRings, Replace};
use cdp_pyramid::footprint::grid_outline;
use cdp_pyramid::{build, BuildOptions, GridLayout, LevelSpec, Pyramid};
use geo::{Contains, Coord, Intersects, LineString};

use common::assert_checks;

const COLS: usize = 40;
const ROWS: usize = 30;

/// A north-up 10 m grid with a round no-data lake; heights a tilted plane plus a hill when
/// `hill`, the plane alone otherwise.
fn grid(hill: bool) -> (GridLayout, Vec<bool>, Vec<[f64; 3]>) {
    let layout = common::layout_10m(COLS, ROWS);
    let mut valid = Vec::new();
    let mut points = Vec::new();
    for r in 0..ROWS {
        for c in 0..COLS {
            let lake = (c as f64 - 12.0).powi(2) + (r as f64 - 10.0).powi(2) < 16.0;
            valid.push(!lake);
            if !lake {
                let [x, y] = layout.cell_point(c, r);
                points.push([x, y, height(x, y, hill)]);
            }
        }
    }
    (layout, valid, points)
}

fn height(x: f64, y: f64, hill: bool) -> f64 {
    let (u, v) = ((x - 500_000.0) / 10.0, (4_000_000.0 - y) / 10.0);
    let bump = if hill {
        25.0 * (u / 6.0).sin() * (v / 5.0).cos()
    } else {
        0.0
    };
    100.0 + 0.5 * u - 0.25 * v + bump
}

/// A polygon in cell units (column, row from the north-west corner's centre) made into x, y.
fn polygon(place: &str, exterior: &[(f64, f64)], holes: &[&[(f64, f64)]]) -> Polygon {
    let xy = |r: &[(f64, f64)]| {
        r.iter()
            .map(|&(c, row)| [500_005.0 + 10.0 * c, 3_999_995.0 - 10.0 * row])
            .collect()
    };
    Polygon {
        place: place.into(),
        exterior: xy(exterior),
        holes: holes.iter().map(|h| xy(h)).collect(),
    }
}

fn geo_polygon(p: &Polygon) -> geo::Polygon<f64> {
    let ring =
        |r: &[[f64; 2]]| LineString::new(r.iter().map(|v| Coord { x: v[0], y: v[1] }).collect());
    geo::Polygon::new(ring(&p.exterior), p.holes.iter().map(|h| ring(h)).collect())
}

/// A tilted square with a square hole, off the cell centres, across the lake and the
/// grid's eastern edge; an erase polygon across its southern side.
fn polygons() -> (Polygon, Polygon) {
    let clip_p = polygon(
        "clip.geojson, feature 0",
        &[(3.3, 2.1), (30.7, 4.4), (44.0, 20.2), (6.1, 26.6)],
        &[&[(20.2, 12.3), (24.6, 12.9), (24.1, 17.7), (19.8, 16.9)]],
    );
    let erase_p = polygon(
        "erase.geojson, feature 0",
        &[(10.4, 21.3), (18.9, 20.8), (19.6, 29.5), (9.7, 29.9)],
        &[],
    );
    (clip_p, erase_p)
}

/// The pyramid, its points, its footprint rings and how many points were dropped.
type Clipped = (Pyramid, Vec<[f64; 3]>, Vec<Vec<[f64; 3]>>, usize);

fn build_clipped(hill: bool) -> Clipped {
    let (layout, valid, points) = grid(hill);
    let outline = grid_outline(&layout, &valid, &points).unwrap();
    let (c, e) = polygons();
    let cut = clip(Some(&outline.rings), outline.points, &[c], &[e]).unwrap();
    let opts = BuildOptions {
        levels: "8,3,1,0.3".parse::<LevelSpec>().unwrap(),
        footprint: cut.rings.clone(),
        ..Default::default()
    };
    let p = build(&cut.points, &opts, &mut |_| {}).unwrap();
    (p, cut.points, cut.rings, cut.dropped)
}

#[test]
fn clip_and_erase_keep_exactly_the_points_inside_and_every_level_covers_the_footprint() {
    let (p, kept, rings, dropped) = build_clipped(true);
    assert_checks(&p, "clipped grid");
    let (c, e) = polygons();
    let (c, e) = (geo_polygon(&c), geo_polygon(&e));
    // The points kept are the valid cells inside the clip polygon and outside the erase
    // polygon (none lies on their boundaries: the polygons are off the cell centres).
    let (_, valid, all) = grid(true);
    let expected: Vec<[f64; 3]> = all
        .iter()
        .copied()
        .filter(|q| {
            let q = Coord { x: q[0], y: q[1] };
            c.contains(&q) && !e.contains(&q)
        })
        .collect();
    assert_eq!(kept, expected);
    assert_eq!(dropped, all.len() - kept.len());
    assert!(valid.iter().any(|v| !v), "the grid has its lake");
    // Every level covers the footprint (its outline contains the footprint's, issue 13);
    // the finest covers its area exactly, and no triangle of it lies outside the clip
    // polygon or inside the erase polygon.
    let area: f64 = rings.iter().map(|r| common::ring_area(r)).sum();
    assert!(area > 0.0);
    let last = p.levels.len() as u32 - 1;
    for k in 0..=last {
        let covered = common::level_area(&p, k);
        assert!(
            covered >= area * (1.0 - 1e-9),
            "level {k}: {covered} of {area}"
        );
        if k < last {
            continue;
        }
        for t in p.level_triangles(k) {
            let v = p.triangles[t as usize].v.map(|v| p.points[v as usize]);
            let centroid = Coord {
                x: (v[0].x + v[1].x + v[2].x) / 3.0,
                y: (v[0].y + v[1].y + v[2].y) / 3.0,
            };
            assert!(
                c.contains(&centroid) && !e.contains(&centroid),
                "level {k}: triangle {t}"
            );
        }
        assert!(
            (covered - area).abs() <= 1e-9 * area,
            "level {k}: {covered} of {area}"
        );
    }
}

#[test]
fn ring_vertices_take_their_heights_from_the_full_data_surface() {
    // On a plane the interpolated height of every ring vertex is the plane's.
    let (p, _, rings, _) = build_clipped(false);
    assert_checks(&p, "clipped plane");
    let mut new = 0;
    for r in &rings {
        for v in r {
            let z = height(v[0], v[1], false);
            assert!((v[2] - z).abs() < 1e-9, "{v:?} against {z}");
            let on_cell = ((v[0] - 500_005.0) / 10.0).fract() == 0.0
                && ((3_999_995.0 - v[1]) / 10.0).fract() == 0.0;
            new += usize::from(!on_cell);
        }
    }
    assert!(
        new > 8,
        "the polygons' corners and crossings are new vertices: {new}"
    );
    assert!(p.levels.iter().all(|l| l.max_error <= l.epsilon));
}

#[test]
fn scattered_points_are_clipped_from_their_hull() {
    let pts = common::scattered(2000, 7);
    let b = pts.iter().fold(
        [
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        ],
        |b, q| {
            [
                b[0].min(q[0]),
                b[1].min(q[1]),
                b[2].max(q[0]),
                b[3].max(q[1]),
            ]
        },
    );
    let (w, h) = (b[2] - b[0], b[3] - b[1]);
    let p = Polygon {
        place: "clip.shp, feature 0".into(),
        exterior: vec![
            [b[0] + 0.2 * w, b[1] - 0.1 * h],
            [b[0] + 1.3 * w, b[1] + 0.5 * h],
            [b[0] + 0.2 * w, b[1] + 1.2 * h],
        ],
        holes: vec![],
    };
    let cut = clip(None, pts.clone(), std::slice::from_ref(&p), &[]).unwrap();
    let g = geo_polygon(&p);
    let inside = pts
        .iter()
        .filter(|q| g.contains(&Coord { x: q[0], y: q[1] }))
        .count();
    assert_eq!(cut.points.len(), inside);
    let opts = BuildOptions {
        levels: "5%,1%".parse::<LevelSpec>().unwrap(),
        footprint: cut.rings,
        ..Default::default()
    };
    let pyr = build(&cut.points, &opts, &mut |_| {}).unwrap();
    assert_checks(&pyr, "clipped scattered points");
}

#[test]
fn bad_polygons_are_refused_naming_them() {
    let (layout, valid, points) = grid(true);
    let outline = grid_outline(&layout, &valid, &points).unwrap();
    let run = |c: &[Polygon], e: &[Polygon]| {
        clip(Some(&outline.rings), outline.points.clone(), c, e).unwrap_err()
    };
    let bowtie = polygon(
        "bow.geojson, feature 2",
        &[(1.0, 1.0), (9.0, 9.0), (9.0, 1.0), (1.0, 9.0)],
        &[],
    );
    let e = run(&[bowtie], &[]);
    assert!(matches!(e, ClipError::Invalid { .. }), "{e}");
    assert!(
        e.to_string().contains("bow.geojson, feature 2")
            && e.to_string().contains("self-intersection"),
        "{e}"
    );
    let far = polygon(
        "far.geojson, feature 0",
        &[(100.0, 100.0), (110.0, 100.0), (110.0, 110.0)],
        &[],
    );
    let e = run(&[far], &[]);
    assert_eq!(
        e,
        ClipError::Misses {
            place: "far.geojson, feature 0".into()
        }
    );
    let all = polygon(
        "all.geojson, feature 0",
        &[(-5.0, -5.0), (50.0, -5.0), (50.0, 40.0), (-5.0, 40.0)],
        &[],
    );
    assert!(matches!(run(&[], &[all]), ClipError::Empty(_)));
}

/// A replace polygon with an island, south-east of the lake, off the cell centres.
fn lake_polygon() -> Polygon {
    polygon(
        "lake.geojson, feature 0",
        &[(25.3, 15.2), (36.4, 16.1), (35.7, 26.3), (24.8, 25.6)],
        &[&[(29.2, 19.1), (29.6, 22.4), (32.3, 22.0), (31.9, 19.3)]],
    )
}

/// The grid with its outline and the replace polygon `lake` at height 80 built.
fn build_flat(lake: &Polygon) -> (Pyramid, Vec<FlatRings>) {
    let (layout, valid, points) = grid(true);
    let outline = grid_outline(&layout, &valid, &points).unwrap();
    let replace = [Replace {
        polygon: lake.clone(),
        height: 80.0,
    }];
    let flat = flat_rings(Some(&outline.rings), &outline.points, &replace).unwrap();
    let opts = BuildOptions {
        levels: "8,3,1,0.3".parse::<LevelSpec>().unwrap(),
        footprint: outline.rings,
        flat: flat.clone(),
        ..Default::default()
    };
    (build(&outline.points, &opts, &mut |_| {}).unwrap(), flat)
}

#[test]
fn a_replace_polygon_is_flat_at_its_height_at_every_level_and_its_island_is_not() {
    let lake = lake_polygon();
    let (p, _) = build_flat(&lake);
    assert_checks(&p, "grid with a replace polygon");
    assert_eq!(p.flat.len(), 1);
    assert_eq!(p.flat[0].rings.len(), 2, "the exterior and the island");
    let g = geo_polygon(&lake);
    let island = geo::Polygon::new(g.interiors()[0].clone(), vec![]);
    let at = |v: u32| Coord {
        x: p.points[v as usize].x,
        y: p.points[v as usize].y,
    };
    // Every data point in the closed polygon (its island excluded) has the height; every
    // other one its own.
    let mut flat = 0;
    for (i, q) in p.points.iter().enumerate() {
        if g.intersects(&at(i as u32)) {
            assert_eq!(q.z, 80.0, "point {i}");
            flat += 1;
        } else {
            assert_eq!(q.z, height(q.x, q.y, true), "point {i}");
        }
    }
    assert!(flat > 50, "{flat} flat points");
    for k in 0..p.levels.len() as u32 {
        let (mut inside, mut on_island) = (0, 0);
        for t in p.level_triangles(k) {
            let v = p.triangles[t as usize].v;
            let c = v.map(at);
            let centroid = Coord {
                x: (c[0].x + c[1].x + c[2].x) / 3.0,
                y: (c[0].y + c[1].y + c[2].y) / 3.0,
            };
            if g.contains(&centroid) {
                inside += 1;
                assert!(
                    v.iter().all(|&v| p.points[v as usize].z == 80.0),
                    "level {k}: triangle {t} inside the replace polygon is not flat"
                );
            } else if island.contains(&centroid) {
                on_island += 1;
            }
        }
        assert!(
            inside >= 4 && on_island >= 2,
            "level {k}: {inside}, {on_island}"
        );
    }
}

#[test]
fn the_check_finds_a_point_off_the_height_and_a_replace_ring_edge_missing() {
    let (p, _) = build_flat(&lake_polygon());
    let mut off = p.clone();
    let v = off.flat[0].rings[0].points[0];
    off.points[v as usize].z = 80.5;
    let found = cdp_pyramid::check(&off);
    assert!(
        found
            .iter()
            .any(|v| v.message.contains("do not have its height 80")),
        "{found:#?}"
    );
    // A ring that is not the level's constraints: the island's ring read backwards is the
    // same edges, so move the exterior's first vertex to the island's.
    let mut moved = p.clone();
    let island = moved.flat[0].rings[1].points[0];
    moved.flat[0].rings[0].points[0] = island;
    let found = cdp_pyramid::check(&moved);
    assert!(
        found
            .iter()
            .any(|v| v.message.contains("of replace area ring")
                && v.message.contains("not a real constraint edge")),
        "{found:#?}"
    );
}

#[test]
fn bad_replace_polygons_are_refused_naming_them() {
    let (layout, valid, points) = grid(true);
    let outline = grid_outline(&layout, &valid, &points).unwrap();
    let run = |ps: &[Polygon]| {
        let r: Vec<Replace> = ps
            .iter()
            .map(|p| Replace {
                polygon: p.clone(),
                height: 80.0,
            })
            .collect();
        flat_rings(Some(&outline.rings), &outline.points, &r).unwrap_err()
    };
    let bowtie = polygon(
        "bow.geojson, feature 2",
        &[(25.0, 15.0), (33.0, 23.0), (33.0, 15.0), (25.0, 23.0)],
        &[],
    );
    let e = run(&[bowtie]);
    assert!(
        matches!(e, ClipError::Invalid { .. }) && e.to_string().contains("bow.geojson, feature 2"),
        "{e}"
    );
    let far = polygon(
        "far.geojson, feature 0",
        &[(100.0, 100.0), (110.0, 100.0), (110.0, 110.0)],
        &[],
    );
    assert_eq!(
        run(&[far]),
        ClipError::ReplaceMisses {
            place: "far.geojson, feature 0".into()
        }
    );
    // Across the no-data lake, and across the grid's edge.
    for (name, ring) in [
        (
            "wet.geojson, feature 0",
            [(9.2, 7.1), (15.3, 7.4), (15.1, 13.2), (9.4, 12.8)],
        ),
        (
            "edge.geojson, feature 0",
            [(35.2, 3.1), (41.3, 3.4), (41.1, 8.2), (35.4, 8.8)],
        ),
    ] {
        let e = run(&[polygon(name, &ring, &[])]);
        assert_eq!(e, ClipError::Beyond { place: name.into() }, "{e}");
        assert!(e.to_string().contains("beyond the surface"), "{e}");
    }
    let a = polygon(
        "a.geojson, feature 0",
        &[(25.2, 15.1), (30.3, 15.4), (30.1, 20.2), (25.4, 20.8)],
        &[],
    );
    let b = polygon(
        "b.geojson, feature 1",
        &[(28.2, 18.1), (33.3, 18.4), (33.1, 23.2), (28.4, 23.8)],
        &[],
    );
    let e = run(&[a, b]);
    assert!(matches!(e, ClipError::Overlap { .. }), "{e}");
    assert!(
        e.to_string().contains("a.geojson, feature 0")
            && e.to_string().contains("b.geojson, feature 1"),
        "{e}"
    );
}
