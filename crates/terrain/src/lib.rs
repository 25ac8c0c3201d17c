#![forbid(unsafe_code)]
//! Cesium terrain from a constrained Delaunay pyramid: quantized-mesh-1.0 tiles of the
//! geographic TMS tiling (EPSG:4326), each cut exactly from the level whose ε suits the
//! tile's geometric error, and the `layer.json` that describes them.
//!
//! * [`tiling`]: the tiles of a zoom, Cesium's geometric error of a zoom, the level a zoom
//!   is cut from ([`tiling::level_for_zoom`]) and the deepest zoom ([`tiling::max_zoom`]);
//! * [`reproject`]: the pyramid's CRS to longitude/latitude (`proj4rs`);
//! * [`cut`]: the level's triangles clipped to a tile, sharing every vertex of a tile edge
//!   with the neighbouring tile;
//! * [`fill`]: the rest of the tile's rectangle triangulated (its new corners at the
//!   pyramid's lowest height), so that every tile covers its whole rectangle;
//! * [`quantized`]: the quantized-mesh-1.0 encoding (`quantized-mesh`).
//!
//! [`Terrain`] ties them for one stored pyramid; `cdp serve` serves its tiles and
//! `cdp tiles` writes them to a directory. `docs/API.md` describes the routes.

pub mod cut;
pub mod fill;
pub mod quantized;
pub mod reproject;
pub mod tiling;

pub use cut::TileMesh;
pub use quantized::Encoding;
pub use tiling::{Rect, TileId};

use cdp_store::{Store, StoreError, StoredInfo};
use reproject::Reprojector;
use serde_json::{json, Value};

/// Why a pyramid cannot be served as terrain, or a tile not made.
#[derive(Debug, thiserror::Error)]
pub enum TerrainError {
    #[error("pyramid {pyramid:?} has no CRS, so its tiles cannot be placed on the globe: rebuild it from a file with a CRS (a GeoTIFF's geokeys, a .prj beside an ASCII grid)")]
    NoCrs { pyramid: String },
    #[error(
        "pyramid {pyramid:?}: its CRS {crs:?} cannot be reprojected to longitude/latitude: {why}"
    )]
    UnsupportedCrs {
        pyramid: String,
        crs: String,
        why: String,
    },
    #[error(
        "pyramid {pyramid:?}: its bounds do not reproject to longitude/latitude in its CRS {crs:?}"
    )]
    OutsideCrs { pyramid: String, crs: String },
    #[error("pyramid {pyramid:?} has no levels")]
    NoLevels { pyramid: String },
    #[error("no tile {z}/{x}/{y}: zoom {z} has columns 0 to {} and rows 0 to {} (zooms 0 to {max_zoom} are served)", tiling::columns(*z).saturating_sub(1), tiling::rows(*z).saturating_sub(1))]
    NoSuchTile {
        z: u32,
        x: u32,
        y: u32,
        max_zoom: u32,
    },
    #[error(transparent)]
    Store(#[from] StoreError),
}

/// One stored pyramid as Cesium terrain: its reprojection, where it lies on the globe and
/// which level each zoom is cut from.
#[derive(Debug)]
pub struct Terrain {
    proj: Reprojector,
    /// The pyramid's bounds in longitude/latitude (the reprojected boundary of its x/y
    /// bounds, grown by 1 % of its size on each side).
    bounds: Rect,
    /// The level of each zoom `0..=max_zoom`.
    levels: Vec<u32>,
    /// The height of the fill's corners ([`fill`]): the pyramid's lowest height.
    fill_height: f64,
}

/// How many points per side of a rectangle are reprojected to find its image's bounds.
const SAMPLES: usize = 32;

/// The bounding box of the points `f(s, t)` for `s, t` on the boundary of `[0, 1]²`
/// (`SAMPLES` per side), grown by `grow` of its size on each side; `None` if a point has no
/// image.
fn image_box(f: impl Fn(f64, f64) -> Option<(f64, f64)>, grow: f64) -> Option<[f64; 4]> {
    let mut b = [
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    ];
    for i in 0..=SAMPLES {
        let s = i as f64 / SAMPLES as f64;
        for (u, v) in [(s, 0.0), (s, 1.0), (0.0, s), (1.0, s)] {
            let (x, y) = f(u, v)?;
            b = [b[0].min(x), b[1].min(y), b[2].max(x), b[3].max(y)];
        }
    }
    let (dx, dy) = ((b[2] - b[0]) * grow, (b[3] - b[1]) * grow);
    Some([b[0] - dx, b[1] - dy, b[2] + dx, b[3] + dy])
}

impl Terrain {
    /// The terrain of the stored pyramid `name` described by `info`: fails if it has no CRS
    /// or one that does not reproject.
    pub fn new(name: &str, info: &StoredInfo) -> Result<Terrain, TerrainError> {
        let proj = Reprojector::new(name, info.meta.crs.as_deref())?;
        let Some(finest) = info.levels.last() else {
            return Err(TerrainError::NoLevels {
                pyramid: name.to_string(),
            });
        };
        let b = info.bounds;
        let outside = || TerrainError::OutsideCrs {
            pyramid: name.to_string(),
            crs: info.meta.crs.clone().unwrap_or_default(),
        };
        let g = image_box(
            |s, t| {
                proj.to_geographic(
                    b.min_x + s * (b.max_x - b.min_x),
                    b.min_y + t * (b.max_y - b.min_y),
                )
            },
            0.01,
        )
        .ok_or_else(outside)?;
        let bounds = Rect {
            west: g[0].max(-180.0),
            south: g[1].max(-90.0),
            east: g[2].min(180.0),
            north: g[3].min(90.0),
        };
        if !(bounds.west <= bounds.east && bounds.south <= bounds.north) {
            return Err(outside());
        }
        let spacing = ((bounds.east - bounds.west) * (bounds.north - bounds.south)
            / finest.vertices.max(1) as f64)
            .sqrt();
        let max_zoom = tiling::max_zoom(finest.epsilon, spacing);
        let eps: Vec<f64> = info.levels.iter().map(|l| l.epsilon).collect();
        let mut levels: Vec<u32> = (0..=max_zoom)
            .map(|z| tiling::level_for_zoom(&eps, z))
            .collect();
        *levels.last_mut().expect("zoom 0 at least") = eps.len() as u32 - 1;
        Ok(Terrain {
            proj,
            bounds,
            levels,
            fill_height: b.min_z,
        })
    }

    /// The deepest zoom served.
    pub fn max_zoom(&self) -> u32 {
        self.levels.len() as u32 - 1
    }

    /// The level the tiles of zoom `z` are cut from (`z` at most [`Terrain::max_zoom`]).
    pub fn level(&self, z: u32) -> u32 {
        self.levels[z as usize]
    }

    /// The pyramid's bounds in longitude/latitude (grown a little).
    pub fn bounds(&self) -> Rect {
        self.bounds
    }

    /// The height of the corners the fill adds to a tile ([`fill`]): the pyramid's lowest
    /// height, the same in every tile, so that neighbouring tiles agree on them.
    pub fn fill_height(&self) -> f64 {
        self.fill_height
    }

    /// The tiles of zoom `z` that exist, `[start_x, end_x, start_y, end_y]` (inclusive):
    /// both tiles at zoom 0 (a client always asks for them), then those meeting the bounds.
    pub fn available(&self, z: u32) -> [u32; 4] {
        if z == 0 {
            [0, 1, 0, 0]
        } else {
            tiling::tiles_meeting(z, &self.bounds)
        }
    }

    /// The tile `z/x/y`, if it exists ([`Terrain::available`]).
    pub fn tile_id(&self, z: u32, x: u32, y: u32) -> Result<TileId, TerrainError> {
        let no = TerrainError::NoSuchTile {
            z,
            x,
            y,
            max_zoom: self.max_zoom(),
        };
        let id = TileId::new(z, x, y).ok_or(no)?;
        let [x0, x1, y0, y1] = self.available(z);
        if z > self.max_zoom() || !(x0..=x1).contains(&x) || !(y0..=y1).contains(&y) {
            return Err(TerrainError::NoSuchTile {
                z,
                x,
                y,
                max_zoom: self.max_zoom(),
            });
        }
        Ok(id)
    }

    /// Every tile that exists, zoom by zoom.
    pub fn tiles(&self) -> impl Iterator<Item = TileId> + '_ {
        (0..=self.max_zoom()).flat_map(move |z| {
            let [x0, x1, y0, y1] = self.available(z);
            (y0..=y1).flat_map(move |y| (x0..=x1).map(move |x| TileId { z, x, y }))
        })
    }

    /// The window of the pyramid's CRS that holds every triangle meeting the part of `r`
    /// within the pyramid's bounds: the bounding box of that part's reprojected boundary,
    /// grown by 1 % of its size on each side; `None` if `r` misses the bounds.
    fn window(&self, r: &Rect) -> Option<[f64; 4]> {
        let r = r.intersect(&self.bounds)?;
        image_box(
            |s, t| {
                self.proj.from_geographic(
                    r.west + s * (r.east - r.west),
                    r.south + t * (r.north - r.south),
                )
            },
            0.01,
        )
    }

    /// The mesh of tile `tile`: the triangles of its zoom's level clipped to it ([`cut`]),
    /// then the rest of its rectangle filled ([`fill`]): it covers the whole rectangle.
    pub fn tile_mesh(&self, store: &Store, tile: TileId) -> Result<TileMesh, TerrainError> {
        let rect = tile.rect();
        let mut mesh = match self.window(&rect) {
            Some(window) => {
                let level = store.level_window(self.level(tile.z), Some(window))?;
                cut::cut(&level, &self.proj, &rect)
            }
            None => TileMesh::default(),
        };
        fill::fill(&mut mesh, &rect, self.fill_height);
        Ok(mesh)
    }

    /// Tile `tile` in quantized-mesh-1.0.
    pub fn tile(
        &self,
        store: &Store,
        tile: TileId,
        how: Encoding,
    ) -> Result<Vec<u8>, TerrainError> {
        let mesh = self.tile_mesh(store, tile)?;
        Ok(quantized::encode(&mesh, &tile.rect(), how))
    }

    /// The `layer.json` of the tile set (TileJSON 2.1 as Cesium's `CesiumTerrainProvider`
    /// reads it): `tiles` is the URL template relative to it, `available` the tiles of
    /// every zoom, and the `octvertexnormals` extension is offered.
    pub fn layer_json(&self, name: &str) -> Value {
        let available: Vec<Value> = (0..=self.max_zoom())
            .map(|z| {
                let [x0, x1, y0, y1] = self.available(z);
                json!([{ "startX": x0, "endX": x1, "startY": y0, "endY": y1 }])
            })
            .collect();
        let b = self.bounds;
        json!({
            "tilejson": "2.1.0",
            "name": name,
            "format": "quantized-mesh-1.0",
            "version": "1.0.0",
            "scheme": "tms",
            "projection": "EPSG:4326",
            "tiles": ["{z}/{x}/{y}.terrain"],
            "minzoom": 0,
            "maxzoom": self.max_zoom(),
            "bounds": [b.west, b.south, b.east, b.north],
            "extensions": ["octvertexnormals"],
            "available": available,
            "cdpLevels": self.levels,
        })
    }
}
