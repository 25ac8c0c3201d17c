//! The geographic TMS tiling of Cesium terrain (EPSG:4326, `"scheme": "tms"`) and the rule
//! that chooses a pyramid level for a zoom.
//!
//! Zoom `z` has `2^(z+1)` columns and `2^z` rows of tiles of `180 / 2^z` degrees square;
//! column `x` counts eastward from longitude −180, row `y` northward from latitude −90 (two
//! tiles at zoom 0, the western and eastern hemispheres). Every tile edge is an exact binary
//! fraction of a degree, so the east edge of one tile is bit for bit the west edge of the
//! next.

/// WGS 84's semi-major axis, in metres (the radius Cesium's error estimate uses).
pub const WGS84_A: f64 = 6_378_137.0;

/// The geometric error Cesium assumes for a terrain tile of zoom 0, in metres:
/// `TerrainProvider.getEstimatedLevelZeroGeometricErrorForAHeightmap(ellipsoid, 65, 2)`,
/// that is `a · 2π · 0.25 / (65 · 2)`: a 65-sample heightmap over each of the two tiles of
/// zoom 0. Cesium halves it at each zoom and refines a tile when this error, seen from the
/// camera, exceeds its screen-space tolerance.
pub fn level_zero_geometric_error() -> f64 {
    WGS84_A * 2.0 * std::f64::consts::PI * 0.25 / (65.0 * 2.0)
}

/// The geometric error Cesium assumes for a tile of zoom `z`, in metres.
pub fn geometric_error(z: u32) -> f64 {
    level_zero_geometric_error() / 2f64.powi(z as i32)
}

/// The size of a tile of zoom `z`, in degrees (both ways).
pub fn tile_degrees(z: u32) -> f64 {
    180.0 / 2f64.powi(z as i32)
}

/// The deepest zoom served.
pub const MAX_ZOOM: u32 = 24;

/// One tile of the tiling.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct TileId {
    pub z: u32,
    pub x: u32,
    pub y: u32,
}

impl TileId {
    /// The tile, if `x` and `y` are within zoom `z`'s columns and rows.
    pub fn new(z: u32, x: u32, y: u32) -> Option<TileId> {
        (z <= MAX_ZOOM && x < columns(z) && y < rows(z)).then_some(TileId { z, x, y })
    }

    /// The tile's rectangle in degrees: west, south, east, north.
    pub fn rect(&self) -> Rect {
        let d = tile_degrees(self.z);
        Rect {
            west: -180.0 + self.x as f64 * d,
            south: -90.0 + self.y as f64 * d,
            east: -180.0 + (self.x + 1) as f64 * d,
            north: -90.0 + (self.y + 1) as f64 * d,
        }
    }
}

/// The number of tile columns of zoom `z`.
pub fn columns(z: u32) -> u32 {
    2 << z
}

/// The number of tile rows of zoom `z`.
pub fn rows(z: u32) -> u32 {
    1 << z
}

/// A longitude/latitude rectangle, in degrees.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rect {
    pub west: f64,
    pub south: f64,
    pub east: f64,
    pub north: f64,
}

impl Rect {
    /// The intersection, or `None` if the closed rectangles share no point.
    pub fn intersect(&self, o: &Rect) -> Option<Rect> {
        let r = Rect {
            west: self.west.max(o.west),
            south: self.south.max(o.south),
            east: self.east.min(o.east),
            north: self.north.min(o.north),
        };
        (r.west <= r.east && r.south <= r.north).then_some(r)
    }
}

/// The columns and rows `[start_x, end_x] × [start_y, end_y]` (inclusive) of the tiles of
/// zoom `z` whose closed rectangle meets `r` (a rectangle within the globe).
pub fn tiles_meeting(z: u32, r: &Rect) -> [u32; 4] {
    let d = tile_degrees(z);
    let col = |lon: f64| (((lon + 180.0) / d).floor().max(0.0) as u32).min(columns(z) - 1);
    let row = |lat: f64| (((lat + 90.0) / d).floor().max(0.0) as u32).min(rows(z) - 1);
    [col(r.west), col(r.east), row(r.south), row(r.north)]
}

/// The level a tile of zoom `z` is cut from, for levels of tolerances `epsilons` (coarsest
/// first, decreasing): the coarsest level whose ε is at most the tile's geometric error
/// ([`geometric_error`]), so that the tile is as accurate as Cesium assumes it is, with no
/// more triangles than that needs; the finest level if none is (and at [`max_zoom`]).
pub fn level_for_zoom(epsilons: &[f64], z: u32) -> u32 {
    let g = geometric_error(z);
    let finest = epsilons.len().saturating_sub(1);
    epsilons
        .iter()
        .position(|&e| e <= g)
        .unwrap_or(finest)
        .min(finest) as u32
}

/// The deepest zoom of a pyramid whose finest level has tolerance `finest_epsilon` and a mean
/// vertex spacing of `spacing_deg` degrees: the first zoom whose geometric error is at most
/// the finest ε (deeper tiles would only cut the same level smaller), but no deeper than the
/// zoom whose tiles are at most 16 spacings wide (for a finest ε of 0, every data point),
/// and within [`MAX_ZOOM`].
pub fn max_zoom(finest_epsilon: f64, spacing_deg: f64) -> u32 {
    let by_error = (0..=MAX_ZOOM)
        .find(|&z| geometric_error(z) <= finest_epsilon)
        .unwrap_or(MAX_ZOOM);
    let by_spacing = (0..=MAX_ZOOM)
        .find(|&z| spacing_deg > 0.0 && tile_degrees(z) <= 16.0 * spacing_deg)
        .unwrap_or(MAX_ZOOM);
    by_error.min(by_spacing)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zoom_zero_is_two_hemispheres() {
        assert_eq!((columns(0), rows(0)), (2, 1));
        let w = TileId::new(0, 0, 0).unwrap().rect();
        let e = TileId::new(0, 1, 0).unwrap().rect();
        assert_eq!(
            [w.west, w.south, w.east, w.north],
            [-180.0, -90.0, 0.0, 90.0]
        );
        assert_eq!([e.west, e.east], [0.0, 180.0]);
        assert!(TileId::new(0, 2, 0).is_none());
        assert!(TileId::new(0, 0, 1).is_none());
    }

    #[test]
    fn neighbouring_tiles_share_their_edges_bit_for_bit() {
        for z in [0, 5, 17, MAX_ZOOM] {
            for x in [0, columns(z) / 3, columns(z) - 2] {
                let a = TileId::new(z, x, 0).unwrap().rect();
                let b = TileId::new(z, x + 1, 0).unwrap().rect();
                assert_eq!(a.east.to_bits(), b.west.to_bits(), "z {z} x {x}");
            }
        }
    }

    #[test]
    fn the_level_is_the_coarsest_within_the_tiles_error() {
        let eps = [1000.0, 100.0, 10.0, 1.0];
        let first_below = |g: f64| (0..=MAX_ZOOM).find(|&z| geometric_error(z) < g).unwrap();
        assert_eq!(level_for_zoom(&eps, 0), 0);
        // Level 0 while the tiles' error is at least its ε, then level 1.
        let z = first_below(1000.0);
        assert_eq!(level_for_zoom(&eps, z), 1);
        assert_eq!(level_for_zoom(&eps, z - 1), 0);
        let z = first_below(10.0);
        assert_eq!(level_for_zoom(&eps, z), 3);
        assert_eq!(level_for_zoom(&eps, z - 1), 2);
        assert_eq!(level_for_zoom(&eps, MAX_ZOOM), 3);
        // A coarsest ε smaller than the zoom-0 error: still the coarsest level that fits.
        assert_eq!(level_for_zoom(&[50.0, 5.0], 0), 0);
        assert_eq!(level_for_zoom(&[1e9, 5e8], 0), 1);
    }

    #[test]
    fn tiles_meeting_a_rectangle() {
        let r = Rect {
            west: -0.5,
            south: 10.0,
            east: 0.5,
            north: 10.1,
        };
        assert_eq!(tiles_meeting(0, &r), [0, 1, 0, 0]);
        // zoom 3: 22.5° tiles; −0.5 is in column 7, 0.5 in column 8; 10° in row 4.
        assert_eq!(tiles_meeting(3, &r), [7, 8, 4, 4]);
    }
}
