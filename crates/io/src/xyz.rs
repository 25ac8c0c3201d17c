//! XYZ / CSV text: `x y z` per line, separated by whitespace or commas.

use std::fs::File;
use std::io::Read;
use std::path::Path;

use crate::{io_err, show_token, Location, OriginKind, Origins, Raw, ReadError};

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
fn parse_line(
    line: &[u8],
    text: Option<&str>,
    mut i: usize,
) -> Result<([f64; 3], [usize; 3]), LineError> {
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
        // `text` is `line` as UTF-8 when the whole chunk is; token ends are ASCII
        // separators, hence char boundaries.
        let tok = match text {
            Some(t) => t.get(start..i),
            None => std::str::from_utf8(&line[start..i]).ok(),
        };
        let v = tok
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

/// Bytes read per chunk; lines are parsed from a reused buffer so that a large file does not
/// have to be held in memory.
const CHUNK: usize = 1 << 20;

pub(crate) fn read(path: &Path, progress: &mut dyn FnMut(u64, u64)) -> Result<Raw, ReadError> {
    let mut file = File::open(path).map_err(|e| io_err(path, e))?;
    let total = file.metadata().map(|m| m.len()).unwrap_or(0);
    progress(0, total);
    let mut p = Parser {
        path,
        points: Vec::with_capacity((total / 24) as usize + 1),
        origins: Vec::with_capacity((total / 24) as usize + 1),
        line_no: 0,
        seen_content: false,
    };
    let mut buf: Vec<u8> = Vec::with_capacity(CHUNK * 2);
    let mut done: u64 = 0;
    let mut first_chunk = true;
    loop {
        // Fill up to CHUNK new bytes after the carried-over partial line.
        let old = buf.len();
        buf.resize(old + CHUNK, 0);
        let got = read_full(&mut file, &mut buf[old..]).map_err(|e| io_err(path, e))?;
        buf.truncate(old + got);
        let eof = got == 0;
        if first_chunk {
            first_chunk = false;
            if buf.starts_with(b"\xef\xbb\xbf") {
                buf.drain(..3);
                done += 3;
            }
        }
        // Parse every complete line; at the end of the file, the rest too.
        let end = if eof {
            buf.len()
        } else {
            match buf.iter().rposition(|&b| b == b'\n') {
                Some(k) => k + 1,
                None => {
                    continue; // a line longer than the buffer: read more
                }
            }
        };
        p.lines(&buf[..end])?;
        done += end as u64;
        progress(done.min(total), total);
        buf.drain(..end);
        if eof {
            break;
        }
    }
    let Parser {
        points, origins, ..
    } = p;
    progress(total, total);
    Ok(Raw {
        points: points.into(),
        origins: Origins::Each {
            origins,
            kind: OriginKind::Line,
        },
        crs: None,
        grid: None,
    })
}

/// Reads until `buf` is full or the end of the file; returns the number of bytes read.
fn read_full(file: &mut File, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut n = 0;
    while n < buf.len() {
        match file.read(&mut buf[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(n)
}

struct Parser<'a> {
    path: &'a Path,
    points: Vec<[f64; 3]>,
    origins: Vec<u64>,
    line_no: u64,
    seen_content: bool,
}

impl Parser<'_> {
    /// Parses whole lines (the last one may lack its newline only at the end of the file).
    fn lines(&mut self, bytes: &[u8]) -> Result<(), ReadError> {
        let path = self.path;
        let text = std::str::from_utf8(bytes).ok();
        let mut pos = 0;
        while pos < bytes.len() {
            let rest = &bytes[pos..];
            let len = rest.iter().position(|&b| b == b'\n').unwrap_or(rest.len());
            let line = &rest[..len];
            let line_start = pos;
            pos += len + 1;
            self.line_no += 1;
            let line_no = self.line_no;

            let mut i = 0;
            while i < line.len() && is_ws(line[i]) {
                i += 1;
            }
            if i == line.len() || line[i] == b'#' {
                continue;
            }
            let first = !self.seen_content;
            self.seen_content = true;
            let line_text = text.and_then(|t| t.get(line_start..line_start + len));
            match parse_line(line, line_text, i) {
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
                    self.points.push(v);
                    self.origins.push(line_no);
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
        Ok(())
    }
}
