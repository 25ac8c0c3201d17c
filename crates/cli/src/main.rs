#![forbid(unsafe_code)]
//! `cdp`: build, inspect, extract, query and validate constrained Delaunay pyramids, and
//! measure how closely their levels follow breaklines.
//!
//! Thin: argument parsing, progress bars and output formatting. The work is done by
//! `cdp-io` (reading terrain files), `cdp-pyramid` (building and checking) and `cdp-store`
//! (the SQLite pyramid file, or a PostgreSQL + PostGIS database).

mod build;
mod extract;
mod fidelity;
mod footprint;
mod format;
mod gltf;
mod gpkg;
mod height;
mod info;
mod landxml;
mod list;
mod serve;
mod tiles;
mod tiling;
mod validate;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

const ABOUT: &str = "Constrained Delaunay pyramids: multi-resolution terrain TINs";

const LONG_ABOUT: &str = "\
Constrained Delaunay pyramids: multi-resolution terrain TINs.

A pyramid holds several triangulations (levels) of one terrain, from coarse to fine:
level k approximates every data point within its tolerance ε_k (ε_0 > ε_1 > ...), and
each triangle is stored once for all the levels it lives through. `cdp build` makes a
pyramid file (SQLite) from a terrain file, or a pyramid in a PostgreSQL + PostGIS
database (-o postgresql://USER@HOST:PORT/DB?pyramid=NAME); the other commands read
either.";

const AFTER_HELP: &str = "\
Examples:
  cdp build data/jacksboro.tif                    # writes jacksboro.cdp
  cdp build dem.asc --levels 10,5,2,1 -o dem.cdp  # tolerances in height units
  cdp info jacksboro.cdp
  cdp extract jacksboro.cdp --level 2 --format obj -o level2.obj
  cdp height jacksboro.cdp --level 5 -84.2 36.35
  cdp validate jacksboro.cdp
  cdp fidelity valley.cdp --breaklines data/valley-breaklines.geojson
  cdp serve valley.cdp                            # HTTP API and viewer on 127.0.0.1:8080
  cdp tiles valley.cdp -o valley-terrain/         # Cesium terrain for static hosting
  cdp build data/valley.tif -o 'postgresql://me@db:5432/gis?pyramid=valley'
  cdp info 'postgresql://me@db:5432/gis?pyramid=valley'
  cdp list postgresql://me@db:5432/gis            # the pyramids of a database

Exit status: 0 on success, 1 on an error (or, for validate, on a violation), 2 on a
command-line usage error.";

#[derive(Parser, Debug)]
#[command(name = "cdp", version, about = ABOUT, long_about = LONG_ABOUT, after_help = AFTER_HELP)]
#[command(propagate_version = true, arg_required_else_help = true)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    Build(Box<build::BuildArgs>),
    Info(info::InfoArgs),
    Extract(extract::ExtractArgs),
    Height(height::HeightArgs),
    Validate(validate::ValidateArgs),
    Fidelity(fidelity::FidelityArgs),
    List(list::ListArgs),
    Serve(serve::ServeArgs),
    Tiles(tiles::TilesArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Build(a) => build::run(*a),
        Command::Info(a) => info::run(a),
        Command::Extract(a) => extract::run(a),
        Command::Height(a) => height::run(a),
        Command::Validate(a) => validate::run(a),
        Command::Fidelity(a) => fidelity::run(a),
        Command::List(a) => list::run(a),
        Command::Serve(a) => serve::run(a),
        Command::Tiles(a) => tiles::run(a),
    };
    match result {
        Ok(code) => code,
        Err(e) if is_broken_pipe(&e) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", cause_chain(&e));
            ExitCode::FAILURE
        }
    }
}

/// The error and all its causes, `: `-separated, leaving out a cause whose text the
/// message already contains (many library errors include their source in their text).
fn cause_chain(e: &anyhow::Error) -> String {
    let mut msg = e.to_string();
    for cause in e.chain().skip(1) {
        let c = cause.to_string();
        if !msg.contains(&c) {
            msg.push_str(": ");
            msg.push_str(&c);
        }
    }
    msg
}

/// Whether the error is a write to a closed pipe (`cdp extract ... | head`): not worth a
/// message.
fn is_broken_pipe(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.downcast_ref::<std::io::Error>()
            .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use anyhow::Context;
    use clap::CommandFactory;

    #[test]
    fn cli_is_well_formed() {
        Cli::command().debug_assert();
    }

    #[test]
    fn chain_skips_repeated_causes() {
        let io = std::io::Error::new(std::io::ErrorKind::NotFound, "gone");
        let e = anyhow::Error::new(io).context("cannot read x: gone");
        assert_eq!(cause_chain(&e), "cannot read x: gone");
        let e: anyhow::Result<()> = Err(anyhow::anyhow!("inner")).context("outer");
        assert_eq!(cause_chain(&e.unwrap_err()), "outer: inner");
    }
}
