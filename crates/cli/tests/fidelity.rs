//! `cdp fidelity` on the valley sample: a pyramid built with its breaklines (through the
//! library: `cdp build` takes no breaklines), generalization on and off.

mod common;

use cdp_pyramid::breaklines::Line;
use cdp_pyramid::fidelity::{fidelity, FidelityOptions};
use cdp_pyramid::{build, BuildOptions, LevelSpec};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use common::{cdp, data, ok, s};

const LEVELS: &str = "5%,2%,1%,0.5%,0.2%,0.1%";

fn lines() -> Vec<Line> {
    cdp_io::read_breaklines(&data("valley-breaklines.geojson"))
        .unwrap()
        .lines
        .into_iter()
        .map(Line::from)
        .collect()
}

struct Files {
    _dir: tempfile::TempDir,
    on: PathBuf,
    off: PathBuf,
}

/// valley.tif with its breaklines, generalization on and off, written once for all tests.
fn files() -> &'static Files {
    static F: OnceLock<Files> = OnceLock::new();
    F.get_or_init(|| {
        let dir = tempfile::tempdir_in(env!("CARGO_TARGET_TMPDIR")).unwrap();
        let cloud = cdp_io::read_points(&data("valley.tif"), &Default::default()).unwrap();
        let mut paths = Vec::new();
        for generalize in [true, false] {
            let mut o = BuildOptions {
                levels: LEVELS.parse::<LevelSpec>().unwrap(),
                breaklines: lines(),
                ..Default::default()
            };
            o.generalize.enabled = generalize;
            let p = build(&cloud.points, &o, &mut |_| {}).unwrap();
            let path = dir
                .path()
                .join(if generalize { "on.cdp" } else { "off.cdp" });
            cdp_store::write_pyramid(&path, &p, &Default::default(), &mut |_, _, _| {}).unwrap();
            paths.push(path);
        }
        let off = paths.pop().unwrap();
        let on = paths.pop().unwrap();
        Files { _dir: dir, on, off }
    })
}

fn fidelity_json(file: &Path) -> Value {
    let bl = data("valley-breaklines.geojson");
    let out = ok(&cdp(&[
        "fidelity",
        s(file),
        "--breaklines",
        s(&bl),
        "--json",
    ]));
    serde_json::from_str(&out).expect("valid JSON")
}

#[test]
fn json_matches_the_library_and_generalization_covers_more() {
    let f = files();
    let on = fidelity_json(&f.on);
    let off = fidelity_json(&f.off);
    assert_eq!(on["file"], s(&f.on));
    assert_eq!(
        on["breaklines"],
        serde_json::json!([s(&data("valley-breaklines.geojson"))])
    );
    assert_eq!(on["samples_per_segment"], 16);
    // The same figures as the library on the pyramid read back.
    let p = cdp_store::Store::open(&f.on)
        .unwrap()
        .read_pyramid()
        .unwrap();
    let lib = fidelity(&p, &lines(), &FidelityOptions::default());
    let levels = on["levels"].as_array().unwrap();
    assert_eq!(levels.len(), 6);
    assert_eq!(
        levels,
        &serde_json::to_value(&lib).unwrap().as_array().unwrap()[..]
    );
    for (k, (a, b)) in levels
        .iter()
        .zip(off["levels"].as_array().unwrap())
        .enumerate()
    {
        eprintln!(
            "level {k}: eps {:.3} max {:.3}/{:.3} rms {:.3}/{:.3} covered {:.3}/{:.3} uphill {}/{} (on/off)",
            a["epsilon"].as_f64().unwrap(),
            a["max_deviation"].as_f64().unwrap(),
            b["max_deviation"].as_f64().unwrap(),
            a["rms_deviation"].as_f64().unwrap(),
            b["rms_deviation"].as_f64().unwrap(),
            a["covered_share"].as_f64().unwrap(),
            b["covered_share"].as_f64().unwrap(),
            a["uphill_steps"],
            b["uphill_steps"],
        );
        assert_eq!(a["level"], k);
        assert_eq!(a["lines"], 3);
        assert_eq!(a["skipped_lines"], 0);
        assert_eq!(a["outside_samples"], 0);
        // The river falls monotonically; the ridge crest falls in file order but climbs
        // by more than ε/10 in places (rough); the lake shore is a ring.
        assert_eq!(a["falling_lines"], 1);
        assert_eq!(a["rough_lines"], 1);
        assert_eq!(b["generalized_constraints"], 0);
        let share = |j: &Value| j["covered_share"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&share(a)));
        assert!(share(a) >= share(b), "level {k}");
    }
    assert!(levels[0]["generalized_constraints"].as_u64().unwrap() > 0);
    let rms = |j: &Value| j["rms_deviation"].as_f64().unwrap();
    assert!(rms(&levels[5]) < rms(&levels[0]));
}

#[test]
fn table_has_a_row_per_level() {
    let f = files();
    let bl = data("valley-breaklines.geojson");
    let out = ok(&cdp(&[
        "fidelity",
        s(&f.on),
        "--breaklines",
        s(&bl),
        "--breaklines",
        s(&bl),
        "--samples",
        "8",
    ]));
    eprintln!("{out}");
    assert!(out.contains("valley-breaklines.geojson, "));
    assert!(out.contains("6 read, 6 measured (2 falling at level 0), 0 skipped"));
    assert!(out.contains("8 per segment"));
    let header = out
        .lines()
        .find(|l| l.starts_with("level"))
        .expect("a table");
    for col in [
        "ε",
        "triangles",
        "max dev",
        "RMS dev",
        "covered %",
        "uphill steps",
    ] {
        assert!(header.contains(col), "{header}");
    }
    let rows: Vec<&str> = out
        .lines()
        .skip_while(|l| !l.starts_with("level"))
        .skip(1)
        .take_while(|l| !l.is_empty())
        .collect();
    assert_eq!(rows.len(), 6, "{out}");
    for (k, r) in rows.iter().enumerate() {
        assert!(r.starts_with(&k.to_string()), "{r}");
    }
}

#[test]
fn bad_arguments_are_refused() {
    let f = files();
    let bl = data("valley-breaklines.geojson");
    // Too few samples: a usage error.
    let o = cdp(&[
        "fidelity",
        s(&f.on),
        "--breaklines",
        s(&bl),
        "--samples",
        "4",
    ]);
    assert_eq!(o.status.code(), Some(2));
    // No breaklines: a usage error.
    let o = cdp(&["fidelity", s(&f.on)]);
    assert_eq!(o.status.code(), Some(2));
    // A missing breakline file: an error naming it.
    let o = cdp(&["fidelity", s(&f.on), "--breaklines", "no-such.geojson"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("no-such.geojson"));
}
