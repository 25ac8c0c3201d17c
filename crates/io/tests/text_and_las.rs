//! XYZ/CSV text, ESRI ASCII grids and small LAS/LAZ files written in a tempdir: parsing,
//! duplicate policies, and every error naming the file and the place.

use std::path::{Path, PathBuf};

use cdp_io::{
    read_points, read_points_with_progress, Duplicates, InputFormat, Location, PointCloud,
    ReadError, ReadOptions,
};

fn write(dir: &tempfile::TempDir, name: &str, text: &str) -> PathBuf {
    let path = dir.path().join(name);
    std::fs::write(&path, text).unwrap();
    path
}

fn read(path: &Path) -> Result<PointCloud, ReadError> {
    read_points(path, &ReadOptions::default())
}

fn read_with(path: &Path, d: Duplicates) -> Result<PointCloud, ReadError> {
    read_points(
        path,
        &ReadOptions {
            duplicates: d,
            ..Default::default()
        },
    )
}

/// The error message, checked to name the file.
fn err_msg(path: &Path, r: Result<PointCloud, ReadError>) -> String {
    let e = r.expect_err("expected an error");
    let msg = e.to_string();
    let name = path.file_name().unwrap().to_str().unwrap();
    assert!(msg.contains(name), "message does not name the file: {msg}");
    assert_eq!(e.path(), path);
    msg
}

/// Reading `path` fails with a message that names the file and contains each of `wants`.
fn assert_refused(path: &Path, wants: &[&str]) {
    let msg = err_msg(path, read(path));
    for want in wants {
        assert!(msg.contains(want), "{msg}");
    }
}

// ---------------------------------------------------------------- general

#[test]
fn missing_file() {
    let d = tempfile::tempdir().unwrap();
    for name in ["nope.xyz", "nope.tif", "nope.asc", "nope.laz"] {
        let path = d.path().join(name);
        let e = read(&path).unwrap_err();
        assert!(matches!(e, ReadError::Io { .. }), "{e}");
        let msg = err_msg(&path, Err(e));
        assert!(msg.starts_with("cannot read "), "{msg}");
    }
}

#[test]
fn unsupported_extension() {
    let d = tempfile::tempdir().unwrap();
    for name in ["points.dat", "noext"] {
        let path = write(&d, name, "1 2 3\n");
        assert_refused(&path, &["unsupported file extension"]);
    }
}

#[test]
fn extensions_are_case_insensitive() {
    for (name, want) in [
        ("a.TIF", Some(InputFormat::GeoTiff)),
        ("a.Tiff", Some(InputFormat::GeoTiff)),
        ("a.ASC", Some(InputFormat::AsciiGrid)),
        ("a.CSV", Some(InputFormat::Xyz)),
        ("a.Txt", Some(InputFormat::Xyz)),
        ("a.XYZ", Some(InputFormat::Xyz)),
        ("a.LAZ", Some(InputFormat::Las)),
        ("a.las", Some(InputFormat::Las)),
        ("a.png", None),
    ] {
        assert_eq!(InputFormat::from_path(Path::new(name)), want, "{name}");
    }
}

#[test]
fn duplicates_from_str() {
    for (s, d) in [
        ("error", Duplicates::Error),
        ("first", Duplicates::First),
        ("mean", Duplicates::Mean),
        ("MIN", Duplicates::Min),
        ("max", Duplicates::Max),
    ] {
        assert_eq!(s.parse::<Duplicates>().unwrap(), d);
        assert_eq!(d.to_string(), s.to_lowercase());
    }
    let e = "median".parse::<Duplicates>().unwrap_err();
    assert!(
        e.to_string().contains("median") && e.to_string().contains("error, first, mean, min, max")
    );
    assert_eq!(Duplicates::default(), Duplicates::Error);
    assert_eq!(ReadOptions::default().classes, None);
}

#[test]
fn progress_reaches_total() {
    let d = tempfile::tempdir().unwrap();
    let path = write(&d, "p.xyz", "0 0 1\n1 0 2\n0 1 3\n");
    let mut calls = Vec::new();
    read_points_with_progress(&path, &ReadOptions::default(), &mut |a, b| {
        calls.push((a, b))
    })
    .unwrap();
    assert_eq!(calls.first(), Some(&(0, 18)));
    assert_eq!(calls.last(), Some(&(18, 18)));
}

// ---------------------------------------------------------------- xyz

#[test]
fn xyz_formats() {
    let d = tempfile::tempdir().unwrap();
    let want = vec![[0.0, 0.0, 1.0], [1.5, 0.0, 2.0], [0.0, -2.25, 3.0]];
    let cases = [
        ("ws.xyz", "0 0 1\n1.5 0 2\n0 -2.25 3\n"),
        ("tabs.txt", "0\t0\t1\n  1.5\t 0   2 \n0 -2.25 3"),
        ("header.csv", "x,y,z,intensity\n0,0,1,7\n1.5,0,2,8\n0,-2.25,3,9\n"),
        ("spaced.csv", "X, Y, Z\r\n0, 0, 1\r\n1.5 , 0 , 2\r\n0,-2.25,3\r\n"),
        (
            "comments.xyz",
            "# a comment\n\n   \n# x y z\n0 0 1 extra columns ignored\n\n1.5e0 0e0 +2\n  # indented comment\n0 -2.25 3.0\n",
        ),
        ("bom.xyz", "\u{feff}0 0 1\n1.5 0 2\n0 -2.25 3\n"),
    ];
    for (name, text) in cases {
        let path = write(&d, name, text);
        let pc = read(&path).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(pc.points, want, "{name}");
        assert_eq!(pc.format, InputFormat::Xyz);
        assert_eq!(pc.grid, None);
        assert_eq!(pc.source, path.display().to_string());
    }
}

#[test]
fn xyz_parse_error_names_line_column_token() {
    let d = tempfile::tempdir().unwrap();
    let path = write(&d, "bad.xyz", "0 0 1\n1 0 2\n0 1 3\n1 1 abc\n");
    let e = read(&path).unwrap_err();
    assert!(
        matches!(
            &e,
            ReadError::Parse {
                location: Location::Line {
                    line: 4,
                    column: Some(5)
                },
                what: "z",
                ..
            }
        ),
        "{e:?}"
    );
    let msg = err_msg(&path, Err(e));
    assert!(
        msg.contains("line 4, column 5") && msg.contains("\"abc\""),
        "{msg}"
    );

    // A second non-numeric line is an error, not a header.
    let path = write(&d, "twoheaders.csv", "x,y,z\nlon,lat,h\n0,0,1\n");
    assert_refused(&path, &["line 2, column 1", "\"lon\""]);

    // After comment lines and blank lines, the line number still counts them.
    let path = write(
        &d,
        "later.xyz",
        "# c\n\n0 0 1\n1 0 2\n0 1 3\n\n# c\n1 x1 1\n",
    );
    assert_refused(&path, &["line 8, column 3", "\"x1\"", "(y)"]);
}

#[test]
fn xyz_short_and_empty_fields() {
    let d = tempfile::tempdir().unwrap();
    let path = write(&d, "short.xyz", "0 0 1\n1 0\n");
    assert_refused(&path, &["line 2", "found 2"]);

    let path = write(&d, "empty.csv", "0,0,1\n1,,2\n");
    assert_refused(&path, &["line 2, column 3", "empty field"]);
}

#[test]
fn xyz_non_finite() {
    let d = tempfile::tempdir().unwrap();
    for (text, line, col, what, val) in [
        ("0 0 1\n1 0 NaN\n", 2, 5, "z", "NaN"),
        ("0 0 1\ninf 0 2\n", 2, 1, "x", "inf"),
        ("0 0 1\n1 0 2\n0 -infinity 2\n", 3, 3, "y", "-inf"),
    ] {
        let path = write(&d, "nan.xyz", text);
        let e = read(&path).unwrap_err();
        assert!(matches!(e, ReadError::NonFinite { .. }), "{e}");
        let msg = err_msg(&path, Err(e));
        assert!(
            msg.contains(&format!("line {line}, column {col}"))
                && msg.contains(&format!("{what} is {val}")),
            "{msg}"
        );
    }
}

#[test]
fn xyz_too_few_and_collinear() {
    let d = tempfile::tempdir().unwrap();
    let path = write(&d, "empty.xyz", "# nothing\n");
    assert_refused(&path, &["only 0 distinct points"]);

    let path = write(&d, "two.xyz", "0 0 1\n1 1 2\n0 0 1\n1 1 2\n");
    assert_refused(&path, &["only 2 distinct points"]);

    // Exact test: (3e16, 1e16 + 2) is 6 units off the line through (0, 0) and (3, 1).
    let path = write(
        &d,
        "near.xyz",
        "0 0 1\n3 1 2\n30000000000000000 10000000000000002 3\n",
    );
    assert_eq!(read(&path).unwrap().points.len(), 3);
    let path = write(
        &d,
        "on.xyz",
        "0 0 1\n3 1 2\n30000000000000000 10000000000000000 3\n",
    );
    assert_refused(&path, &["all 3 points are collinear"]);
    // 0.2 = 2 * 0.1 and 0.6 = 2 * 0.3 exactly in binary: on y = 2x.
    let path = write(
        &d,
        "line.xyz",
        "0.1 0.2 1\n0.2 0.4 2\n0.3 0.6 3\n1e-30 2e-30 4\n",
    );
    assert_refused(&path, &["all 4 points are collinear"]);
    let path = write(&d, "line2.xyz", "0 0 1\n1 2 2\n2 4 3\n-3 -6 4\n0.5 1 5\n");
    let e = read(&path).unwrap_err();
    assert!(matches!(
        e,
        ReadError::TooFewPoints {
            distinct: 5,
            collinear: true,
            ..
        }
    ));
    let msg = err_msg(&path, Err(e));
    assert!(msg.contains("all 5 points are collinear"), "{msg}");
}

#[test]
fn xyz_duplicates() {
    let d = tempfile::tempdir().unwrap();
    let text = "0 0 1\n1 0 2\n# c\n0 1 3\n1 0 6\n0 0 1\n1 0 4\n2 2 5\n-0 0 1\n";
    let path = write(&d, "dup.xyz", text);
    let e = read(&path).unwrap_err();
    assert!(
        matches!(
            e,
            ReadError::Duplicate {
                first: Location::Line { line: 2, .. },
                second: Location::Line { line: 5, .. },
                ..
            }
        ),
        "{e}"
    );
    let msg = err_msg(&path, Err(e));
    assert!(
        msg.contains("x = 1, y = 0")
            && msg.contains("z = 2 at line 2")
            && msg.contains("z = 6 at line 5"),
        "{msg}"
    );

    let get = |d| read_with(&path, d).unwrap();
    let first = get(Duplicates::First);
    // Order = first occurrences in input order; (0,0) three times (same z), (1,0) three
    // times (z 2, 6, 4).
    assert_eq!(
        first.points,
        vec![
            [0.0, 0.0, 1.0],
            [1.0, 0.0, 2.0],
            [0.0, 1.0, 3.0],
            [2.0, 2.0, 5.0]
        ]
    );
    assert_eq!(first.merged_duplicates, 2);
    assert_eq!(first.merged_conflicts, 2);
    assert_eq!(get(Duplicates::Mean).points[1], [1.0, 0.0, 4.0]);
    assert_eq!(get(Duplicates::Min).points[1], [1.0, 0.0, 2.0]);
    assert_eq!(get(Duplicates::Max).points[1], [1.0, 0.0, 6.0]);
    for p in [Duplicates::Mean, Duplicates::Min, Duplicates::Max] {
        let pc = get(p);
        assert_eq!(pc.points[0], [0.0, 0.0, 1.0]);
        assert_eq!(pc.points.len(), 4);
    }

    // Exact duplicates alone are merged silently under the default policy.
    let path = write(&d, "exact.xyz", "0 0 1\n1 0 2\n0 1 3\n1 0 2\n0 0 1\n");
    let pc = read(&path).unwrap();
    assert_eq!(pc.points.len(), 3);
    assert_eq!(pc.merged_duplicates, 2);
    assert_eq!(pc.merged_conflicts, 0);
}

// ---------------------------------------------------------------- asc

const ASC: &str = "ncols 3\nnrows 2\nxllcorner 100\nyllcorner 200\ncellsize 10\nNODATA_value -9999\n1 2 3\n4 -9999 6\n";

#[test]
fn asc_basic_nodata_and_prj() {
    let d = tempfile::tempdir().unwrap();
    let path = write(&d, "g.asc", ASC);
    let pc = read(&path).unwrap();
    assert_eq!(
        pc.points,
        vec![
            [105.0, 215.0, 1.0],
            [115.0, 215.0, 2.0],
            [125.0, 215.0, 3.0],
            [105.0, 205.0, 4.0],
            [125.0, 205.0, 6.0],
        ]
    );
    assert_eq!(pc.crs, None);
    let g = pc.grid.unwrap();
    assert_eq!((g.cols, g.rows, g.pixel_is_point), (3, 2, false));
    assert_eq!(g.geotransform, [100.0, 10.0, 0.0, 220.0, 0.0, -10.0]);

    write(&d, "g.prj", "PROJCS[\"x\"]\n");
    assert_eq!(read(&path).unwrap().crs.as_deref(), Some("PROJCS[\"x\"]"));
}

#[test]
fn asc_header_variants() {
    let d = tempfile::tempdir().unwrap();
    // Case-insensitive keys, centre origin, values spread over lines, CRLF.
    let path = write(
        &d,
        "c.asc",
        "NCOLS 3\r\nNROWS 2\r\nXLLCENTER 105\r\nYLLCENTER 205\r\nCELLSIZE 10\r\n1 2\r\n3 4 5 6\r\n",
    );
    let pc = read(&path).unwrap();
    assert_eq!(pc.points[0], [105.0, 215.0, 1.0]);
    assert_eq!(pc.points[5], [125.0, 205.0, 6.0]);
    let g = pc.grid.unwrap();
    assert!(g.pixel_is_point);
    assert_eq!(g.geotransform, [105.0, 10.0, 0.0, 215.0, 0.0, -10.0]);

    // dx / dy.
    let path = write(
        &d,
        "dxdy.asc",
        "ncols 2\nnrows 2\nxllcorner 0\nyllcorner 0\ndx 2\ndy 1\n1 2\n3 4\n",
    );
    let pc = read(&path).unwrap();
    assert_eq!(
        pc.points,
        vec![
            [1.0, 1.5, 1.0],
            [3.0, 1.5, 2.0],
            [1.0, 0.5, 3.0],
            [3.0, 0.5, 4.0]
        ]
    );

    // NaN nodata.
    let path = write(
        &d,
        "nan.asc",
        "ncols 2\nnrows 2\nxllcorner 0\nyllcorner 0\ncellsize 1\nnodata_value nan\n1 2\nnan 4\n",
    );
    assert_eq!(read(&path).unwrap().points.len(), 3);
}

#[test]
fn asc_errors() {
    let d = tempfile::tempdir().unwrap();
    let cases: &[(&str, &str, &[&str])] = &[
        (
            "badncols.asc",
            "ncols abc\nnrows 2\n",
            &["line 1, column 7", "\"abc\"", "ncols"],
        ),
        (
            "fracncols.asc",
            "ncols 2.5\nnrows 2\n",
            &["line 1, column 7", "positive integer"],
        ),
        (
            "unknown.asc",
            "ncols 2\nnrows 2\nfoo 3\n",
            &["line 3, column 1", "unknown header key \"foo\""],
        ),
        (
            "missing.asc",
            "ncols 2\nnrows 2\nxllcorner 0\ncellsize 1\n1 2\n3 4\n",
            &["line 1", "header has no yllcorner or yllcenter"],
        ),
        (
            "nocell.asc",
            "ncols 2\nnrows 2\nxllcorner 0\nyllcorner 0\n1 2\n3 4\n",
            &["cellsize"],
        ),
        (
            "zerocell.asc",
            "ncols 2\nnrows 2\nxllcorner 0\nyllcorner 0\ncellsize 0\n1 2\n3 4\n",
            &["line 5, column 10", "cellsize must be positive"],
        ),
        (
            "noval.asc",
            "ncols\nnrows 2\n",
            &["line 1, column 1", "ncols has no value"],
        ),
        (
            "badval.asc",
            "ncols 3\nnrows 2\nxllcorner 0\nyllcorner 0\ncellsize 1\n1 2 3\n4 5x 6\n",
            &["line 7, column 3", "\"5x\"", "height"],
        ),
        (
            "short.asc",
            "ncols 3\nnrows 2\nxllcorner 0\nyllcorner 0\ncellsize 1\n1 2 3\n4 5\n",
            &["line 8", "file ends after 5 values", "pixel (col 2, row 1)"],
        ),
        (
            "long.asc",
            "ncols 3\nnrows 2\nxllcorner 0\nyllcorner 0\ncellsize 1\n1 2 3\n4 5 6\n7\n",
            &["line 8, column 1", "extra value \"7\""],
        ),
        (
            "nanval.asc",
            "ncols 3\nnrows 2\nxllcorner 0\nyllcorner 0\ncellsize 1\n1 2 3\n4 inf 6\n",
            &["line 7, column 3", "height is inf"],
        ),
        (
            "mixed.asc",
            "ncols 2\nnrows 2\nxllcorner 0\nyllcenter 0\ncellsize 1\n1 2\n3 4\n",
            &["mixes a corner and a centre"],
        ),
        (
            "onerow.asc",
            "ncols 4\nnrows 1\nxllcorner 0\nyllcorner 0\ncellsize 1\n1 2 3 4\n",
            &["all 4 points are collinear"],
        ),
    ];
    for (name, text, needles) in cases {
        let path = write(&d, name, text);
        let msg = err_msg(&path, read(&path));
        for n in *needles {
            assert!(msg.contains(n), "{name}: {msg:?} lacks {n:?}");
        }
    }
}

// ---------------------------------------------------------------- las

fn write_las(path: &Path, pts: &[(f64, f64, f64, u8)]) {
    let mut w = las::Writer::from_path(path, las::Header::default()).unwrap();
    for &(x, y, z, c) in pts {
        w.write_point(las::Point {
            x,
            y,
            z,
            classification: las::point::Classification::new(c).unwrap(),
            ..Default::default()
        })
        .unwrap();
    }
    w.close().unwrap();
}

#[test]
fn las_and_laz_small_files() {
    let d = tempfile::tempdir().unwrap();
    let pts = [
        (0.0, 0.0, 10.0, 2),
        (1.0, 0.0, 11.0, 1),
        (0.0, 1.0, 12.0, 2),
        (1.0, 1.0, 13.0, 2),
        (1.0, 0.0, 14.0, 2), // duplicate of index 1 with another z
        (0.0, 0.0, 10.0, 2), // exact duplicate of index 0
    ];
    for name in ["small.las", "small.LAZ"] {
        let path = d.path().join(name);
        write_las(&path, &pts);
        let e = read(&path).unwrap_err();
        assert!(
            matches!(
                e,
                ReadError::Duplicate {
                    first: Location::Index(1),
                    second: Location::Index(4),
                    ..
                }
            ),
            "{e}"
        );
        let msg = err_msg(&path, Err(e));
        assert!(
            msg.contains("point index 1") && msg.contains("point index 4"),
            "{msg}"
        );
        assert!(msg.contains("z = 11") && msg.contains("z = 14"), "{msg}");

        let pc = read_with(&path, Duplicates::Max).unwrap();
        assert_eq!(pc.points.len(), 4);
        assert_eq!(pc.points[1], [1.0, 0.0, 14.0]);
        assert_eq!(pc.merged_duplicates, 1);
        assert_eq!(pc.merged_conflicts, 1);
        assert_eq!(pc.crs, None);

        // Ground only: index 1 is dropped, so the (1,0) pair is no longer a conflict.
        let ground = read_points(
            &path,
            &ReadOptions {
                classes: Some(vec![2]),
                duplicates: Duplicates::Error,
            },
        )
        .unwrap();
        assert_eq!(
            ground.points,
            vec![
                [0.0, 0.0, 10.0],
                [0.0, 1.0, 12.0],
                [1.0, 1.0, 13.0],
                [1.0, 0.0, 14.0]
            ]
        );

        // A class with no points.
        let none = read_points(
            &path,
            &ReadOptions {
                classes: Some(vec![9]),
                duplicates: Duplicates::Error,
            },
        );
        let msg = err_msg(&path, none);
        assert!(msg.contains("only 0 distinct points"), "{msg}");
    }
}

#[test]
fn las_collinear_and_garbage() {
    let d = tempfile::tempdir().unwrap();
    let path = d.path().join("line.las");
    write_las(
        &path,
        &[(0.0, 0.0, 1.0, 2), (1.0, 1.0, 2.0, 2), (2.0, 2.0, 3.0, 2)],
    );
    assert_refused(&path, &["all 3 points are collinear"]);

    let path = write(
        &d,
        "garbage.laz",
        "this is not a las file at all, not even close to one",
    );
    let e = read(&path).unwrap_err();
    assert!(matches!(e, ReadError::Las { .. }), "{e}");
    let msg = err_msg(&path, Err(e));
    assert!(msg.contains("cannot read LAS/LAZ"), "{msg}");
}

// ---------------------------------------------------------------- robustness

#[test]
fn xyz_large_file_across_chunks() {
    // Larger than the reader's 1 MiB chunk, with a line longer than a chunk, CRLF endings
    // and an error far into the file: line numbers must run on across chunks.
    let d = tempfile::tempdir().unwrap();
    let mut text = String::from("x,y,z,comment\r\n");
    let mut want = Vec::new();
    for i in 0..60_000u32 {
        let (x, y, z) = (
            f64::from(i % 300) * 0.1,
            f64::from(i / 300) * 0.25,
            f64::from(i) * 0.5,
        );
        text.push_str(&format!("{x},{y},{z}\r\n"));
        want.push([x, y, z]);
        if i == 30_000 {
            text.push_str(&format!("1e9,1e9,7,{}\r\n", "a".repeat(1_500_000)));
            want.push([1e9, 1e9, 7.0]);
        }
    }
    assert!(text.len() > 2 << 20);
    let path = write(&d, "big.csv", &text);
    let pc = read(&path).unwrap();
    assert_eq!(pc.points.len(), want.len());
    assert!(pc.points == want);

    text.push_str("1,2,oops\r\n");
    let path = write(&d, "big-bad.csv", &text);
    let msg = err_msg(&path, read(&path));
    // 1 header + 60,000 + 1 long line + the bad one.
    assert!(
        msg.contains("line 60003, column 5") && msg.contains("\"oops\""),
        "{msg}"
    );
}

#[test]
fn mean_does_not_overflow() {
    let d = tempfile::tempdir().unwrap();
    let path = write(&d, "huge.xyz", "0 0 1e308\n0 0 1.5e308\n1 0 1\n0 1 1\n");
    let pc = read_with(&path, Duplicates::Mean).unwrap();
    assert_eq!(pc.points[0][2], 1.25e308);
}

#[test]
fn asc_header_promising_too_much() {
    let d = tempfile::tempdir().unwrap();
    let path = write(
        &d,
        "huge.asc",
        "ncols 4000000000\nnrows 4000000000\nxllcorner 0\nyllcorner 0\ncellsize 1\n1 2 3\n",
    );
    assert_refused(&path, &["promises 16000000000000000000 values"]);
}

fn sample(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../data")
        .join(name)
}

#[test]
fn truncated_and_garbage_binaries_are_errors() {
    let d = tempfile::tempdir().unwrap();
    for (src, keep) in [
        ("valley.tif", 1000usize),
        ("valley.tif", 200_000),
        ("autzen_trim.laz", 1000),
        ("autzen_trim.laz", 300_000),
    ] {
        let bytes = std::fs::read(sample(src)).unwrap();
        let ext = Path::new(src).extension().unwrap().to_str().unwrap();
        let path = d.path().join(format!("cut{keep}.{ext}"));
        std::fs::write(&path, &bytes[..keep]).unwrap();
        let msg = err_msg(&path, read(&path));
        assert!(!msg.is_empty());
    }
    let path = write(&d, "garbage.tif", "II*\0garbage garbage garbage");
    err_msg(&path, read(&path));
    let path = write(&d, "text.tiff", "just some text");
    err_msg(&path, read(&path));
}

#[test]
fn progress_for_grids_and_las() {
    for name in ["valley.tif", "jacksboro.asc", "autzen_trim.laz"] {
        let mut last = (0, 1);
        let mut calls = 0;
        read_points_with_progress(
            &sample(name),
            &ReadOptions {
                duplicates: Duplicates::First,
                ..Default::default()
            },
            &mut |a, b| {
                assert!(a <= b);
                assert!(a >= last.0 || b != last.1);
                last = (a, b);
                calls += 1;
            },
        )
        .unwrap();
        assert!(calls >= 2, "{name}");
        assert_eq!(last.0, last.1, "{name}");
    }
}
