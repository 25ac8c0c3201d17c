//! `cdp build`'s footprint: the outline of a grid's valid cells (`--footprint outline`) cut
//! by the `--clip` and `--erase` polygons, the `--replace` polygons (flat water) inside it,
//! and what the build says about them.

use crate::format::int;
use anyhow::{bail, Context, Result};
use cdp_io::PointCloud;
use cdp_pyramid::footprint::clip::Polygon;
use cdp_pyramid::footprint::flat::{FlatRings, Replace};
use std::path::{Path, PathBuf};

/// Where the footprint comes from.
pub struct FootprintInput<'a> {
    /// The terrain file (for messages).
    pub input: &'a Path,
    /// Whether a grid's no-data cells are outside the surface (`--footprint outline`).
    pub outline: bool,
    /// For scattered points: the concave outline by this maximum edge length (`--max-edge`).
    pub max_edge: Option<f64>,
    pub clip: &'a [PathBuf],
    pub erase: &'a [PathBuf],
    pub replace: &'a [PathBuf],
}

/// The footprint of a build: its rings (empty: the convex hull) and the replace areas.
pub struct Surface {
    pub rings: Vec<Vec<[f64; 3]>>,
    pub flat: Vec<FlatRings>,
}

impl FootprintInput<'_> {
    /// Whether [`footprint`] of `cloud` reads its points (otherwise it is
    /// [`Surface::hull`]): polygons to cut or make flat, a `--max-edge`, or the outline of a
    /// grid's no-data cells.
    pub fn needs_points<P>(&self, cloud: &PointCloud<P>) -> bool {
        self.max_edge.is_some()
            || (self.outline && cloud.grid.is_some() && cloud.valid.is_some())
            || !(self.clip.is_empty() && self.erase.is_empty() && self.replace.is_empty())
    }
}

impl Surface {
    /// No footprint (the convex hull) and no replace areas.
    pub fn hull() -> Surface {
        Surface {
            rings: Vec::new(),
            flat: Vec::new(),
        }
    }
}

/// The footprint of `cloud` and its replace areas, its points reduced to those in the
/// surface. `say` prints a line of the build's summary.
pub fn footprint(
    f: &FootprintInput,
    cloud: &mut PointCloud,
    say: &mut dyn FnMut(String),
) -> Result<Surface> {
    let rings = outline(f, cloud, say)?;
    if f.replace.is_empty() {
        return Ok(Surface {
            rings,
            flat: Vec::new(),
        });
    }
    let mut replace = Vec::new();
    for (set, p) in polygons(f.replace, cloud.crs.as_deref(), f.input)? {
        let height = p.file.height(&set)?;
        replace.push(Replace {
            polygon: p.polygon,
            height,
        });
    }
    let base = (!rings.is_empty()).then_some(rings.as_slice());
    let flat = cdp_pyramid::footprint::flat::flat_rings(base, &cloud.points, &replace)
        .context("cannot make the replace areas of the --replace polygons")?;
    say(format!(
        "replace: {} polygon(s), flat at their heights",
        int(flat.len() as u64)
    ));
    Ok(Surface { rings, flat })
}

/// The footprint rings of `cloud` (empty: the convex hull), its points reduced to those in
/// the surface.
fn outline(
    f: &FootprintInput,
    cloud: &mut PointCloud,
    say: &mut dyn FnMut(String),
) -> Result<Vec<Vec<[f64; 3]>>> {
    let mut rings = Vec::new();
    if let Some(length) = f.max_edge {
        if cloud.grid.is_some() {
            bail!(
                "{}: --max-edge is for scattered points (LAS/LAZ, XYZ); a grid's footprint is the outline of its valid cells (--footprint)",
                f.input.display()
            );
        }
        rings = cdp_pyramid::footprint::concave::max_edge_outline(&cloud.points, length)
            .with_context(|| format!("{}: no outline by --max-edge", f.input.display()))?;
        say(format!(
            "footprint: the outline by --max-edge {length}: {} vertices",
            int(rings[0].len() as u64)
        ));
    }
    if let (Some(grid), Some(valid), true) = (&cloud.grid, &cloud.valid, f.outline) {
        let outline = cdp_pyramid::footprint::grid_outline(grid, valid, &cloud.points)
            .with_context(|| format!("{}: no outline of the valid cells", f.input.display()))?;
        let vertices: usize = outline.rings.iter().map(Vec::len).sum();
        say(format!(
            "footprint: {} ring(s), {} vertices, around {} no-data cell(s){}",
            int(outline.rings.len() as u64),
            int(vertices as u64),
            int(valid.iter().filter(|&&v| !v).count() as u64),
            if outline.dropped > 0 {
                format!(
                    "; {} valid cell(s) dropped (alone or on a line one cell wide: no area)",
                    int(outline.dropped as u64)
                )
            } else {
                String::new()
            }
        ));
        cloud.points = outline.points;
        rings = outline.rings;
    }
    if f.clip.is_empty() && f.erase.is_empty() {
        return Ok(rings);
    }
    let plain = |files| -> Result<Vec<Polygon>> {
        Ok(polygons(files, cloud.crs.as_deref(), f.input)?
            .into_iter()
            .map(|(_, p)| p.polygon)
            .collect())
    };
    let (clip, erase) = (plain(f.clip)?, plain(f.erase)?);
    let points = std::mem::take(&mut cloud.points);
    let base = (!rings.is_empty()).then_some(rings.as_slice());
    let cut = cdp_pyramid::footprint::clip::clip(base, points, &clip, &erase)
        .context("cannot make the footprint of the --clip and --erase polygons")?;
    let vertices: usize = cut.rings.iter().map(Vec::len).sum();
    say(format!(
        "footprint: {} clip and {} erase polygon(s): {} ring(s), {} vertices; {} point(s) outside dropped",
        int(clip.len() as u64),
        int(erase.len() as u64),
        int(cut.rings.len() as u64),
        int(vertices as u64),
        int(cut.dropped as u64)
    ));
    cloud.points = cut.points;
    Ok(cut.rings)
}

/// A polygon as read, and as the footprint takes it.
struct Read {
    file: cdp_io::Polygon,
    polygon: Polygon,
}

/// The polygons of `files` with their files' names, refusing a file whose CRS is known to
/// differ from the data's.
fn polygons(files: &[PathBuf], crs: Option<&str>, input: &Path) -> Result<Vec<(String, Read)>> {
    let mut out = Vec::new();
    for path in files {
        let set = cdp_io::read_polygons(path)?;
        if let (Some(theirs), Some(ours)) = (set.crs.as_deref(), crs) {
            if let (Some(a), Some(b)) = (cdp_io::epsg_code(theirs), cdp_io::epsg_code(ours)) {
                if a != b {
                    bail!(
                        "{}: the polygons are in EPSG:{a} but {} is in EPSG:{b} (reproject them first)",
                        path.display(),
                        input.display()
                    );
                }
            }
        }
        out.extend(set.polygons.iter().map(|p| {
            let xy = |r: &[[f64; 3]]| r.iter().map(|v| [v[0], v[1]]).collect();
            let polygon = Polygon {
                place: p.place(&set.source),
                exterior: xy(&p.exterior),
                holes: p.holes.iter().map(|h| xy(h)).collect(),
            };
            (
                set.source.clone(),
                Read {
                    file: p.clone(),
                    polygon,
                },
            )
        }));
    }
    Ok(out)
}
