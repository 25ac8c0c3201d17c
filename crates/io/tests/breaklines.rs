//! Breakline readers: the shipped GeoJSON samples, GeoJSON and shapefiles written in a tempdir,
//! and every error naming the file and the place.

use std::path::{Path, PathBuf};

use cdp_io::{read_breaklines, Breakline, BreaklineSet, FeaturePlace, ReadError};
use shapefile::dbase::{self, FieldValue};
use shapefile::{Point, PointM, PointZ, Polygon, PolygonRing, Polyline, PolylineM, PolylineZ};

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../data")
        .join(name)
}

fn write(dir: &tempfile::TempDir, name: &str, text: &str) -> PathBuf {
    let path = dir.path().join(name);
    std::fs::write(&path, text).unwrap();
    path
}

fn read_ok(path: &Path) -> BreaklineSet {
    read_breaklines(path).unwrap_or_else(|e| panic!("reading {}: {e}", path.display()))
}

/// The error message, checked to name the file.
fn err_msg(path: &Path) -> String {
    let e = read_breaklines(path).expect_err("expected an error");
    let msg = e.to_string();
    let name = path.file_name().unwrap().to_str().unwrap();
    assert!(msg.contains(name), "message does not name the file: {msg}");
    assert_eq!(e.path(), path);
    msg
}

/// Writes `text` as a GeoJSON file and returns the error message (checked to name the file).
fn geojson_err(text: &str) -> String {
    let d = tempfile::tempdir().unwrap();
    let path = write(&d, "bad.geojson", text);
    err_msg(&path)
}

/// Checks that `text`, as a GeoJSON file, is refused with a message that contains `want`.
fn assert_geojson_err(text: &str, want: &str) {
    let msg = geojson_err(text);
    assert!(msg.contains(want), "{msg}");
}

/// Checks that a file of one feature with `geometry` (and `extra` members) is refused with a
/// message that contains `want`.
fn assert_feature_err(geometry: &str, extra: &str, want: &str) {
    assert_geojson_err(&feature(geometry, extra), want);
}

fn geojson_ok(text: &str) -> BreaklineSet {
    let d = tempfile::tempdir().unwrap();
    let path = write(&d, "lines.geojson", text);
    read_ok(&path)
}

fn xy(line: &Breakline) -> Vec<[f64; 2]> {
    line.vertices.iter().map(|v| [v[0], v[1]]).collect()
}

fn fc(features: &[&str]) -> String {
    format!(
        r#"{{"type":"FeatureCollection","features":[{}]}}"#,
        features.join(",")
    )
}

fn feature(geometry: &str, extra: &str) -> String {
    format!(r#"{{"type":"Feature"{extra},"properties":{{}},"geometry":{geometry}}}"#)
}

// ---------------------------------------------------------------- shipped samples

#[test]
fn valley_breaklines() {
    let path = data("valley-breaklines.geojson");
    let set = read_ok(&path);
    assert_eq!(set.crs.as_deref(), Some("EPSG:32633"));
    assert_eq!(set.source, path.display().to_string());
    assert_eq!(set.lines.len(), 3);
    for (i, l) in set.lines.iter().enumerate() {
        assert_eq!(l.id, i as i64);
        assert_eq!(l.feature_index, i);
        assert_eq!(l.part, 0);
        assert!(l.has_z);
        assert!(l.vertices.iter().all(|v| v.iter().all(|c| c.is_finite())));
    }
    let labels: Vec<_> = set.lines.iter().map(|l| l.label.as_deref()).collect();
    assert_eq!(
        labels,
        [
            Some("river centreline (thalweg)"),
            Some("ridge crest"),
            Some("lake shoreline")
        ]
    );

    let river = &set.lines[0];
    assert_eq!(river.vertices.len(), 286);
    assert!(!river.closed);
    assert_eq!(river.vertices[0], [500000.0, 5201274.384159741, 376.0]);
    assert!(
        river.vertices.windows(2).all(|w| w[1][2] < w[0][2]),
        "river z is not strictly decreasing"
    );
    assert_eq!(river.segment_count(), 285);

    let ridge = &set.lines[1];
    assert_eq!(ridge.vertices.len(), 137);
    assert!(!ridge.closed);

    let lake = &set.lines[2];
    assert!(lake.closed);
    assert_eq!(lake.vertices.len(), 96);
    assert_ne!(lake.vertices[0], lake.vertices[95]);
    assert_eq!(lake.segment_count(), 96);
    assert_eq!(lake.segments().last(), Some((95, 0)));
}

#[test]
fn jacksboro_streams() {
    let path = data("jacksboro-streams.geojson");
    let set = read_ok(&path);
    assert_eq!(set.crs.as_deref(), Some("urn:ogc:def:crs:OGC:1.3:CRS84"));
    assert_eq!(set.lines.len(), 45);
    let total: usize = set.lines.iter().map(|l| l.vertices.len()).sum();
    assert_eq!(total, 2194);
    assert!(set
        .lines
        .iter()
        .all(|l| l.has_z && !l.closed && l.part == 0));

    // The ids are those of the `id` property, also once the `id` members are removed.
    let mut json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    let features = json["features"].as_array_mut().unwrap();
    let prop_ids: Vec<i64> = features
        .iter()
        .map(|f| f["properties"]["id"].as_i64().unwrap())
        .collect();
    let ids: Vec<i64> = set.lines.iter().map(|l| l.id).collect();
    assert_eq!(ids, prop_ids);
    // Reverse the property ids so that they differ from the indices.
    for f in features.iter_mut() {
        f.as_object_mut().unwrap().remove("id");
        let id = f["properties"]["id"].as_i64().unwrap();
        f["properties"]["id"] = serde_json::json!(1000 - id);
    }
    let d = tempfile::tempdir().unwrap();
    let p2 = write(&d, "streams.json", &json.to_string());
    let set2 = read_ok(&p2);
    let ids2: Vec<i64> = set2.lines.iter().map(|l| l.id).collect();
    let want: Vec<i64> = prop_ids.iter().map(|i| 1000 - i).collect();
    assert_eq!(ids2, want);
    for (a, b) in set.lines.iter().zip(&set2.lines) {
        assert_eq!(a.vertices, b.vertices);
    }
}

// ---------------------------------------------------------------- GeoJSON written here

#[test]
fn polygon_with_hole_and_multilinestring() {
    let poly = r#"{"type":"Polygon","coordinates":[
        [[0,0,1],[10,0,2],[10,10,3],[0,10,4],[0,0,1]],
        [[2,2,5],[2,4,5],[4,4,5],[2,2,5]]]}"#;
    let multi = r#"{"type":"MultiLineString","coordinates":[
        [[20,0,1],[21,0,2],[21,0,2],[22,1,3]],
        [[30,0,0],[31,1,1]]]}"#;
    let text = fc(&[
        &feature(poly, r#","id":"7""#),
        &feature(multi, r#","id":"shore""#),
    ]);
    let set = geojson_ok(&text);
    assert_eq!(set.crs, None);
    assert_eq!(set.lines.len(), 4);

    let outer = &set.lines[0];
    assert_eq!((outer.id, outer.feature_index, outer.part), (7, 0, 0));
    assert_eq!(outer.label, None);
    assert!(outer.closed && outer.has_z);
    assert_eq!(
        outer.vertices,
        [[0., 0., 1.], [10., 0., 2.], [10., 10., 3.], [0., 10., 4.]]
    );
    let hole = &set.lines[1];
    assert_eq!((hole.id, hole.feature_index, hole.part), (7, 0, 1));
    assert!(hole.closed);
    assert_eq!(xy(hole), [[2., 2.], [2., 4.], [4., 4.]]);

    let a = &set.lines[2];
    assert_eq!((a.id, a.feature_index, a.part), (1, 1, 0));
    assert_eq!(a.label.as_deref(), Some("shore"));
    assert!(!a.closed);
    // The consecutive duplicate is kept.
    assert_eq!(a.vertices.len(), 4);
    assert_eq!(a.vertices[1], a.vertices[2]);
    assert_eq!(a.segment_count(), 3);
    let b = &set.lines[3];
    assert_eq!((b.id, b.feature_index, b.part), (1, 1, 1));
    assert_eq!(b.vertices, [[30., 0., 0.], [31., 1., 1.]]);
}

#[test]
fn multipolygon_and_nested_geometry_collection() {
    let g = r#"{"type":"GeometryCollection","geometries":[
        {"type":"LineString","coordinates":[[0,0],[1,1]]},
        {"type":"GeometryCollection","geometries":[
            {"type":"MultiPolygon","coordinates":[
                [[[0,0],[1,0],[1,1],[0,0]]],
                [[[5,5],[6,5],[6,6]], [[5.2,5.1],[5.8,5.1],[5.8,5.7],[5.2,5.1]]]]}]},
        {"type":"LineString","coordinates":[[9,9],[8,8]]}]}"#;
    let set = geojson_ok(&feature(g, r#","id":3"#));
    let parts: Vec<_> = set
        .lines
        .iter()
        .map(|l| (l.id, l.feature_index, l.part, l.closed, l.vertices.len()))
        .collect();
    assert_eq!(
        parts,
        [
            (3, 0, 0, false, 2),
            (3, 0, 1, true, 3),
            // A ring that does not repeat its first vertex is closed all the same.
            (3, 0, 2, true, 3),
            (3, 0, 3, true, 3),
            (3, 0, 4, false, 2),
        ]
    );
}

#[test]
fn two_d_input_and_extra_dimensions() {
    let text = fc(&[
        &feature(
            r#"{"type":"LineString","coordinates":[[0,0],[1,0.5],[2,0]]}"#,
            "",
        ),
        &feature(
            r#"{"type":"LineString","coordinates":[[0,1,5,99],[1,2,6,98]]}"#,
            "",
        ),
    ]);
    let set = geojson_ok(&text);
    let a = &set.lines[0];
    assert!(!a.has_z);
    assert!(a.vertices.iter().all(|v| v[2].is_nan()));
    assert_eq!(xy(a), [[0., 0.], [1., 0.5], [2., 0.]]);
    assert_eq!(a.id, 0);
    let b = &set.lines[1];
    assert!(b.has_z);
    assert_eq!(b.vertices, [[0., 1., 5.], [1., 2., 6.]]);
    assert_eq!(b.id, 1);
}

#[test]
fn ids_labels_and_top_levels() {
    let text = fc(&[
        // `id` member integer wins over the property.
        r#"{"type":"Feature","id":12,"properties":{"id":5,"name":"dyke","kind":"levee"},
            "geometry":{"type":"LineString","coordinates":[[0,0],[1,0]]}}"#,
        // No member: the property; `kind` when there is no `name`.
        r#"{"type":"Feature","properties":{"id":5,"kind":"ridge"},
            "geometry":{"type":"LineString","coordinates":[[0,0],[1,0]]}}"#,
        // A non-integer property id: the index.
        r#"{"type":"Feature","properties":{"id":"x5"},
            "geometry":{"type":"LineString","coordinates":[[0,0],[1,0]]}}"#,
        // No geometry: skipped, but counted.
        r#"{"type":"Feature","id":40,"properties":null,"geometry":null}"#,
        r#"{"type":"Feature","id":" 41 ","properties":null,
            "geometry":{"type":"LineString","coordinates":[[0,0],[1,0]]}}"#,
    ]);
    let set = geojson_ok(&text);
    let got: Vec<_> = set
        .lines
        .iter()
        .map(|l| (l.id, l.feature_index, l.label.as_deref()))
        .collect();
    assert_eq!(
        got,
        [
            (12, 0, Some("dyke")),
            (5, 1, Some("ridge")),
            (2, 2, None),
            (41, 4, None)
        ]
    );

    // A single Feature.
    let set = geojson_ok(
        r#"{"type":"Feature","id":9,"properties":{"name":"n"},"crs":null,
            "geometry":{"type":"LineString","coordinates":[[0,0],[1,0]]}}"#,
    );
    assert_eq!(set.lines.len(), 1);
    assert_eq!(
        (
            set.lines[0].id,
            set.lines[0].feature_index,
            set.lines[0].label.as_deref()
        ),
        (9, 0, Some("n"))
    );

    // A bare geometry, with a BOM and a CRS.
    let set = geojson_ok(
        "\u{feff}{\"type\":\"MultiLineString\",\"crs\":{\"type\":\"name\",\"properties\":{\"name\":\"EPSG:2994\"}},\
         \"coordinates\":[[[0,0],[1,0]],[[0,1],[1,1]]]}",
    );
    assert_eq!(set.crs.as_deref(), Some("EPSG:2994"));
    assert_eq!(set.lines.len(), 2);
    assert_eq!((set.lines[1].id, set.lines[1].part), (0, 1));

    // An empty collection.
    let set = geojson_ok(r#"{"type":"FeatureCollection","features":[]}"#);
    assert!(set.lines.is_empty());
}

#[test]
fn closed_line_that_is_not_a_polygon() {
    let set = geojson_ok(&feature(
        r#"{"type":"LineString","coordinates":[[0,0,1],[1,0,1],[1,1,1],[0,0,1]]}"#,
        "",
    ));
    let l = &set.lines[0];
    assert!(l.closed);
    assert_eq!(l.vertices.len(), 3);
    // -0.0 and 0.0 are the same position.
    let set = geojson_ok(&feature(
        r#"{"type":"LineString","coordinates":[[0,0],[1,0],[1,1],[-0.0,0]]}"#,
        "",
    ));
    assert!(set.lines[0].closed);
    assert_eq!(set.lines[0].vertices.len(), 3);
}

// ---------------------------------------------------------------- GeoJSON errors

#[test]
fn point_features_are_errors() {
    let line = feature(r#"{"type":"LineString","coordinates":[[0,0],[1,0]]}"#, "");
    let point = feature(r#"{"type":"Point","coordinates":[0,0]}"#, "");
    let msg = geojson_err(&fc(&[&line, &line, &line, &point]));
    assert!(
        msg.ends_with(": feature 3: Point geometry is not a line"),
        "{msg}"
    );
    let mp = feature(
        r#"{"type":"MultiPoint","coordinates":[[0,0]]}"#,
        r#","id":8"#,
    );
    let msg = geojson_err(&fc(&[&line, &mp]));
    assert!(
        msg.ends_with(": feature 1 (id 8): MultiPoint geometry is not a line"),
        "{msg}"
    );
    let d = tempfile::tempdir().unwrap();
    let e = read_breaklines(&write(&d, "p.geojson", &fc(&[&point]))).unwrap_err();
    match e {
        ReadError::Breakline { place, .. } => assert_eq!(
            place,
            FeaturePlace {
                feature: 0,
                id: None,
                part: None,
                vertex: None
            }
        ),
        other => panic!("unexpected {other:?}"),
    }
}

#[test]
fn unsupported_geometry_type() {
    assert_feature_err(
        r#"{"type":"Curve","coordinates":[]}"#,
        "",
        "feature 0: unsupported geometry type \"Curve\"",
    );
    assert_geojson_err(
        r#"{"type":"Topology","objects":{}}"#,
        "unsupported geometry type \"Topology\"",
    );
}

#[test]
fn mixed_dimensions() {
    let msg = geojson_err(&fc(&[
        &feature(r#"{"type":"LineString","coordinates":[[0,0],[1,0]]}"#, ""),
        &feature(
            r#"{"type":"MultiLineString","coordinates":[[[0,0,1],[1,0,1]],[[0,0,1],[1,1,1],[2,2],[3,3,3]]]}"#,
            r#","id":4"#,
        ),
    ]));
    assert!(
        msg.contains("feature 1 (id 4), part 1, vertex 2: the position is 2D but vertex 0 is 3D"),
        "{msg}"
    );
}

#[test]
fn non_finite_coordinates() {
    // Not JSON, but written by some tools (Python's json module by default).
    assert_geojson_err(
        &fc(&[
            &feature(r#"{"type":"LineString","coordinates":[[0,0],[1,0]]}"#, ""),
            r#"{"type":"Feature","properties":{"name":"NaN","note":"Infinity \" NaN"},
            "geometry":{"type":"LineString","coordinates":[[0,0,1],[1,NaN,2]]}}"#,
        ]),
        "feature 1, part 0, vertex 1: y is NaN, not a finite number",
    );
    for (geometry, want) in [
        (
            r#"{"type":"LineString","coordinates":[[0,0,1],[1,0,2],[2,0,-Infinity]]}"#,
            "feature 0, part 0, vertex 2: z is -inf, not a finite number",
        ),
        (
            r#"{"type":"LineString","coordinates":[[Infinity,0],[1,0]]}"#,
            "vertex 0: x is inf, not a finite number",
        ),
    ] {
        assert_feature_err(geometry, "", want);
    }
    // A number too large for f64 is a JSON error with its place.
    assert_geojson_err(
        "{\"type\":\"LineString\",\n\"coordinates\":[[0,0],[1e999,0]]}",
        "line 2, column",
    );
    // NaN in properties only does not hide the line.
    let set = geojson_ok(
        r#"{"type":"Feature","properties":{"length":NaN,"name":"a"},
            "geometry":{"type":"LineString","coordinates":[[0,0],[1,0]]}}"#,
    );
    assert_eq!(set.lines[0].label.as_deref(), Some("a"));
}

#[test]
fn too_few_distinct_vertices() {
    for (geometry, extra, want) in [
        (
            r#"{"type":"LineString","coordinates":[[1,2,3]]}"#,
            r#","id":"5""#,
            "feature 0 (id 5), part 0: a line needs at least 2 distinct vertices, found 1",
        ),
        (
            r#"{"type":"MultiLineString","coordinates":[[[0,0],[1,1]],[[1,2],[1,2],[1,2]]]}"#,
            "",
            "feature 0, part 1: a line needs at least 2 distinct vertices, found 1 (of 3 vertices)",
        ),
        (r#"{"type":"LineString","coordinates":[]}"#, "", "found 0"),
        (
            r#"{"type":"Polygon","coordinates":[[[0,0],[1,1],[0,0]]]}"#,
            "",
            "feature 0, part 0: a ring needs at least 3 distinct vertices, found 2",
        ),
        // A line that goes out and back is a ring with 2 distinct vertices.
        (
            r#"{"type":"LineString","coordinates":[[0,0],[1,1],[0,0]]}"#,
            "",
            "feature 0, part 0: a ring needs at least 3 distinct vertices, found 2 (of 3 vertices)",
        ),
    ] {
        assert_feature_err(geometry, extra, want);
    }
}

#[test]
fn ring_closing_at_another_height() {
    assert_feature_err(
        r#"{"type":"LineString","coordinates":[[0,0,1],[1,0,1],[1,1,1],[0,0,2]]}"#,
        "",
        "feature 0, part 0, vertex 3: the last vertex returns to the first one's (x, y) = (0, 0) with z = 2 instead of 1",
    );
}

#[test]
fn malformed_geojson() {
    let msg =
        geojson_err("{\"type\": \"FeatureCollection\",\n  \"features\": [\n    {\"type\": }]}");
    assert!(msg.contains("line 3, column"), "{msg}");
    assert!(msg.contains("invalid JSON"), "{msg}");
    let e = {
        let d = tempfile::tempdir().unwrap();
        let p = write(&d, "x.json", "[1,");
        read_breaklines(&p).unwrap_err()
    };
    assert!(
        matches!(
            e,
            ReadError::Invalid {
                location: Some(_),
                ..
            }
        ),
        "{e}"
    );

    for (text, want) in [
        ("[1, 2]".to_string(), "top level is not an object"),
        (r#"{"features":[]}"#.to_string(), "no \"type\""),
        (
            r#"{"type":"FeatureCollection"}"#.to_string(),
            "no \"features\" array",
        ),
        (fc(&["42"]), "feature 0: not a JSON object"),
        (
            fc(&[r#"{"type":"LineString","coordinates":[[0,0],[1,1]]}"#]),
            "feature 0: type is \"LineString\", expected \"Feature\"",
        ),
        (
            fc(&[r#"{"type":"Feature","properties":{}}"#]),
            "feature 0: no \"geometry\" member",
        ),
    ] {
        assert_geojson_err(&text, want);
    }
    for (geometry, want) in [
        (
            r#"{"type":"LineString"}"#,
            "feature 0: the LineString has no \"coordinates\"",
        ),
        (
            r#"{"type":"LineString","coordinates":[[0,0],"a"]}"#,
            "feature 0, part 0, vertex 1: the position is not an array",
        ),
        (
            r#"{"type":"LineString","coordinates":[[0,0],[1]]}"#,
            "vertex 1: a position needs at least 2 numbers, found 1",
        ),
        (
            r#"{"type":"LineString","coordinates":[[0,0],[1,"2"]]}"#,
            "vertex 1: y is not a number: \"2\"",
        ),
        (
            r#"{"type":"MultiLineString","coordinates":[5]}"#,
            "feature 0, part 0: the MultiLineString's coordinates are not an array",
        ),
    ] {
        assert_feature_err(geometry, "", want);
    }
}

#[test]
fn missing_file_and_unsupported_extension() {
    let d = tempfile::tempdir().unwrap();
    for name in ["nope.geojson", "nope.shp"] {
        let path = d.path().join(name);
        let e = read_breaklines(&path).unwrap_err();
        assert!(matches!(e, ReadError::Io { .. }), "{e}");
        err_msg(&path);
    }
    let path = write(&d, "lines.dxf", "");
    let msg = err_msg(&path);
    assert!(
        msg.contains(
            "unsupported breakline file extension: \"dxf\" (expected .geojson, .json or .shp)"
        ),
        "{msg}"
    );
}

// ---------------------------------------------------------------- shapefiles

/// Writes `shapes` as the shapefile at `path`, with its .shx index.
fn write_shp<S: shapefile::record::EsriShape>(path: &Path, shapes: &[S]) {
    let mut w = shapefile::ShapeWriter::from_path(path).unwrap();
    for shape in shapes {
        w.write_shape(shape).unwrap();
    }
    w.finalize().unwrap();
}

fn pz(x: f64, y: f64, z: f64) -> PointZ {
    PointZ::new(x, y, z, shapefile::NO_DATA)
}

#[test]
fn shapefile_polyline_z() {
    let d = tempfile::tempdir().unwrap();
    let path = d.path().join("lines.shp");
    write_shp(
        &path,
        &[
            PolylineZ::new(vec![
                pz(0.0, 0.0, 10.0),
                pz(1.0, 0.0, 9.0),
                pz(1.0, 0.0, 9.0),
                pz(2.0, 1.0, 8.0),
            ]),
            PolylineZ::with_parts(vec![
                vec![pz(5.0, 5.0, 1.0), pz(6.0, 5.0, 2.0)],
                vec![
                    pz(7.0, 7.0, 3.0),
                    pz(8.0, 7.0, 3.0),
                    pz(8.0, 8.0, 3.0),
                    pz(7.0, 7.0, 3.0),
                ],
            ]),
        ],
    );
    std::fs::write(
        path.with_extension("prj"),
        "PROJCS[\"WGS 84 / UTM zone 33N\"]\n",
    )
    .unwrap();
    let set = read_ok(&path);
    assert_eq!(
        set.crs.as_deref(),
        Some("PROJCS[\"WGS 84 / UTM zone 33N\"]")
    );
    assert_eq!(set.source, path.display().to_string());
    let got: Vec<_> = set
        .lines
        .iter()
        .map(|l| {
            (
                l.id,
                l.feature_index,
                l.part,
                l.closed,
                l.has_z,
                l.label.clone(),
            )
        })
        .collect();
    assert_eq!(
        got,
        [
            (0, 0, 0, false, true, None),
            (1, 1, 0, false, true, None),
            (1, 1, 1, true, true, None)
        ]
    );
    assert_eq!(
        set.lines[0].vertices,
        [[0., 0., 10.], [1., 0., 9.], [1., 0., 9.], [2., 1., 8.]]
    );
    assert_eq!(
        set.lines[2].vertices,
        [[7., 7., 3.], [8., 7., 3.], [8., 8., 3.]]
    );

    // Without the .shx index too.
    std::fs::remove_file(path.with_extension("shx")).unwrap();
    assert_eq!(read_ok(&path).lines, set.lines);
}

#[test]
fn shapefile_polygon_2d_with_names() {
    let d = tempfile::tempdir().unwrap();
    let path = d.path().join("lakes.shp");
    // Outer rings clockwise and holes counter-clockwise, as shapefiles want them (the writer
    // would reorder them otherwise).
    let outer = vec![
        Point::new(0.0, 0.0),
        Point::new(0.0, 10.0),
        Point::new(10.0, 10.0),
        Point::new(10.0, 0.0),
        Point::new(0.0, 0.0),
    ];
    let hole = vec![
        Point::new(2.0, 2.0),
        Point::new(4.0, 2.0),
        Point::new(4.0, 4.0),
        Point::new(2.0, 2.0),
    ];
    {
        let table =
            dbase::TableWriterBuilder::new().add_character_field("NAME".try_into().unwrap(), 30);
        let mut w = shapefile::Writer::from_path(&path, table).unwrap();
        let mut rec = dbase::Record::default();
        rec.insert(
            "NAME".to_string(),
            FieldValue::Character(Some("lake".into())),
        );
        w.write_shape_and_record(
            &Polygon::with_rings(vec![
                PolygonRing::Outer(outer.clone()),
                PolygonRing::Inner(hole.clone()),
            ]),
            &rec,
        )
        .unwrap();
        let mut rec = dbase::Record::default();
        rec.insert("NAME".to_string(), FieldValue::Character(None));
        w.write_shape_and_record(
            &Polygon::new(PolygonRing::Outer(vec![
                Point::new(20.0, 0.0),
                Point::new(20.0, 1.0),
                Point::new(21.0, 0.0),
                Point::new(20.0, 0.0),
            ])),
            &rec,
        )
        .unwrap();
    }
    let set = read_ok(&path);
    assert_eq!(set.crs, None);
    assert_eq!(set.lines.len(), 3);
    let l = &set.lines[0];
    assert_eq!((l.id, l.part, l.closed, l.has_z), (0, 0, true, false));
    assert_eq!(l.label.as_deref(), Some("lake"));
    assert!(l.vertices.iter().all(|v| v[2].is_nan()));
    let want: Vec<[f64; 2]> = outer[..4].iter().map(|p| [p.x, p.y]).collect();
    assert_eq!(xy(l), want);
    let h = &set.lines[1];
    assert_eq!((h.id, h.part, h.closed), (0, 1, true));
    let want: Vec<[f64; 2]> = hole[..3].iter().map(|p| [p.x, p.y]).collect();
    assert_eq!(xy(h), want);
    assert_eq!(h.label.as_deref(), Some("lake"));
    let t = &set.lines[2];
    assert_eq!((t.id, t.feature_index, t.part, t.closed), (1, 1, 0, true));
    assert_eq!(t.label, None);
    assert_eq!(t.vertices.len(), 3);
}

#[test]
fn shapefile_polyline_2d_and_m() {
    let d = tempfile::tempdir().unwrap();
    let path = d.path().join("flat.shp");
    write_shp(
        &path,
        &[Polyline::new(vec![
            Point::new(0.0, 0.0),
            Point::new(3.0, 4.0),
        ])],
    );
    let set = read_ok(&path);
    assert_eq!(set.lines.len(), 1);
    assert!(!set.lines[0].has_z);
    assert_eq!(xy(&set.lines[0]), [[0., 0.], [3., 4.]]);
    assert!(set.lines[0].vertices[1][2].is_nan());

    let path = d.path().join("measured.shp");
    write_shp(
        &path,
        &[PolylineM::new(vec![
            PointM::new(0.0, 0.0, 5.0),
            PointM::new(1.0, 1.0, 6.0),
        ])],
    );
    let set = read_ok(&path);
    assert!(!set.lines[0].has_z);
    assert!(set.lines[0].vertices.iter().all(|v| v[2].is_nan()));
}

#[test]
fn shapefile_errors() {
    let d = tempfile::tempdir().unwrap();

    // A NaN height.
    let path = d.path().join("nan.shp");
    write_shp(
        &path,
        &[
            PolylineZ::new(vec![pz(0.0, 0.0, 1.0), pz(1.0, 0.0, 2.0)]),
            PolylineZ::with_parts(vec![
                vec![pz(0.0, 0.0, 1.0), pz(1.0, 0.0, 2.0)],
                vec![pz(0.0, 1.0, 1.0), pz(1.0, 1.0, 2.0), pz(2.0, 1.0, f64::NAN)],
            ]),
        ],
    );
    let msg = err_msg(&path);
    assert!(
        msg.ends_with(": feature 1, part 1, vertex 2: z is NaN, not a finite number"),
        "{msg}"
    );

    // One distinct vertex.
    let path = d.path().join("short.shp");
    write_shp(
        &path,
        &[Polyline::new(vec![
            Point::new(1.0, 1.0),
            Point::new(1.0, 1.0),
        ])],
    );
    let msg = err_msg(&path);
    assert!(
        msg.contains("feature 0, part 0: a line needs at least 2 distinct vertices, found 1"),
        "{msg}"
    );

    // Points.
    let path = d.path().join("points.shp");
    write_shp(&path, &[Point::new(1.0, 1.0)]);
    let msg = err_msg(&path);
    assert!(
        msg.ends_with(": feature 0: Point geometry is not a line"),
        "{msg}"
    );

    // Not a shapefile.
    let path = write(
        &d,
        "junk.shp",
        "this is not a shapefile, it is only some text to read",
    );
    let e = read_breaklines(&path).unwrap_err();
    assert!(matches!(e, ReadError::Shapefile { .. }), "{e}");
    let msg = err_msg(&path);
    assert!(msg.contains("cannot read shapefile"), "{msg}");

    // Truncated.
    let good = d.path().join("nan.shp");
    let bytes = std::fs::read(&good).unwrap();
    let path = d.path().join("cut.shp");
    std::fs::write(&path, &bytes[..bytes.len() - 20]).unwrap();
    let msg = err_msg(&path);
    assert!(msg.contains("cannot read shapefile at feature 1"), "{msg}");
}

#[test]
fn jacksboro_streams_lie_exactly_on_grid_points() {
    use std::collections::HashMap;
    let grid = cdp_io::read_points(&data("jacksboro.tif"), &Default::default()).unwrap();
    let z_at: HashMap<(u64, u64), f64> = grid
        .points
        .iter()
        .map(|p| ((p[0].to_bits(), p[1].to_bits()), p[2]))
        .collect();
    let set = read_ok(&data("jacksboro-streams.geojson"));
    let mut off = 0;
    for l in &set.lines {
        for v in &l.vertices {
            match z_at.get(&(v[0].to_bits(), v[1].to_bits())) {
                Some(&z) => assert_eq!(z, v[2]),
                None => off += 1,
            }
        }
    }
    assert_eq!(off, 0, "stream vertices not bit for bit on a cell centre");
}
