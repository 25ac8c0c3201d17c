//! ESRI ASCII grid (`.asc`), with an optional sibling `.prj` (WKT) for the CRS.

use std::path::Path;

use crate::cells::CellPoints;
use crate::geotiff::grid_coords;
use crate::{invalid, io_err, show_token, GridLayout, Location, Raw, ReadError};

#[inline]
fn is_ws(b: u8) -> bool {
    matches!(b, b' ' | b'\t' | b'\r' | b'\n' | b'\x0b' | b'\x0c')
}

/// Whitespace-separated tokens with their line and column (both 1-based).
struct Tokens<'a> {
    bytes: &'a [u8],
    pos: usize,
    line: u64,
    line_start: usize,
}

struct Token<'a> {
    text: &'a [u8],
    line: u64,
    column: u64,
}

impl Token<'_> {
    fn location(&self) -> Location {
        Location::Line {
            line: self.line,
            column: Some(self.column),
        }
    }
}

impl<'a> Tokens<'a> {
    fn new(bytes: &'a [u8]) -> Self {
        let pos = if bytes.starts_with(b"\xef\xbb\xbf") {
            3
        } else {
            0
        };
        Tokens {
            bytes,
            pos,
            line: 1,
            line_start: 0,
        }
    }

    fn skip_ws(&mut self) {
        while self.pos < self.bytes.len() && is_ws(self.bytes[self.pos]) {
            if self.bytes[self.pos] == b'\n' {
                self.line += 1;
                self.line_start = self.pos + 1;
            }
            self.pos += 1;
        }
    }

    /// The next token without consuming it.
    fn peek(&mut self) -> Option<Token<'a>> {
        self.skip_ws();
        if self.pos >= self.bytes.len() {
            return None;
        }
        let start = self.pos;
        let mut end = start;
        while end < self.bytes.len() && !is_ws(self.bytes[end]) {
            end += 1;
        }
        Some(Token {
            text: &self.bytes[start..end],
            line: self.line,
            column: (start - self.line_start) as u64 + 1,
        })
    }

    fn next_token(&mut self) -> Option<Token<'a>> {
        let t = self.peek()?;
        self.pos += t.text.len();
        Some(t)
    }

    /// Skips the rest of the current line (after a header value).
    fn skip_line(&mut self) {
        while self.pos < self.bytes.len() && self.bytes[self.pos] != b'\n' {
            self.pos += 1;
        }
    }
}

fn parse_f64(tok: &[u8]) -> Option<f64> {
    std::str::from_utf8(tok).ok()?.parse::<f64>().ok()
}

#[derive(Default)]
struct Header {
    ncols: Option<usize>,
    nrows: Option<usize>,
    x: Option<(f64, bool)>, // value, is centre
    y: Option<(f64, bool)>,
    cellsize: Option<f64>,
    dx: Option<f64>,
    dy: Option<f64>,
    nodata: Option<f64>,
}

/// The grid's points, as its nodes where it can if `nodes` ([`CellPoints`]).
pub(crate) fn read(
    path: &Path,
    progress: &mut dyn FnMut(u64, u64),
    nodes: bool,
) -> Result<Raw, ReadError> {
    let bytes = std::fs::read(path).map_err(|e| io_err(path, e))?;
    let crs = read_prj(path)?;
    let mut raw = parse(path, &bytes, progress, nodes)?;
    raw.crs = crs;
    Ok(raw)
}

/// The WKT of a sibling `.prj` file, if there is one.
pub(crate) fn read_prj(path: &Path) -> Result<Option<String>, ReadError> {
    for ext in ["prj", "PRJ"] {
        let prj = path.with_extension(ext);
        match std::fs::read(&prj) {
            Ok(b) => {
                let s = String::from_utf8_lossy(&b).trim().to_string();
                return Ok(if s.is_empty() { None } else { Some(s) });
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => continue,
            Err(e) => return Err(io_err(&prj, e)),
        }
    }
    Ok(None)
}

pub(crate) fn parse(
    path: &Path,
    bytes: &[u8],
    progress: &mut dyn FnMut(u64, u64),
    nodes: bool,
) -> Result<Raw, ReadError> {
    let mut toks = Tokens::new(bytes);
    let mut h = Header::default();

    // Header: `key value` lines until the first token that starts like a number.
    while let Some(key_tok) = toks.peek() {
        let first = key_tok.text.first().copied().unwrap_or(b'0');
        if first.is_ascii_digit()
            || matches!(first, b'-' | b'+' | b'.')
            || parse_f64(key_tok.text).is_some()
        {
            break;
        }
        toks.next_token();
        let key = String::from_utf8_lossy(key_tok.text).to_ascii_lowercase();
        let what: &'static str = match key.as_str() {
            "ncols" => "ncols",
            "nrows" => "nrows",
            "xllcorner" => "xllcorner",
            "xllcenter" => "xllcenter",
            "yllcorner" => "yllcorner",
            "yllcenter" => "yllcenter",
            "cellsize" => "cellsize",
            "dx" => "dx",
            "dy" => "dy",
            "nodata_value" => "NODATA_value",
            _ => {
                return Err(invalid(
                    path,
                    Some(key_tok.location()),
                    format!(
                        "unknown header key {:?} (expected ncols, nrows, xllcorner, xllcenter, yllcorner, yllcenter, cellsize, dx, dy or NODATA_value)",
                        show_token(key_tok.text)
                    ),
                ))
            }
        };
        let Some(val_tok) = toks.next_token().filter(|t| t.line == key_tok.line) else {
            return Err(invalid(
                path,
                Some(key_tok.location()),
                format!("header key {what} has no value"),
            ));
        };
        let parse_err = || ReadError::Parse {
            path: path.to_path_buf(),
            location: val_tok.location(),
            token: show_token(val_tok.text),
            what,
        };
        let v = parse_f64(val_tok.text).ok_or_else(parse_err)?;
        match what {
            "ncols" | "nrows" => {
                if !(v >= 1.0 && v.fract() == 0.0 && v <= u32::MAX as f64) {
                    return Err(invalid(
                        path,
                        Some(val_tok.location()),
                        format!(
                            "{what} must be a positive integer, found {:?}",
                            show_token(val_tok.text)
                        ),
                    ));
                }
                let n = v as usize;
                if what == "ncols" {
                    h.ncols = Some(n);
                } else {
                    h.nrows = Some(n);
                }
            }
            _ if what == "NODATA_value" => h.nodata = Some(v),
            _ => {
                if !v.is_finite() {
                    return Err(ReadError::NonFinite {
                        path: path.to_path_buf(),
                        location: val_tok.location(),
                        what,
                        value: v,
                    });
                }
                match what {
                    "xllcorner" => h.x = Some((v, false)),
                    "xllcenter" => h.x = Some((v, true)),
                    "yllcorner" => h.y = Some((v, false)),
                    "yllcenter" => h.y = Some((v, true)),
                    _ => {
                        if v <= 0.0 {
                            return Err(invalid(
                                path,
                                Some(val_tok.location()),
                                format!("{what} must be positive, found {v}"),
                            ));
                        }
                        match what {
                            "cellsize" => h.cellsize = Some(v),
                            "dx" => h.dx = Some(v),
                            _ => h.dy = Some(v),
                        }
                    }
                }
            }
        }
        toks.skip_line();
    }

    let header_line = Some(Location::Line {
        line: 1,
        column: None,
    });
    let missing = |k: &str| invalid(path, header_line, format!("header has no {k}"));
    let cols = h.ncols.ok_or_else(|| missing("ncols"))?;
    let rows = h.nrows.ok_or_else(|| missing("nrows"))?;
    let (xll, x_center) = h.x.ok_or_else(|| missing("xllcorner or xllcenter"))?;
    let (yll, y_center) = h.y.ok_or_else(|| missing("yllcorner or yllcenter"))?;
    if x_center != y_center {
        return Err(invalid(
            path,
            header_line,
            "header mixes a corner and a centre origin (xllcorner with yllcenter or the reverse)",
        ));
    }
    let (dx, dy) = match (h.cellsize, h.dx, h.dy) {
        (Some(c), None, None) => (c, c),
        (None, Some(dx), Some(dy)) => (dx, dy),
        (Some(c), Some(dx), Some(dy)) if c == dx && c == dy => (c, c),
        _ => {
            return Err(invalid(
                path,
                header_line,
                "header needs either cellsize or both dx and dy",
            ))
        }
    };
    // Each value takes at least two bytes (a digit and a separator): refuse a header that
    // promises more values than the file can hold before allocating for them.
    let promised = cols as u64 * rows as u64;
    if promised > (bytes.len() as u64).div_ceil(2) {
        return Err(invalid(
            path,
            header_line,
            format!(
                "the header promises {promised} values ({cols} columns x {rows} rows) but the file has only {} bytes",
                bytes.len()
            ),
        ));
    }
    let pixel_is_point = x_center;
    // Top edge (corner) or top cell centre (centre): the same float formula as GDAL's.
    let y0 = if pixel_is_point {
        yll + (rows - 1) as f64 * dy
    } else {
        yll + rows as f64 * dy
    };
    let grid = GridLayout {
        cols,
        rows,
        geotransform: [xll, dx, 0.0, y0, 0.0, -dy],
        pixel_is_point,
        origin: [0, 0],
    };
    let (xs, ys, distinct_xy) = grid_coords(&grid);
    for (k, &x) in xs.iter().enumerate() {
        if !x.is_finite() {
            return Err(ReadError::NonFinite {
                path: path.to_path_buf(),
                location: Location::Pixel {
                    col: k as u64,
                    row: 0,
                },
                what: "x",
                value: x,
            });
        }
    }
    for (k, &y) in ys.iter().enumerate() {
        if !y.is_finite() {
            return Err(ReadError::NonFinite {
                path: path.to_path_buf(),
                location: Location::Pixel {
                    col: 0,
                    row: k as u64,
                },
                what: "y",
                value: y,
            });
        }
    }

    let total = (cols as u64) * (rows as u64);
    progress(0, total);
    let cap = (total as usize).min(bytes.len() / 2 + 1);
    let mut points = CellPoints::new(grid, (&xs, &ys), distinct_xy, nodes, cap);
    let nodata = h.nodata;
    for (row, &y) in ys.iter().enumerate() {
        for (col, &x) in xs.iter().enumerate() {
            let Some(t) = toks.next_token() else {
                let read = row as u64 * cols as u64 + col as u64;
                return Err(invalid(
                    path,
                    Some(Location::Line {
                        line: toks.line,
                        column: None,
                    }),
                    format!(
                        "file ends after {read} values; the header promises {total} ({cols} columns x {rows} rows), so pixel (col {col}, row {row}) is missing"
                    ),
                ));
            };
            let v = parse_f64(t.text).ok_or_else(|| ReadError::Parse {
                path: path.to_path_buf(),
                location: t.location(),
                token: show_token(t.text),
                what: "height",
            })?;
            let is_nodata = match nodata {
                Some(nd) if nd.is_nan() => v.is_nan(),
                Some(nd) => v == nd,
                None => false,
            };
            if is_nodata {
                points.skipped(col, row);
                continue;
            }
            if !v.is_finite() {
                return Err(ReadError::NonFinite {
                    path: path.to_path_buf(),
                    location: t.location(),
                    what: "height",
                    value: v,
                });
            }
            points.kept(col, row, [x, y, v]);
        }
        if row % 64 == 63 {
            progress((row as u64 + 1) * cols as u64, total);
        }
    }
    if let Some(t) = toks.next_token() {
        return Err(invalid(
            path,
            Some(t.location()),
            format!(
                "extra value {:?} after the {total} values of the grid ({cols} columns x {rows} rows)",
                show_token(t.text)
            ),
        ));
    }
    progress(total, total);
    let (points, origins) = points.finish();
    Ok(Raw {
        points,
        origins,
        crs: None,
        grid: Some(grid),
    })
}
