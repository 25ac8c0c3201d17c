//! `cdp extract`: one level (optionally in a window) as JSON, OBJ, PLY, GeoJSON, LandXML or
//! glTF; one level or all of them as a GeoPackage.

use crate::format;
use crate::gltf;
use crate::gpkg;
use crate::landxml::write_landxml;
use anyhow::{Context, Result};
use cdp_store::{EdgeKind, LevelMesh};
use clap::{Args, ValueEnum};
use serde_json::json;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Write one level of a pyramid (or every level, as a GeoPackage): its triangles, vertices
/// and constraint edges.
///
/// With --bbox, only the triangles whose closed area meets the closed window (exact test)
/// and the constraint edges meeting it, with their vertices. Triangles are
/// counter-clockwise.
#[derive(Args, Debug)]
#[command(after_help = "\
Formats (and the tools that open them):
  json     for scripts: {\"level\", \"epsilon\", \"max_error\", \"vertices\": [[id, x, y, z],
           ...], \"triangles\": [[a, b, c], ...], \"constraints\": [[a, b, \"real\"|
           \"generalized\"], ...]} (a, b, c: point ids, as in vertices)
  obj      Wavefront OBJ (Blender, MeshLab, CloudCompare): `v x y z` lines, then `f i j k`
           (1-based indices into the v lines) and `l i j` lines for the constraint edges
  ply      ASCII PLY (MeshLab, CloudCompare, Blender): vertex (x, y, z, id), face
           (vertex_indices, 0-based) and edge (vertex1, vertex2, kind: 1 real, 2
           generalized) elements
  geojson  GeoJSON FeatureCollection (QGIS, GDAL/OGR, web maps): a Polygon per triangle
           (closed ring, properties id and level), a LineString per constraint edge
           (properties kind and level); coordinates x, y, z
  landxml  LandXML 1.2 TIN Surface (Civil 3D, 12d Model, Trimble Business Center): Pnts with
           \"northing easting elevation\" (y before x) and id = point id + 1, Faces (counter-
           clockwise; n: the 1-based faces across the three sides, 0 for none), the
           constraint edges as SourceData/Breaklines chained into polylines, desc \"real\" or
           \"generalized\"; units metres, the CRS as epsgCode or ogcWktCode
  glb      binary glTF 2.0 (Blender, three.js, Cesium, glTF viewers); one node (\"FILE level
           K\") whose mesh has a TRIANGLES primitive (float32 POSITION and NORMAL, unsigned
           short or int indices) and a LINES primitive per constraint kind (extras.kind
           \"real\" or \"generalized\"). Positions are x east, y north, z up, minus the
           node's extras.offset [x, y, z] (float64: the window's centre, else the level's;
           z mid-height), so a vertex is position + offset; the node's rotation turns z up
           into glTF's y up; extras also hold the CRS, level, epsilon and max_error
  gltf     the same as glTF JSON (needs -o OUT.gltf) with its buffer in OUT.bin beside it
  gpkg     OGC GeoPackage 1.3 (QGIS, GDAL/OGR, ArcGIS; needs -o): a 3D Polygon layer
           level_K per level (--level K, or every level with --all-levels; property
           triangle_id) and a 3D Line String layer constraint_edges, each edge once with
           a, b (point ids), kind (real|generalized), first_level and last_level (its
           lifetime); the CRS as its EPSG definition, or the input's WKT; R*Tree spatial
           indexes (gpkg_rtree_index)

Examples:
  cdp extract jb.cdp --level 0
  cdp extract jb.cdp --level 3 --bbox=-84.3,36.2,-84.2,36.3 -o part.geojson
  cdp extract valley.cdp --level 4 -o level4.glb
  cdp extract valley.cdp --all-levels -o valley.gpkg")]
pub struct ExtractArgs {
    /// The pyramid file. Or a PostgreSQL pyramid:
    /// `postgresql://USER@HOST:PORT/DB?pyramid=NAME`.
    #[arg(value_name = "FILE")]
    pub file: PathBuf,

    /// The level to extract, from 0 (the coarsest) to the number of levels - 1.
    #[arg(short, long, value_name = "K", required_unless_present = "all_levels")]
    pub level: Option<u32>,

    /// Every level, each as a layer of its own (--format gpkg only).
    #[arg(long, conflicts_with = "level")]
    pub all_levels: bool,

    /// Only what meets this window (closed; in the coordinates of the data). Write
    /// `--bbox=-84.3,...` or `--bbox -84.3,...` for negative numbers.
    #[arg(long, value_name = "MINX,MINY,MAXX,MAXY", value_parser = parse_bbox, allow_hyphen_values = true)]
    pub bbox: Option<[f64; 4]>,

    /// The output format. [default: from OUT's extension (.json, .obj, .ply, .geojson,
    /// .xml, .glb, .gltf, .gpkg), else json]
    #[arg(short, long, value_enum, value_name = "FORMAT")]
    pub format: Option<Format>,

    /// Write to this file instead of standard output (replaced if it exists; written to a
    /// temporary file beside it and renamed, so a failed extract leaves the old file).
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
    /// Binary glTF 2.0.
    Glb,
    /// glTF 2.0 JSON with a .bin beside it (needs -o).
    Gltf,
    /// OGC GeoPackage (needs -o).
    Gpkg,
}

/// What the output says about the level besides its mesh.
pub struct SurfaceInfo<'a> {
    /// The surface's name (e.g. the pyramid's file stem and the level).
    pub name: &'a str,
    /// The pyramid's CRS (`EPSG:N` or WKT), if known.
    pub crs: Option<&'a str>,
    /// When the pyramid was built, `YYYY-MM-DDTHH:MM:SSZ` (the file's `created_at`): the
    /// document's date and time.
    pub created_at: &'a str,
    /// The window asked, if any.
    pub window: Option<[f64; 4]>,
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
        "glb" => Format::Glb,
        "gltf" => Format::Gltf,
        "gpkg" => Format::Gpkg,
        _ => return None,
    })
}

pub fn run(a: ExtractArgs) -> Result<ExitCode> {
    let fmt = a
        .format
        .or_else(|| a.output.as_deref().and_then(format_from_extension))
        .unwrap_or(Format::Json);
    if fmt == Format::Gltf && a.output.is_none() {
        anyhow::bail!(
            "--format gltf writes a .bin beside the .gltf: give -o FILE.gltf (or use --format \
             glb, one file, to standard output)"
        );
    }
    if fmt == Format::Gpkg && a.output.is_none() {
        anyhow::bail!("--format gpkg writes a SQLite file: give -o FILE.gpkg");
    }
    if a.all_levels && fmt != Format::Gpkg {
        anyhow::bail!(
            "--all-levels writes every level as a layer of its own, which only --format gpkg \
             holds; {} holds one level: give --level K",
            fmt.to_possible_value()
                .expect("no variant is skipped")
                .get_name()
        );
    }
    let store = format::open_store(&a.file)?;
    let stem = a
        .file
        .file_stem()
        .map_or("pyramid".into(), |s| s.to_string_lossy());
    if a.all_levels || fmt == Format::Gpkg {
        let levels: Vec<u32> = match a.level {
            Some(k) => {
                format::check_level(store.info(), k)?;
                vec![k]
            }
            None => (0..store.info().levels.len() as u32).collect(),
        };
        let surface = SurfaceInfo {
            name: &stem,
            crs: store.info().meta.crs.as_deref(),
            created_at: &store.info().created_at,
            window: a.bbox,
        };
        let path = a.output.as_deref().expect("checked above");
        gpkg::write_gpkg(path, &store, &levels, &surface)?;
        return Ok(ExitCode::SUCCESS);
    }
    let level = a
        .level
        .expect("--level or --all-levels, which is handled above");
    format::check_level(store.info(), level)?;
    let mesh = store
        .level_window(level, a.bbox)
        // The file, or the URL without its password.
        .with_context(|| {
            format!(
                "cannot read level {level} of {}",
                store.info().path.display()
            )
        })?;
    let name = format!("{stem} level {level}");
    let surface = SurfaceInfo {
        name: &name,
        crs: store.info().meta.crs.as_deref(),
        created_at: &store.info().created_at,
        window: a.bbox,
    };
    let write = |w: &mut dyn Write| write_mesh(&mut BufWriter::new(w), &mesh, fmt, &surface);
    match &a.output {
        None => write(&mut std::io::stdout().lock()).context("cannot write to standard output")?,
        Some(path) if fmt == Format::Gltf => {
            let doc = gltf::document(&mesh, &surface);
            let bin = path.with_extension("bin");
            let bin_name = bin
                .file_name()
                .and_then(|n| n.to_str())
                .with_context(|| format!("{} has no UTF-8 file name", bin.display()))?
                .to_string();
            if bin == *path {
                anyhow::bail!(
                    "{} would be both the .gltf and its .bin: give -o FILE.gltf",
                    path.display()
                );
            }
            if gltf::has_buffer(&doc) {
                write_file(&bin, |w| gltf::write_bin(w, &doc))?;
            }
            if let Err(e) = write_file(path, |w| gltf::write_gltf(w, &doc, &bin_name)) {
                let _ = std::fs::remove_file(&bin);
                return Err(e);
            }
        }
        Some(path) => write_file(path, write)?,
    }
    Ok(ExitCode::SUCCESS)
}

/// The constraint edges of `m` of kind `kind`, as indices into `m.vertices`, in edge order.
pub fn ends_of_kind(m: &LevelMesh, kind: EdgeKind) -> impl Iterator<Item = [u32; 2]> + '_ {
    m.constraint_ends
        .iter()
        .zip(&m.constraints)
        .filter(move |(_, c)| c.2 == kind)
        .map(|(e, _)| *e)
}

/// Writes `path` with `write`, atomically: into a temporary file beside it, renamed over
/// `path` once whole and synced, so a failed write leaves `path` as it was (or absent).
fn write_file(
    path: &Path,
    write: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let written = (|| -> std::io::Result<()> {
        let mut f = tempfile::Builder::new()
            .prefix(".cdp-extract-")
            .tempfile_in(dir)?;
        write(f.as_file_mut())?;
        f.as_file().sync_all()?;
        f.persist(path).map_err(|e| e.error)?;
        Ok(())
    })();
    written.with_context(|| format!("cannot write {}", path.display()))
}

/// Writes `m` in one file of format `fmt` (not gltf, whose buffer is a file of its own).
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
        Format::Glb => gltf::write_glb(w, &gltf::document(m, surface)),
        Format::Gltf | Format::Gpkg => Err(std::io::Error::other(
            "a .gltf (with its .bin) or a .gpkg is written by run, to a file",
        )),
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
    use cdp_store::Point3;

    #[test]
    fn help_describes_every_format() {
        use clap::Args as _;
        let cmd = ExtractArgs::augment_args(clap::Command::new("extract"));
        let help = cmd.get_after_help().expect("after_help").to_string();
        for f in Format::value_variants() {
            let name = f.to_possible_value().unwrap().get_name().to_string();
            assert!(
                help.lines().any(|l| l.starts_with(&format!("  {name} "))),
                "{name} in:\n{help}"
            );
            let ext = if *f == Format::Landxml { "xml" } else { &name };
            let path = PathBuf::from(format!("out.{ext}"));
            assert_eq!(format_from_extension(&path), Some(*f));
        }
    }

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
            window: None,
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
