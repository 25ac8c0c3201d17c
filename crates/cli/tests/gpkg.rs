//! `cdp extract --format gpkg`: GDAL (Debian gdal-bin and python3-gdal, installed by
//! scripts/test.sh) opens the GeoPackage and reports the layers, feature counts, geometry
//! types and CRS expected; GDAL's GeoPackage validator (validate_gpkg) finds nothing wrong;
//! the features GDAL reads back (ogr2ogr to GeoJSON) are the level's triangles and constraint
//! edges of `cdp extract --format json`, with the edges' lifetimes.
mod common;

use common::*;
use serde_json::Value;
use std::collections::HashMap;
use std::path::Path;
use std::process::Command;

/// Runs a GDAL tool, which must succeed; its standard output.
#[track_caller]
fn gdal(tool: &str, args: &[&str]) -> String {
    let out = Command::new(tool).args(args).output().unwrap_or_else(|e| {
        panic!("{tool} does not run ({e}): scripts/test.sh installs Debian's gdal-bin")
    });
    assert!(
        out.status.success(),
        "{tool} {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !err.contains("Warning") && !err.contains("ERROR"),
        "{tool} {args:?}: {err}"
    );
    String::from_utf8(out.stdout).unwrap()
}

/// `ogrinfo -so` of one layer: (geometry type, feature count, the text).
fn layer_summary(file: &Path, layer: &str) -> (String, u64, String) {
    let text = gdal("ogrinfo", &["-ro", "-so", s(file), layer]);
    let field = |name: &str| {
        text.lines()
            .find_map(|l| l.strip_prefix(name))
            .unwrap_or_else(|| panic!("no {name} in {text}"))
            .trim()
            .to_string()
    };
    let count = field("Feature Count:").parse().unwrap();
    (field("Geometry:"), count, text)
}

/// The layer names ogrinfo lists, with their geometry types.
fn layers(file: &Path) -> Vec<String> {
    gdal("ogrinfo", &["-ro", "-q", s(file)])
        .lines()
        .filter_map(|l| l.split_once(": ").map(|(_, rest)| rest.to_string()))
        .collect()
}

/// A layer as GDAL reads it, as GeoJSON features.
fn features(file: &Path, layer: &str) -> Vec<Value> {
    let out = file.with_file_name(format!("{layer}.geojson"));
    let _ = std::fs::remove_file(&out);
    gdal(
        "ogr2ogr",
        &[
            "-f",
            "GeoJSON",
            "-lco",
            "COORDINATE_PRECISION=9",
            s(&out),
            s(file),
            layer,
        ],
    );
    let v: Value = serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();
    v["features"].as_array().unwrap().clone()
}

#[track_caller]
fn assert_valid_gpkg(file: &Path) {
    let out = Command::new("/usr/bin/python3")
        .args(["-m", "osgeo_utils.samples.validate_gpkg", s(file)])
        .output()
        .expect("python3 runs");
    assert!(
        out.status.success() && out.stdout.is_empty() && out.stderr.is_empty(),
        "validate_gpkg {}: {}{}",
        file.display(),
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

#[track_caller]
fn assert_close(got: &Value, want: [f64; 3]) {
    for (c, w) in want.iter().enumerate() {
        let g = got[c].as_f64().unwrap();
        assert!((g - w).abs() <= 1e-6, "{got} against {want:?}");
    }
}

/// The triangles of layer `level_K` are those of the JSON level `j`, corner by corner.
#[track_caller]
fn assert_triangles(file: &Path, j: &Value) {
    let k = j["level"].as_u64().unwrap();
    let vertices: HashMap<u64, [f64; 3]> = json_vertices(j).into_iter().collect();
    let want = j["triangles"].as_array().unwrap();
    let got = features(file, &format!("level_{k}"));
    assert_eq!(got.len(), want.len());
    for (f, t) in got.iter().zip(want) {
        assert_eq!(f["geometry"]["type"], "Polygon");
        let ring = f["geometry"]["coordinates"][0].as_array().unwrap();
        assert_eq!(ring.len(), 4, "a closed triangle");
        for (c, id) in t.as_array().unwrap().iter().chain([&t[0]]).enumerate() {
            assert_close(&ring[c], vertices[&id.as_u64().unwrap()]);
        }
    }
}

/// The edges layer's features as (a, b, kind, first level, last level), their coordinates
/// checked against `vertices` (every level's, by point id).
fn edges(file: &Path, vertices: &HashMap<u64, [f64; 3]>) -> Vec<(u64, u64, String, u64, u64)> {
    features(file, "constraint_edges")
        .iter()
        .map(|f| {
            let p = &f["properties"];
            let u = |name: &str| p[name].as_u64().unwrap();
            let line = f["geometry"]["coordinates"].as_array().unwrap();
            assert_eq!(f["geometry"]["type"], "LineString");
            assert_close(&line[0], vertices[&u("a")]);
            assert_close(&line[1], vertices[&u("b")]);
            let (a, b) = (u("a"), u("b"));
            (
                a.min(b),
                a.max(b),
                p["kind"].as_str().unwrap().to_string(),
                u("first_level"),
                u("last_level"),
            )
        })
        .collect()
}

/// The edges alive at level `k`, as `json_constraints` gives them.
fn alive_at(edges: &[(u64, u64, String, u64, u64)], k: u64) -> Vec<(u64, u64, String)> {
    let mut out: Vec<_> = edges
        .iter()
        .filter(|e| e.3 <= k && k <= e.4)
        .map(|e| (e.0, e.1, e.2.clone()))
        .collect();
    out.sort();
    out
}

#[test]
fn all_levels_gpkg_opens_in_gdal_with_every_level_its_edges_and_the_crs() {
    let dir = tempfile::tempdir_in(env!("CARGO_TARGET_TMPDIR")).unwrap();
    let file = build_valley(dir.path());
    let info = json(&cdp(&["info", s(&file), "--json"]));
    let levels = info["levels"].as_array().unwrap();
    let out = dir.path().join("valley.gpkg");
    // The format from the extension.
    ok(&cdp(&["extract", s(&file), "--all-levels", "-o", s(&out)]));
    assert_valid_gpkg(&out);

    let mut want_layers: Vec<String> = (0..levels.len())
        .map(|k| format!("level_{k} (3D Polygon)"))
        .collect();
    want_layers.push("constraint_edges (3D Line String)".into());
    assert_eq!(layers(&out), want_layers);

    let mut all_vertices = HashMap::new();
    let mut per_level = Vec::new();
    for (k, l) in levels.iter().enumerate() {
        let (geometry, count, text) = layer_summary(&out, &format!("level_{k}"));
        assert_eq!(geometry, "3D Polygon");
        assert_eq!(count, l["triangles"].as_u64().unwrap());
        assert!(text.contains("ID[\"EPSG\",32633]]"), "{text}");
        let j = json(&cdp(&["extract", s(&file), "--level", &k.to_string()]));
        assert_triangles(&out, &j);
        all_vertices.extend(json_vertices(&j));
        per_level.push(json_constraints(&j));
    }

    // Every stored constraint edge once, alive exactly at the levels that have it.
    let (geometry, count, text) = layer_summary(&out, "constraint_edges");
    assert_eq!(geometry, "3D Line String");
    assert_eq!(count, info["totals"]["constraints"].as_u64().unwrap());
    assert!(text.contains("ID[\"EPSG\",32633]]"), "{text}");
    let edges = edges(&out, &all_vertices);
    for (k, want) in per_level.iter().enumerate() {
        assert!(!want.is_empty());
        assert_eq!(&alive_at(&edges, k as u64), want, "level {k}");
    }
    assert!(edges.iter().any(|e| e.2 == "real") && edges.iter().any(|e| e.2 == "generalized"));
}

#[test]
fn one_level_in_a_window_is_a_gpkg_of_that_level_and_its_edges() {
    let dir = tempfile::tempdir_in(env!("CARGO_TARGET_TMPDIR")).unwrap();
    let file = build_valley(dir.path());
    let (level, window) = VALLEY_EXTRACTS[2];
    let window = window.unwrap();
    let j = json(&cdp(&["extract", s(&file), "--level", level, window]));
    let out = dir.path().join("window.gpkg");
    ok(&cdp(&[
        "extract",
        s(&file),
        "--level",
        level,
        window,
        "--format",
        "gpkg",
        "-o",
        s(&out),
    ]));
    assert_valid_gpkg(&out);
    assert_eq!(
        layers(&out),
        [
            format!("level_{level} (3D Polygon)"),
            "constraint_edges (3D Line String)".into()
        ]
    );
    let (_, count, _) = layer_summary(&out, &format!("level_{level}"));
    assert_eq!(count as usize, j["triangles"].as_array().unwrap().len());
    assert_triangles(&out, &j);
    let vertices = json_vertices(&j).into_iter().collect();
    let edges = edges(&out, &vertices);
    let k: u64 = level.parse().unwrap();
    assert!(edges.iter().all(|e| e.3 <= k && k <= e.4));
    assert_eq!(alive_at(&edges, k), json_constraints(&j));

    // Replaced when it exists (as the other formats are), atomically: no file is left
    // beside it.
    ok(&cdp(&["extract", s(&file), "--level", "0", "-o", s(&out)]));
    assert_eq!(layers(&out)[0], "level_0 (3D Polygon)");
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .filter(|n| n.contains("tmp"))
        .collect();
    assert!(names.is_empty(), "{names:?}");

    // A GeoPackage is a file; --all-levels needs a format that holds several levels.
    let e = fails(
        &cdp(&["extract", s(&file), "--level", "1", "--format", "gpkg"]),
        1,
    );
    assert!(e.contains("-o FILE.gpkg"), "{e}");
    let e = fails(
        &cdp(&[
            "extract",
            s(&file),
            "--all-levels",
            "-o",
            s(&dir.path().join("a.glb")),
        ]),
        1,
    );
    assert!(
        e.contains("only --format gpkg") && e.contains("glb holds one level"),
        "{e}"
    );
    let e = fails(&cdp(&["extract", s(&file)]), 2);
    assert!(e.contains("--level"), "{e}");
}

#[test]
fn gpkg_crs_is_epsg_4326_or_the_inputs_wkt() {
    let dir = tempfile::tempdir_in(env!("CARGO_TARGET_TMPDIR")).unwrap();
    // The GeoTIFF says EPSG:4326; the ESRI ASCII grid's .prj is an (ESRI) WKT, which GDAL
    // reads as WGS 84 from the definition in gpkg_spatial_ref_sys.
    let prj = std::fs::read_to_string(data("jacksboro.prj")).unwrap();
    for (input, srs_id, want) in [
        ("jacksboro.tif", 4326, "ID[\"EPSG\",4326]]"),
        ("jacksboro.asc", 100000, "GEOGCRS[\"WGS 84\""),
    ] {
        let file = dir.path().join(format!("{input}.cdp"));
        ok(&cdp(&[
            "build",
            s(&data(input)),
            "--levels",
            "20",
            "-o",
            s(&file),
        ]));
        let out = dir.path().join(format!("{input}.gpkg"));
        ok(&cdp(&["extract", s(&file), "--level", "0", "-o", s(&out)]));
        assert_valid_gpkg(&out);
        let (_, count, text) = layer_summary(&out, "level_0");
        assert!(count > 0);
        assert!(text.contains(want), "{input}: {text}");
        let sql = concat!(
            "SELECT g.srs_id, s.definition FROM gpkg_geometry_columns AS g",
            " JOIN gpkg_spatial_ref_sys AS s ON s.srs_id = g.srs_id WHERE g.table_name = 'level_0'"
        );
        let rows = gdal("ogrinfo", &["-ro", s(&out), "-sql", sql]);
        assert!(
            rows.contains(&format!("srs_id (Integer64) = {srs_id}")),
            "{rows}"
        );
        if srs_id == 100000 {
            assert!(rows.contains(prj.trim()), "{rows}");
        }
    }
}
