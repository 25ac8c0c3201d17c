//! The summary of a pyramid file as JSON: what `cdp info --json` prints and
//! `GET /api/pyramids/{name}` answers.

use cdp_pyramid::footprint::area::LevelArea;
use cdp_store::{Bounds, StoredInfo};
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
}

/// The JSON of `cdp info --json` (and `cdp build --json`, and `GET /api/pyramids/{name}`),
/// pretty-printed, without a final newline.
pub fn info_json(info: &StoredInfo) -> String {
    info_json_with(info, None)
}

/// [`info_json`] with the footprint areas of every level measured from the file
/// (`cdp_pyramid::footprint::area`), as `outside_area` and `uncovered_area` of each level.
pub fn info_json_with(info: &StoredInfo, areas: Option<&[LevelArea]>) -> String {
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
    };
    serde_json::to_string_pretty(&j).expect("serializable")
}

/// The vertices of the finest level: every point that is a vertex of some level.
pub fn finest_vertices(info: &StoredInfo) -> u64 {
    info.levels.iter().map(|l| l.vertices).max().unwrap_or(0)
}
