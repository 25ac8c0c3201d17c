//! Building a constrained Delaunay pyramid (paper §2.1) by greedy insertion.

use crate::levels::{LevelError, LevelSpec};
use crate::model::{Meta, Pyramid};

/// How to build.
#[derive(Clone, Debug, Default)]
pub struct BuildOptions {
    pub levels: LevelSpec,
    /// Copied into the pyramid (CRS, sources, build parameters).
    pub meta: Meta,
}

/// Progress reports of a build, for progress bars.
#[derive(Clone, Debug)]
pub enum Progress {
    /// Refinement of `level` goes on: `vertices` so far, current worst error.
    Refining { level: usize, epsilon: f64, vertices: usize, max_error: f64 },
    /// `level` is sealed.
    LevelDone { level: usize, epsilon: f64, vertices: usize, triangles: usize, max_error: f64 },
    /// Links between `level - 1` and `level` being computed.
    Linking { level: usize },
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BuildError {
    #[error(transparent)]
    Levels(#[from] LevelError),
    #[error("point {index} has a non-finite coordinate or height")]
    NonFinite { index: usize },
    #[error("the points do not span an area: {0}")]
    Degenerate(String),
}

/// Builds the pyramid of `points` (x, y, z; the index is the point id).
pub fn build(points: &[[f64; 3]], opts: &BuildOptions, progress: &mut dyn FnMut(&Progress)) -> Result<Pyramid, BuildError> {
    let _ = (points, opts, progress);
    todo!("being written")
}
