//! `cdp build --tile-size`: divide & conquer through the binary.
mod common;

use common::*;
use std::path::Path;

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
        let every_level: Vec<String> = (0..6)
            .map(|k| {
                let k = k.to_string();
                ok(&cdp(&[
                    "extract",
                    s(&file),
                    "--level",
                    &k,
                    "--format",
                    "json",
                ]))
            })
            .collect();
        levels.push(every_level);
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
        1,
    );
    assert!(err.contains("--tile-size must be at least 2"), "{err}");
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
