//! The Python peers (pydelatin), run from `.venv` (made by `scripts/setup-python.sh`) in child
//! processes, one fresh process per error bound.

// Used by the `pyramid` command.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{bail, ensure, Context, Result};
use cdp_io::{read_points, ReadOptions};
use serde_json::Value;

use crate::fractal::write_raw_f32;

/// One pydelatin run at one error bound, as `peers/pydelatin_run.py` reports it.
#[derive(Clone, Debug, PartialEq)]
pub struct PeerRun {
    /// The `max_error` given to `pydelatin.Delatin`, in z units.
    pub max_error_asked: f64,
    /// Wall time of the `Delatin` construction (grid copy + greedy insertion), not the load.
    pub seconds: f64,
    pub vertices: usize,
    pub triangles: usize,
    /// The largest vertical error of the final mesh, as pydelatin reports it (`Delatin.error`).
    pub max_error: f64,
    /// Peak RSS of the whole child process (interpreter, numpy, grid and mesh), in MiB.
    pub peak_rss_mib: f64,
    /// Peak RSS right after the grid was loaded, before `Delatin`, in MiB.
    pub baseline_rss_mib: f64,
}

/// A raw float32 grid written for the peers.
#[derive(Clone, Debug, PartialEq)]
pub struct RawGrid {
    pub path: PathBuf,
    pub width: usize,
    pub height: usize,
    pub z_min: f64,
    pub z_max: f64,
}

impl RawGrid {
    /// `fraction` of the z range, e.g. `0.002` for the 0.2% level.
    pub fn eps(&self, fraction: f64) -> f64 {
        (self.z_max - self.z_min) * fraction
    }
}

/// The repository root (`crates/bench/../..`).
pub fn repo_root() -> PathBuf {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    root.canonicalize().unwrap_or(root)
}

/// `.venv/bin/python` in the repository root, or an error telling how to make it.
pub fn venv_python() -> Result<PathBuf> {
    let py = repo_root().join(".venv/bin/python");
    if !py.exists() {
        bail!(
            "{} is missing: run scripts/setup-python.sh (in {}) to install the Python peers",
            py.display(),
            repo_root().display()
        );
    }
    Ok(py)
}

/// Runs pydelatin on the `w` x `h` raw float32 grid `raw` (row 0 north) at each error bound
/// of `eps` (z units), each in a fresh Python process.
pub fn pydelatin(raw: &Path, w: usize, h: usize, eps: &[f64]) -> Result<Vec<PeerRun>> {
    if eps.is_empty() {
        return Ok(Vec::new());
    }
    let py = venv_python()?;
    let script = repo_root().join("crates/bench/peers/pydelatin_run.py");
    let out = Command::new(&py)
        .arg(&script)
        .arg(raw)
        .arg(w.to_string())
        .arg(h.to_string())
        .args(eps.iter().map(|e| e.to_string()))
        .output()
        .with_context(|| format!("starting {} {}", py.display(), script.display()))?;
    if !out.status.success() {
        bail!(
            "pydelatin on {} failed ({}): {}",
            raw.display(),
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    let text = String::from_utf8(out.stdout)?;
    let runs = text
        .lines()
        .filter(|l| !l.trim().is_empty())
        .map(parse_run)
        .collect::<Result<Vec<_>>>()?;
    ensure!(
        runs.len() == eps.len(),
        "pydelatin printed {} results for {} error bounds",
        runs.len(),
        eps.len()
    );
    Ok(runs)
}

fn parse_run(line: &str) -> Result<PeerRun> {
    let v: Value =
        serde_json::from_str(line).with_context(|| format!("pydelatin output {line:?}"))?;
    let f = |k: &str| {
        v[k].as_f64()
            .with_context(|| format!("no number {k:?} in pydelatin output {line:?}"))
    };
    let u = |k: &str| {
        v[k].as_u64()
            .map(|n| n as usize)
            .with_context(|| format!("no count {k:?} in pydelatin output {line:?}"))
    };
    Ok(PeerRun {
        max_error_asked: f("max_error_asked")?,
        seconds: f("seconds")?,
        vertices: u("vertices")?,
        triangles: u("triangles")?,
        max_error: f("max_error")?,
        peak_rss_mib: f("peak_rss_mib")?,
        baseline_rss_mib: f("baseline_rss_mib")?,
    })
}

/// `data/jacksboro.tif` in the repository.
pub fn jacksboro_tif() -> PathBuf {
    repo_root().join("data/jacksboro.tif")
}

/// Writes the grid of `data/jacksboro.tif` (403 x 344) to `out` as raw float32 for the peers.
pub fn jacksboro_raw(out: &Path) -> Result<RawGrid> {
    grid_raw(&jacksboro_tif(), out)
}

/// Writes the grid of a raster file without nodata (read with `cdp_io`) to `out` as raw
/// float32, row 0 north.
pub fn grid_raw(raster: &Path, out: &Path) -> Result<RawGrid> {
    let pc = read_points(raster, &ReadOptions::default())
        .with_context(|| format!("reading {}", raster.display()))?;
    let g = pc
        .grid
        .with_context(|| format!("{} is not a grid", raster.display()))?;
    ensure!(
        pc.points.len() == g.cols * g.rows,
        "{} has {} points for {} x {} cells (nodata?)",
        raster.display(),
        pc.points.len(),
        g.cols,
        g.rows
    );
    ensure!(
        g.geotransform[5] < 0.0 && g.geotransform[2] == 0.0 && g.geotransform[4] == 0.0,
        "{} is not a north-up grid",
        raster.display()
    );
    let z: Vec<f32> = pc.points.iter().map(|p| p[2] as f32).collect();
    write_raw_f32(out, g.cols, g.rows, &z)?;
    let (z_min, z_max) = pc
        .points
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(p[2]), hi.max(p[2]))
        });
    Ok(RawGrid {
        path: out.to_path_buf(),
        width: g.cols,
        height: g.rows,
        z_min,
        z_max,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fractal::read_raw_f32;

    #[test]
    fn jacksboro_raw_is_north_up_row_major() {
        let d = tempfile::tempdir().unwrap();
        let raw = jacksboro_raw(&d.path().join("j.f32")).unwrap();
        assert_eq!((raw.width, raw.height), (403, 344));
        assert_eq!((raw.z_min, raw.z_max), (236.0, 1076.0));
        let z = read_raw_f32(&raw.path, raw.width, raw.height).unwrap();
        let pc = read_points(&jacksboro_tif(), &ReadOptions::default()).unwrap();
        assert!(z.iter().zip(&pc.points).all(|(a, p)| f64::from(*a) == p[2]));
        assert!((raw.eps(0.002) - 1.68).abs() < 1e-9);
    }

    #[test]
    fn parses_a_line() {
        let r = parse_run(
            r#"{"peer": "pydelatin", "max_error_asked": 4.2, "seconds": 0.5, "vertices": 10,
                "triangles": 12, "max_error": 4.1, "peak_rss_mib": 30.5,
                "baseline_rss_mib": 29.0, "width": 3, "height": 4}"#,
        )
        .unwrap();
        assert_eq!((r.vertices, r.triangles, r.max_error), (10, 12, 4.1));
        assert!(parse_run(r#"{"seconds": 1}"#).is_err());
    }

    /// Runs the real peer when `.venv` exists (skips otherwise): a plane is two triangles, and
    /// the dumped vertices, converted to north-up rows, carry the heights of those cells.
    #[test]
    fn pydelatin_on_small_grids() {
        if venv_python().is_err() {
            eprintln!("skipped: no .venv (scripts/setup-python.sh)");
            return;
        }
        let d = tempfile::tempdir().unwrap();
        let (w, h) = (9, 6);
        let plane: Vec<f32> = (0..w * h).map(|i| (i % w + 3 * (i / w)) as f32).collect();
        let path = d.path().join("plane.f32");
        write_raw_f32(&path, w, h, &plane).unwrap();
        let runs = pydelatin(&path, w, h, &[0.5, 0.1]).unwrap();
        assert_eq!(runs.len(), 2);
        for r in &runs {
            assert_eq!((r.vertices, r.triangles), (4, 2), "{r:?}");
            assert!(r.max_error < 1e-3 && r.peak_rss_mib >= r.baseline_rss_mib);
        }
        assert_eq!(runs[1].max_error_asked, 0.1);

        // A bumpy grid, with the vertices dumped.
        let z = crate::fractal::fractal_dem(4, 5);
        let n = 17;
        let path = d.path().join("f.f32");
        write_raw_f32(&path, n, n, &z).unwrap();
        let dump = d.path().join("v.json");
        let st = Command::new(venv_python().unwrap())
            .arg(repo_root().join("crates/bench/peers/pydelatin_run.py"))
            .args([path.to_str().unwrap(), "17", "17", "5", "--dump-vertices"])
            .arg(&dump)
            .output()
            .unwrap();
        assert!(
            st.status.success(),
            "{}",
            String::from_utf8_lossy(&st.stderr)
        );
        let run = parse_run(String::from_utf8(st.stdout).unwrap().trim()).unwrap();
        let v: Value = serde_json::from_str(&std::fs::read_to_string(&dump).unwrap()).unwrap();
        let verts = v["vertices"].as_array().unwrap();
        assert_eq!(verts.len(), run.vertices);
        assert!(run.vertices > 4 && run.max_error <= 5.0);
        for p in verts {
            let (c, r, pz) = (
                p[0].as_u64().unwrap() as usize,
                p[1].as_u64().unwrap() as usize,
                p[2].as_f64().unwrap(),
            );
            // (serde_json's float parsing is not exact to the last f64 bit.)
            assert_eq!(pz as f32, z[r * n + c], "vertex at ({c}, {r})");
        }
    }

    /// The figures of the report: `cargo test --release -p cdp-bench -- --ignored --nocapture
    /// pydelatin_figures` (jacksboro and the 2049 x 2049 fractal, seed 1, at 5%..0.1% of
    /// their z ranges).
    #[test]
    #[ignore]
    fn pydelatin_figures() {
        let d = tempfile::tempdir().unwrap();
        let raw = jacksboro_raw(&d.path().join("jacksboro.f32")).unwrap();
        let fr = [0.05, 0.02, 0.01, 0.005, 0.002, 0.001];
        let eps: Vec<f64> = fr.iter().map(|&f| raw.eps(f)).collect();
        for (f, r) in fr
            .iter()
            .zip(pydelatin(&raw.path, raw.width, raw.height, &eps).unwrap())
        {
            println!("jacksboro {:.1}% {r:?}", f * 100.0);
        }
        let n = crate::fractal::fractal_side(11);
        let path = d.path().join("fractal11.f32");
        write_raw_f32(&path, n, n, &crate::fractal::fractal_dem(11, 1)).unwrap();
        let range = f64::from(crate::fractal::Z_MAX - crate::fractal::Z_MIN);
        let eps: Vec<f64> = fr.iter().map(|&f| range * f).collect();
        for (f, r) in fr.iter().zip(pydelatin(&path, n, n, &eps).unwrap()) {
            println!("fractal11 {:.1}% {r:?}", f * 100.0);
        }
    }
}
