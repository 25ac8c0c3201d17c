//! `cdp tiles`: the Cesium terrain of a pyramid written to a directory (`cdp-terrain`).

use crate::format;
use anyhow::{Context, Result};
use cdp_terrain::{Encoding, Terrain, TileId};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Write the pyramid's Cesium terrain (quantized-mesh-1.0 tiles) to a directory, for
/// static hosting.
///
/// Writes DIR/layer.json and every tile as DIR/Z/X/Y.terrain, the same tiles `cdp serve`
/// answers at /tiles/NAME/..., with the octvertexnormals extension (a client that did
/// not ask for normals skips it) and not gzipped (compress them on the web server if
/// wanted, with `Content-Encoding: gzip`). The pyramid must have a CRS. Tiles are made on
/// all cores (`RAYON_NUM_THREADS` to change), with a progress bar on a terminal.
#[derive(Args, Debug)]
#[command(after_help = "\
Examples:
  cdp tiles valley.cdp -o valley-terrain/
  # then serve valley-terrain/ over HTTP and point Cesium's CesiumTerrainProvider at it")]
pub struct TilesArgs {
    /// The pyramid file. Or a PostgreSQL pyramid:
    /// `postgresql://USER@HOST:PORT/DB?pyramid=NAME`.
    #[arg(value_name = "FILE")]
    pub file: PathBuf,

    /// The directory to write (created if missing; tiles already in it are overwritten).
    #[arg(short, long, value_name = "DIR")]
    pub output: PathBuf,

    /// The tile set's name in layer.json (default: the file stem).
    #[arg(long, value_name = "NAME")]
    pub name: Option<String>,

    /// No progress bar.
    #[arg(short, long)]
    pub quiet: bool,
}

pub fn run(a: TilesArgs) -> Result<ExitCode> {
    let store = format::open_store(&a.file)?;
    let name = match &a.name {
        Some(n) => n.clone(),
        None => a
            .file
            .file_stem()
            .and_then(|s| s.to_str())
            .unwrap_or("terrain")
            .to_string(),
    };
    let terrain = Terrain::new(&name, store.info())?;
    drop(store);
    std::fs::create_dir_all(&a.output)
        .with_context(|| format!("cannot create {}", a.output.display()))?;
    let tiles: Vec<TileId> = terrain.tiles().collect();
    let mp = format::progress(a.quiet);
    let bar = mp.add(ProgressBar::new(tiles.len() as u64));
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} tiles ({per_sec}, {eta} left)")
            .expect("a valid template")
            .progress_chars("=> "),
    );
    let how = Encoding {
        normals: true,
        gzip: false,
    };
    tiles.par_iter().try_for_each_init(
        || format::open_store(&a.file),
        |store, &t| -> Result<()> {
            let store = store.as_ref().map_err(|e| anyhow::anyhow!("{e:#}"))?;
            let bytes = terrain.tile(store, t, how)?;
            write_tile(&a.output, t, &bytes)?;
            bar.inc(1);
            Ok(())
        },
    )?;
    bar.finish_and_clear();
    let layer = a.output.join("layer.json");
    std::fs::write(
        &layer,
        serde_json::to_vec_pretty(&terrain.layer_json(&name)).expect("serializable"),
    )
    .with_context(|| format!("cannot write {}", layer.display()))?;
    eprintln!(
        "{}: {} tiles, zooms 0 to {}, in {}",
        a.file.display(),
        tiles.len(),
        terrain.max_zoom(),
        a.output.display()
    );
    Ok(ExitCode::SUCCESS)
}

fn write_tile(dir: &Path, t: TileId, bytes: &[u8]) -> Result<()> {
    let d = dir.join(t.z.to_string()).join(t.x.to_string());
    std::fs::create_dir_all(&d).with_context(|| format!("cannot create {}", d.display()))?;
    let f = d.join(format!("{}.terrain", t.y));
    std::fs::write(&f, bytes).with_context(|| format!("cannot write {}", f.display()))
}
