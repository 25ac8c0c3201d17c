//! The Dask driver (`python -m cdp_dask`, python/cdp_dask): the steps of a tiled build run as
//! tasks of a real `LocalCluster` of two worker processes give the file of `cdp build`.
mod common;

use common::*;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The repository's Python environment (scripts/setup-python.sh installs Dask into it).
fn venv_python() -> PathBuf {
    let py = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../.venv/bin/python");
    assert!(
        py.exists(),
        "{} is missing: run scripts/setup-python.sh",
        py.display()
    );
    py
}

fn driver(plan: &Path, out: &Path, workers: &str) -> std::process::Output {
    Command::new(venv_python())
        .args(["-m", "cdp_dask", s(plan), "--workers", workers, "--cdp"])
        .arg(env!("CARGO_BIN_EXE_cdp"))
        .args(["-o", s(out)])
        .env(
            "PYTHONPATH",
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../python"),
        )
        .output()
        .unwrap()
}

#[test]
fn a_tiled_build_on_a_dask_local_cluster_gives_the_file_of_cdp_build() {
    let dir = tempfile::tempdir_in(env!("CARGO_TARGET_TMPDIR")).unwrap();
    let parts = dir.path().join("parts");
    let base = jacksboro_streams_tiled();
    build_with(&base, &["--parts", s(&parts), "--step", "plan"]);
    let plan = parts.join("plan.json");
    let merged = dir.path().join("dask.cdp");
    let out = driver(&plan, &merged, "2");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    ok(&cdp(&["validate", s(&merged)]));
    let direct = dir.path().join("direct.cdp");
    build_with(&base, &["-o", s(&direct)]);
    assert_same_levels(&merged, &direct, 6);

    // A tile whose step cannot run (its part directory unwritable): a clear error naming the
    // step, and no pyramid file.
    let failing = dir.path().join("failing.cdp");
    std::fs::remove_file(parts.join("coarse.part")).unwrap();
    std::fs::create_dir(parts.join("coarse.part")).unwrap();
    let out = driver(&plan, &failing, "2");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(err.contains("step coarse failed"), "{err}");
    assert!(!failing.exists());
}
