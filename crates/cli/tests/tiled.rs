//! `cdp build --tile-size`: divide & conquer through the binary.
mod common;

use common::*;
use std::path::Path;

/// Every level of `file` as `cdp extract --format json` gives it.
fn every_level(file: &Path, levels: usize) -> Vec<String> {
    (0..levels)
        .map(|k| {
            let k = k.to_string();
            ok(&cdp(&[
                "extract",
                s(file),
                "--level",
                &k,
                "--format",
                "json",
            ]))
        })
        .collect()
}

#[test]
fn a_tiled_build_with_breaklines_validates_and_does_not_depend_on_the_threads() {
    let dir = tempfile::tempdir_in(env!("CARGO_TARGET_TMPDIR")).unwrap();
    let mut levels = Vec::new();
    for threads in ["1", "2"] {
        let file = dir.path().join(format!("j{threads}.cdp"));
        let (input, lines) = (data("jacksboro.tif"), data("jacksboro-streams.geojson"));
        let args = [
            "build",
            s(&input),
            "--breaklines",
            s(&lines),
            "-o",
            s(&file),
            "--tile-size",
            "100",
            "--threads",
            threads,
        ];
        let out = ok(&cdp(&args));
        assert!(out.contains("6 level(s)"), "{out}");
        ok(&cdp(&["validate", s(&file)]));
        let info = json(&cdp(&["info", s(&file), "--json"]));
        assert_eq!(info["build_params"]["tile_size"], 100);
        // 138,632 points halved at the median four times: 16 tiles of about 8,700 (≤ 100²).
        assert_eq!(info["build_params"]["tiles"], 16);
        let text = ok(&cdp(&["info", s(&file)]));
        assert!(
            text.contains("tiling    16 tile(s) of at most 100 × 100 points"),
            "{text}"
        );
        levels.push(every_level(&file, 6));
    }
    assert!(
        levels[0] == levels[1],
        "--threads 1 and 2 give the same levels"
    );
}

#[test]
fn tiles_too_small_are_refused_clearly() {
    let dir = tempfile::tempdir_in(env!("CARGO_TARGET_TMPDIR")).unwrap();
    let file = dir.path().join("j.cdp");
    let input = data("jacksboro.tif");
    let err = fails(
        &cdp(&["build", s(&input), "-o", s(&file), "--tile-size", "1"]),
        2,
    );
    assert!(
        err.contains("--tile-size") && err.contains("expected a size of at least 2, auto or whole"),
        "{err}"
    );
    assert!(!file.exists());
}

#[test]
fn the_steps_of_a_tiled_build_run_apart_give_the_same_file() {
    // plan, coarse, the tiles in another order (one twice) with the input files gone (a tile
    // step reads only its parts), merge: the levels of `cdp build` without --step, and a valid
    // file.
    let dir = tempfile::tempdir_in(env!("CARGO_TARGET_TMPDIR")).unwrap();
    let parts = dir.path().join("parts");
    let (input, lines) = (dir.path().join("j.tif"), dir.path().join("j.geojson"));
    std::fs::copy(data("jacksboro.tif"), &input).unwrap();
    std::fs::copy(data("jacksboro-streams.geojson"), &lines).unwrap();
    let base = tiled_args(&input, &lines);
    let step_with = |step: &str, extra: &[&str]| {
        let mut args: Vec<&str> = base.iter().map(String::as_str).collect();
        args.extend(["--parts", s(&parts), "--step", step]);
        args.extend_from_slice(extra);
        cdp(&args)
    };
    let step = |step: &str| step_with(step, &[]);
    let err = fails(&step("tile:0"), 1);
    assert!(
        err.contains("input-0.part does not exist: run --step plan first"),
        "{err}"
    );
    ok(&step("plan"));
    let plan: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(parts.join("plan.json")).unwrap()).unwrap();
    let steps: Vec<&str> = plan["steps"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    assert_eq!(steps.len(), 16 + 2, "{plan}");
    assert_eq!((steps[0], steps[17]), ("coarse", "merge"));
    let err = fails(&step("tile:0"), 1);
    assert!(err.contains("run --step coarse first"), "{err}");
    ok(&step("coarse"));
    let away = |from: &Path| std::path::PathBuf::from(format!("{}.away", s(from)));
    for f in [&input, &lines] {
        std::fs::rename(f, away(f)).unwrap();
    }
    for k in (0..16).rev() {
        ok(&step(&format!("tile:{k}")));
    }
    let first = std::fs::read(parts.join("tile-3.part")).unwrap();
    ok(&step("tile:3"));
    assert!(
        std::fs::read(parts.join("tile-3.part")).unwrap() == first,
        "a tile built again is the same part"
    );
    let err = fails(&step("tile:16"), 1);
    assert!(
        err.contains("there is no tile 16: the plan has 16 tile(s)"),
        "{err}"
    );
    for f in [&input, &lines] {
        std::fs::rename(away(f), f).unwrap();
    }
    let merged = dir.path().join("merged.cdp");
    ok(&step_with("merge", &["-o", s(&merged)]));
    ok(&cdp(&["validate", s(&merged)]));
    let direct = dir.path().join("direct.cdp");
    build_with(&base, &["-o", s(&direct)]);
    assert_same_levels(&merged, &direct, 6);
    // Parts of one plan are never merged with other options: the merge names the part.
    let other = dir.path().join("other.cdp");
    let err = fails(
        &step_with(
            "merge",
            &["-o", s(&other), "--levels", "4%,2%,1%,0.5%,0.2%,0.1%"],
        ),
        1,
    );
    assert!(
        err.contains("coarse.part is of another plan (other input or options): run the steps again from --step plan"),
        "{err}"
    );
    assert!(!other.exists());
    // A tile's part missing (the merge reads them all at once): the merge names it.
    std::fs::remove_file(parts.join("tile-5.part")).unwrap();
    let err = fails(&step_with("merge", &["-o", s(&other)]), 1);
    assert!(
        err.contains("tile-5.part does not exist: run --step tile:5 first"),
        "{err}"
    );
    assert!(!other.exists());
}

/// A grid of 1025 × 1024 points (1,049,600: just above the rule's threshold), as a float32
/// GeoTIFF.
fn million_point_grid(path: &Path) {
    let (cols, rows) = (1025usize, 1024usize);
    let data: Vec<f32> = (0..cols * rows)
        .map(|i| {
            let (x, y) = ((i % cols) as f32, (i / cols) as f32);
            // Bumps of a few cells: enough vertices for every tile to be merged.
            (x / 37.0).sin() * 20.0
                + (y / 53.0).cos() * 15.0
                + 0.01 * x
                + 2.0 * (x / 3.1).sin() * (y / 2.7).sin()
        })
        .collect();
    let transform = [0.0, 1.0, 0.0, rows as f64, 0.0, -1.0];
    cdp_io::write_geotiff(path, cols, rows, &data, transform, None, None).unwrap();
}

#[test]
fn a_million_points_are_tiled_by_default_and_the_summary_says_how_and_within_what() {
    let dir = tempfile::tempdir_in(env!("CARGO_TARGET_TMPDIR")).unwrap();
    let tif = dir.path().join("grid.tif");
    million_point_grid(&tif);
    let file = dir.path().join("auto.cdp");
    let levels = ["--levels", "2%,0.5%"];
    let mut args = vec!["build", s(&tif), "-o", s(&file), "--memory", "8GiB"];
    args.extend(levels);
    let out = ok(&cdp(&args));
    // A sixteenth of the points is 65,600, less than the smallest tile of the rule (2^18).
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    assert!(
        out.contains(&format!(
            "tiling: tiles of at most 512 × 512 points, {threads} at once (--tile-size auto, for 1,049,600 points)"
        )),
        "{out}"
    );
    assert!(out.contains("memory: budget 8.0 GiB\n"), "{out}");
    assert!(!out.contains("warning"), "{out}");
    let info = json(&cdp(&["info", s(&file), "--json"]));
    let params = &info["build_params"];
    assert_eq!(params["tiling"], "auto");
    assert_eq!(params["tile_size"], 512);
    assert_eq!(params["memory"], 8u64 << 30);
    let tiles = params["tiles"]
        .as_u64()
        .expect("a tiled build records its tiles");
    assert!(tiles >= 4, "{tiles} tiles");
    let text = ok(&cdp(&["info", s(&file)]));
    assert!(
        text.contains(&format!(
            "tiling    {tiles} tile(s) of at most 512 × 512 points"
        )),
        "{text}"
    );
    ok(&cdp(&["validate", s(&file)]));

    // Whole, on a budget below what the build is expected to need: built, with a warning
    // (on stderr, as the display is hidden), and no tiling in the file.
    let whole = dir.path().join("whole.cdp");
    let mut args = vec!["build", s(&tif), "-o", s(&whole), "--quiet"];
    args.extend(["--tile-size", "whole", "--memory", "16MiB"]);
    args.extend(levels);
    let o = cdp(&args);
    ok(&o);
    let err = stderr(&o);
    assert!(
        err.contains("warning: this build is expected to need about")
            && err.contains("more than the budget of 16.0 MiB"),
        "{err}"
    );
    let info = json(&cdp(&["info", s(&whole), "--json"]));
    assert_eq!(info["build_params"]["tiling"], "whole");
    assert!(info["build_params"]["tiles"].is_null());
    assert!(info["build_params"]["memory"].is_null());
}

#[test]
fn heights_read_from_the_input_under_a_tight_budget_give_the_same_pyramid() {
    let dir = tempfile::tempdir_in(env!("CARGO_TARGET_TMPDIR")).unwrap();
    let (cols, rows) = (301usize, 257usize);
    let data: Vec<f32> = (0..cols * rows)
        .map(|i| {
            let (x, y) = ((i % cols) as f32, (i / cols) as f32);
            (x / 17.0).sin() * 20.0 + (y / 23.0).cos() * 15.0 + (x / 3.1).sin() * (y / 2.7).sin()
        })
        .collect();
    let tif = dir.path().join("grid.tif");
    let transform = [500_000.0, 2.0, 0.0, 4_000_000.0, 0.0, -2.0];
    cdp_io::write_geotiff_tiled(&tif, cols, rows, &data, transform, Some(32633), 64).unwrap();
    let mut levels = Vec::new();
    // 309 KB of heights: held under 1 GiB, read from the file under 64 KiB.
    for (memory, read) in [("1GiB", false), ("64KiB", true)] {
        let file = dir.path().join(format!("g{memory}.cdp"));
        let args = [
            "build",
            s(&tif),
            "-o",
            s(&file),
            "--tile-size",
            "100",
            "--memory",
            memory,
            "--levels",
            "5%,1%,0.3%",
        ];
        let out = ok(&cdp(&args));
        assert_eq!(
            out.contains("heights: read from the input as needed"),
            read,
            "{out}"
        );
        ok(&cdp(&["validate", s(&file)]));
        levels.push(every_level(&file, 3));
    }
    assert!(levels[0] == levels[1], "the same levels either way");
}

#[test]
fn a_step_needs_a_tile_size_and_a_bad_one_is_named() {
    let dir = tempfile::tempdir_in(env!("CARGO_TARGET_TMPDIR")).unwrap();
    let input = data("jacksboro.tif");
    let parts = dir.path().join("parts");
    let e = fails(
        &cdp(&["build", s(&input), "--parts", s(&parts), "--step", "plan"]),
        1,
    );
    assert!(e.contains("--step needs --tile-size N"), "{e}");
    let e = fails(&cdp(&["build", s(&input), "--memory", "lots"]), 2);
    assert!(e.contains("--memory"), "{e}");
}
