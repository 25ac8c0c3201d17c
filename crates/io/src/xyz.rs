//! XYZ / CSV text: `x y z` per line, separated by whitespace or commas.

use std::path::Path;

use crate::{io_err, show_token, Location, OriginKind, Raw, ReadError};

const NAMES: [&str; 3] = ["x", "y", "z"];

#[inline]
fn is_ws(b: u8) -> bool {
    matches!(b, b' ' | b'\t' | b'\r' | b'\x0b' | b'\x0c')
}

#[inline]
fn is_sep(b: u8) -> bool {
    is_ws(b) || b == b','
}

/// Why a line did not give three numbers.
enum LineError {
    /// Token at byte range could not be parsed as field k.
    Parse {
        start: usize,
        end: usize,
        field: usize,
    },
    /// A field was empty (two commas) at byte offset.
    Empty { at: usize, field: usize },
    /// The line ended after `found` fields.
    Short { found: usize },
}

/// Parses the first three fields of a line (which has content).
#[inline]
fn parse_line(line: &[u8], mut i: usize) -> Result<([f64; 3], [usize; 3]), LineError> {
    let mut vals = [0.0f64; 3];
    let mut starts = [0usize; 3];
    for k in 0..3 {
        if i >= line.len() {
            return Err(LineError::Short { found: k });
        }
        if line[i] == b',' {
            return Err(LineError::Empty { at: i, field: k });
        }
        let start = i;
        while i < line.len() && !is_sep(line[i]) {
            i += 1;
        }
        let tok = &line[start..i];
        let v = std::str::from_utf8(tok)
            .ok()
            .and_then(|s| s.parse::<f64>().ok())
            .ok_or(LineError::Parse {
                start,
                end: i,
                field: k,
            })?;
        vals[k] = v;
        starts[k] = start;
        if k < 2 {
            while i < line.len() && is_ws(line[i]) {
                i += 1;
            }
            if i < line.len() && line[i] == b',' {
                i += 1;
                while i < line.len() && is_ws(line[i]) {
                    i += 1;
                }
            }
        }
    }
    Ok((vals, starts))
}

pub(crate) fn read(path: &Path, progress: &mut dyn FnMut(u64, u64)) -> Result<Raw, ReadError> {
    let bytes = std::fs::read(path).map_err(|e| io_err(path, e))?;
    parse(path, &bytes, progress)
}

pub(crate) fn parse(
    path: &Path,
    bytes: &[u8],
    progress: &mut dyn FnMut(u64, u64),
) -> Result<Raw, ReadError> {
    let total = bytes.len() as u64;
    progress(0, total);
    let mut pos = if bytes.starts_with(b"\xef\xbb\xbf") {
        3
    } else {
        0
    };
    // About 30 bytes per line in typical files.
    let mut points: Vec<[f64; 3]> = Vec::with_capacity(bytes.len() / 24 + 1);
    let mut origins: Vec<u64> = Vec::with_capacity(bytes.len() / 24 + 1);
    let mut line_no: u64 = 0;
    let mut seen_content = false;
    let mut next_report = 1u64 << 20;
    while pos < bytes.len() {
        let rest = &bytes[pos..];
        let len = rest.iter().position(|&b| b == b'\n').unwrap_or(rest.len());
        let line = &rest[..len];
        pos += len + 1;
        line_no += 1;
        if pos as u64 >= next_report {
            progress((pos as u64).min(total), total);
            next_report = pos as u64 + (1 << 20);
        }

        let mut i = 0;
        while i < line.len() && is_ws(line[i]) {
            i += 1;
        }
        if i == line.len() || line[i] == b'#' {
            continue;
        }
        let first = !seen_content;
        seen_content = true;
        match parse_line(line, i) {
            Ok((v, starts)) => {
                for k in 0..3 {
                    if !v[k].is_finite() {
                        return Err(ReadError::NonFinite {
                            path: path.to_path_buf(),
                            location: Location::Line {
                                line: line_no,
                                column: Some(starts[k] as u64 + 1),
                            },
                            what: NAMES[k],
                            value: v[k],
                        });
                    }
                }
                points.push(v);
                origins.push(line_no);
            }
            // A first line that is not numbers is a header.
            Err(LineError::Parse { .. }) if first => continue,
            Err(LineError::Parse { start, end, field }) => {
                return Err(ReadError::Parse {
                    path: path.to_path_buf(),
                    location: Location::Line {
                        line: line_no,
                        column: Some(start as u64 + 1),
                    },
                    token: show_token(&line[start..end]),
                    what: NAMES[field],
                });
            }
            Err(LineError::Empty { at, field }) => {
                return Err(crate::invalid(
                    path,
                    Some(Location::Line {
                        line: line_no,
                        column: Some(at as u64 + 1),
                    }),
                    format!("empty field where {} was expected", NAMES[field]),
                ));
            }
            Err(LineError::Short { found }) => {
                return Err(crate::invalid(
                    path,
                    Some(Location::Line {
                        line: line_no,
                        column: Some(line.len() as u64 + 1),
                    }),
                    format!(
                        "expected at least 3 values (x y z), found {found}: {:?}",
                        show_token(line)
                    ),
                ));
            }
        }
    }
    progress(total, total);
    Ok(Raw {
        points,
        origins,
        kind: OriginKind::Line,
        crs: None,
        grid: None,
        distinct_xy: false,
    })
}
