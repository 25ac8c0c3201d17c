//! The summary of a pyramid file as JSON: what `cdp info --json` prints and
//! `GET /api/pyramids/{name}` answers.

use cdp_pyramid::footprint::area::LevelArea;
use cdp_store::{Bounds, Store, StoreError, StoredInfo};
use serde::Serialize;
use serde_json::Value;

/// One level of `cdp info --json`.
#[derive(Serialize)]
struct LevelJson {
    level: usize,
    epsilon: f64,
    vertices: u64,
    triangles: u64,
    constraints: u64,
    real_constraints: u64,
    generalized_constraints: u64,
    max_error: f64,
    rmse: f64,
    /// With a footprint, when measured (`cdp info`): the area the level covers outside it
    /// and the area of it the level leaves uncovered.
    #[serde(skip_serializing_if = "Option::is_none")]
    outside_area: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    uncovered_area: Option<f64>,
}

/// The totals of `cdp info --json`.
#[derive(Serialize)]
struct TotalsJson {
    levels: usize,
    points: u64,
    vertices: u64,
    triangles: u64,
    level_triangles: u64,
    constraints: u64,
    links: u64,
    /// The footprint's rings and ring vertices (0 without a footprint).
    footprint_rings: u64,
    footprint_vertices: u64,
}

/// A replace area (flat water) of `cdp info --json`: its height, area and rings, and per
/// level how much of it the level covers flat ([`flat_areas`]).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FlatAreaJson {
    pub height: f64,
    /// The area inside its rings (the exterior's less the holes'), in square x/y units.
    pub area: f64,
    /// The exterior ring (counter-clockwise) first, then the holes (clockwise).
    pub rings: Vec<FlatRingJson>,
    /// Per level, from the coarsest.
    pub levels: Vec<FlatLevelJson>,
}

/// A ring of a replace area: its line id (its segments' in L) and its vertices' `[x, y]`
/// (the first not repeated).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FlatRingJson {
    pub line_id: i64,
    pub coordinates: Vec<[f64; 2]>,
}

/// How much of a replace area a level covers flat
/// (`cdp_pyramid::footprint::area::flat_cover`): the area and count of its triangles inside
/// the rings with their three corners at the height.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FlatLevelJson {
    pub level: usize,
    pub flat_area: f64,
    pub triangles: usize,
}

/// The replace areas of `store` with their figures (empty without any): the rings'
/// coordinates from the coarsest level (their vertices are vertices of every level), the
/// triangles of each level from a window over the area's box.
///
/// # Errors
/// A read that fails; a ring vertex that is not a vertex of the coarsest level.
pub fn flat_areas(store: &Store) -> Result<Vec<FlatAreaJson>, StoreError> {
    let info = store.info();
    if info.flat.is_empty() {
        return Ok(Vec::new());
    }
    let coarsest = store.level_window(0, None)?;
    let xy = |v: u32| -> Result<[f64; 2], StoreError> {
        let i = coarsest
            .vertices
            .binary_search_by_key(&v, |p| p.0)
            .map_err(|_| {
                StoreError::Corrupt(format!(
                    "the replace areas' ring vertex {v} is not a vertex of level 0"
                ))
            })?;
        let q = coarsest.vertices[i].1;
        Ok([q.x, q.y])
    };
    let mut out = Vec::with_capacity(info.flat.len());
    for (k, a) in info.flat.iter().enumerate() {
        let rings = a
            .rings
            .iter()
            .map(|r| {
                Ok(FlatRingJson {
                    line_id: r.line_id,
                    coordinates: r.points.iter().map(|&v| xy(v)).collect::<Result<_, _>>()?,
                })
            })
            .collect::<Result<Vec<_>, StoreError>>()?;
        let xy_rings: Vec<Vec<[f64; 2]>> = rings.iter().map(|r| r.coordinates.clone()).collect();
        let area: f64 = xy_rings
            .iter()
            .map(|r| cdp_pyramid::footprint::signed_area(r))
            .sum();
        let mut bbox = [
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        ];
        for q in xy_rings.iter().flatten() {
            bbox = [
                bbox[0].min(q[0]),
                bbox[1].min(q[1]),
                bbox[2].max(q[0]),
                bbox[3].max(q[1]),
            ];
        }
        let mut levels = Vec::with_capacity(info.levels.len());
        for level in 0..info.levels.len() {
            let m = store.level_window(level as u32, Some(bbox))?;
            let tris: Vec<[[f64; 3]; 3]> = m
                .triangle_corners
                .iter()
                .map(|c| {
                    c.map(|i| {
                        let q = m.vertices[i as usize].1;
                        [q.x, q.y, q.z]
                    })
                })
                .collect();
            let (flat_area, triangles) =
                cdp_pyramid::footprint::area::flat_cover(&xy_rings, a.height, &tris)
                    .map_err(|e| StoreError::Corrupt(format!("replace area {k}: {e}")))?;
            levels.push(FlatLevelJson {
                level,
                flat_area,
                triangles,
            });
        }
        out.push(FlatAreaJson {
            height: a.height,
            area,
            rings,
            levels,
        });
    }
    Ok(out)
}

/// `cdp info --json`, in this key order.
#[derive(Serialize)]
struct InfoJson<'a> {
    file: String,
    levels: Vec<LevelJson>,
    totals: TotalsJson,
    bounds: &'a Bounds,
    crs: &'a Option<String>,
    file_size: u64,
    format_version: u32,
    generator: &'a Option<String>,
    created_at: &'a str,
    sources: &'a [String],
    build_params: &'a Value,
    /// The replace areas (flat water), only when the pyramid has some.
    #[serde(skip_serializing_if = "none")]
    flat_areas: &'a [FlatAreaJson],
}

fn none(flat: &&[FlatAreaJson]) -> bool {
    flat.is_empty()
}

/// The JSON of `cdp info --json` (and `cdp build --json`, and `GET /api/pyramids/{name}`),
/// pretty-printed, without a final newline.
pub fn info_json(info: &StoredInfo) -> String {
    info_json_with(info, None, &[])
}

/// [`info_json`] with the footprint areas of every level measured from the file
/// (`cdp_pyramid::footprint::area`), as `outside_area` and `uncovered_area` of each level,
/// and the replace areas `flat` ([`flat_areas`]) as `flat_areas`.
pub fn info_json_with(
    info: &StoredInfo,
    areas: Option<&[LevelArea]>,
    flat: &[FlatAreaJson],
) -> String {
    let c = info.counts;
    let j = InfoJson {
        file: info.path.display().to_string(),
        levels: info
            .levels
            .iter()
            .enumerate()
            .map(|(k, l)| LevelJson {
                level: k,
                epsilon: l.epsilon,
                vertices: l.vertices,
                triangles: l.triangles,
                constraints: l.real_constraints + l.generalized_constraints,
                real_constraints: l.real_constraints,
                generalized_constraints: l.generalized_constraints,
                max_error: l.max_error,
                rmse: l.rmse,
                outside_area: areas.map(|a| a[k].outside),
                uncovered_area: areas.map(|a| a[k].uncovered),
            })
            .collect(),
        totals: TotalsJson {
            levels: info.levels.len(),
            points: c.points,
            vertices: finest_vertices(info),
            triangles: c.triangles,
            level_triangles: info.levels.iter().map(|l| l.triangles).sum(),
            constraints: c.edges,
            links: c.links,
            footprint_rings: c.footprint_rings,
            footprint_vertices: c.footprint_vertices,
        },
        bounds: &info.bounds,
        crs: &info.meta.crs,
        file_size: info.file_size,
        format_version: info.format_version,
        generator: &info.generator,
        created_at: &info.created_at,
        sources: &info.meta.sources,
        build_params: &info.meta.build_params,
        flat_areas: flat,
    };
    serde_json::to_string_pretty(&j).expect("serializable")
}

/// The vertices of the finest level: every point that is a vertex of some level.
pub fn finest_vertices(info: &StoredInfo) -> u64 {
    info.levels.iter().map(|l| l.vertices).max().unwrap_or(0)
}
