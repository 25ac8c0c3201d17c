//! The tiling `cdp build` takes (`--tile-size`, `--memory`), and how its summary says so.
//! The rule itself is the library's ([`cdp_pyramid::budget`]).

use crate::build::TileSize;
use crate::format::int;
use bytesize::ByteSize;
use cdp_pyramid::budget::{self, Input, Whole};

/// The tiling of one build.
#[derive(Clone, Debug)]
pub struct TilingChoice {
    /// Tiles of at most N × N points, or none.
    pub tile_size: Option<usize>,
    /// The budget, bytes, when the automatic rule used it.
    pub memory: Option<u64>,
    asked: TileSize,
    budget: Budget,
    input: Input,
    auto: Option<budget::AutoTiling>,
    estimate: u64,
}

/// Where the budget came from.
#[derive(Clone, Copy, Debug)]
struct Budget {
    bytes: u64,
    /// `Some(total)`: half of this machine's physical memory (or of its cgroup's limit).
    default_of: Option<u64>,
}

impl Budget {
    /// `memory` (`--memory`), or half of the physical memory.
    fn of(memory: Option<u64>) -> Budget {
        match memory {
            Some(bytes) => Budget {
                bytes,
                default_of: None,
            },
            None => {
                let total = physical_memory();
                Budget {
                    bytes: total / 2,
                    default_of: Some(total),
                }
            }
        }
    }
}

/// The memory budget of a build in bytes: `memory` (`--memory`), or half of the physical
/// memory.
pub fn budget_bytes(memory: Option<u64>) -> u64 {
    Budget::of(memory).bytes
}

impl TilingChoice {
    /// The tiling for `asked` (`--tile-size`) with the budget `memory` (`--memory`; default
    /// half of the physical memory) and `threads` tiles at once.
    pub fn choose(asked: TileSize, memory: Option<u64>, input: Input, threads: usize) -> Self {
        let budget = Budget::of(memory);
        let (tile_size, auto) = match asked {
            TileSize::Given(n) => (Some(n), None),
            TileSize::Whole => (None, None),
            TileSize::Auto => {
                let t = budget::auto_tiling(input, budget.bytes, threads);
                (t.tile_size.ok(), Some(t))
            }
        };
        TilingChoice {
            tile_size,
            memory: auto.map(|_| budget.bytes),
            asked,
            budget,
            input,
            auto,
            estimate: budget::estimated_peak(input, tile_size, threads),
        }
    }

    /// How the tiling was chosen, for the file's build parameters.
    pub fn rule(&self) -> &'static str {
        match self.asked {
            TileSize::Given(_) => "given",
            TileSize::Whole => "whole",
            TileSize::Auto => "auto",
        }
    }

    /// The summary's lines: the tiling and why, and the budget.
    pub fn describe(&self, threads: usize) -> String {
        let tiling = match (self.tile_size, self.auto.map(|t| t.tile_size)) {
            (Some(n), None) => format!("tiles of at most {n} × {n} points (--tile-size {n})"),
            (Some(n), Some(_)) => format!(
                "tiles of at most {n} × {n} points, {threads} at once (--tile-size auto, for {} points{})",
                int(self.input.points as u64),
                if self.auto.is_some_and(|t| t.shrunk) {
                    "; smaller to stay within --memory"
                } else {
                    ""
                }
            ),
            (None, Some(Err(Whole::Small))) => format!(
                "none (--tile-size auto: fewer than {} points)",
                int(budget::MIN_TILED_POINTS as u64)
            ),
            (None, Some(Err(Whole::Footprint))) => {
                "none (--tile-size auto: a footprint or replace areas are not tiled yet)".into()
            }
            (None, _) => "none (--tile-size whole)".into(),
        };
        let of = match self.budget.default_of {
            Some(total) => format!(", half of this machine's {}", size(total)),
            None => String::new(),
        };
        // The expected peak is not printed: it grows with the pyramid's triangles as well as
        // with the points (BENCHMARKS.md), which the model of `budget` only roughly knows.
        format!(
            "tiling: {tiling}\nmemory: budget {}{of}",
            size(self.budget.bytes)
        )
    }

    /// A warning when the build is expected to need more than the budget.
    pub fn warning(&self) -> Option<String> {
        (self.estimate > self.budget.bytes).then(|| {
            format!(
                "warning: this build is expected to need about {}, more than the budget of {}: \
                 the tiles keep within it, but the merge and the write still hold the whole \
                 pyramid in memory",
                size(self.estimate),
                size(self.budget.bytes)
            )
        })
    }
}

/// `1.5 GiB`.
fn size(bytes: u64) -> String {
    ByteSize(bytes).display().iec().to_string()
}

/// The physical memory of this machine, or its cgroup's limit if lower (a container's);
/// 4 GiB if neither can be read.
fn physical_memory() -> u64 {
    let mut sys = sysinfo::System::new();
    sys.refresh_memory();
    let total = sys.total_memory();
    let limit = sys.cgroup_limits().map(|c| c.total_memory);
    match (total, limit) {
        (0, None) | (0, Some(0)) => 4 << 30,
        (0, Some(l)) => l,
        (t, Some(l)) if l > 0 => t.min(l),
        (t, _) => t,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(points: usize) -> Input {
        Input {
            points,
            grid: true,
            footprint: false,
        }
    }

    #[test]
    fn the_summary_says_which_rule_chose_the_tiling() {
        let gib = Some(8 << 30);
        let auto = TilingChoice::choose(TileSize::Auto, gib, grid(2049 * 2049), 2);
        assert_eq!((auto.tile_size, auto.rule()), (Some(513), "auto"));
        assert_eq!(auto.memory, gib);
        let text = auto.describe(2);
        assert!(
            text.contains("tiles of at most 513 × 513 points, 2 at once (--tile-size auto, for 4,198,401 points)"),
            "{text}"
        );
        assert!(text.contains("memory: budget 8.0 GiB"), "{text}");
        assert!(auto.warning().is_none());

        let small = TilingChoice::choose(TileSize::Auto, gib, grid(138_632), 2);
        assert_eq!(small.tile_size, None);
        assert!(small
            .describe(2)
            .contains("none (--tile-size auto: fewer than 1,048,576 points)"));

        let given = TilingChoice::choose(TileSize::Given(100), gib, grid(138_632), 2);
        assert_eq!((given.tile_size, given.memory), (Some(100), None));
        assert!(given.describe(2).contains("(--tile-size 100)"));

        let whole = TilingChoice::choose(TileSize::Whole, Some(1 << 30), grid(8193 * 8193), 2);
        assert_eq!(whole.tile_size, None);
        assert!(whole.describe(2).contains("none (--tile-size whole)"));
        // 67M points whole need more than 1 GiB.
        let w = whole.warning().expect("a warning");
        assert!(w.contains("more than the budget of 1.0 GiB"), "{w}");
    }

    #[test]
    fn the_default_budget_is_half_of_this_machines_memory() {
        let c = TilingChoice::choose(TileSize::Auto, None, grid(1000), 1);
        let total = physical_memory();
        assert!(total > 0);
        assert_eq!(c.memory, Some(total / 2));
        assert!(c
            .describe(1)
            .contains(&format!("half of this machine's {}", size(total))));
    }
}
