//! `cdp height`: the interpolated height of a level at points.

use crate::format;
use anyhow::{bail, Context, Result};
use cdp_store::Store;
use clap::Args;
use std::io::{BufRead, BufWriter, Write};
use std::path::PathBuf;
use std::process::ExitCode;

/// Interpolate the height of a level at a point, or at many points read from stdin.
///
/// The height is linear on the level's triangle that contains (X, Y) (its boundary
/// included); at a vertex it is the vertex's z. With `-` instead of X Y, reads one point
/// per line from standard input (`x y`, separated by whitespace or a comma; empty lines
/// and lines starting with # are skipped) and prints `x y z` per point, z = nan for a
/// point outside the level's surface (with a count of those on stderr). A point is outside
/// the surface when no triangle of the level holds it: outside the hull of the data, or,
/// for a grid with no-data cells, outside the footprint (the outline of its valid cells).
#[derive(Args, Debug)]
#[command(allow_negative_numbers = true)]
#[command(after_help = "\
Examples:
  cdp height jb.cdp --level 5 -84.2 36.35
  printf '-84.2 36.35\\n-84.25,36.3\\n' | cdp height jb.cdp --level 5 -")]
pub struct HeightArgs {
    /// The pyramid file. Or a PostgreSQL pyramid:
    /// `postgresql://USER@HOST:PORT/DB?pyramid=NAME`.
    #[arg(value_name = "FILE")]
    pub file: PathBuf,

    /// The level, from 0 (the coarsest) to the number of levels - 1.
    #[arg(short, long, value_name = "K")]
    pub level: u32,

    /// X Y: the point; or `-` to read points from standard input.
    #[arg(value_name = "X Y | -", num_args = 1..=2, required = true)]
    pub point: Vec<String>,
}

fn coord(s: &str, what: &str) -> Result<f64> {
    let v: f64 = s
        .trim()
        .parse()
        .map_err(|_| anyhow::anyhow!("{what} is {s:?}, not a number"))?;
    if !v.is_finite() {
        bail!("{what} is {s:?}, not a finite number");
    }
    Ok(v)
}

pub fn run(a: HeightArgs) -> Result<ExitCode> {
    let store = format::open_store(&a.file)?;
    format::check_level(store.info(), a.level)?;
    match a.point.as_slice() {
        [dash] if dash == "-" => batch(&store, a.level),
        [x, y] => {
            let (x, y) = (coord(x, "X")?, coord(y, "Y")?);
            match store.height(a.level, x, y)? {
                Some(z) => {
                    writeln!(std::io::stdout().lock(), "{z}")?;
                    Ok(ExitCode::SUCCESS)
                }
                None => {
                    let b = store.info().bounds;
                    bail!(
                        "({x}, {y}) is outside the surface of level {} (in no triangle: outside the hull of the data or its footprint; data bounds x {} .. {}, y {} .. {})",
                        a.level,
                        b.min_x,
                        b.max_x,
                        b.min_y,
                        b.max_y
                    )
                }
            }
        }
        [one] => bail!("expected X Y or -, got only {one:?}"),
        _ => bail!("expected X Y or -"),
    }
}

fn batch(store: &Store, level: u32) -> Result<ExitCode> {
    let stdin = std::io::stdin().lock();
    let mut out = BufWriter::new(std::io::stdout().lock());
    let (mut total, mut outside) = (0u64, 0u64);
    for (i, line) in stdin.lines().enumerate() {
        let n = i + 1;
        let line = line.with_context(|| format!("cannot read standard input at line {n}"))?;
        let t = line.trim();
        if t.is_empty() || t.starts_with('#') {
            continue;
        }
        let fields: Vec<&str> = t
            .split(|c: char| c.is_whitespace() || c == ',')
            .filter(|f| !f.is_empty())
            .collect();
        let [xs, ys] = fields.as_slice() else {
            bail!(
                "standard input, line {n}: expected 2 numbers `x y`, found {} field(s): {t:?}",
                fields.len()
            );
        };
        let x = coord(xs, "x").with_context(|| format!("standard input, line {n}"))?;
        let y = coord(ys, "y").with_context(|| format!("standard input, line {n}"))?;
        total += 1;
        match store.height(level, x, y)? {
            Some(z) => writeln!(out, "{x} {y} {z}")?,
            None => {
                outside += 1;
                writeln!(out, "{x} {y} nan")?;
            }
        }
    }
    out.flush()?;
    if outside > 0 {
        eprintln!(
            "warning: {outside} of {total} point(s) are outside the surface of level {level}; their height is nan"
        );
    }
    Ok(ExitCode::SUCCESS)
}
