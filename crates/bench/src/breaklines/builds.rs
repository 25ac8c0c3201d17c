//! The samples and the builds of `cdp-bench breaklines`: what is built, with which options,
//! and the timed builds and writes.

use std::path::Path;
use std::time::Instant;

use anyhow::{Context, Result};
use cdp_pyramid::breaklines::Line;
use cdp_pyramid::build::{DEFAULT_LINE_TOLERANCE, DEFAULT_RIVER_TOLERANCE};
use cdp_pyramid::generalize::{GeneralizeOptions, DEFAULT_GAMMA, DEFAULT_RADIUS};
use cdp_pyramid::GridLayout;
use cdp_pyramid::{build, BuildOptions, LevelSpec, Meta, Pyramid};
use serde_json::json;

use super::LEVELS;
use crate::measure::median;
use crate::peers::repo_root;

/// A terrain sample with its breaklines, read as `cdp build` reads them.
pub struct Sample {
    pub name: &'static str,
    pub points: Vec<[f64; 3]>,
    pub grid: Option<GridLayout>,
    pub crs: Option<String>,
    pub lines: Vec<Line>,
    pub sources: Vec<String>,
    /// The level pictured in `docs/`.
    pub picture_level: usize,
}

pub fn read_sample(
    name: &'static str,
    tif: &str,
    lines: &str,
    picture_level: usize,
) -> Result<Sample> {
    let root = repo_root();
    let (tif, bl) = (root.join(tif), root.join(lines));
    let cloud = cdp_io::read_points(&tif, &cdp_io::ReadOptions::default())
        .with_context(|| format!("reading {}", tif.display()))?;
    let set = cdp_io::read_breaklines(&bl).with_context(|| format!("reading {}", bl.display()))?;
    Ok(Sample {
        name,
        grid: cloud.grid,
        points: cloud.points,
        crs: cloud.crs,
        lines: set.lines.into_iter().map(Line::from).collect(),
        sources: vec![tif.display().to_string(), bl.display().to_string()],
        picture_level,
    })
}

/// The builds compared.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Config {
    /// Breaklines, generalization with the given parameters.
    On {
        radius: f64,
        gamma: f64,
        line_tolerance: f64,
    },
    /// Breaklines, no generalization.
    Off,
    /// No breaklines.
    None,
}

impl Config {
    pub const DEFAULT_ON: Config = Config::On {
        radius: DEFAULT_RADIUS,
        gamma: DEFAULT_GAMMA,
        line_tolerance: DEFAULT_LINE_TOLERANCE,
    };
    /// The paper's generalization only: breakline vertices treated like any other point.
    pub const PAPER: Config = Config::On {
        radius: DEFAULT_RADIUS,
        gamma: DEFAULT_GAMMA,
        line_tolerance: 1.0,
    };

    pub fn name(self) -> String {
        match self {
            Config::On {
                radius,
                gamma,
                line_tolerance,
            } => {
                if line_tolerance == 1.0 {
                    format!(
                        "breaklines, paper's generalization only (radius {radius}, γ {gamma}, \
                         line tolerance 1)"
                    )
                } else {
                    format!(
                        "breaklines, generalization on (radius {radius}, γ {gamma}, \
                         line tolerance {line_tolerance}, river tolerance \
                         {DEFAULT_RIVER_TOLERANCE})"
                    )
                }
            }
            Config::Off => "breaklines, generalization off".into(),
            Config::None => "no breaklines".into(),
        }
    }

    pub fn key(self) -> String {
        match self {
            Config::On { line_tolerance, .. } => {
                if line_tolerance == 1.0 {
                    "generalize_paper".into()
                } else if line_tolerance == DEFAULT_LINE_TOLERANCE {
                    "generalize_on".into()
                } else {
                    format!("generalize_lt{line_tolerance}")
                }
            }
            Config::Off => "generalize_off".into(),
            Config::None => "no_breaklines".into(),
        }
    }
}

fn options(s: &Sample, c: Config, levels: &str) -> Result<BuildOptions> {
    let spec: LevelSpec = levels.parse()?;
    // The paper's method alone has no river rule either; without generalization the
    // breakline vertices are plain points too (both tolerances 1).
    let (generalize, line_tolerance, river_tolerance) = match c {
        Config::On {
            radius,
            gamma,
            line_tolerance,
        } => (
            GeneralizeOptions {
                enabled: true,
                radius,
                gamma,
            },
            line_tolerance,
            if line_tolerance == 1.0 {
                1.0
            } else {
                DEFAULT_RIVER_TOLERANCE
            },
        ),
        _ => (
            GeneralizeOptions {
                enabled: false,
                ..Default::default()
            },
            1.0,
            1.0,
        ),
    };
    Ok(BuildOptions {
        levels: spec,
        meta: Meta {
            crs: s.crs.clone(),
            sources: s.sources.clone(),
            build_params: json!({ "levels": levels, "config": c.key() }),
        },
        breaklines: if c == Config::None {
            Vec::new()
        } else {
            s.lines.clone()
        },
        breakline_options: Default::default(),
        generalize,
        line_tolerance,
        river_tolerance,
        grid: s.grid,
        footprint: Vec::new(),
        flat: Vec::new(),
    })
}

pub fn build_one(s: &Sample, c: Config, levels: &str) -> Result<Pyramid> {
    let opts = options(s, c, levels)?;
    build(&s.points, &opts, &mut |_| {}).with_context(|| format!("{}: {}", s.name, c.name()))
}

/// Median times of one sample and configuration, and the pyramid of the first run.
pub struct Timed {
    pub config: Config,
    pub build_s: f64,
    pub write_s: f64,
    pub file_bytes: u64,
    /// Whether every run gave the same pyramid (by [`fingerprint`]).
    pub identical: bool,
    pub pyramid: Pyramid,
}

pub fn time_builds(s: &Sample, runs: usize, dir: &Path) -> Result<Vec<Timed>> {
    let configs = [Config::DEFAULT_ON, Config::PAPER, Config::Off, Config::None];
    let mut builds = vec![Vec::new(); configs.len()];
    let mut writes = vec![Vec::new(); configs.len()];
    let mut sizes = vec![0u64; configs.len()];
    let mut kept: Vec<Option<Pyramid>> = vec![None; configs.len()];
    let mut prints: Vec<Vec<Vec<u64>>> = vec![Vec::new(); configs.len()];
    // Runs outermost: a drift of the machine spreads over the configurations alike.
    for _ in 0..runs.max(1) {
        for (i, &c) in configs.iter().enumerate() {
            let opts = options(s, c, LEVELS)?;
            let t = Instant::now();
            let p = build(&s.points, &opts, &mut |_| {})
                .with_context(|| format!("{}: {}", s.name, c.name()))?;
            builds[i].push(t.elapsed().as_secs_f64());
            let file = dir.join(format!("{}-{}.cdp", s.name, c.key()));
            let t = Instant::now();
            cdp_store::write_pyramid(
                &file,
                &p,
                &cdp_store::WriteOptions {
                    force: true,
                    ..Default::default()
                },
                &mut |_, _, _| {},
            )
            .with_context(|| format!("writing {}", file.display()))?;
            writes[i].push(t.elapsed().as_secs_f64());
            sizes[i] = std::fs::metadata(&file).map_or(0, |m| m.len());
            std::fs::remove_file(&file).ok();
            prints[i].push(fingerprint(&p));
            if kept[i].is_none() {
                kept[i] = Some(p);
            }
        }
    }
    Ok(configs
        .iter()
        .enumerate()
        .map(|(i, &config)| Timed {
            config,
            build_s: median(builds[i].clone()),
            write_s: median(writes[i].clone()),
            file_bytes: sizes[i],
            identical: prints[i].windows(2).all(|w| w[0] == w[1]),
            pyramid: kept[i].take().expect("at least one run"),
        })
        .collect())
}

/// What identifies a build's result, to tell whether repeated runs agree.
fn fingerprint(p: &Pyramid) -> Vec<u64> {
    let mut f = vec![
        p.triangles.len() as u64,
        p.edges.len() as u64,
        p.links.len() as u64,
    ];
    f.extend(p.levels.iter().map(|l| l.triangles));
    f
}
