//! `cdp extract`: one level (optionally in a window) as JSON, OBJ, PLY, GeoJSON or LandXML.

use crate::format;
use crate::landxml::{write_landxml, SurfaceInfo};
use anyhow::{Context, Result};
use cdp_store::LevelMesh;
use clap::{Args, ValueEnum};
use serde_json::json;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Write one level of a pyramid: its triangles, vertices and constraint edges.
///
/// With --bbox, only the triangles whose closed area meets the closed window (exact test)
/// and the constraint edges meeting it, with their vertices. Triangles are
/// counter-clockwise.
#[derive(Args, Debug)]
#[command(after_help = "\
Formats:
  json     {\"level\", \"epsilon\", \"max_error\", \"vertices\": [[id, x, y, z], ...],
           \"triangles\": [[a, b, c], ...], \"constraints\": [[a, b, \"real\"|\"generalized\"], ...]}
           (a, b, c: point ids, as in vertices)
  obj      Wavefront OBJ: `v x y z` lines, then `f i j k` (1-based indices into the v lines)
           and `l i j` lines for the constraint edges
  ply      ASCII PLY: vertex (x, y, z, id), face (vertex_indices, 0-based) and edge (vertex1,
           vertex2, kind: 1 real, 2 generalized) elements
  geojson  FeatureCollection: a Polygon per triangle (closed ring, properties id and level),
           a LineString per constraint edge (properties kind and level); coordinates x, y, z
           (QGIS, GDAL/OGR, web maps)
  landxml  LandXML 1.2 TIN Surface (Civil 3D, 12d Model, Trimble Business Center): Pnts with
           \"northing easting elevation\" (y before x) and id = point id + 1, Faces (counter-
           clockwise), the constraint edges as SourceData/Breaklines chained into polylines,
           desc \"real\" or \"generalized\"; units metres, the CRS as epsgCode or ogcWktCode

Examples:
  cdp extract jb.cdp --level 0
  cdp extract jb.cdp --level 3 --bbox=-84.3,36.2,-84.2,36.3 -o part.geojson")]
pub struct ExtractArgs {
    /// The pyramid file.
    #[arg(value_name = "FILE")]
    pub file: PathBuf,

    /// The level to extract, from 0 (the coarsest) to the number of levels - 1.
    #[arg(short, long, value_name = "K")]
    pub level: u32,

    /// Only what meets this window (closed; in the coordinates of the data). Write
    /// `--bbox=-84.3,...` or `--bbox -84.3,...` for negative numbers.
    #[arg(long, value_name = "MINX,MINY,MAXX,MAXY", value_parser = parse_bbox, allow_hyphen_values = true)]
    pub bbox: Option<[f64; 4]>,

    /// The output format. [default: from OUT's extension (.json, .obj, .ply, .geojson,
    /// .xml), else json]
    #[arg(short, long, value_enum, value_name = "FORMAT")]
    pub format: Option<Format>,

    /// Write to this file instead of standard output (replaced if it exists).
    #[arg(short, long, value_name = "OUT")]
    pub output: Option<PathBuf>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Format {
    /// JSON with vertex ids (the default).
    Json,
    /// Wavefront OBJ.
    Obj,
    /// ASCII PLY.
    Ply,
    /// GeoJSON FeatureCollection.
    Geojson,
    /// LandXML 1.2 TIN surface.
    Landxml,
}

/// Parses `MINX,MINY,MAXX,MAXY`: four finite numbers with min <= max.
pub fn parse_bbox(s: &str) -> Result<[f64; 4], String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    if parts.len() != 4 {
        return Err(format!(
            "expected 4 comma-separated numbers MINX,MINY,MAXX,MAXY, got {}",
            parts.len()
        ));
    }
    let names = ["MINX", "MINY", "MAXX", "MAXY"];
    let mut b = [0.0; 4];
    for (i, p) in parts.iter().enumerate() {
        let v: f64 = p
            .parse()
            .map_err(|_| format!("{} is {p:?}, not a number", names[i]))?;
        if !v.is_finite() {
            return Err(format!("{} is {p:?}, not a finite number", names[i]));
        }
        b[i] = v;
    }
    if b[0] > b[2] {
        return Err(format!("MINX {} is greater than MAXX {}", b[0], b[2]));
    }
    if b[1] > b[3] {
        return Err(format!("MINY {} is greater than MAXY {}", b[1], b[3]));
    }
    Ok(b)
}

fn format_from_extension(path: &Path) -> Option<Format> {
    let ext = path.extension()?.to_str()?.to_ascii_lowercase();
    Some(match ext.as_str() {
        "json" => Format::Json,
        "obj" => Format::Obj,
        "ply" => Format::Ply,
        "geojson" => Format::Geojson,
        "xml" | "landxml" => Format::Landxml,
        _ => return None,
    })
}

pub fn run(a: ExtractArgs) -> Result<ExitCode> {
    let store = format::open_store(&a.file)?;
    format::check_level(store.info(), a.level)?;
    let mesh = store
        .level_window(a.level, a.bbox)
        .with_context(|| format!("cannot read level {} of {}", a.level, a.file.display()))?;
    let fmt = a
        .format
        .or_else(|| a.output.as_deref().and_then(format_from_extension))
        .unwrap_or(Format::Json);
    let stem = a
        .file
        .file_stem()
        .map_or("pyramid".into(), |s| s.to_string_lossy());
    let name = format!("{stem} level {}", a.level);
    let surface = SurfaceInfo {
        name: &name,
        crs: store.info().meta.crs.as_deref(),
        created_at: &store.info().created_at,
    };
    match &a.output {
        None => {
            let mut w = BufWriter::new(std::io::stdout().lock());
            write_mesh(&mut w, &mesh, fmt, &surface).context("cannot write to standard output")?;
        }
        Some(path) => {
            let written = (|| -> std::io::Result<()> {
                let mut w = BufWriter::new(std::fs::File::create(path)?);
                write_mesh(&mut w, &mesh, fmt, &surface)?;
                w.into_inner().map_err(|e| e.into_error())?.sync_all()
            })();
            if let Err(e) = written {
                let _ = std::fs::remove_file(path);
                return Err(e).with_context(|| format!("cannot write {}", path.display()));
            }
        }
    }
    Ok(ExitCode::SUCCESS)
}

pub fn write_mesh(
    w: &mut impl Write,
    m: &LevelMesh,
    fmt: Format,
    surface: &SurfaceInfo,
) -> std::io::Result<()> {
    match fmt {
        Format::Json => write_json(w, m),
        Format::Obj => write_obj(w, m),
        Format::Ply => write_ply(w, m),
        Format::Geojson => write_geojson(w, m),
        Format::Landxml => write_landxml(w, m, surface),
    }?;
    w.flush()
}

fn write_json(w: &mut impl Write, m: &LevelMesh) -> std::io::Result<()> {
    // The same encoder as the server's triangles route: one shape, one implementation.
    cdp_server::encode::write_mesh_json(w, m)?;
    writeln!(w)
}

fn write_obj(w: &mut impl Write, m: &LevelMesh) -> std::io::Result<()> {
    writeln!(
        w,
        "# cdp level {}, epsilon {}, max error {}: {} vertices, {} triangles, {} constraint edges",
        m.level,
        m.epsilon,
        m.max_error,
        m.vertices.len(),
        m.triangles.len(),
        m.constraints.len()
    )?;
    writeln!(w, "o level_{}", m.level)?;
    for (_, p) in &m.vertices {
        writeln!(w, "v {} {} {}", p.x, p.y, p.z)?;
    }
    for [a, b, c] in &m.triangle_corners {
        writeln!(w, "f {} {} {}", a + 1, b + 1, c + 1)?;
    }
    for [a, b] in &m.constraint_ends {
        writeln!(w, "l {} {}", a + 1, b + 1)?;
    }
    Ok(())
}

fn write_ply(w: &mut impl Write, m: &LevelMesh) -> std::io::Result<()> {
    writeln!(w, "ply")?;
    writeln!(w, "format ascii 1.0")?;
    writeln!(
        w,
        "comment cdp level {}, epsilon {}, max error {}",
        m.level, m.epsilon, m.max_error
    )?;
    writeln!(w, "comment vertex id: the point id in the pyramid; edge kind: 1 real, 2 generalized constraint")?;
    writeln!(w, "element vertex {}", m.vertices.len())?;
    writeln!(w, "property double x")?;
    writeln!(w, "property double y")?;
    writeln!(w, "property double z")?;
    writeln!(w, "property uint id")?;
    writeln!(w, "element face {}", m.triangles.len())?;
    writeln!(w, "property list uchar uint vertex_indices")?;
    writeln!(w, "element edge {}", m.constraints.len())?;
    writeln!(w, "property uint vertex1")?;
    writeln!(w, "property uint vertex2")?;
    writeln!(w, "property uchar kind")?;
    writeln!(w, "end_header")?;
    for (id, p) in &m.vertices {
        writeln!(w, "{} {} {} {id}", p.x, p.y, p.z)?;
    }
    for [a, b, c] in &m.triangle_corners {
        writeln!(w, "3 {a} {b} {c}")?;
    }
    for ([a, b], (_, _, k)) in m.constraint_ends.iter().zip(&m.constraints) {
        writeln!(w, "{a} {b} {}", cdp_server::encode::kind_code(*k))?;
    }
    Ok(())
}

fn write_geojson(w: &mut impl Write, m: &LevelMesh) -> std::io::Result<()> {
    let at = |id: u32| {
        let p = m.vertices[m.index_of(id)].1;
        [p.x, p.y, p.z]
    };
    write!(w, "{{\"type\":\"FeatureCollection\",\"features\":[")?;
    let mut first = true;
    let mut sep = |w: &mut dyn Write| -> std::io::Result<()> {
        if !first {
            w.write_all(b",\n")?;
        } else {
            w.write_all(b"\n")?;
        }
        first = false;
        Ok(())
    };
    for (id, [a, b, c]) in &m.triangles {
        sep(w)?;
        let f = json!({
            "type": "Feature",
            "geometry": {
                "type": "Polygon",
                "coordinates": [[at(*a), at(*b), at(*c), at(*a)]],
            },
            "properties": {"id": id, "level": m.level},
        });
        serde_json::to_writer(&mut *w, &f)?;
    }
    for (a, b, k) in &m.constraints {
        sep(w)?;
        let f = json!({
            "type": "Feature",
            "geometry": {"type": "LineString", "coordinates": [at(*a), at(*b)]},
            "properties": {"kind": k.as_str(), "level": m.level},
        });
        serde_json::to_writer(&mut *w, &f)?;
    }
    writeln!(w, "\n]}}")
}

#[cfg(test)]
mod tests {
    use super::*;
    use cdp_store::{EdgeKind, Point3};

    #[test]
    fn bbox_parsing() {
        assert_eq!(parse_bbox("1,2,3,4"), Ok([1.0, 2.0, 3.0, 4.0]));
        assert_eq!(parse_bbox(" -1, -2 ,3,4"), Ok([-1.0, -2.0, 3.0, 4.0]));
        assert_eq!(parse_bbox("1,1,1,1"), Ok([1.0; 4]));
        assert!(parse_bbox("1,2,3").unwrap_err().contains("expected 4"));
        assert!(parse_bbox("1,2,3,4,5").unwrap_err().contains("expected 4"));
        assert!(parse_bbox("1,x,3,4").unwrap_err().contains("MINY"));
        assert!(parse_bbox("1,NaN,3,4").unwrap_err().contains("finite"));
        assert!(parse_bbox("1,2,3,inf").unwrap_err().contains("finite"));
        assert!(parse_bbox("3,2,1,4")
            .unwrap_err()
            .contains("MINX 3 is greater"));
        assert!(parse_bbox("1,4,3,2")
            .unwrap_err()
            .contains("MINY 4 is greater"));
    }

    fn mesh() -> LevelMesh {
        let p = |x, y, z| Point3 { x, y, z };
        LevelMesh {
            level: 1,
            epsilon: 0.5,
            max_error: 0.25,
            vertices: vec![
                (3, p(0.0, 0.0, 1.0)),
                (7, p(1.0, 0.0, 2.0)),
                (9, p(0.0, 1.0, 3.5)),
            ],
            triangles: vec![(4, [3, 7, 9])],
            constraints: vec![(3, 7, EdgeKind::Real)],
            triangle_corners: vec![[0, 1, 2]],
            constraint_ends: vec![[0, 1]],
        }
    }

    fn render(fmt: Format) -> String {
        let mut v = Vec::new();
        let surface = SurfaceInfo {
            name: "test",
            crs: Some("EPSG:32633"),
            created_at: "2026-12-17T06:00:00Z",
        };
        write_mesh(&mut v, &mesh(), fmt, &surface).unwrap();
        String::from_utf8(v).unwrap()
    }

    #[test]
    fn formats() {
        let j: serde_json::Value = serde_json::from_str(&render(Format::Json)).unwrap();
        assert_eq!(
            j,
            json!({"level": 1, "epsilon": 0.5, "max_error": 0.25,
                "vertices": [[3, 0.0, 0.0, 1.0], [7, 1.0, 0.0, 2.0], [9, 0.0, 1.0, 3.5]],
                "triangles": [[3, 7, 9]], "constraints": [[3, 7, "real"]]})
        );
        let obj = render(Format::Obj);
        assert!(obj.contains("\nv 0 1 3.5\nf 1 2 3\nl 1 2\n"), "{obj}");
        let ply = render(Format::Ply);
        assert!(
            ply.contains("end_header\n0 0 1 3\n1 0 2 7\n0 1 3.5 9\n3 0 1 2\n0 1 1\n"),
            "{ply}"
        );
        let g: serde_json::Value = serde_json::from_str(&render(Format::Geojson)).unwrap();
        assert_eq!(g["features"].as_array().unwrap().len(), 2);
        assert_eq!(
            g["features"][0]["geometry"]["coordinates"],
            json!([[
                [0.0, 0.0, 1.0],
                [1.0, 0.0, 2.0],
                [0.0, 1.0, 3.5],
                [0.0, 0.0, 1.0]
            ]])
        );
        assert_eq!(g["features"][0]["properties"], json!({"id": 4, "level": 1}));
        assert_eq!(
            g["features"][1]["properties"],
            json!({"kind": "real", "level": 1})
        );
    }
}
