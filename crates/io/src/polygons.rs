//! Footprint polygons (`cdp build --clip`, `--erase`): the polygons and multipolygons of a
//! GeoJSON file or an ESRI shapefile, with their holes.
//!
//! [`read_polygons`] reads the file with the breakline readers ([`crate::read_breaklines`]:
//! the same checks of each ring, the same places in errors) and groups the rings back into
//! polygons: every exterior ring starts a polygon, and the holes that follow it are its
//! holes. A file with lines that are not polygon rings, or with no polygon at all, is refused.
//!
//! # The height of a replace polygon ([`Polygon::height`], `cdp build --replace`)
//! A replace polygon's height is given by its feature, in either or both of two ways:
//! * an attribute named `elevation`, `height` or `z` (any case): a GeoJSON property or a
//!   `.dbf` field that is a number (null and empty values count as absent);
//! * Z coordinates (3D positions, shapefile PolygonZ), the same on every vertex of every
//!   ring of the polygon.
//!
//! Every height given must be the same number; a polygon without any, with Z coordinates that
//! differ, with an attribute that is not a number, or with two heights that differ is refused,
//! naming the file and the feature.

use std::path::Path;

use crate::breaklines::{read_breaklines, FeaturePlace, RingRole};
use crate::{invalid, ReadError};

/// One polygon: an exterior ring and its holes, each as read (z NaN when 2D; the ring's
/// closing vertex not repeated).
#[derive(Clone, Debug, PartialEq)]
pub struct Polygon {
    /// The feature's id (as [`crate::Breakline::id`]).
    pub id: i64,
    /// The 0-based index of the feature in the file.
    pub feature_index: usize,
    /// The 0-based part of the feature where the exterior ring is (polygons of a
    /// MultiPolygon are numbered by their rings, as the breakline parts).
    pub part: usize,
    /// The exterior ring's vertices.
    pub exterior: Vec<[f64; 3]>,
    /// The holes' vertices, in file order.
    pub holes: Vec<Vec<[f64; 3]>>,
    /// Whether the rings have Z coordinates.
    pub has_z: bool,
    /// The feature's height attributes (see [`crate::Breakline::heights`]).
    pub heights: Vec<(String, Result<f64, String>)>,
}

impl Polygon {
    /// Where the polygon is in its file, for messages: `clip.geojson, feature 3, part 0`.
    pub fn place(&self, source: &str) -> String {
        crate::breaklines::feature_place(source, self.id, self.feature_index, self.part)
    }

    /// The height of the polygon as a replace polygon (see the module docs); `source` is its
    /// file, for messages.
    ///
    /// # Errors
    /// No height, Z coordinates that differ, an attribute that is not a number, two heights
    /// that differ.
    pub fn height(&self, source: &str) -> Result<f64, ReadError> {
        let fail = |message: String| ReadError::Breakline {
            path: source.into(),
            place: FeaturePlace {
                feature: self.feature_index,
                id: (self.id != self.feature_index as i64).then_some(self.id),
                part: Some(self.part),
                vertex: None,
            },
            message,
        };
        let mut given: Vec<(String, f64)> = Vec::new();
        for (name, v) in &self.heights {
            match v {
                Ok(h) if h.is_finite() => given.push((format!("the attribute {name}"), *h)),
                Ok(h) => {
                    return Err(fail(format!(
                        "the attribute {name} is {h}, not a finite height"
                    )))
                }
                Err(text) => {
                    return Err(fail(format!(
                        "the attribute {name} is {text}, not a number (a replace polygon's height)"
                    )))
                }
            }
        }
        if self.has_z {
            let z = self
                .exterior
                .iter()
                .chain(self.holes.iter().flatten())
                .map(|v| v[2]);
            let (lo, hi) = z.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), z| {
                (lo.min(z), hi.max(z))
            });
            if lo != hi {
                return Err(fail(format!(
                    "the Z coordinates of the replace polygon differ (from {lo} to {hi}): its height is ambiguous (make them equal, or drop them and give an elevation attribute)"
                )));
            }
            given.push(("the Z coordinates".into(), lo));
        }
        let Some((first, h)) = given.first().cloned() else {
            return Err(fail(
                "the replace polygon has no height: give it an attribute elevation, height or z, or Z coordinates all equal".into(),
            ));
        };
        if let Some((other, g)) = given.iter().find(|(_, g)| *g != h) {
            return Err(fail(format!(
                "the replace polygon's height is ambiguous: {first} says {h}, {other} {g}"
            )));
        }
        Ok(h)
    }
}

/// The polygons of one file.
#[derive(Clone, Debug, PartialEq)]
pub struct PolygonSet {
    /// The polygons, in file order.
    pub polygons: Vec<Polygon>,
    /// The CRS named by the file, as [`crate::BreaklineSet::crs`].
    pub crs: Option<String>,
    /// The file, as given.
    pub source: String,
}

/// Reads the polygons of a GeoJSON (`.geojson`, `.json`) or shapefile (`.shp`) file: Polygon
/// and MultiPolygon geometries (shapefile Polygon, PolygonM, PolygonZ records), each polygon
/// an exterior ring with its holes.
///
/// # Errors
/// Everything [`read_breaklines`] refuses; a feature that is a line rather than a polygon
/// (naming it); a file without any polygon.
pub fn read_polygons(path: &Path) -> Result<PolygonSet, ReadError> {
    let set = read_breaklines(path)?;
    let mut polygons: Vec<Polygon> = Vec::new();
    for line in set.lines {
        let place = FeaturePlace {
            feature: line.feature_index,
            id: (line.id != line.feature_index as i64).then_some(line.id),
            part: Some(line.part),
            vertex: None,
        };
        match line.ring {
            None => {
                return Err(ReadError::Breakline {
                    path: path.to_path_buf(),
                    place,
                    message: "a line, not a polygon (footprint polygons are Polygon or MultiPolygon geometries)".into(),
                })
            }
            Some(RingRole::Exterior) => polygons.push(Polygon {
                id: line.id,
                feature_index: line.feature_index,
                part: line.part,
                exterior: line.vertices,
                holes: Vec::new(),
                has_z: line.has_z,
                heights: line.heights,
            }),
            Some(RingRole::Hole) => match polygons.last_mut() {
                Some(p) if p.feature_index == line.feature_index => p.holes.push(line.vertices),
                _ => {
                    return Err(ReadError::Breakline {
                        path: path.to_path_buf(),
                        place,
                        message: "a hole (inner ring) before any exterior ring of its feature"
                            .into(),
                    })
                }
            },
        }
    }
    if polygons.is_empty() {
        return Err(invalid(
            path,
            None,
            "the file holds no polygon (footprint polygons are Polygon or MultiPolygon geometries)",
        ));
    }
    Ok(PolygonSet {
        polygons,
        crs: set.crs,
        source: path.display().to_string(),
    })
}

/// The EPSG code a CRS string names, if it names one: `EPSG:NNNN` (as the readers write
/// them), or the CRS's own `AUTHORITY["EPSG","NNNN"]` (WKT 1) or `ID["EPSG",NNNN]` (WKT 2),
/// the last one in the text. Two CRSs can be told apart when both have one.
pub fn epsg_code(crs: &str) -> Option<u32> {
    let s = crs.trim();
    if let Some(code) = s.strip_prefix("EPSG:").or_else(|| s.strip_prefix("epsg:")) {
        return code.trim().parse().ok();
    }
    let upper = s.to_ascii_uppercase();
    let at = ["AUTHORITY[\"EPSG\"", "ID[\"EPSG\""]
        .iter()
        .filter_map(|k| upper.rfind(k).map(|i| i + k.len()))
        .max()?;
    let digits: String = upper[at..]
        .trim_start_matches(|c: char| c == ',' || c == '"' || c.is_whitespace())
        .chars()
        .take_while(char::is_ascii_digit)
        .collect();
    digits.parse().ok()
}

#[cfg(test)]
mod tests {
    use super::epsg_code;

    #[test]
    fn epsg_codes_are_found_in_codes_and_wkt() {
        assert_eq!(epsg_code("EPSG:32633"), Some(32633));
        let wkt1 = r#"PROJCS["WGS 84 / UTM zone 33N",GEOGCS["WGS 84",AUTHORITY["EPSG","4326"]],AUTHORITY["EPSG","32633"]]"#;
        assert_eq!(epsg_code(wkt1), Some(32633));
        let wkt2 = r#"PROJCRS["x",BASEGEOGCRS["y",ID["EPSG",4326]],ID["EPSG",26915]]"#;
        assert_eq!(epsg_code(wkt2), Some(26915));
        assert_eq!(epsg_code("urn:ogc:def:crs:OGC:1.3:CRS84"), None);
        assert_eq!(epsg_code(r#"LOCAL_CS["somewhere"]"#), None);
    }
}
