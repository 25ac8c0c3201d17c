//! `cdp build --tile-size`: divide & conquer through the binary.
mod common;

use common::*;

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
