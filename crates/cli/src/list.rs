//! `cdp list`: the pyramids of a PostgreSQL database.

use anyhow::{bail, Result};
use cdp_store::Location;
use clap::Args;
use std::io::Write;
use std::process::ExitCode;

/// List the pyramids of a PostgreSQL + PostGIS database.
///
/// One line per pyramid, by name: the name, the URL that opens it (without password) and
/// the schema of its live version (docs/POSTGIS.md).
#[derive(Args, Debug)]
pub struct ListArgs {
    /// The database: `postgresql://USER@HOST:PORT/DB` (a `?pyramid=` is ignored).
    #[arg(value_name = "URL")]
    pub url: String,

    /// Print JSON: `[{"name", "url", "schema"}, ...]`.
    #[arg(long)]
    pub json: bool,
}

pub fn run(a: ListArgs) -> Result<ExitCode> {
    let Location::Pg(db) = Location::parse(&a.url)? else {
        bail!("{}: expected a postgresql:// URL", a.url);
    };
    let pyramids = cdp_store::pg::list_pyramids(&db)?;
    let mut out = std::io::stdout().lock();
    let rows: Vec<(String, String, String)> = pyramids
        .into_iter()
        .map(|(name, schema)| {
            let url = db.with_pyramid(&name).map(|l| l.to_string());
            url.map(|u| (name, u, schema))
        })
        .collect::<Result<_, _>>()?;
    if a.json {
        let v: Vec<_> = rows
            .iter()
            .map(|(n, u, s)| serde_json::json!({"name": n, "url": u, "schema": s}))
            .collect();
        writeln!(out, "{}", serde_json::Value::Array(v))?;
    } else {
        for (n, u, s) in &rows {
            writeln!(out, "{n}\t{u}\t{s}")?;
        }
    }
    Ok(ExitCode::SUCCESS)
}
