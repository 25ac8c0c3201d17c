//! `cdp extract --format glb|gltf`: the Khronos glTF validator (npm `gltf-validator`, in
//! tests/gltf-validator, installed by scripts/test.sh) reports no error, and the file, decoded
//! here from its bytes, is the level of `cdp extract --format json`: positions plus the
//! node's offset within 1 mm of the vertices, the triangles' indices, the constraint edges as
//! lines of their kind.
mod common;

use common::*;
use serde_json::Value;
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::Command;

fn validator_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/gltf-validator")
}

/// The validator's report on `file`.
fn validate(file: &Path) -> Value {
    let dir = validator_dir();
    assert!(
        dir.join("node_modules/gltf-validator/package.json")
            .exists(),
        "the glTF validator is not installed in {}: run scripts/test.sh (it installs it with \
         npm ci)",
        dir.display()
    );
    let out = Command::new("node")
        .arg(dir.join("validate.mjs"))
        .arg(file)
        .output()
        .expect("node runs (scripts/test.sh installs it)");
    assert!(
        out.status.success(),
        "the validator failed on {}: {}",
        file.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

#[track_caller]
fn assert_no_errors(file: &Path) {
    let report = validate(file);
    let issues = &report["issues"];
    assert_eq!(
        issues["numErrors"],
        0,
        "{}: {}",
        file.display(),
        issues["messages"]
    );
    assert_eq!(
        issues["numWarnings"],
        0,
        "{}: {}",
        file.display(),
        issues["messages"]
    );
}

/// The JSON and the binary buffer of a .glb (read by the GLB layout of the glTF 2.0
/// specification) or of a .gltf and the .bin its buffer names.
fn decode(file: &Path) -> (Value, Vec<u8>) {
    let bytes = std::fs::read(file).unwrap();
    let u32_at = |i: usize| u32::from_le_bytes(bytes[i..i + 4].try_into().unwrap()) as usize;
    if file.extension().unwrap() == "glb" {
        assert_eq!(&bytes[0..4], b"glTF");
        assert_eq!(u32_at(4), 2);
        assert_eq!(u32_at(8), bytes.len());
        let json_len = u32_at(12);
        assert_eq!(&bytes[16..20], b"JSON");
        let json: Value = serde_json::from_slice(&bytes[20..20 + json_len]).unwrap();
        let bin_at = 20 + json_len;
        let bin_len = u32_at(bin_at);
        assert_eq!(&bytes[bin_at + 4..bin_at + 8], b"BIN\0");
        let bin = bytes[bin_at + 8..bin_at + 8 + bin_len].to_vec();
        (json, bin)
    } else {
        let json: Value = serde_json::from_slice(&bytes).unwrap();
        let uri = json["buffers"][0]["uri"].as_str().unwrap();
        assert!(!uri.contains('/'), "the .bin is beside the .gltf: {uri}");
        let bin = std::fs::read(file.with_file_name(percent_decoded(uri))).unwrap();
        (json, bin)
    }
}

/// A relative URI's path as a file name (%XX decoded).
fn percent_decoded(uri: &str) -> String {
    let b = uri.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'%' {
            out.push(u8::from_str_radix(&uri[i + 1..i + 3], 16).unwrap());
            i += 3;
        } else {
            out.push(b[i]);
            i += 1;
        }
    }
    String::from_utf8(out).unwrap()
}

/// The values of accessor `i`, as f64 (floats, unsigned shorts or ints).
fn accessor(json: &Value, bin: &[u8], i: &Value) -> (Vec<f64>, u64) {
    let a = &json["accessors"][i.as_u64().unwrap() as usize];
    let view = &json["bufferViews"][a["bufferView"].as_u64().unwrap() as usize];
    let start = view["byteOffset"].as_u64().unwrap_or(0) + a["byteOffset"].as_u64().unwrap_or(0);
    let per = match a["type"].as_str().unwrap() {
        "SCALAR" => 1,
        "VEC3" => 3,
        t => panic!("accessor type {t}"),
    };
    let n = a["count"].as_u64().unwrap() * per;
    let ty = a["componentType"].as_u64().unwrap();
    let size = match ty {
        5123 => 2,
        5125 | 5126 => 4,
        t => panic!("component type {t}"),
    };
    let at = |k: u64| &bin[(start + k * size) as usize..(start + (k + 1) * size) as usize];
    let values = (0..n)
        .map(|k| match ty {
            5123 => u16::from_le_bytes(at(k).try_into().unwrap()) as f64,
            5125 => u32::from_le_bytes(at(k).try_into().unwrap()) as f64,
            _ => f32::from_le_bytes(at(k).try_into().unwrap()) as f64,
        })
        .collect();
    (values, ty)
}

/// Checks the glTF `file` against the level's JSON `j`; returns the index component type.
#[track_caller]
fn assert_is_level(file: &Path, j: &Value) -> u64 {
    assert_no_errors(file);
    let (g, bin) = decode(file);
    let vertices = json_vertices(j);
    let node = &g["nodes"][g["scenes"][g["scene"].as_u64().unwrap() as usize]["nodes"][0]
        .as_u64()
        .unwrap() as usize];
    assert_eq!(node["extras"]["level"], j["level"]);
    let offset: Vec<f64> = node["extras"]["offset"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    let mesh = &g["meshes"][node["mesh"].as_u64().unwrap() as usize];
    let primitives = mesh["primitives"].as_array().unwrap();
    let surface = &primitives[0];
    assert_eq!(surface["mode"].as_u64().unwrap_or(4), 4, "TRIANGLES");

    // Positions plus the offset: the level's vertices, within 1 mm.
    let (pos, _) = accessor(&g, &bin, &surface["attributes"]["POSITION"]);
    assert_eq!(pos.len(), 3 * vertices.len());
    for (k, (id, v)) in vertices.iter().enumerate() {
        for c in 0..3 {
            let d = (pos[3 * k + c] + offset[c] - v[c]).abs();
            assert!(d <= 1e-3, "vertex {id} coordinate {c}: off by {d}");
        }
    }

    // Normals: unit, upward (the triangles are counter-clockwise seen from above).
    let (normals, _) = accessor(&g, &bin, &surface["attributes"]["NORMAL"]);
    assert_eq!(normals.len(), pos.len());
    for n in normals.chunks(3) {
        let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
        assert!((len - 1.0).abs() < 1e-5 && n[2] > 0.0, "normal {n:?}");
    }

    // Indices: 3 × triangles, the level's triangles in order.
    let (idx, ty) = accessor(&g, &bin, &surface["indices"]);
    let triangles = j["triangles"].as_array().unwrap();
    assert_eq!(idx.len(), 3 * triangles.len());
    for (t, want) in idx.chunks(3).zip(triangles) {
        let got: Vec<u64> = t.iter().map(|&i| vertices[i as usize].0).collect();
        let want: Vec<u64> = want
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_u64().unwrap())
            .collect();
        assert_eq!(got, want);
    }

    // Lines: the level's constraint edges, each once, in the primitive of its kind.
    let mut lines = Vec::new();
    for p in &primitives[1..] {
        assert_eq!(p["mode"], 1, "LINES");
        assert_eq!(
            p["attributes"]["POSITION"],
            surface["attributes"]["POSITION"]
        );
        let kind = p["extras"]["kind"].as_str().unwrap().to_string();
        let (idx, line_ty) = accessor(&g, &bin, &p["indices"]);
        assert_eq!(line_ty, ty);
        for e in idx.chunks(2) {
            let (a, b) = (vertices[e[0] as usize].0, vertices[e[1] as usize].0);
            lines.push((a.min(b), a.max(b), kind.clone()));
        }
    }
    lines.sort();
    assert_eq!(lines, json_constraints(j), "{}", file.display());
    ty
}

#[test]
fn glb_and_gltf_are_valid_and_the_level_with_its_breaklines() {
    let dir = tempfile::tempdir_in(env!("CARGO_TARGET_TMPDIR")).unwrap();
    let file = build_valley(dir.path());
    let mut kinds = BTreeSet::new();
    for (level, window) in VALLEY_EXTRACTS {
        let mut args = vec!["extract", s(&file), "--level", level];
        args.extend(window);
        let j = json(&cdp(&[&args[..], &["--format", "json"]].concat()));
        assert!(!j["constraints"].as_array().unwrap().is_empty());
        for c in j["constraints"].as_array().unwrap() {
            kinds.insert(c[2].as_str().unwrap().to_string());
        }
        // The format from the extension.
        for ext in ["glb", "gltf"] {
            let out = dir.path().join(format!("level {level}.{ext}"));
            ok(&cdp(&[&args[..], &["-o", s(&out)]].concat()));
            assert_eq!(assert_is_level(&out, &j), 5123, "unsigned short indices");
        }
        // A .glb to standard output is the same file.
        let stdout = cdp(&[&args[..], &["--format", "glb"]].concat());
        assert!(stdout.status.success(), "{}", stderr(&stdout));
        let written = std::fs::read(dir.path().join(format!("level {level}.glb"))).unwrap();
        assert!(stdout.stdout == written);
    }
    assert_eq!(kinds, BTreeSet::from(["generalized".into(), "real".into()]));

    // The window's centre is the offset; the CRS is recorded with it.
    let out = dir.path().join("w.glb");
    ok(&cdp(&[
        "extract",
        s(&file),
        "--level",
        "2",
        "--bbox",
        "500000,5200000,501000,5202000",
        "-o",
        s(&out),
    ]));
    let extras = &decode(&out).0["nodes"][0]["extras"];
    assert_eq!(extras["offset"][0], 500500.0);
    assert_eq!(extras["offset"][1], 5201000.0);
    assert_eq!(extras["crs"], "EPSG:32633");

    // A .gltf needs -o (its .bin is a file of its own).
    let e = fails(
        &cdp(&["extract", s(&file), "--level", "1", "--format", "gltf"]),
        1,
    );
    assert!(e.contains("-o FILE.gltf"), "{e}");
}

#[test]
fn glb_indices_are_unsigned_int_when_a_level_has_more_than_65535_vertices() {
    let dir = tempfile::tempdir_in(env!("CARGO_TARGET_TMPDIR")).unwrap();
    let file = dir.path().join("jacksboro.cdp");
    ok(&cdp(&[
        "build",
        s(&data("jacksboro.tif")),
        "--breaklines",
        s(&data("jacksboro-streams.geojson")),
        "--levels",
        "20,0.5",
        "-o",
        s(&file),
    ]));
    let j = json(&cdp(&["extract", s(&file), "--level", "1"]));
    assert!(j["vertices"].as_array().unwrap().len() > 65535);
    let out = dir.path().join("l1.glb");
    ok(&cdp(&["extract", s(&file), "--level", "1", "-o", s(&out)]));
    assert_eq!(assert_is_level(&out, &j), 5125);
}
