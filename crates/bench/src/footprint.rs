//! `cdp-bench footprint` (issue 13): what a footprint costs and what it saves.
//!
//! On jacksboro with issue 13's no-data regions cut out of it (the north-east quarter, a
//! round lake, a one-cell hole and a diagonal coastline across the south-west corner), in
//! this process and the same run:
//! * `outline` — the valid cells with their outline kept (`cdp build`'s default);
//! * `hull` — the same points over their convex hull (`--footprint hull`);
//! * `filled` — the whole grid, its no-data cells filled with their real heights;
//!
//! per level the no-data area covered (inside the points' convex hull, as a share of the
//! no-data area there: 100% for `hull`, by construction, and what `outline` leaves), the
//! vertices against `filled` (the cost of the outline), and the build times (medians). The
//! same for the LAZ sample with `--max-edge` against its convex hull. Builds only: nothing is
//! written.

use std::collections::HashMap;
use std::time::Instant;

use anyhow::{Context, Result};
use cdp_pyramid::footprint::area::level_areas_against;
use cdp_pyramid::footprint::concave::max_edge_outline;
use cdp_pyramid::footprint::{grid_outline, signed_area};
use cdp_pyramid::geom::convex_hull;
use cdp_pyramid::{build, BuildOptions, GridLayout, LevelSpec, Pyramid, Ring};

use crate::measure::{median, round};
use crate::peers::repo_root;

#[derive(clap::Args)]
pub struct Args {
    /// Runs per timed build; the median is reported.
    #[arg(long, default_value_t = 3)]
    pub runs: usize,
    /// The levels of every build.
    #[arg(long, default_value = "5%,2%,1%,0.5%,0.2%,0.1%")]
    pub levels: String,
    /// Where the pictures of the holed jacksboro's levels 0 and 3 go (SVG; render them to
    /// PNG with a browser). [default: none]
    #[arg(long)]
    pub pictures: Option<std::path::PathBuf>,
    /// The LAZ sample's maximum edge length (feet, as its CRS).
    #[arg(long, default_value_t = 30.0)]
    pub max_edge: f64,
}

/// Whether cell (col, row) of a `cols` × `rows` grid holds data in issue 13's case.
fn valid_cell(c: usize, r: usize, cols: usize, rows: usize) -> bool {
    let (x, y) = (c as f64 / cols as f64, r as f64 / rows as f64);
    let quarter = x >= 0.5 && y < 0.5;
    let lake = (x - 0.3).powi(2) + (y - 0.7).powi(2) < 0.1f64.powi(2);
    let one_cell = c == cols / 4 && r == rows / 4;
    let coast = x + (1.0 - y) < 0.25;
    !(quarter || lake || one_cell || coast)
}

/// A build's median time and the pyramid of its first run.
struct Timed {
    name: &'static str,
    build_s: f64,
    pyramid: Pyramid,
}

fn timed(name: &'static str, runs: usize, f: impl Fn() -> Result<Pyramid>) -> Result<Timed> {
    let mut times = Vec::new();
    let mut first = None;
    for _ in 0..runs.max(1) {
        let t = Instant::now();
        let p = f()?;
        times.push(t.elapsed().as_secs_f64());
        first.get_or_insert(p);
    }
    Ok(Timed {
        name,
        build_s: median(times),
        pyramid: first.expect("a run"),
    })
}

/// The rings `rings` (`[x, y, z]`) as rings of point ids into `points`.
fn ring_ids(rings: &[Vec<[f64; 3]>], points: &[[f64; 3]]) -> Vec<Ring> {
    let key = |p: &[f64; 3]| (p[0].to_bits(), p[1].to_bits());
    let id: HashMap<(u64, u64), u32> = points
        .iter()
        .enumerate()
        .map(|(i, p)| (key(p), i as u32))
        .collect();
    rings
        .iter()
        .enumerate()
        .map(|(k, r)| Ring {
            line_id: k as i64,
            points: r.iter().map(|v| id[&key(v)]).collect(),
        })
        .collect()
}

/// The area of the convex hull of `points`.
fn hull_area(points: &[[f64; 3]]) -> f64 {
    let xy: Vec<cdp_cdt::Point> = points
        .iter()
        .map(|p| cdp_cdt::Point::new(p[0], p[1]))
        .collect();
    let hull: Vec<[f64; 2]> = convex_hull(&xy)
        .iter()
        .map(|&i| [xy[i as usize].x, xy[i as usize].y])
        .collect();
    signed_area(&hull)
}

fn options(
    levels: &str,
    grid: Option<GridLayout>,
    footprint: Vec<Vec<[f64; 3]>>,
) -> Result<BuildOptions> {
    Ok(BuildOptions {
        levels: levels.parse::<LevelSpec>()?,
        grid,
        footprint,
        ..Default::default()
    })
}

/// One comparison: the footprint build, the hull build, the reference; the no-data area
/// inside the hull; the rings as ids.
struct Case {
    title: String,
    builds: Vec<Timed>,
    nodata_area: f64,
    rings: Vec<Ring>,
    note: String,
}

fn table(c: &Case) -> String {
    let mut s = format!("### {}\n\n{}\n\n", c.title, c.note);
    let covered: Vec<Vec<f64>> = c.builds[..2]
        .iter()
        .map(|b| {
            level_areas_against(&b.pyramid, &c.rings)
                .iter()
                .map(|a| a.outside)
                .collect()
        })
        .collect();
    let reference = c.builds.get(2);
    s += &format!(
        "| level | ε | no-data covered, {} | no-data covered, {} | vertices, {} | vertices, {} |{}\n|---|---|---|---|---|---|{}\n",
        c.builds[0].name,
        c.builds[1].name,
        c.builds[0].name,
        c.builds[1].name,
        reference.map_or(String::new(), |r| format!(" vertices, {} | {} / {} |", r.name, c.builds[0].name, r.name)),
        if reference.is_some() { "---|---|" } else { "" },
    );
    let p = &c.builds[0].pyramid;
    for (k, level) in p.levels.iter().enumerate() {
        let share = |i: usize| 100.0 * covered[i][k] / c.nodata_area;
        let v = |b: &Timed| b.pyramid.levels[k].vertices;
        s += &format!(
            "| {k} | {} | {}% | {}% | {} | {} |{}\n",
            round(level.epsilon, 3),
            round(share(0), 2),
            round(share(1), 2),
            v(&c.builds[0]),
            v(&c.builds[1]),
            reference.map_or(String::new(), |r| format!(
                " {} | {} |",
                v(r),
                round(v(&c.builds[0]) as f64 / v(r) as f64, 3)
            )),
        );
    }
    s += "\n| build | median build time (s) | ratio to the first |\n|---|---|---|\n";
    for b in &c.builds {
        s += &format!(
            "| {} | {} | {} |\n",
            b.name,
            round(b.build_s, 3),
            round(b.build_s / c.builds[0].build_s, 3)
        );
    }
    s
}

fn grid_case(a: &Args) -> Result<Case> {
    let tif = repo_root().join("data/jacksboro.tif");
    let cloud = cdp_io::read_points(&tif, &cdp_io::ReadOptions::default())
        .with_context(|| format!("reading {}", tif.display()))?;
    let layout = cloud.grid.context("jacksboro is a grid")?;
    let (cols, rows) = (layout.cols, layout.rows);
    let valid: Vec<bool> = (0..rows * cols)
        .map(|i| valid_cell(i % cols, i / cols, cols, rows))
        .collect();
    let masked: Vec<[f64; 3]> = cloud
        .points
        .iter()
        .zip(&valid)
        .filter_map(|(p, &v)| v.then_some(*p))
        .collect();
    let outline = grid_outline(&layout, &valid, &masked)?;
    let footprint_area: f64 = outline
        .rings
        .iter()
        .map(|r| signed_area(&r.iter().map(|v| [v[0], v[1]]).collect::<Vec<_>>()))
        .sum();
    let nodata_area = hull_area(&outline.points) - footprint_area;
    let rings = ring_ids(&outline.rings, &outline.points);
    let grid = Some(layout);
    let builds = vec![
        timed("outline", a.runs, || {
            let o = options(&a.levels, grid, outline.rings.clone())?;
            Ok(build(&outline.points, &o, &mut |_| {})?)
        })?,
        timed("hull", a.runs, || {
            let o = options(&a.levels, grid, Vec::new())?;
            Ok(build(&outline.points, &o, &mut |_| {})?)
        })?,
        timed("filled", a.runs, || {
            let o = options(&a.levels, grid, Vec::new())?;
            Ok(build(&cloud.points, &o, &mut |_| {})?)
        })?,
    ];
    if let Some(dir) = &a.pictures {
        for k in [0, 3] {
            let svg = crate::breaklines::footprint_picture(
                "jacksboro with no-data regions",
                cloud.crs.as_deref(),
                &builds[0].pyramid,
                k,
            );
            let path = dir.join(format!("jacksboro-holes-level{k}.svg"));
            std::fs::write(&path, svg).with_context(|| format!("writing {}", path.display()))?;
        }
    }
    let nodata = valid.iter().filter(|&&v| !v).count();
    Ok(Case {
        title: "jacksboro with issue 13's no-data regions".into(),
        note: format!(
            "{cols} × {rows} cells, {nodata} no data (the north-east quarter, a round lake, a one-cell hole, a diagonal coast), {} valid cells kept, {} dropped (no area); the outline: {} ring(s), {} vertices. No-data area inside the points' convex hull: {:.4e} square units of the CRS ({}). `filled` is the whole grid with its real heights (and the builder's raster scan, which a grid with no-data cells does without). Levels {}.",
            outline.points.len(),
            outline.dropped,
            outline.rings.len(),
            outline.rings.iter().map(Vec::len).sum::<usize>(),
            nodata_area,
            cloud.crs.as_deref().unwrap_or("no CRS"),
            a.levels
        ),
        builds,
        nodata_area,
        rings,
    })
}

fn laz_case(a: &Args) -> Result<Case> {
    let laz = repo_root().join("data/autzen_trim.laz");
    let ground = cdp_io::ReadOptions {
        classes: Some(vec![2]),
        duplicates: cdp_io::Duplicates::Mean,
    };
    let cloud =
        cdp_io::read_points(&laz, &ground).with_context(|| format!("reading {}", laz.display()))?;
    let points = cloud.points;
    let t = Instant::now();
    let outline = max_edge_outline(&points, a.max_edge)?;
    let outline_s = t.elapsed().as_secs_f64();
    let ring: Vec<[f64; 2]> = outline[0].iter().map(|v| [v[0], v[1]]).collect();
    let nodata_area = hull_area(&points) - signed_area(&ring);
    let rings = ring_ids(&outline, &points);
    let builds = vec![
        timed("max-edge", a.runs, || {
            let o = options(&a.levels, None, outline.clone())?;
            Ok(build(&points, &o, &mut |_| {})?)
        })?,
        timed("hull", a.runs, || {
            let o = options(&a.levels, None, Vec::new())?;
            Ok(build(&points, &o, &mut |_| {})?)
        })?,
    ];
    Ok(Case {
        title: format!("the LAZ sample with --max-edge {}", a.max_edge),
        note: format!(
            "data/autzen_trim.laz, its {} ground points (class 2, `--duplicates mean`; feet); the outline by --max-edge {}: {} vertices, found in {} s; the area between it and the convex hull: {} ft². Levels {}.",
            points.len(),
            a.max_edge,
            ring.len(),
            round(outline_s, 3),
            round(nodata_area, 0),
            a.levels
        ),
        builds,
        nodata_area,
        rings,
    })
}

pub fn run(a: &Args) -> Result<()> {
    let mut out = format!(
        "Command: `cargo run --release -p cdp-bench -- footprint --runs {} --levels {} --max-edge {}`\n\n",
        a.runs, a.levels, a.max_edge
    );
    for case in [grid_case(a)?, laz_case(a)?] {
        out += &table(&case);
        out += "\n";
    }
    print!("{out}");
    Ok(())
}
