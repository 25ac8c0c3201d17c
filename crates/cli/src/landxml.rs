//! LandXML 1.2 of one level: a TIN `Surface` for Civil 3D, 12d, Trimble Business Center and
//! the other tools that read LandXML surfaces.
//!
//! The level's vertices are the `Pnts` (`P` text is "northing easting elevation", y before
//! x, with the pyramid's point id + 1 as the `id`, so ids are stable across levels and
//! windows), its triangles the `Faces` (counter-clockwise, `F` text the three point ids, `n`
//! the 1-based indices of the faces across its three sides, 0 for none in the file), and
//! its constraint edges the `SourceData/Breaklines`: chained into polylines of one kind, a
//! `Breakline` with `desc="real"` (a part of the input's breaklines) or `desc="generalized"`
//! (the paper's generalized constraints of a coarse level). Units are metres (LandXML needs
//! them; cdp does not know the CRS's units) and the CRS is named when the pyramid has one
//! (`epsgCode` for `EPSG:N`, `ogcWktCode` for WKT).

use crate::extract::{ends_of_kind, SurfaceInfo};
use cdp_store::{EdgeKind, LevelMesh};
use quick_xml::events::{BytesDecl, BytesText, Event};
use quick_xml::Writer;
use std::collections::{BTreeMap, HashMap};
use std::io::Write;

/// Writes the level `m` as a LandXML 1.2 document.
pub fn write_landxml(w: &mut impl Write, m: &LevelMesh, info: &SurfaceInfo) -> std::io::Result<()> {
    let mut x = Writer::new_with_indent(w, b' ', 1);
    x.write_event(Event::Decl(BytesDecl::new("1.0", Some("UTF-8"), None)))?;
    let (date, time) = info
        .created_at
        .trim_end_matches('Z')
        .split_once('T')
        .unwrap_or((info.created_at, "00:00:00"));
    x.create_element("LandXML")
        .with_attributes([
            ("xmlns", "http://www.landxml.org/schema/LandXML-1.2"),
            ("xmlns:xsi", "http://www.w3.org/2001/XMLSchema-instance"),
            (
                "xsi:schemaLocation",
                "http://www.landxml.org/schema/LandXML-1.2 http://www.landxml.org/schema/LandXML-1.2/LandXML-1.2.xsd",
            ),
            ("version", "1.2"),
            ("date", date),
            ("time", time),
        ])
        .write_inner_content(|x| {
            within(x, "Units", &[], |x| {
                x.create_element("Metric")
                    .with_attributes([
                        ("areaUnit", "squareMeter"),
                        ("linearUnit", "meter"),
                        ("volumeUnit", "cubicMeter"),
                        ("temperatureUnit", "celsius"),
                        ("pressureUnit", "milliBars"),
                        ("angularUnit", "decimal degrees"),
                        ("directionUnit", "decimal degrees"),
                    ])
                    .write_empty()?;
                Ok(())
            })?;
            if let Some(crs) = info.crs {
                let el = x.create_element("CoordinateSystem");
                match crs.strip_prefix("EPSG:") {
                    Some(code) => el.with_attribute(("epsgCode", code)).write_empty()?,
                    None => el.with_attribute(("ogcWktCode", crs)).write_empty()?,
                };
            }
            x.create_element("Application")
                .with_attributes([
                    ("name", "cdp"),
                    ("version", env!("CARGO_PKG_VERSION")),
                    ("desc", "constrained Delaunay pyramid"),
                ])
                .write_empty()?;
            within(x, "Surfaces", &[], |x| {
                let desc = format!(
                    "cdp level {}, epsilon {}, max error {}",
                    m.level, m.epsilon, m.max_error
                );
                let attrs = [("name", info.name), ("desc", desc.as_str())];
                within(x, "Surface", &attrs, |x| surface(x, m))
            })
        })?;
    x.into_inner().write_all(b"\n")
}

fn surface<W: Write>(x: &mut Writer<W>, m: &LevelMesh) -> std::io::Result<()> {
    let id = |k: usize| m.vertices[k].0 as u64 + 1;
    let lines = chains(m);
    if !lines.is_empty() {
        within(x, "SourceData", &[], |x| {
            within(x, "Breaklines", &[], |x| {
                for (kind, chain) in &lines {
                    let mut text = String::new();
                    for &k in chain {
                        let p = m.vertices[k as usize].1;
                        push_point(&mut text, p.y, p.x, p.z);
                    }
                    let attrs = [("brkType", "standard"), ("desc", kind.as_str())];
                    within(x, "Breakline", &attrs, |x| {
                        x.create_element("PntList3D")
                            .write_text_content(BytesText::new(&text))?;
                        Ok(())
                    })?;
                }
                Ok(())
            })
        })?;
    }
    let (lo, hi) = m
        .vertices
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), (_, p)| {
            (lo.min(p.z), hi.max(p.z))
        });
    let (lo, hi) = (lo.to_string(), hi.to_string());
    let mut def = x
        .create_element("Definition")
        .with_attribute(("surfType", "TIN"));
    if !m.vertices.is_empty() {
        def = def.with_attributes([("elevMin", lo.as_str()), ("elevMax", hi.as_str())]);
    }
    def.write_inner_content(|x| {
        within(x, "Pnts", &[], |x| {
            let mut text = String::new();
            for (k, (_, p)) in m.vertices.iter().enumerate() {
                text.clear();
                push_point(&mut text, p.y, p.x, p.z);
                x.create_element("P")
                    .with_attribute(("id", id(k).to_string().as_str()))
                    .write_text_content(BytesText::new(&text))?;
            }
            Ok(())
        })?;
        within(x, "Faces", &[], |x| {
            let n = neighbours(m);
            for (c, n) in m.triangle_corners.iter().zip(&n) {
                let text = format!(
                    "{} {} {}",
                    id(c[0] as usize),
                    id(c[1] as usize),
                    id(c[2] as usize)
                );
                let n = format!("{} {} {}", n[0], n[1], n[2]);
                x.create_element("F")
                    .with_attribute(("n", n.as_str()))
                    .write_text_content(BytesText::new(&text))?;
            }
            Ok(())
        })?;
        Ok(())
    })?;
    Ok(())
}

/// Per face, LandXML's `n`: the 1-based index in the Faces of the face across each side
/// (first to second corner, second to third, third to first), 0 where no face of `m` is
/// there (the surface's boundary, or the window's).
fn neighbours(m: &LevelMesh) -> Vec<[usize; 3]> {
    let sides = |c: &[u32; 3]| [[c[0], c[1]], [c[1], c[2]], [c[2], c[0]]];
    let mut face_of: HashMap<[u32; 2], usize> = HashMap::with_capacity(3 * m.triangles.len());
    for (f, c) in m.triangle_corners.iter().enumerate() {
        for side in sides(c) {
            face_of.insert(side, f + 1);
        }
    }
    m.triangle_corners
        .iter()
        .map(|c| sides(c).map(|[a, b]| face_of.get(&[b, a]).copied().unwrap_or(0)))
        .collect()
}

/// Writes the element `name` with `attrs` around what `inner` writes.
fn within<W: Write>(
    x: &mut Writer<W>,
    name: &str,
    attrs: &[(&str, &str)],
    inner: impl FnOnce(&mut Writer<W>) -> std::io::Result<()>,
) -> std::io::Result<()> {
    x.create_element(name)
        .with_attributes(attrs.iter().copied())
        .write_inner_content(inner)?;
    Ok(())
}

/// Appends "a b c" (shortest round-trip decimals), space-separated from what is there.
fn push_point(text: &mut String, a: f64, b: f64, c: f64) {
    use std::fmt::Write as _;
    let sep = if text.is_empty() { "" } else { " " };
    let _ = write!(text, "{sep}{a} {b} {c}");
}

/// The constraint edges of `m` chained into polylines of one kind (indices into
/// `m.vertices`): through every vertex where exactly two edges of the kind meet; what is
/// left is closed rings. Every edge is in exactly one chain.
fn chains(m: &LevelMesh) -> Vec<(EdgeKind, Vec<u32>)> {
    let mut out = Vec::new();
    for kind in [EdgeKind::Real, EdgeKind::Generalized] {
        let edges: Vec<[u32; 2]> = ends_of_kind(m, kind).collect();
        let mut at: BTreeMap<u32, Vec<usize>> = BTreeMap::new();
        for (i, e) in edges.iter().enumerate() {
            at.entry(e[0]).or_default().push(i);
            at.entry(e[1]).or_default().push(i);
        }
        let mut used = vec![false; edges.len()];
        let walk = |start: u32, first: usize, used: &mut Vec<bool>| {
            let mut chain = vec![start];
            let (mut v, mut e) = (start, first);
            loop {
                used[e] = true;
                v = if edges[e][0] == v {
                    edges[e][1]
                } else {
                    edges[e][0]
                };
                chain.push(v);
                let next = at[&v].iter().copied().find(|&f| !used[f]);
                match next {
                    Some(f) if at[&v].len() == 2 => e = f,
                    _ => break,
                }
            }
            chain
        };
        // Open chains start at the ends and branch points; then the rings.
        for (&v, incident) in &at {
            if incident.len() != 2 {
                for &e in incident {
                    if !used[e] {
                        out.push((kind, walk(v, e, &mut used)));
                    }
                }
            }
        }
        for e in 0..edges.len() {
            if !used[e] {
                out.push((kind, walk(edges[e][0], e, &mut used)));
            }
        }
    }
    out
}
