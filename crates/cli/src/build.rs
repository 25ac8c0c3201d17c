//! `cdp build`: read a terrain file, build its pyramid, write the pyramid file.

use crate::format::{self, bytes, int, num, secs};
use anyhow::{bail, Context, Result};
use cdp_io::{Duplicates, ReadOptions};
use cdp_pyramid::{BuildOptions, LevelSpec, Meta, Points, Progress, PyramidSource, Tolerance};
use cdp_store::{write_pyramid_to, Location, WriteOptions, WriteStage};
use clap::{Args, ValueEnum};
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

/// Build a pyramid file from a terrain file.
///
/// Reads the points of INPUT, builds the levels by greedy insertion (each level adds points
/// until every data point is within the level's tolerance of the surface), and writes the
/// pyramid file atomically: on any error no output file is left behind. Then prints a
/// summary table (or, with --json, the same JSON as `cdp info --json`).
#[derive(Args, Debug)]
#[command(after_help = "\
Examples:
  cdp build data/jacksboro.tif
  cdp build data/jacksboro.xyz --levels 5%,1%,0.2% -o jb.cdp --force
  cdp build data/autzen_trim.laz --classes 2 --duplicates mean")]
pub struct BuildArgs {
    /// The terrain file. Format by extension: GeoTIFF (.tif, .tiff), ESRI ASCII grid
    /// (.asc, with an optional .prj beside it), XYZ text (.xyz, .csv, .txt: one `x y z`
    /// per line, whitespace or commas), LAS/LAZ (.las, .laz).
    #[arg(value_name = "INPUT")]
    pub input: PathBuf,

    /// The level tolerances, coarsest first, comma-separated and strictly decreasing:
    /// heights in the data's units (`40,20,10`) or percentages of the data's z range
    /// (`5%,2%,1%`). [default: six levels geometric from 5% to 0.1% of the z range:
    /// 5%, 2.29%, 1.05%, 0.48%, 0.22%, 0.1%]
    #[arg(long, value_name = "EPS,...", allow_hyphen_values = true)]
    pub levels: Option<LevelSpec>,

    /// The pyramid file to write, or a PostgreSQL + PostGIS database's pyramid:
    /// `postgresql://USER@HOST:PORT/DB?pyramid=NAME` (password from PGPASSWORD or
    /// ~/.pgpass as libpq finds it; docs/POSTGIS.md). [default: INPUT's file stem + `.cdp`,
    /// in the current directory]
    #[arg(short, long, value_name = "OUT")]
    pub output: Option<PathBuf>,

    /// Replace OUT if it exists (atomically, once the new file or version is complete).
    /// Without it, an existing OUT is an error, reported before anything is read.
    #[arg(long)]
    pub force: bool,

    /// For a postgresql:// OUT: also write every triangle as a PostGIS POLYGON Z and the
    /// per-level views cdp_NAME.level_K_triangles over them, for QGIS and SQL
    /// (docs/POSTGIS.md). Without it the pyramid has the level views of its constraint
    /// edges only; with it, the write takes several times longer and the pyramid is many
    /// times larger in the database.
    #[arg(long)]
    pub pg_triangle_views: bool,

    /// What to do with points that share x and y but differ in z. Exact duplicates (same
    /// z) are always merged silently.
    #[arg(long, value_enum, default_value_t = DupPolicy::Error, value_name = "POLICY")]
    pub duplicates: DupPolicy,

    /// LAS/LAZ only: keep only the points of these classification codes, comma-separated
    /// (e.g. `2` for ground, `2,9` for ground and water). [default: all points]
    #[arg(long, value_name = "CODE,...", value_delimiter = ',')]
    pub classes: Option<Vec<u8>>,

    /// Show no progress bars and no warnings (progress bars are also hidden when stderr is
    /// not a terminal).
    #[arg(short, long)]
    pub quiet: bool,

    /// Print the summary as JSON, the same as `cdp info --json` on the new file.
    #[arg(long)]
    pub json: bool,

    /// The surface of a grid with no-data cells: `outline` keeps the no-data cells outside
    /// it — every level is bounded by the outline of the valid cells (the polygon through
    /// the centres of the valid cells along it, see docs/FORMAT.md), kept as constraint
    /// rings, and triangles outside are not stored; `hull` triangulates the convex hull of
    /// the valid cells' points, across the no-data cells. A footprint is not tiled yet: the
    /// automatic tiling builds such an input whole, and an explicit --tile-size N is refused.
    #[arg(long, value_enum, default_value_t = FootprintArg::Outline, value_name = "outline|hull")]
    pub footprint: FootprintArg,

    /// Scattered points (LAS/LAZ, XYZ): bound the surface by their concave outline instead
    /// of their convex hull — the Delaunay triangulation less the boundary triangles whose
    /// edge on the boundary is longer than LENGTH (longest first, never pinching the outline
    /// at a point; docs/FORMAT.md). The outline runs through data points, kept as a
    /// constraint ring at every level; no point is dropped. Not for grids (their footprint
    /// is the outline of the valid cells).
    #[arg(long, value_name = "LENGTH")]
    pub max_edge: Option<f64>,

    /// Keep only the surface inside these polygons (GeoJSON or Shapefile Polygon and
    /// MultiPolygon features, with holes): the footprint is the grid's outline (or the
    /// points' convex hull) intersected with them, its boundary kept as constraint rings at
    /// every level, whose new vertices take their heights from the surface of all the data;
    /// the points outside are dropped. Repeatable (their union). See docs/FORMAT.md.
    #[arg(long, value_name = "POLYGONS")]
    pub clip: Vec<PathBuf>,

    /// Cut these polygons out of the surface (holes; GeoJSON or Shapefile polygons, as
    /// --clip). Repeatable.
    #[arg(long, value_name = "POLYGONS")]
    pub erase: Vec<PathBuf>,

    /// Flat water: inside these polygons (GeoJSON or Shapefile, as --clip; holes are
    /// islands) the surface is flat at the polygon's height, taken from its attribute
    /// `elevation`, `height` or `z`, or from its Z coordinates when all are equal (all that
    /// are given must agree). The data points inside or on a polygon take its height (they
    /// are the data points there, for E ≤ ε), and its rings are constraint rings at every
    /// level. Each polygon must lie in the surface (after --clip and --erase) and not overlap
    /// another. Repeatable. See docs/FORMAT.md.
    #[arg(long, value_name = "POLYGONS")]
    pub replace: Vec<PathBuf>,

    /// Breaklines (rivers, ridges, shores) to keep at every level: GeoJSON (LineString,
    /// MultiLineString; Polygon and MultiPolygon rings as closed lines) or ESRI Shapefile,
    /// 2D or 3D. Repeatable. Every breakline vertex becomes a data point; each segment
    /// enters a level as soon as both its ends are vertices of it.
    #[arg(long, value_name = "FILE")]
    pub breaklines: Vec<PathBuf>,

    /// Where breakline heights come from: `given` uses 3D coordinates as they are (2D
    /// vertices are interpolated from the surface); `surface` interpolates every vertex from
    /// the full-resolution surface of the data points.
    #[arg(long, value_enum, default_value_t = BreaklineZArg::Given, value_name = "FROM")]
    pub breakline_z: BreaklineZArg,

    /// Split two crossing breaklines at their crossing (one new vertex, z from the first
    /// line; the z conflict is reported) instead of refusing them.
    #[arg(long)]
    pub split_crossings: bool,

    /// Generalize breaklines at coarse levels (paper §2.2): chains of breakline segments not
    /// yet in a level are represented by edges between vertices already in it.
    #[arg(long, value_enum, default_value_t = OnOff::On, value_name = "on|off")]
    pub generalize: OnOff,

    /// The radius of the neighbourhoods U(·) used by generalization, as a multiple of the
    /// level's typical edge length h (the side of an equilateral triangle of the level's
    /// mean triangle area).
    #[arg(long, default_value_t = cdp_pyramid::generalize::DEFAULT_RADIUS, value_name = "FACTOR")]
    pub radius: f64,

    /// γ: how far (as a multiple of h) the breakline path that a generalized edge stands for
    /// may stray from it (paper §2.2, property 3).
    #[arg(long, default_value_t = cdp_pyramid::generalize::DEFAULT_GAMMA, value_name = "FACTOR")]
    pub gamma: f64,

    /// Every level keeps the breakline vertices within this fraction of its ε, with or
    /// without generalization (0 < F ≤ 1; 1 treats them like every other point), so that the
    /// level has vertices on the lines where its surface would stray from them.
    #[arg(
        long,
        default_value_t = cdp_pyramid::build::DEFAULT_LINE_TOLERANCE,
        value_name = "FRACTION"
    )]
    pub line_tolerance: f64,

    /// The vertices of lines that are rivers at a level (drawn
    /// downstream, with no uphill step of their own above ε/10 there) are kept within this
    /// fraction of its ε, so the surface does not climb along them by more than ε/10.
    /// At or above --line-tolerance there is no river rule.
    #[arg(
        long,
        default_value_t = cdp_pyramid::build::DEFAULT_RIVER_TOLERANCE,
        value_name = "FRACTION"
    )]
    pub river_tolerance: f64,

    /// Divide & conquer (paper §3): build tiles of at most N × N points (N² points of
    /// scattered input) on their own and merge them level by level. A size larger than the
    /// data means one tile, as a whole build. Breakline segments that join two tiles become
    /// constraints in the merge, and generalized constraints are searched across seams too.
    /// `auto` (the default): inputs of 1,048,576 points or more in 16 tiles or so (smaller
    /// tiles only when --memory is tight), smaller inputs and inputs with a footprint or
    /// replace areas whole; `whole`: no tiles.
    /// The summary prints the tiling, `cdp info` shows it.
    #[arg(long, value_name = "N|auto|whole", default_value = "auto")]
    pub tile_size: TileSize,

    /// The memory the build may use, as `1GiB`, `512 MiB`, `2G` or bytes (default: half of
    /// this machine's physical memory). The automatic tiling keeps the running tiles within
    /// it; the summary warns when the build is expected to need more.
    #[arg(long, value_name = "SIZE")]
    pub memory: Option<bytesize::ByteSize>,

    /// Tiles built at once (default: all cores). The pyramid does not depend on it.
    #[arg(long, value_name = "N")]
    pub threads: Option<usize>,

    /// Run one step of a tiled build (with --tile-size and --parts), so that the steps can
    /// run apart, in other processes or on other machines: `plan` writes DIR/plan.json (the
    /// tiles, the steps in order, the arguments that run them: see `python -m cdp_dask`) and
    /// each tile's part of the data (DIR/input-K.part), `coarse` DIR/coarse.part (the coarse
    /// levels), `tile:K` DIR/tile-K.part (after `coarse`, from DIR/input-K.part and
    /// DIR/coarse.part only, not the input; the tiles in any order), `merge` the pyramid file
    /// from them (-o). Every step takes the same input and options, and a --tile-size N; the
    /// file is the one a build without --step writes. A step run again rewrites its part
    /// whole; a part of another plan (other input or options) is refused.
    #[arg(long, value_name = "STEP", requires = "parts")]
    pub step: Option<Step>,

    /// The directory of a tiled build's part files (see --step).
    #[arg(long, value_name = "DIR")]
    pub parts: Option<PathBuf>,
}

/// `--tile-size`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TileSize {
    /// The rule of [`cdp_pyramid::budget`].
    Auto,
    /// No tiles.
    Whole,
    /// Tiles of at most N × N points.
    Given(usize),
}

impl std::str::FromStr for TileSize {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "auto" => Ok(TileSize::Auto),
            "whole" => Ok(TileSize::Whole),
            _ => match s.parse::<usize>() {
                Ok(n) if n >= 2 => Ok(TileSize::Given(n)),
                _ => Err(format!(
                    "expected a size of at least 2, auto or whole, not {s:?}"
                )),
            },
        }
    }
}

/// One step of a tiled build (`--step`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Step {
    Plan,
    Coarse,
    Tile(usize),
    Merge,
}

impl std::str::FromStr for Step {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "plan" => Ok(Step::Plan),
            "coarse" => Ok(Step::Coarse),
            "merge" => Ok(Step::Merge),
            _ => s
                .strip_prefix("tile:")
                .and_then(|k| k.parse().ok())
                .map(Step::Tile)
                .ok_or_else(|| format!("expected plan, coarse, tile:K or merge, not {s:?}")),
        }
    }
}

impl std::fmt::Display for Step {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        match self {
            Step::Plan => write!(f, "plan"),
            Step::Coarse => write!(f, "coarse"),
            Step::Tile(k) => write!(f, "tile:{k}"),
            Step::Merge => write!(f, "merge"),
        }
    }
}

/// Reads the part file `path` that `step` writes (a missing one says to run the step).
fn read_step_part<T: serde::de::DeserializeOwned>(path: &Path, step: Step) -> Result<T> {
    if !path.exists() {
        bail!("{} does not exist: run --step {step} first", path.display());
    }
    Ok(cdp_store::part::read_part(path)?)
}

/// The part file of the coarse levels, and of tile `k`, in the parts directory.
fn coarse_part(dir: &Path) -> PathBuf {
    dir.join("coarse.part")
}

fn tile_part(dir: &Path, k: usize) -> PathBuf {
    dir.join(format!("tile-{k}.part"))
}

/// The part file of tile `k`'s input (written by the plan step).
fn input_part(dir: &Path, k: usize) -> PathBuf {
    dir.join(format!("input-{k}.part"))
}

/// Runs a `step` other than `merge` of the tiled build `build` over the parts directory
/// `dir`, printing what it wrote. `out` and `force` are the merge's pyramid file and
/// `--force`, recorded in the plan.
fn run_step(
    step: Step,
    build: &cdp_pyramid::tiled::TiledBuild,
    dir: &Path,
    (out, force): (&Path, bool),
    progress: &mut dyn FnMut(&Progress),
) -> Result<()> {
    use cdp_store::part::write_part;
    use rayon::prelude::*;
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let tiles = build.tiles().len();
    let written = match step {
        Step::Plan => {
            let mut steps = vec![Step::Coarse.to_string()];
            steps.extend((0..tiles).map(|k| Step::Tile(k).to_string()));
            steps.push(Step::Merge.to_string());
            // The build's own arguments without the step, and where they are relative to:
            // what a driver runs for every step (`python -m cdp_dask`).
            let mut args: Vec<String> = std::env::args().skip(1).collect();
            if let Some(i) = args.iter().position(|a| a == "--step") {
                args.drain(i..(i + 2).min(args.len()));
            }
            args.retain(|a| a != "--step=plan");
            let cwd = std::env::current_dir().context("no current directory")?;
            let plan = serde_json::json!({
                "cdp_args": args,
                "cwd": cwd,
                // The merge's pyramid file (relative to cwd) and whether it may replace one.
                "output": out,
                "force": force,
                "tiles": build.tiles().iter().map(|t| serde_json::json!({
                    // Infinite on the outer sides: null there.
                    "rect": t.rect.map(|v| v.is_finite().then_some(v)),
                    "points": t.points.len(),
                })).collect::<Vec<_>>(),
                "steps": steps,
                "parts": steps.iter().map(|s| match s.parse::<Step>() {
                    Ok(Step::Coarse) => Some(coarse_part(dir)),
                    Ok(Step::Tile(k)) => Some(tile_part(dir, k)),
                    _ => None,
                }).collect::<Vec<_>>(),
            });
            // Each tile's input, so that a tile step reads only its own part of the data.
            (0..tiles)
                .into_par_iter()
                .try_for_each(|k| write_part(&input_part(dir, k), &build.tile_input(k)))?;
            let path = dir.join("plan.json");
            let temp = cdp_store::temp_path(&path);
            std::fs::write(&temp, serde_json::to_string_pretty(&plan)? + "\n")
                .and_then(|()| std::fs::rename(&temp, &path))
                .with_context(|| format!("cannot write {}", path.display()))?;
            path
        }
        Step::Coarse => {
            let coarse = build.coarse(progress)?;
            let path = coarse_part(dir);
            write_part(&path, &build.coarse_part(coarse))?;
            path
        }
        Step::Tile(_) | Step::Merge => unreachable!("run without the input's build"),
    };
    println!("{step}: wrote {}", written.display());
    Ok(())
}

/// What to say of a part of another plan than the step's (other data or options).
fn another_plan(path: &Path) -> String {
    format!(
        "{} is of another plan (other input or options): run the steps again from --step plan",
        path.display()
    )
}

/// The tile step `k` over the parts directory `dir`: tile `k`'s input from the plan step and
/// the coarse levels from the coarse step, and nothing else (not the input file).
fn tile_step(k: usize, dir: &Path) -> Result<()> {
    use cdp_pyramid::tiled::{CoarsePart, TileInput, TilePyramid};
    let input_path = input_part(dir, k);
    if !input_path.exists() {
        let plan: Option<serde_json::Value> = std::fs::read(dir.join("plan.json"))
            .ok()
            .and_then(|b| serde_json::from_slice(&b).ok());
        if let Some(n) = plan.and_then(|p| p["tiles"].as_array().map(Vec::len)) {
            if k >= n {
                bail!(
                    "there is no tile {k}: the plan has {n} tile(s), 0 to {}",
                    n.saturating_sub(1)
                );
            }
        }
    }
    let input: TileInput = read_step_part(&input_path, Step::Plan)?;
    let coarse: CoarsePart = read_step_part(&coarse_part(dir), Step::Coarse)?;
    if coarse.vertices().key() != input.key() {
        bail!(
            "{} and {} are of different plans: run the steps again from --step plan",
            coarse_part(dir).display(),
            input_path.display()
        );
    }
    // No tile is built when the coarse levels are all the levels.
    let tile: Option<TilePyramid> = (!coarse.complete())
        .then(|| input.build(coarse.vertices()))
        .transpose()
        .with_context(|| format!("cannot build tile {k}"))?;
    let path = tile_part(dir, k);
    cdp_store::part::write_part(&path, &tile)?;
    println!("{}: wrote {}", Step::Tile(k), path.display());
    Ok(())
}

/// The parts the merge step reads: the coarse levels and, unless they are all the levels,
/// every tile's pyramid in the plan's order.
struct MergeParts {
    coarse: cdp_pyramid::tiled::CoarsePart,
    tiles: Vec<cdp_pyramid::tiled::TilePyramid>,
}

/// Reads the merge step's parts from `dir` (the tiles of its plan.json), every file read and
/// decoded on the build's threads at once; the first failure in the plan's order.
fn read_merge_parts(dir: &Path) -> Result<MergeParts> {
    use rayon::prelude::*;
    let plan_path = dir.join("plan.json");
    let plan: serde_json::Value = std::fs::read(&plan_path)
        .map_err(anyhow::Error::from)
        .and_then(|b| Ok(serde_json::from_slice(&b)?))
        .with_context(|| format!("cannot read {}: run --step plan first", plan_path.display()))?;
    let n = plan["tiles"]
        .as_array()
        .map(Vec::len)
        .with_context(|| format!("{} lists no tiles", plan_path.display()))?;
    let read_tile = |k: usize| -> Result<cdp_pyramid::tiled::TilePyramid> {
        let path = tile_part(dir, k);
        let tile: Option<cdp_pyramid::tiled::TilePyramid> = read_step_part(&path, Step::Tile(k))?;
        tile.with_context(|| {
            format!(
                "{} holds no tile: run --step tile:{k} again",
                path.display()
            )
        })
    };
    let (coarse, tiles) = rayon::join(
        || read_step_part::<cdp_pyramid::tiled::CoarsePart>(&coarse_part(dir), Step::Coarse),
        || (0..n).into_par_iter().map(read_tile).collect::<Vec<_>>(),
    );
    let coarse = coarse?;
    // No tile is built when the coarse levels are all the levels.
    let tiles = if coarse.complete() {
        Vec::new()
    } else {
        tiles.into_iter().collect::<Result<_>>()?
    };
    Ok(MergeParts { coarse, tiles })
}

/// The merge step: the `parts` read from `dir` merged into the pyramid of `build`.
fn merge_parts(
    build: cdp_pyramid::tiled::TiledBuild,
    parts: MergeParts,
    dir: &Path,
    progress: &mut dyn FnMut(&Progress),
) -> Result<cdp_pyramid::MergedPyramid> {
    let path = coarse_part(dir);
    let coarse = build
        .coarse_from_part(parts.coarse)
        .with_context(|| another_plan(&path))?;
    if !build.complete(&coarse) {
        if parts.tiles.len() != build.tiles().len() {
            bail!(another_plan(&dir.join("plan.json")));
        }
        for (k, tile) in parts.tiles.iter().enumerate() {
            if tile.key() != build.key() {
                bail!(another_plan(&tile_part(dir, k)));
            }
        }
    }
    Ok(build.merged(coarse, parts.tiles, progress)?)
}

/// `--breakline-z` values.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum BreaklineZArg {
    /// 3D vertices keep their z; 2D ones are interpolated from the surface.
    Given,
    /// Every vertex is interpolated from the surface of the data points.
    Surface,
}

/// `--footprint` values.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum FootprintArg {
    /// The outline of a grid's valid cells bounds every level.
    Outline,
    /// The convex hull of the points.
    Hull,
}

/// `on` / `off`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum OnOff {
    On,
    Off,
}

/// `--duplicates` values.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum DupPolicy {
    /// Fail, naming both points and where they are in the file.
    Error,
    /// Keep the first point's z.
    First,
    /// Use the mean z.
    Mean,
    /// Use the lowest z.
    Min,
    /// Use the highest z.
    Max,
}

impl From<DupPolicy> for Duplicates {
    fn from(d: DupPolicy) -> Self {
        match d {
            DupPolicy::Error => Duplicates::Error,
            DupPolicy::First => Duplicates::First,
            DupPolicy::Mean => Duplicates::Mean,
            DupPolicy::Min => Duplicates::Min,
            DupPolicy::Max => Duplicates::Max,
        }
    }
}

/// Fails before any work if the destination exists and `force` is not set; for a
/// PostgreSQL database, also if it cannot be reached or the URL names no pyramid.
fn check_destination(at: &Location, force: bool) -> Result<()> {
    let exists = match at {
        Location::File(path) => std::fs::symlink_metadata(path).is_ok(),
        Location::Pg(pg) => {
            let name = pg.required_pyramid()?;
            let live = cdp_store::pg::list_pyramids(pg)?;
            live.iter().any(|(n, _)| n == name)
        }
    };
    if exists && !force {
        bail!("{at} already exists (use --force to overwrite it, or -o to write elsewhere)");
    }
    Ok(())
}

/// The default output: INPUT's stem + `.cdp` in the current directory.
fn default_output(input: &Path) -> Result<PathBuf> {
    let stem = input
        .file_stem()
        .filter(|s| !s.is_empty())
        .with_context(|| {
            format!(
                "cannot name the output after {}: give -o OUT",
                input.display()
            )
        })?;
    let mut name = stem.to_os_string();
    name.push(".cdp");
    Ok(PathBuf::from(name))
}

/// Tolerances of one kind can be checked before reading: their order does not depend on
/// the z range.
fn check_levels_early(spec: &LevelSpec) -> Result<()> {
    let all_abs = spec.0.iter().all(|t| matches!(t, Tolerance::Absolute(_)));
    let all_pct = spec.0.iter().all(|t| matches!(t, Tolerance::Percent(_)));
    if all_abs || all_pct {
        spec.resolve(100.0).context("invalid --levels")?;
    }
    Ok(())
}

fn bar_style(template: &str) -> ProgressStyle {
    ProgressStyle::with_template(template)
        .expect("a valid template")
        .progress_chars("=> ")
}

pub fn run(a: BuildArgs) -> Result<ExitCode> {
    let start = Instant::now();
    let out = match &a.output {
        Some(o) => o.clone(),
        None => default_output(&a.input)?,
    };
    // Only a build, or the merge step of one, writes the pyramid file.
    let writes = matches!(a.step, None | Some(Step::Merge));
    let at = format::location(&out)?;
    if a.pg_triangle_views && matches!(at, Location::File(_)) {
        bail!(
            "{}: --pg-triangle-views is for a postgresql:// output (a file has no views)",
            out.display()
        );
    }
    if writes {
        check_destination(&at, a.force)?;
    }
    let spec = a.levels.clone().unwrap_or_default();
    check_levels_early(&spec)?;
    if !(a.radius.is_finite() && a.radius >= 0.0 && a.gamma.is_finite() && a.gamma >= 0.0) {
        bail!("--radius and --gamma must be finite and not negative");
    }
    for (flag, f) in [
        ("--line-tolerance", a.line_tolerance),
        ("--river-tolerance", a.river_tolerance),
    ] {
        if !(f > 0.0 && f <= 1.0) {
            bail!("{flag} must be in (0, 1] (a fraction of each level's ε), not {f}");
        }
    }
    if a.threads == Some(0) {
        bail!("--threads must be at least 1");
    }
    if a.step.is_some() && !matches!(a.tile_size, TileSize::Given(_)) {
        bail!("--step needs --tile-size N, the same in every step of the build");
    }
    let threads = a.threads.unwrap_or_else(|| {
        std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get)
    });
    // Every parallel part of the build and the write runs on these threads.
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build_global()
        .context("setting up the build's threads")?;
    let mp = format::progress(a.quiet);
    // A tile step reads its parts only.
    if let (Some(Step::Tile(k)), Some(dir)) = (a.step, &a.parts) {
        tile_step(k, dir)?;
        return Ok(ExitCode::SUCCESS);
    }

    // CDP_PROFILE: the phases on stderr, as the builder prints its own.
    let profile = std::env::var_os("CDP_PROFILE").is_some();
    // The merge step's parts, read on the build's threads while this one reads the input
    // (on one thread: after it, so that one thread is one core).
    let merge_parts_read = match (a.step, &a.parts) {
        (Some(Step::Merge), Some(dir)) if threads > 1 => {
            let dir = dir.clone();
            Some(std::thread::spawn(move || {
                let t = Instant::now();
                let parts = read_merge_parts(&dir);
                if profile {
                    eprintln!("merge: parts read {:?}", t.elapsed());
                }
                parts
            }))
        }
        _ => None,
    };

    // Read.
    let t0 = Instant::now();
    let ropts = ReadOptions {
        classes: a.classes.clone(),
        duplicates: a.duplicates.into(),
    };
    let read_bar = mp.add(ProgressBar::new(0));
    read_bar.set_style(bar_style(
        "{prefix:>9} [{bar:30}] {percent:>3}% {msg} ({elapsed})",
    ));
    read_bar.set_prefix("reading");
    read_bar.set_message(a.input.display().to_string());
    let mut bar = |done, total| {
        read_bar.set_length(total);
        read_bar.set_position(done);
    };
    // A tiled build takes a grid's nodes without the list of points (a build the automatic
    // tiling makes whole takes the list from them); a float32 GeoTIFF's without their
    // heights, read from the file when needed if holding them would take more than their
    // share of the budget (`cdp_pyramid::budget::held_heights_limit`).
    let mut heights = None;
    let cloud = match a.tile_size {
        TileSize::Whole => {
            cdp_io::read_points_with_progress(&a.input, &ropts, &mut bar).map(Into::into)
        }
        TileSize::Auto | TileSize::Given(_) => {
            match cdp_io::read_grid_heights(
                &a.input,
                cdp_pyramid::budget::HEIGHT_CACHE_BYTES,
                cdp_pyramid::budget::held_heights_limit(crate::tiling::budget_bytes(
                    a.memory.map(|m| m.as_u64()),
                )),
                &mut bar,
            ) {
                Ok(Some((cloud, reader))) => {
                    heights = Some(reader);
                    Ok(cloud)
                }
                Ok(None) => cdp_io::read_points_implicit_with_progress(&a.input, &ropts, &mut bar),
                Err(e) => Err(e),
            }
        }
    };
    read_bar.finish_and_clear();
    let mut cloud = cloud?;
    let t_read = t0.elapsed();
    if profile {
        eprintln!("read {t_read:?}");
    }
    if !a.quiet {
        let _ = mp.println(format!(
            "read {} points from {} ({}) in {}",
            int(cloud.points.len() as u64),
            a.input.display(),
            cloud.format,
            secs(t_read)
        ));
        if cloud.merged_conflicts > 0 {
            // A warning goes to stderr even when the progress display is hidden.
            let w = format!(
                "warning: merged {} points with the same x, y but another z (--duplicates {})",
                int(cloud.merged_conflicts as u64),
                ropts.duplicates
            );
            if mp.is_hidden() {
                eprintln!("{w}");
            } else {
                let _ = mp.println(w);
            }
        }
    }

    // The footprint: the outline of a grid's valid cells, cut by the user's polygons.
    let input = crate::footprint::FootprintInput {
        input: &a.input,
        outline: a.footprint == FootprintArg::Outline,
        max_edge: a.max_edge,
        clip: &a.clip,
        erase: &a.erase,
        replace: &a.replace,
    };
    let footprint = if input.needs_points(&cloud) {
        let mut list = cloud.into_list();
        let footprint = crate::footprint::footprint(&input, &mut list, &mut |line| {
            if !a.quiet {
                let _ = mp.println(line);
            }
        })?;
        cloud = list.into();
        footprint
    } else {
        crate::footprint::Surface::hull()
    };

    // Breaklines.
    let mut lines = Vec::new();
    for path in &a.breaklines {
        let set = cdp_io::read_breaklines(path)?;
        if !a.quiet {
            let _ = mp.println(format!(
                "read {} breakline(s) from {}",
                int(set.lines.len() as u64),
                path.display()
            ));
        }
        lines.extend(set.into_lines());
    }

    // The tiling, from the input's size and the memory budget.
    let tiling = crate::tiling::TilingChoice::choose(
        a.tile_size,
        a.memory.map(|m| m.as_u64()),
        cdp_pyramid::budget::Input {
            points: cloud.points.len(),
            grid: cloud.grid.is_some(),
            footprint: !footprint.rings.is_empty() || !footprint.flat.is_empty(),
        },
        threads,
    );
    if let Some(w) = tiling.warning() {
        if mp.is_hidden() {
            eprintln!("{w}");
        } else {
            let _ = mp.println(w);
        }
    }

    // Build.
    let t1 = Instant::now();
    let mut sources = vec![a.input.display().to_string()];
    sources.extend(
        a.breaklines
            .iter()
            .chain(&a.clip)
            .chain(&a.erase)
            .chain(&a.replace)
            .map(|p| p.display().to_string()),
    );
    let names = |files: &[PathBuf]| -> Vec<String> {
        files.iter().map(|p| p.display().to_string()).collect()
    };
    let build_params = serde_json::json!({
        "levels": spec.to_string(),
        "duplicates": ropts.duplicates.name(),
        "classes": a.classes,
        "input_format": cloud.format.name(),
        "breaklines": a.breaklines.iter().map(|p| p.display().to_string()).collect::<Vec<_>>(),
        "breakline_z": format!("{:?}", a.breakline_z).to_lowercase(),
        "split_crossings": a.split_crossings,
        "generalize": a.generalize == OnOff::On,
        "radius": a.radius,
        "gamma": a.gamma,
        "line_tolerance": a.line_tolerance,
        "river_tolerance": a.river_tolerance,
        "tile_size": tiling.tile_size,
        "tiling": tiling.rule(),
        "memory": tiling.memory,
        "footprint": format!("{:?}", a.footprint).to_lowercase(),
        "max_edge": a.max_edge,
        "clip": names(&a.clip),
        "erase": names(&a.erase),
        "replace": names(&a.replace),
        "generator": format!("cdp {}", env!("CARGO_PKG_VERSION")),
    });
    let opts = BuildOptions {
        levels: spec,
        meta: Meta {
            crs: cloud.crs.clone(),
            sources,
            build_params,
        },
        breaklines: lines,
        breakline_options: cdp_pyramid::breaklines::BreaklineOptions {
            z: match a.breakline_z {
                BreaklineZArg::Given => cdp_pyramid::breaklines::BreaklineZ::AsGiven,
                BreaklineZArg::Surface => cdp_pyramid::breaklines::BreaklineZ::Surface,
            },
            split_crossings: a.split_crossings,
        },
        generalize: cdp_pyramid::generalize::GeneralizeOptions {
            enabled: a.generalize == OnOff::On,
            radius: a.radius,
            gamma: a.gamma,
        },
        line_tolerance: a.line_tolerance,
        river_tolerance: a.river_tolerance,
        grid: cloud.grid,
        footprint: footprint.rings,
        flat: footprint.flat,
    };
    let points = std::mem::replace(&mut cloud.points, Points::List(Vec::new()));
    // A tiled build's pyramid as the build holds it (a grid's points implicit), written so.
    let pyramid = {
        let mut bars = LevelBars::new(&mp);
        let r: Result<Box<dyn PyramidSource>> = match (tiling.tile_size, a.step, &a.parts) {
            (Some(n), Some(step), Some(dir)) => {
                let tiling = cdp_pyramid::Tiling::new(n, threads);
                let t = Instant::now();
                let build = cdp_pyramid::tiled::TiledBuild::new(points, &opts, tiling, &mut |p| {
                    bars.report(p)
                })?;
                if profile {
                    eprintln!("tiled: prepare and plan {:?}", t.elapsed());
                }
                if step != Step::Merge {
                    run_step(step, &build, dir, (&out, a.force), &mut |p| bars.report(p))?;
                    bars.finish();
                    return Ok(ExitCode::SUCCESS);
                }
                let t = Instant::now();
                let parts = match merge_parts_read {
                    Some(reading) => reading
                        .join()
                        .map_err(|_| anyhow::anyhow!("the thread reading the parts failed"))??,
                    None => read_merge_parts(dir)?,
                };
                if profile {
                    eprintln!("merge: waited for the parts {:?}", t.elapsed());
                }
                merge_parts(build, parts, dir, &mut |p| bars.report(p))
                    .map(|p| Box::new(p) as Box<dyn PyramidSource>)
            }
            (None, _, _) => Ok(Box::new(cdp_pyramid::build_owned(
                points.into_list(),
                &opts,
                &mut |p| bars.report(p),
            )?)),
            (Some(n), _, _) => {
                let tiling = cdp_pyramid::Tiling::new(n, threads);
                Ok(Box::new(cdp_pyramid::build_tiled_merged(
                    points,
                    &opts,
                    tiling,
                    &mut |p| bars.report(p),
                )?))
            }
        };
        bars.finish();
        r
    }
    .with_context(|| format!("cannot build the pyramid of {}", a.input.display()))?;
    drop(cloud);
    let t_build = t1.elapsed();

    // Write.
    let t2 = Instant::now();
    let write_bar = mp.add(ProgressBar::new(0));
    write_bar.set_style(bar_style(
        "{prefix:>9} [{bar:30}] {pos}/{len} {msg} ({elapsed})",
    ));
    write_bar.set_prefix("writing");
    let mut stage = None;
    let written = write_pyramid_to(
        &at,
        &*pyramid,
        &WriteOptions {
            force: a.force,
            triangle_views: a.pg_triangle_views,
        },
        &mut |s, done, total| {
            if stage != Some(s) {
                if profile {
                    // Where the write's memory goes: at the end of each stage (the checks
                    // before the first).
                    eprintln!(
                        "write: {} done at {:?} ({})",
                        stage.map_or("checks", stage_name),
                        t2.elapsed(),
                        cdp_pyramid::build::resident_memory()
                    );
                }
                stage = Some(s);
                write_bar.set_message(stage_name(s));
                write_bar.set_length(total);
            }
            write_bar.set_position(done);
        },
    );
    if profile {
        eprintln!(
            "write: done {:?} ({})",
            t2.elapsed(),
            cdp_pyramid::build::resident_memory()
        );
    }
    write_bar.finish_and_clear();
    // Heights read from the input while writing: a failed read gave NaN heights.
    let written = match heights
        .as_ref()
        .and_then(|h| cdp_pyramid::HeightReader::failure(&**h))
    {
        Some(f) if written.is_ok() => {
            if let Location::File(path) = &at {
                let _ = std::fs::remove_file(path);
            }
            Err(anyhow::anyhow!(f))
        }
        _ => written.map_err(anyhow::Error::from),
    };
    written.with_context(|| format!("cannot write {at}"))?;
    // The footprint areas of the levels, measured on the pyramid as written.
    let areas = pyramid
        .as_pyramid()
        .and_then(cdp_pyramid::footprint::area::level_areas);
    drop(pyramid);
    let t_write = t2.elapsed();

    let store = format::open_store(&out)?;
    let info = store.info();
    let mut w = std::io::stdout().lock();
    if a.json {
        let flat = format::flat_areas(&store)?;
        writeln!(w, "{}", format::info_json(info, areas.as_deref(), &flat))?;
    } else {
        writeln!(
            w,
            "wrote {}, {}: {} level(s) from {}",
            at,
            bytes(info.file_size),
            info.levels.len(),
            a.input.display()
        )?;
        writeln!(w, "{}", tiling.describe(threads))?;
        if heights.is_some() {
            writeln!(
                w,
                "heights: read from the input as needed (more than an eighth of the budget \
                 held; a cache of {} MiB)",
                cdp_pyramid::budget::HEIGHT_CACHE_BYTES >> 20
            )?;
        }
        if let Some(f) = format::footprint_line(info) {
            writeln!(w, "footprint: {f}")?;
        }
        if let Some(f) = format::flat_line(info) {
            writeln!(w, "replace: {f}")?;
        }
        write!(w, "{}", format::levels_table(info))?;
        if let Some(areas) = &areas {
            write!(w, "{}", format::footprint_table(areas))?;
        }
        writeln!(
            w,
            "time: read {}, build {}, write {}, total {}",
            secs(t_read),
            secs(t_build),
            secs(t_write),
            secs(start.elapsed())
        )?;
    }
    Ok(ExitCode::SUCCESS)
}

fn stage_name(s: WriteStage) -> &'static str {
    match s {
        WriteStage::Points => "points",
        WriteStage::Triangles => "triangle blocks",
        WriteStage::Edges => "constraint edges",
        WriteStage::Finish => "finishing",
    }
}

/// One spinner per level while it is refined, then its figures; one for the links.
struct LevelBars<'a> {
    mp: &'a MultiProgress,
    levels: BTreeMap<usize, ProgressBar>,
    links: Option<ProgressBar>,
    tiles: Option<ProgressBar>,
    last_draw: Instant,
}

impl<'a> LevelBars<'a> {
    fn new(mp: &'a MultiProgress) -> Self {
        LevelBars {
            mp,
            levels: BTreeMap::new(),
            links: None,
            tiles: None,
            last_draw: Instant::now() - Duration::from_secs(1),
        }
    }

    fn spinner(&mut self, level: usize) -> &ProgressBar {
        let mp = self.mp;
        self.levels.entry(level).or_insert_with(|| {
            let b = mp.add(ProgressBar::new_spinner());
            b.set_style(
                ProgressStyle::with_template("{spinner} {prefix:>9} {msg} ({elapsed})")
                    .expect("a valid template"),
            );
            b.set_prefix(format!("level {level}"));
            b.enable_steady_tick(Duration::from_millis(120));
            b
        })
    }

    fn report(&mut self, p: &Progress) {
        match *p {
            Progress::Breaklines(ref r) => {
                let _ = self.mp.println(format!(
                    "breaklines: {} line(s), {} point(s) added",
                    r.lines, r.added_points
                ));
            }
            Progress::Refining {
                level,
                epsilon,
                vertices,
                max_error,
            } => {
                // Reports may come for every insertion: format at most 20 times a second.
                let now = Instant::now();
                if now.duration_since(self.last_draw) < Duration::from_millis(50)
                    && self.levels.contains_key(&level)
                {
                    return;
                }
                self.last_draw = now;
                self.spinner(level).set_message(format!(
                    "ε {}: {} vertices, max error {}",
                    num(epsilon),
                    int(vertices as u64),
                    num(max_error)
                ));
            }
            Progress::LevelDone {
                level,
                epsilon,
                vertices,
                triangles,
                max_error,
            } => {
                let b = self.spinner(level).clone();
                b.set_style(
                    ProgressStyle::with_template("  {prefix:>9} {msg}").expect("a valid template"),
                );
                b.finish_with_message(format!(
                    "ε {}: {} vertices, {} triangles, max error {}",
                    num(epsilon),
                    int(vertices as u64),
                    int(triangles as u64),
                    num(max_error)
                ));
            }
            Progress::Tiles { done, total } => {
                let mp = self.mp;
                let b = self.tiles.get_or_insert_with(|| {
                    let b = mp.add(ProgressBar::new(total as u64));
                    b.set_style(bar_style("{prefix:>9} [{bar:30}] {pos}/{len} ({elapsed})"));
                    b.set_prefix("tiles");
                    b
                });
                b.set_position(done as u64);
                if done == total {
                    b.finish_with_message("");
                    let _ = mp.println(format!("built {total} tiles"));
                }
            }
            Progress::Coarse => {
                let _ = self
                    .mp
                    .println("building the coarse levels of all the data");
            }
            Progress::Merging { level, levels } => {
                self.spinner(level)
                    .set_message(format!("merging the tiles ({} of {levels})", level + 1));
            }
            Progress::Linking { level } => {
                let mp = self.mp;
                let b = self.links.get_or_insert_with(|| {
                    let b = mp.add(ProgressBar::new_spinner());
                    b.set_style(
                        ProgressStyle::with_template("{spinner} {prefix:>9} {msg} ({elapsed})")
                            .expect("a valid template"),
                    );
                    b.set_prefix("links");
                    b.enable_steady_tick(Duration::from_millis(120));
                    b
                });
                b.set_message(format!("levels {} → {level}", level.saturating_sub(1)));
            }
        }
    }

    fn finish(self) {
        for b in self.levels.values() {
            if !b.is_finished() {
                b.finish_and_clear();
            }
        }
        for b in self.links.iter().chain(&self.tiles) {
            b.finish_and_clear();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_output_is_the_stem_in_the_current_directory() {
        assert_eq!(
            default_output(Path::new("../data/jacksboro.tif")).unwrap(),
            PathBuf::from("jacksboro.cdp")
        );
        assert_eq!(
            default_output(Path::new("a.b.xyz")).unwrap(),
            PathBuf::from("a.b.cdp")
        );
        assert!(default_output(Path::new("/")).is_err());
    }

    #[test]
    fn early_level_check() {
        assert!(check_levels_early(&"4,5".parse().unwrap()).is_err());
        assert!(check_levels_early(&"5%,1%".parse().unwrap()).is_ok());
        assert!(check_levels_early(&"5%,1".parse().unwrap()).is_ok());
    }
}
