//! Breaklines: lines that the surface must follow (rivers, ridges, shores), from GeoJSON or an
//! ESRI shapefile.
//!
//! [`read_breaklines`] turns every line of a file into a [`Breakline`]: each LineString, each
//! part of a MultiLineString or multi-part shapefile polyline, and each ring of a polygon
//! (outer rings and holes alike). The readers check what can be checked on one line alone —
//! finite coordinates, at least two distinct vertices (three for a ring), one dimension (2D or
//! 3D) per line — and nothing that involves two lines or the terrain: crossings, overlaps and the
//! extent are the pyramid builder's to check, with exact predicates.
//!
//! Consecutive duplicate vertices are kept as they are (the builder reports zero-length segments
//! with their place). A line whose last vertex has the `(x, y)` of its first one is a ring: the
//! last vertex is dropped and [`Breakline::closed`] is set.
//!
//! Features without a geometry (GeoJSON `"geometry": null`, shapefile null shapes) are skipped;
//! they still count in the feature indices.

use std::collections::HashSet;
use std::fmt;
use std::path::Path;

use serde_json::{Map, Value};

use crate::{invalid, io_err, Location, ReadError};

/// One breakline: a polyline, open or closed, in 2D or 3D.
#[derive(Clone, Debug, PartialEq)]
pub struct Breakline {
    /// The feature's id: for GeoJSON, the feature's `id` member if it is an integer (or a string
    /// that parses as one), else its `id` property if that is an integer, else the feature's
    /// 0-based index in the file. For shapefiles: the 0-based record index.
    pub id: i64,
    /// A human-readable label, if any: for GeoJSON, the feature's `name` property, else its
    /// `kind` property, else its `id` member when that is a string that is not an integer; for
    /// shapefiles, the `name` attribute (any case) of the sibling `.dbf` file, if there is one.
    pub label: Option<String>,
    /// The 0-based index of the feature (shapefile record) in the file; 0 for a GeoJSON file that
    /// holds a single Feature or a bare Geometry.
    pub feature_index: usize,
    /// The 0-based number of this line within its feature: MultiLineString parts, polygon rings
    /// (outer ring first, then the holes; MultiPolygon rings numbered on across the polygons),
    /// GeometryCollection members in order, shapefile parts.
    pub part: usize,
    /// The vertices `[x, y, z]` in file order; `z` is NaN when the line is 2D (`has_z` false).
    /// Consecutive duplicates are kept; for a closed line the repeated last vertex is not.
    pub vertices: Vec<[f64; 3]>,
    /// Whether the line has heights (3D GeoJSON positions; shapefile `PolylineZ`/`PolygonZ`).
    pub has_z: bool,
    /// Whether the line returns to `vertices[0]` after its last vertex (polygon rings, and lines
    /// whose last vertex had the `(x, y)` of the first one).
    pub closed: bool,
    /// For a ring of a polygon (GeoJSON Polygon or MultiPolygon, shapefile polygon), which
    /// ring it is; `None` for a line, closed or not.
    pub ring: Option<RingRole>,
    /// The feature's height attributes, in file order: its properties (GeoJSON) or `.dbf`
    /// fields (shapefile) named `elevation`, `height` or `z` (any case) that are not null,
    /// each with its number, or the value as written when it is not a number. What
    /// `cdp build --replace` takes a polygon's height from.
    pub heights: Vec<(String, Result<f64, String>)>,
}

/// The names of the attributes that give a feature's height (see [`Breakline::heights`]).
pub const HEIGHT_ATTRIBUTES: [&str; 3] = ["elevation", "height", "z"];

fn is_height_attribute(name: &str) -> bool {
    HEIGHT_ATTRIBUTES
        .iter()
        .any(|h| name.eq_ignore_ascii_case(h))
}

/// Which ring of its polygon a polygon ring is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RingRole {
    /// The first ring of a polygon (GeoJSON), a shapefile's outer ring.
    Exterior,
    /// A later ring of the polygon (GeoJSON), a shapefile's inner ring: a hole in the last
    /// exterior ring before it.
    Hole,
}

impl Breakline {
    /// The number of segments: `vertices.len() - 1` for an open line, `vertices.len()` for a
    /// closed one.
    pub fn segment_count(&self) -> usize {
        if self.closed {
            self.vertices.len()
        } else {
            self.vertices.len().saturating_sub(1)
        }
    }

    /// The segments as pairs of vertex indices into [`Breakline::vertices`], in order (for a
    /// closed line, the last one is `(len - 1, 0)`).
    pub fn segments(&self) -> impl Iterator<Item = (usize, usize)> + '_ {
        let n = self.vertices.len();
        (0..self.segment_count()).map(move |i| (i, (i + 1) % n))
    }

    /// Where the line is in its file `source`, for messages: `streams.geojson, feature 3
    /// (id 12), part 0`.
    pub fn place(&self, source: &str) -> String {
        feature_place(source, self.id, self.feature_index, self.part)
    }
}

/// `source, feature F (id I), part P`: the id only when it is not the index.
pub(crate) fn feature_place(source: &str, id: i64, feature: usize, part: usize) -> String {
    let id = if id != feature as i64 {
        format!(" (id {id})")
    } else {
        String::new()
    };
    format!("{source}, feature {feature}{id}, part {part}")
}

/// The builder's input for a breakline: its id, vertices and whether it is closed (without
/// its place: [`BreaklineSet::into_lines`] names it).
impl From<Breakline> for cdp_pyramid::breaklines::Line {
    fn from(l: Breakline) -> Self {
        cdp_pyramid::breaklines::Line {
            id: l.id,
            vertices: l.vertices,
            closed: l.closed,
            place: None,
        }
    }
}

/// The breaklines read from one file.
#[derive(Clone, Debug, PartialEq)]
pub struct BreaklineSet {
    /// The lines, in file order (features in order, parts in order within a feature).
    pub lines: Vec<Breakline>,
    /// The coordinate reference system, if the file names one: for GeoJSON the (pre-RFC 7946)
    /// `crs` member's name, with `urn:ogc:def:crs:EPSG::NNNN` written as `"EPSG:NNNN"` and any
    /// other name (such as `urn:ogc:def:crs:OGC:1.3:CRS84`) as it is; for a shapefile the WKT of
    /// the sibling `.prj` file.
    pub crs: Option<String>,
    /// The file the lines were read from, as given.
    pub source: String,
}

impl BreaklineSet {
    /// The builder's input for the lines, each named by its place in the file (so that the
    /// builder's errors name the file and the feature).
    pub fn into_lines(self) -> Vec<cdp_pyramid::breaklines::Line> {
        let source = self.source;
        self.lines
            .into_iter()
            .map(|l| {
                let place = l.place(&source);
                cdp_pyramid::breaklines::Line {
                    place: Some(place),
                    ..l.into()
                }
            })
            .collect()
    }
}

/// Where in a breakline file something was found: a feature, and the part and vertex in it
/// where known.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct FeaturePlace {
    /// The 0-based feature (shapefile record) index.
    pub feature: usize,
    /// The feature's id, if it has one of its own (not the index).
    pub id: Option<i64>,
    /// The 0-based part (line) within the feature.
    pub part: Option<usize>,
    /// The 0-based vertex within the part, as in the file (before the closing vertex of a ring
    /// is dropped).
    pub vertex: Option<usize>,
}

impl FeaturePlace {
    fn feature(feature: usize, id: Option<i64>) -> Self {
        FeaturePlace {
            feature,
            id,
            part: None,
            vertex: None,
        }
    }

    fn part(self, part: usize) -> Self {
        FeaturePlace {
            part: Some(part),
            ..self
        }
    }

    fn vertex(self, vertex: usize) -> Self {
        FeaturePlace {
            vertex: Some(vertex),
            ..self
        }
    }
}

impl fmt::Display for FeaturePlace {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "feature {}", self.feature)?;
        if let Some(id) = self.id {
            write!(f, " (id {id})")?;
        }
        if let Some(p) = self.part {
            write!(f, ", part {p}")?;
        }
        if let Some(v) = self.vertex {
            write!(f, ", vertex {v}")?;
        }
        Ok(())
    }
}

/// Breakline file formats, chosen by file extension.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum BreaklineFormat {
    /// GeoJSON (`.geojson`, `.json`).
    GeoJson,
    /// ESRI shapefile (`.shp`, with optional `.shx`, `.dbf`, `.prj` siblings).
    Shapefile,
}

impl BreaklineFormat {
    /// The format for a file name's extension (case-insensitive), if it is one of ours.
    pub fn from_path(path: &Path) -> Option<BreaklineFormat> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        Some(match ext.as_str() {
            "geojson" | "json" => BreaklineFormat::GeoJson,
            "shp" => BreaklineFormat::Shapefile,
            _ => return None,
        })
    }

    /// A short human-readable name ("GeoJSON", "shapefile").
    pub fn name(self) -> &'static str {
        match self {
            BreaklineFormat::GeoJson => "GeoJSON",
            BreaklineFormat::Shapefile => "shapefile",
        }
    }
}

impl fmt::Display for BreaklineFormat {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Reads the breaklines of a GeoJSON (`.geojson`, `.json`) or shapefile (`.shp`) file (the
/// extension is compared case-insensitively).
///
/// Every line of the file becomes a [`Breakline`]: each LineString, each part of a
/// MultiLineString or multi-part shapefile polyline, and each ring of a polygon (outer rings and
/// holes alike). Checked here is what can be checked on one line alone: finite coordinates, at
/// least 2 distinct vertices (3 for a ring), one dimension (2D or 3D) per line, and for a 3D
/// line that returns to its start, the same `z` there. Nothing that involves two lines or the
/// terrain is checked (crossings, overlaps, the extent): that is the pyramid builder's job, with
/// exact predicates. Consecutive duplicate vertices are kept (the builder reports zero-length
/// segments with their place). A line whose last vertex has the `(x, y)` of its first one is a
/// ring: the last vertex is dropped and [`Breakline::closed`] is set. Features without a
/// geometry (GeoJSON `"geometry": null`, shapefile null shapes) are skipped but still count in
/// the feature indices. Errors ([`ReadError::Breakline`]) name the file, the feature (and its
/// id), the part and the vertex.
///
/// GeoJSON: a FeatureCollection, a single Feature or a bare Geometry; LineString,
/// MultiLineString, Polygon, MultiPolygon and GeometryCollection geometries (nested
/// collections too); positions of 2 or more numbers (beyond the third ignored), all of one
/// line of the same dimension. `NaN` and `Infinity` tokens, which are not JSON but which some
/// writers emit, are reported as non-finite coordinates with their place.
///
/// Shapefile: `Polyline`, `PolylineM`, `Polygon`, `PolygonM` (2D; M ignored) and `PolylineZ`,
/// `PolygonZ` (3D) records, one breakline per part; a sibling `.prj` gives the CRS and a sibling
/// `.dbf` with a `name` field the labels.
pub fn read_breaklines(path: &Path) -> Result<BreaklineSet, ReadError> {
    match BreaklineFormat::from_path(path) {
        Some(BreaklineFormat::GeoJson) => read_geojson(path),
        Some(BreaklineFormat::Shapefile) => read_shapefile(path),
        None => Err(ReadError::Unsupported {
            path: path.to_path_buf(),
            what: "breakline file extension",
            found: format!(
                "{:?} (expected .geojson, .json or .shp)",
                path.extension()
                    .map(|e| e.to_string_lossy().into_owned())
                    .unwrap_or_default()
            ),
        }),
    }
}

fn feature_err(path: &Path, place: FeaturePlace, message: impl Into<String>) -> ReadError {
    ReadError::Breakline {
        path: path.to_path_buf(),
        place,
        message: message.into(),
    }
}

/// Exact position key: the bits of x and y, with -0.0 taken as 0.0.
fn xy_key(v: &[f64; 3]) -> (u64, u64) {
    ((v[0] + 0.0).to_bits(), (v[1] + 0.0).to_bits())
}

/// Checks one line and makes it a [`Breakline`]. `ring` says the line is a polygon ring
/// (closed whether or not its last vertex repeats the first).
fn make_line(
    path: &Path,
    place: FeaturePlace,
    id: i64,
    label: &Option<String>,
    mut vertices: Vec<[f64; 3]>,
    has_z: bool,
    role: Option<RingRole>,
) -> Result<Breakline, ReadError> {
    let ring = role.is_some();
    const NAMES: [&str; 3] = ["x", "y", "z"];
    let dims = if has_z { 3 } else { 2 };
    for (i, v) in vertices.iter().enumerate() {
        for k in 0..dims {
            if !v[k].is_finite() {
                return Err(feature_err(
                    path,
                    place.vertex(i),
                    format!("{} is {}, not a finite number", NAMES[k], v[k]),
                ));
            }
        }
    }
    let n = vertices.len();
    let mut closed = ring;
    if n >= 2 && vertices[0][0] == vertices[n - 1][0] && vertices[0][1] == vertices[n - 1][1] {
        if has_z && vertices[0][2] != vertices[n - 1][2] {
            return Err(feature_err(
                path,
                place.vertex(n - 1),
                format!(
                    "the last vertex returns to the first one's (x, y) = ({}, {}) with z = {} instead of {}",
                    vertices[0][0], vertices[0][1], vertices[n - 1][2], vertices[0][2]
                ),
            ));
        }
        closed = true;
        vertices.pop();
    }
    // A ring needs 3 distinct vertices; a line that is not a polygon ring but returns to its
    // start is reported as a line when it has fewer than 2.
    let need = if ring { 3 } else { 2 };
    let mut seen = HashSet::new();
    for v in &vertices {
        seen.insert(xy_key(v));
        if seen.len() >= 3 {
            break;
        }
    }
    let distinct = seen.len();
    let need = if distinct >= need && closed { 3 } else { need };
    if distinct < need {
        let what = if need == 3 { "a ring" } else { "a line" };
        return Err(feature_err(
            path,
            place,
            format!("{what} needs at least {need} distinct vertices, found {distinct} (of {n} vertices)"),
        ));
    }
    Ok(Breakline {
        id,
        label: label.clone(),
        feature_index: place.feature,
        part: place.part.unwrap_or(0),
        vertices,
        has_z,
        closed,
        ring: role,
        heights: Vec::new(),
    })
}

// ------------------------------------------------------------------------------------ GeoJSON

/// The strings that stand for the non-JSON tokens `NaN`, `Infinity` and `-Infinity` once
/// [`patch_non_finite`] has replaced them.
const NAN_MARK: &str = "\u{0}NaN";
const INF_MARK: &str = "\u{0}Infinity";
const NEG_INF_MARK: &str = "\u{0}-Infinity";

/// Replaces the bare tokens `NaN`, `Infinity`, `+Infinity` and `-Infinity` (outside strings) by
/// marker strings, or returns `None` if there are none.
fn patch_non_finite(bytes: &[u8]) -> Option<Vec<u8>> {
    let tokens: [(&[u8], &str); 4] = [
        (b"NaN", NAN_MARK),
        (b"-Infinity", NEG_INF_MARK),
        (b"+Infinity", INF_MARK),
        (b"Infinity", INF_MARK),
    ];
    let mut out = Vec::with_capacity(bytes.len() + 64);
    let mut found = false;
    let mut in_string = false;
    let mut i = 0;
    'outer: while i < bytes.len() {
        let b = bytes[i];
        if in_string {
            out.push(b);
            if b == b'\\' && i + 1 < bytes.len() {
                out.push(bytes[i + 1]);
                i += 2;
                continue;
            }
            if b == b'"' {
                in_string = false;
            }
            i += 1;
            continue;
        }
        if b == b'"' {
            in_string = true;
        } else if matches!(b, b'N' | b'I' | b'-' | b'+') {
            for (tok, mark) in tokens {
                if bytes[i..].starts_with(tok)
                    && !bytes
                        .get(i + tok.len())
                        .is_some_and(|c| c.is_ascii_alphanumeric())
                {
                    out.push(b'"');
                    out.extend_from_slice(b"\\u0000");
                    out.extend_from_slice(&mark.as_bytes()[1..]);
                    out.push(b'"');
                    i += tok.len();
                    found = true;
                    continue 'outer;
                }
            }
        }
        out.push(b);
        i += 1;
    }
    found.then_some(out)
}

fn json_error(path: &Path, e: serde_json::Error) -> ReadError {
    let (line, column) = (e.line() as u64, e.column() as u64);
    let msg = e.to_string();
    let suffix = format!(" at line {line} column {column}");
    let msg = msg.strip_suffix(&suffix).unwrap_or(&msg).to_string();
    invalid(
        path,
        (line > 0).then_some(Location::Line {
            line,
            column: (column > 0).then_some(column),
        }),
        format!("invalid JSON: {msg}"),
    )
}

fn parse_json(path: &Path, bytes: &[u8]) -> Result<Value, ReadError> {
    let bytes = bytes.strip_prefix(b"\xef\xbb\xbf").unwrap_or(bytes);
    match serde_json::from_slice(bytes) {
        Ok(v) => Ok(v),
        Err(e) => {
            if e.is_syntax() {
                if let Some(patched) = patch_non_finite(bytes) {
                    if let Ok(v) = serde_json::from_slice(&patched) {
                        return Ok(v);
                    }
                }
            }
            Err(json_error(path, e))
        }
    }
}

/// A JSON value as an `i64`, if it is an integer (or a float with an integral value in range).
fn as_integer(v: &Value) -> Option<i64> {
    if let Some(i) = v.as_i64() {
        return Some(i);
    }
    let f = v.as_f64()?;
    // 2^63 is exactly representable; [-2^63, 2^63) is the range of i64.
    let limit = 9_223_372_036_854_775_808.0_f64;
    (f.fract() == 0.0 && (-limit..limit).contains(&f)).then_some(f as i64)
}

/// A string value that is not one of our non-finite markers.
fn as_text(v: &Value) -> Option<&str> {
    v.as_str().filter(|s| !s.starts_with('\u{0}'))
}

/// The CRS named by a pre-RFC 7946 `crs` member.
fn geojson_crs(obj: &Map<String, Value>) -> Option<String> {
    let crs = obj.get("crs")?.as_object()?;
    let props = crs.get("properties")?.as_object()?;
    let name = props
        .get("name")
        .or_else(|| props.get("href"))
        .and_then(as_text)?
        .trim();
    if name.is_empty() {
        return None;
    }
    // urn:ogc:def:crs:EPSG::32633, urn:ogc:def:crs:EPSG:6.6:32633, EPSG:32633
    let lower = name.to_ascii_lowercase();
    let code = if let Some(rest) = lower.strip_prefix("urn:ogc:def:crs:epsg:") {
        rest.rsplit(':').next()
    } else {
        lower.strip_prefix("epsg:")
    };
    if let Some(code) = code {
        if !code.is_empty() && code.bytes().all(|b| b.is_ascii_digit()) {
            return Some(format!("EPSG:{code}"));
        }
    }
    Some(name.to_string())
}

fn type_of(obj: &Map<String, Value>) -> Option<&str> {
    obj.get("type").and_then(Value::as_str)
}

fn read_geojson(path: &Path) -> Result<BreaklineSet, ReadError> {
    let bytes = std::fs::read(path).map_err(|e| io_err(path, e))?;
    let value = parse_json(path, &bytes)?;
    let obj = value
        .as_object()
        .ok_or_else(|| invalid(path, None, "the GeoJSON top level is not an object"))?;
    let mut r = GeoJsonReader {
        path,
        lines: Vec::new(),
    };
    match type_of(obj) {
        Some("FeatureCollection") => {
            let features = obj
                .get("features")
                .and_then(Value::as_array)
                .ok_or_else(|| {
                    invalid(
                        path,
                        None,
                        "the FeatureCollection has no \"features\" array",
                    )
                })?;
            for (i, f) in features.iter().enumerate() {
                r.feature(i, f)?;
            }
        }
        Some("Feature") => r.feature(0, &value)?,
        Some(_) => {
            let ctx = Ctx {
                place: FeaturePlace::feature(0, None),
                id: 0,
                label: None,
                heights: Vec::new(),
            };
            let mut part = 0;
            r.geometry(&ctx, &value, &mut part)?;
        }
        None => {
            return Err(invalid(
                path,
                None,
                "the GeoJSON top level has no \"type\" (expected FeatureCollection, Feature or a geometry)",
            ))
        }
    }
    Ok(BreaklineSet {
        lines: r.lines,
        crs: geojson_crs(obj),
        source: path.display().to_string(),
    })
}

/// The feature a geometry belongs to.
struct Ctx {
    place: FeaturePlace,
    id: i64,
    label: Option<String>,
    heights: Vec<(String, Result<f64, String>)>,
}

struct GeoJsonReader<'a> {
    path: &'a Path,
    lines: Vec<Breakline>,
}

impl GeoJsonReader<'_> {
    fn feature(&mut self, index: usize, f: &Value) -> Result<(), ReadError> {
        let path = self.path;
        let no_id = FeaturePlace::feature(index, None);
        let obj = f
            .as_object()
            .ok_or_else(|| feature_err(path, no_id, "not a JSON object"))?;
        match type_of(obj) {
            Some("Feature") => {}
            Some(t) => {
                return Err(feature_err(
                    path,
                    no_id,
                    format!("type is {t:?}, expected \"Feature\""),
                ))
            }
            None => return Err(feature_err(path, no_id, "no \"type\" member")),
        }
        let props = obj.get("properties").and_then(Value::as_object);
        let member_id = obj.get("id");
        let id = member_id
            .and_then(|v| as_integer(v).or_else(|| as_text(v)?.trim().parse::<i64>().ok()))
            .or_else(|| props.and_then(|p| p.get("id")).and_then(as_integer));
        let label = props
            .and_then(|p| {
                p.get("name")
                    .and_then(as_text)
                    .or_else(|| p.get("kind").and_then(as_text))
            })
            .or_else(|| {
                member_id
                    .and_then(as_text)
                    .filter(|s| s.trim().parse::<i64>().is_err())
            })
            .map(str::to_string);
        let heights = props
            .into_iter()
            .flatten()
            .filter(|(k, v)| is_height_attribute(k) && !v.is_null())
            .map(|(k, v)| (k.clone(), v.as_f64().ok_or_else(|| short(&v.to_string()))))
            .collect();
        let ctx = Ctx {
            place: FeaturePlace::feature(index, id),
            id: id.unwrap_or(index as i64),
            label,
            heights,
        };
        let mut part = 0;
        match obj.get("geometry") {
            None => Err(feature_err(path, ctx.place, "no \"geometry\" member")),
            Some(g) => self.geometry(&ctx, g, &mut part),
        }
    }

    fn geometry(&mut self, ctx: &Ctx, g: &Value, part: &mut usize) -> Result<(), ReadError> {
        let path = self.path;
        if g.is_null() {
            return Ok(());
        }
        let obj = g
            .as_object()
            .ok_or_else(|| feature_err(path, ctx.place, "the geometry is not a JSON object"))?;
        let t = type_of(obj)
            .ok_or_else(|| feature_err(path, ctx.place, "the geometry has no \"type\""))?;
        if t == "GeometryCollection" {
            let members = obj
                .get("geometries")
                .and_then(Value::as_array)
                .ok_or_else(|| {
                    feature_err(
                        path,
                        ctx.place,
                        "the GeometryCollection has no \"geometries\" array",
                    )
                })?;
            for m in members {
                self.geometry(ctx, m, part)?;
            }
            return Ok(());
        }
        // Nesting depth of the line arrays within `coordinates`, and whether they are rings.
        let polygon = Some(RingRole::Exterior);
        let (depth, ring) = match t {
            "LineString" => (0, None),
            "MultiLineString" => (1, None),
            "Polygon" => (1, polygon),
            "MultiPolygon" => (2, polygon),
            "Point" | "MultiPoint" => {
                return Err(feature_err(
                    path,
                    ctx.place,
                    format!("{t} geometry is not a line"),
                ))
            }
            _ => {
                return Err(feature_err(
                    path,
                    ctx.place,
                    format!("unsupported geometry type {t:?}"),
                ))
            }
        };
        let coords = obj.get("coordinates").ok_or_else(|| {
            feature_err(path, ctx.place, format!("the {t} has no \"coordinates\""))
        })?;
        self.lines_at(ctx, t, coords, depth, ring, part)
    }

    fn lines_at(
        &mut self,
        ctx: &Ctx,
        t: &str,
        coords: &Value,
        depth: usize,
        ring: Option<RingRole>,
        part: &mut usize,
    ) -> Result<(), ReadError> {
        let path = self.path;
        let arr = coords.as_array().ok_or_else(|| {
            feature_err(
                path,
                ctx.place.part(*part),
                format!("the {t}'s coordinates are not an array"),
            )
        })?;
        if depth > 0 {
            for (k, c) in arr.iter().enumerate() {
                // A polygon's rings: the first is its exterior, the others holes.
                let role = match (ring, depth) {
                    (None, _) => None,
                    (Some(_), 1) if k > 0 => Some(RingRole::Hole),
                    (Some(_), 1) => Some(RingRole::Exterior),
                    (Some(r), _) => Some(r),
                };
                self.lines_at(ctx, t, c, depth - 1, role, part)?;
            }
            return Ok(());
        }
        let place = ctx.place.part(*part);
        let mut vertices = Vec::with_capacity(arr.len());
        let mut dims = 0;
        for (i, p) in arr.iter().enumerate() {
            let pos = p.as_array().ok_or_else(|| {
                feature_err(path, place.vertex(i), "the position is not an array")
            })?;
            let d = pos.len().min(3);
            if d < 2 {
                return Err(feature_err(
                    path,
                    place.vertex(i),
                    format!("a position needs at least 2 numbers, found {}", pos.len()),
                ));
            }
            if i == 0 {
                dims = d;
            } else if d != dims {
                return Err(feature_err(
                    path,
                    place.vertex(i),
                    format!(
                        "the position is {d}D but vertex 0 is {dims}D (mixed 2D and 3D positions in one line)"
                    ),
                ));
            }
            let mut v = [f64::NAN; 3];
            for k in 0..d {
                v[k] = number(&pos[k]).ok_or_else(|| {
                    feature_err(
                        path,
                        place.vertex(i),
                        format!(
                            "{} is not a number: {}",
                            ["x", "y", "z"][k],
                            short(&pos[k].to_string())
                        ),
                    )
                })?;
            }
            vertices.push(v);
        }
        let mut line = make_line(path, place, ctx.id, &ctx.label, vertices, dims == 3, ring)?;
        line.heights.clone_from(&ctx.heights);
        self.lines.push(line);
        *part += 1;
        Ok(())
    }
}

/// A coordinate: a JSON number, or one of the markers of [`patch_non_finite`].
fn number(v: &Value) -> Option<f64> {
    match v {
        Value::Number(n) => n.as_f64(),
        Value::String(s) => match s.as_str() {
            NAN_MARK => Some(f64::NAN),
            INF_MARK => Some(f64::INFINITY),
            NEG_INF_MARK => Some(f64::NEG_INFINITY),
            _ => None,
        },
        _ => None,
    }
}

fn short(s: &str) -> String {
    crate::show_token(s.as_bytes())
}

// ---------------------------------------------------------------------------------- shapefile

fn shp_err(path: &Path, index: Option<usize>, e: shapefile::Error) -> ReadError {
    match e {
        shapefile::Error::IoError(source) if index.is_none() => io_err(path, source),
        source => ReadError::Shapefile {
            path: path.to_path_buf(),
            index,
            source: Box::new(source),
        },
    }
}

/// A sibling file with the given extension (lower or upper case), if it exists.
fn sibling(path: &Path, ext: &str) -> Option<std::path::PathBuf> {
    [ext.to_ascii_lowercase(), ext.to_ascii_uppercase()]
        .into_iter()
        .map(|e| path.with_extension(e))
        .find(|p| p.is_file())
}

/// What a record of the sibling `.dbf` file says of its shape: the `name` attribute (any
/// case) and the height attributes (see [`Breakline::heights`]).
#[derive(Clone, Default)]
struct Record {
    name: Option<String>,
    heights: Vec<(String, Result<f64, String>)>,
}

/// The [`Record`] of each record of the sibling `.dbf` file, if there is one.
fn dbf_records(path: &Path) -> Result<Vec<Record>, ReadError> {
    use shapefile::dbase::{self, FieldValue};
    let Some(dbf) = sibling(path, "dbf") else {
        return Ok(Vec::new());
    };
    let wrap = |index, e: dbase::Error| ReadError::Shapefile {
        path: dbf.clone(),
        index,
        source: Box::new(shapefile::Error::DbaseError(e)),
    };
    let mut reader = dbase::ReaderBuilder::new()
        .with_encoding(dbase::encoding::UnicodeLossy)
        .open(&dbf)
        .map_err(|e| wrap(None, e))?;
    let names: Vec<String> = reader
        .fields()
        .iter()
        .map(|f| f.name().to_string())
        .collect();
    let name_field = names
        .iter()
        .find(|n| n.eq_ignore_ascii_case("name"))
        .cloned();
    let height_fields: Vec<String> = names
        .iter()
        .filter(|n| is_height_attribute(n))
        .cloned()
        .collect();
    if name_field.is_none() && height_fields.is_empty() {
        return Ok(Vec::new());
    }
    let mut records = Vec::new();
    for (i, rec) in reader.iter_records().enumerate() {
        let rec = rec.map_err(|e| wrap(Some(i), e))?;
        let name = match name_field.as_ref().and_then(|f| rec.get(f)) {
            Some(FieldValue::Character(Some(s))) | Some(FieldValue::Memo(s)) => {
                let s = s.trim();
                (!s.is_empty()).then(|| s.to_string())
            }
            _ => None,
        };
        let heights = height_fields
            .iter()
            .filter_map(|f| {
                let v = match rec.get(f)? {
                    FieldValue::Numeric(Some(x)) | FieldValue::Double(x) => Ok(*x),
                    FieldValue::Float(Some(x)) => Ok(f64::from(*x)),
                    FieldValue::Integer(x) => Ok(f64::from(*x)),
                    FieldValue::Currency(x) => Ok(*x),
                    FieldValue::Numeric(None) | FieldValue::Float(None) => return None,
                    FieldValue::Character(None) => return None,
                    FieldValue::Character(Some(s)) if s.trim().is_empty() => return None,
                    other => Err(short(&format!("{other:?}"))),
                };
                Some((f.clone(), v))
            })
            .collect();
        records.push(Record { name, heights });
    }
    Ok(records)
}

fn read_shapefile(path: &Path) -> Result<BreaklineSet, ReadError> {
    use shapefile::Shape;
    let mut reader = shapefile::ShapeReader::from_path(path).map_err(|e| shp_err(path, None, e))?;
    let crs = crate::asc::read_prj(path)?;
    let records = dbf_records(path)?;
    let mut lines = Vec::new();
    for (i, shape) in reader.iter_shapes().enumerate() {
        let shape = shape.map_err(|e| shp_err(path, Some(i), e))?;
        let place = FeaturePlace::feature(i, None);
        let record = records.get(i).cloned().unwrap_or_default();
        let label = record.name;
        let xy = |parts: Vec<(Vec<[f64; 3]>, Option<RingRole>)>, has_z: bool| {
            parts
                .into_iter()
                .enumerate()
                .map(|(k, (v, role))| {
                    let mut line =
                        make_line(path, place.part(k), i as i64, &label, v, has_z, role)?;
                    line.heights.clone_from(&record.heights);
                    Ok::<_, ReadError>(line)
                })
                .collect::<Result<Vec<_>, _>>()
        };
        let got = match shape {
            Shape::NullShape => continue,
            Shape::Polyline(p) => xy(parts2(p.parts(), |q| [q.x, q.y, f64::NAN]), false)?,
            Shape::PolylineM(p) => xy(parts2(p.parts(), |q| [q.x, q.y, f64::NAN]), false)?,
            Shape::PolylineZ(p) => xy(parts2(p.parts(), |q| [q.x, q.y, q.z]), true)?,
            Shape::Polygon(p) => xy(rings2(p.rings(), |q| [q.x, q.y, f64::NAN]), false)?,
            Shape::PolygonM(p) => xy(rings2(p.rings(), |q| [q.x, q.y, f64::NAN]), false)?,
            Shape::PolygonZ(p) => xy(rings2(p.rings(), |q| [q.x, q.y, q.z]), true)?,
            other => {
                let t = other.shapetype();
                let what = if matches!(t, shapefile::ShapeType::Multipatch) {
                    format!("{t} geometry is not supported")
                } else {
                    format!("{t} geometry is not a line")
                };
                return Err(feature_err(path, place, what));
            }
        };
        lines.extend(got);
    }
    Ok(BreaklineSet {
        lines,
        crs,
        source: path.display().to_string(),
    })
}

type Parts = Vec<(Vec<[f64; 3]>, Option<RingRole>)>;

fn parts2<P>(parts: &[Vec<P>], f: impl Fn(&P) -> [f64; 3]) -> Parts {
    parts
        .iter()
        .map(|p| (p.iter().map(&f).collect(), None))
        .collect()
}

fn rings2<P>(rings: &[shapefile::PolygonRing<P>], f: impl Fn(&P) -> [f64; 3]) -> Parts {
    rings
        .iter()
        .map(|r| {
            let role = match r {
                shapefile::PolygonRing::Outer(_) => RingRole::Exterior,
                shapefile::PolygonRing::Inner(_) => RingRole::Hole,
            };
            (r.points().iter().map(&f).collect(), Some(role))
        })
        .collect()
}
