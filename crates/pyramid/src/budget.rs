//! The tiling a build takes when none is asked for (`cdp build --tile-size auto`, the
//! default), from the input's size and the memory budget (`--memory`), and the memory the
//! build is expected to need.
//!
//! # The rule
//! - Inputs of fewer than [`MIN_TILED_POINTS`] points, and inputs with a footprint or
//!   replace areas (not tiled yet), are built whole: on them the merge costs more than the
//!   second core gains (jacksboro, 138,632 points: the tiled build at 2 threads takes 1.5×
//!   the whole build's time, BENCHMARKS.md).
//! - Larger inputs are cut into tiles of about a sixteenth of the points
//!   ([`TILES_WANTED`]; never fewer than [`MIN_TILE_POINTS`] a tile), so that two to eight
//!   cores stay busy to the end of the tile phase and every tile keeps enough vertices at the
//!   first tiled level for the merge to stay within +3% of the untiled vertex counts.
//! - The side is the least N with N² at least that (the 2049² fractal gets 513, the 4097²
//!   1025, the 8193² 2049: 16 tiles each, of about the sizes measured in BENCHMARKS.md).
//! - Only when the budget is tight does it shrink the tiles: `threads` tiles are built at
//!   once, each needing about [`TILE_BYTES_PER_POINT`] a point, beside the part of the build
//!   that grows with the whole input ([`estimated_peak`]). If even that part exceeds the
//!   budget, smaller tiles would not help: the tiles stay as above and [`AutoTiling::fits`]
//!   is false, for the caller to warn.
//!
//! The tiling depends on the input and on the budget (and `threads`) only when the budget
//! is tight, so the same input gives the same tiling — and so the same pyramid — on any
//! machine with room for it; `cdp info` shows the tiling used, and `--tile-size N` repeats it.

/// The bound of the cache of decoded chunks through which a tiled build of a float32
/// GeoTIFF without no-data reads its heights from the file when it needs them, instead of
/// holding 4 bytes a node for the whole build (`cdp_io::read_grid_heights`), when holding
/// them would take more than [`held_heights_limit`]. 32 MiB hold a chunk row of a
/// 16,384-cell-wide file in 256² tiles eight times over.
pub const HEIGHT_CACHE_BYTES: u64 = 32 << 20;

/// A tiled build holds a float32 GeoTIFF's heights when they take at most this share of
/// the memory budget (1 / N), and reads them from the file when it needs them otherwise.
/// Reading them costs time (the coarse levels' raster scans through the cache took 1.55×
/// as long on the 8193² fractal, BENCHMARKS.md), so a build holds them while the budget
/// has room: at the default budget (half of the machine's memory) of a 24 GiB machine up to
/// about 390M cells, at `--memory 1GiB` up to 33.5M (the 4097² fractal's 16.8M held, the
/// 8193²'s 67M read).
pub const HELD_HEIGHTS_SHARE: u64 = 8;

/// The most bytes of heights a tiled build holds under a budget of `memory` bytes.
pub fn held_heights_limit(memory: u64) -> u64 {
    memory / HELD_HEIGHTS_SHARE
}

/// Inputs with fewer points are built whole.
pub const MIN_TILED_POINTS: usize = 1 << 20;

/// The number of tiles the rule aims at.
pub const TILES_WANTED: usize = 16;

/// No tile of the automatic rule holds fewer points than this.
pub const MIN_TILE_POINTS: usize = 1 << 18;

/// What a build needs whatever its size (the binary, the threads, SQLite): the untiled
/// build of jacksboro (138,632 points) peaks at 47 MB.
pub const BASE_BYTES: u64 = 40 << 20;

/// The peak memory of a whole (untiled) build, a point: 884 MiB on the 4097² fractal
/// (`cdp-bench memory`, BENCHMARKS.md).
pub const WHOLE_BYTES_PER_POINT: u64 = 56;

/// The part of a tiled build's peak memory that grows with the input, a point, for a grid
/// whose points are kept implicit: the tiled build of the 4097² fractal in 16 tiles at 2
/// threads peaks at 793 MiB, 49.5 B a point, of which the two running tiles are about 16
/// (BENCHMARKS.md, the tiled build written as it holds it).
pub const TILED_GRID_BYTES_PER_POINT: u64 = 36;

/// The same for points that are not a grid's (scattered points: x, y, z of each kept).
pub const TILED_LIST_BYTES_PER_POINT: u64 = TILED_GRID_BYTES_PER_POINT + 24;

/// The memory of one running tile build, a point of the tile: its points, its kernel,
/// its records (a tile step of 1,048,576 points peaks at 132 MB, BENCHMARKS.md).
pub const TILE_BYTES_PER_POINT: u64 = 128;

/// What the input is, for the rule.
#[derive(Clone, Copy, Debug)]
pub struct Input {
    pub points: usize,
    /// The points are a grid's nodes (kept implicit by the tiled build).
    pub grid: bool,
    /// The build has a footprint or replace areas (not tiled yet).
    pub footprint: bool,
}

/// Why a build is whole.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Whole {
    /// Fewer than [`MIN_TILED_POINTS`] points.
    Small,
    /// A footprint or replace areas.
    Footprint,
}

/// The rule's answer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct AutoTiling {
    /// `Ok(N)`: tiles of at most N × N points; `Err(why)`: the build is whole.
    pub tile_size: Result<usize, Whole>,
    /// The expected peak memory of the build, bytes ([`estimated_peak`]).
    pub estimate: u64,
    /// The estimate is within the budget.
    pub fits: bool,
    /// The budget made the tiles smaller than the rule's size.
    pub shrunk: bool,
}

/// The tiling of `input` for a budget of `memory` bytes with `threads` tiles built at once.
pub fn auto_tiling(input: Input, memory: u64, threads: usize) -> AutoTiling {
    let whole = |why| {
        let estimate = estimated_peak(input, None, threads);
        AutoTiling {
            tile_size: Err(why),
            estimate,
            fits: estimate <= memory,
            shrunk: false,
        }
    };
    if input.footprint {
        return whole(Whole::Footprint);
    }
    if input.points < MIN_TILED_POINTS {
        return whole(Whole::Small);
    }
    let wanted = input.points.div_ceil(TILES_WANTED).max(MIN_TILE_POINTS);
    let size = (wanted as f64).sqrt().ceil() as usize;
    let fixed = estimated_peak(input, Some(0), threads);
    // The tile points the budget leaves room for, beside the part that grows with the input.
    let room = memory.saturating_sub(fixed) / (threads.max(1) as u64 * TILE_BYTES_PER_POINT);
    let (size, shrunk) = if fixed < memory && (room as usize) < size * size {
        (((room as f64).sqrt().floor() as usize).max(MIN_SIDE), true)
    } else {
        (size, false)
    };
    let estimate = estimated_peak(input, Some(size), threads);
    AutoTiling {
        tile_size: Ok(size),
        estimate,
        fits: estimate <= memory,
        shrunk,
    }
}

/// The smallest side the rule gives for a tight budget.
const MIN_SIDE: usize = 64;

/// The expected peak memory, bytes, of building `input` whole (`tile_size` None) or in
/// tiles of at most `tile_size`² points, `threads` at once: the measured bytes a point of
/// the whole input (`WHOLE_BYTES_PER_POINT`, `TILED_*_BYTES_PER_POINT`) plus the running
/// tiles (`TILE_BYTES_PER_POINT` a tile point) plus [`BASE_BYTES`]. A model fitted to the memory benchmarks,
/// not a bound.
pub fn estimated_peak(input: Input, tile_size: Option<usize>, threads: usize) -> u64 {
    let n = input.points as u64;
    match tile_size {
        None => BASE_BYTES + n * WHOLE_BYTES_PER_POINT,
        Some(s) => {
            let per_point = if input.grid {
                TILED_GRID_BYTES_PER_POINT
            } else {
                TILED_LIST_BYTES_PER_POINT
            };
            let tile = (s as u64 * s as u64).min(n);
            BASE_BYTES + n * per_point + threads.max(1) as u64 * tile * TILE_BYTES_PER_POINT
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GIB: u64 = 1 << 30;

    fn grid(side: usize) -> Input {
        Input {
            points: side * side,
            grid: true,
            footprint: false,
        }
    }

    #[test]
    fn the_measured_tile_sizes_come_out_with_room_to_spare() {
        for (side_in, tile) in [(2049, 513), (4097, 1025), (8193, 2049)] {
            for threads in [1, 2, 8] {
                let t = auto_tiling(grid(side_in), 64 * GIB, threads);
                assert_eq!(t.tile_size, Ok(tile), "{side_in}² at {threads} threads");
                assert!(t.fits && !t.shrunk);
            }
        }
    }

    #[test]
    fn small_inputs_and_footprints_are_built_whole() {
        let t = auto_tiling(grid(1023), 64 * GIB, 2);
        assert_eq!(t.tile_size, Err(Whole::Small));
        assert_eq!(t.estimate, BASE_BYTES + 1023 * 1023 * WHOLE_BYTES_PER_POINT);
        let with_footprint = Input {
            footprint: true,
            ..grid(4097)
        };
        assert_eq!(
            auto_tiling(with_footprint, 64 * GIB, 2).tile_size,
            Err(Whole::Footprint)
        );
        // Just at the threshold: tiles of the smallest size the rule gives.
        assert_eq!(auto_tiling(grid(1024), 64 * GIB, 2).tile_size, Ok(512));
    }

    #[test]
    fn a_tight_budget_shrinks_the_tiles_within_it() {
        let input = grid(4097);
        let roomy = auto_tiling(input, 64 * GIB, 2);
        // A budget just above the part that grows with the input, and room for two tiles
        // of about 300² points beside it.
        let fixed = estimated_peak(input, Some(0), 2);
        let memory = fixed + 2 * 300 * 300 * TILE_BYTES_PER_POINT;
        let tight = auto_tiling(input, memory, 2);
        assert!(tight.shrunk && tight.fits, "{tight:?}");
        assert_eq!(tight.tile_size, Ok(300));
        assert!(tight.estimate <= memory && tight.estimate < roomy.estimate);
        // More threads, less room each.
        let memory = fixed + 8 * 300 * 300 * TILE_BYTES_PER_POINT;
        assert_eq!(auto_tiling(input, memory, 8).tile_size, Ok(300));
    }

    #[test]
    fn a_budget_below_what_grows_with_the_input_keeps_the_tiles_and_says_it_does_not_fit() {
        let input = grid(8193);
        let t = auto_tiling(input, GIB, 2);
        assert_eq!(t.tile_size, Ok(2049));
        assert!(!t.fits && !t.shrunk);
        assert!(t.estimate > GIB);
        // Scattered points need more than a grid's.
        let scattered = Input {
            grid: false,
            ..input
        };
        assert!(estimated_peak(scattered, Some(2049), 2) > t.estimate);
    }
}
