//! The plain data of a constrained Delaunay pyramid: what the builder produces, what the
//! store writes and reads back, what the checks inspect. No behaviour lives here.
//!
//! Ids are indices: point `i` is `points[i]`, triangle `t` is `triangles[t]`, and so on.
//! Levels are numbered from 0 (coarsest, ε_0 largest) to `levels.len() - 1` (finest).

use serde::{Deserialize, Serialize};

/// A data point of S with its height. Its index in [`Pyramid::points`] is its stable id
/// (the paper's tuple identifier).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Point3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

/// Per-level figures, as `cdp info` prints them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LevelInfo {
    /// The tolerance ε_i of the level, in height units.
    pub epsilon: f64,
    /// E(CDT_i): the largest vertical error over all data points.
    pub max_error: f64,
    /// Root mean square vertical error over all data points.
    pub rmse: f64,
    pub vertices: u64,
    pub triangles: u64,
    pub real_constraints: u64,
    pub generalized_constraints: u64,
    /// The radius of the neighbourhoods U(·) used to generalize breaklines at this level
    /// (paper §2.2), in x/y units; 0 when generalization is off.
    #[serde(default)]
    pub radius: f64,
    /// The tolerance γ(ε_i): how far the path a generalized edge stands for may stray from it.
    #[serde(default)]
    pub gamma: f64,
    /// The line tolerance of the level, as a fraction of ε: no breakline vertex is further
    /// than `line_tolerance × epsilon` from the level's surface; 1 when there is none.
    #[serde(default = "one")]
    pub line_tolerance: f64,
    /// The same for the vertices of the lines that are rivers at this level (see
    /// [`crate::BuildOptions::river_tolerance`]); 1 when there is none.
    #[serde(default = "one")]
    pub river_tolerance: f64,
}

fn one() -> f64 {
    1.0
}

/// A triangle stored once for all the levels it lives through: it belongs to level k iff
/// `first_level <= k <= last_level`. Vertices are point ids, counter-clockwise.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Triangle {
    pub v: [u32; 3],
    pub first_level: u32,
    pub last_level: u32,
}

/// What a constraint edge stands for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum EdgeKind {
    /// A segment of a breakline, both endpoints in S_i (paper §2.1).
    Real,
    /// An edge between vertices of S_i standing for a chain of not-yet-inserted breakline
    /// segments (paper §2.2).
    Generalized,
}

impl EdgeKind {
    pub fn as_str(self) -> &'static str {
        match self {
            EdgeKind::Real => "real",
            EdgeKind::Generalized => "generalized",
        }
    }
}

/// A constraint edge between two point ids with its lifetime.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ConstraintEdge {
    pub a: u32,
    pub b: u32,
    pub kind: EdgeKind,
    pub first_level: u32,
    pub last_level: u32,
    /// The ids of the breaklines this edge belongs to (one for a real edge; one or more for
    /// a generalized edge).
    pub line_ids: Vec<i64>,
    /// For a generalized edge: the breakline vertices (point ids) of the path it stands
    /// for, strictly between its ends, in order from `a` to `b`. Empty for a real edge.
    #[serde(default)]
    pub path: Vec<u32>,
}

/// A segment of the breaklines L: two point ids and the breakline it belongs to. L is
/// stored in full, whether or not both its end points ever become vertices.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Segment {
    pub a: u32,
    pub b: u32,
    pub line_id: i64,
}

/// A conceptual link (paper §2.1, pyramid property 3): triangle `parent`, replaced after
/// level `parent.last_level`, overlaps `child`, born at level `parent.last_level + 1`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct Link {
    pub parent: u32,
    pub child: u32,
}

/// A ring of the footprint (see [`crate::footprint`]): a closed sequence of point ids (the
/// first not repeated) with the surface on its left — outer rings counter-clockwise, holes
/// clockwise. Its edges are the segments of L with the id `line_id`, constraint edges of
/// every level.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Ring {
    pub line_id: i64,
    pub points: Vec<u32>,
}

/// A replace area (flat water, `cdp build --replace`; see [`crate::footprint::flat`]): a
/// polygon whose surface is flat at `height`. Its rings (the exterior counter-clockwise,
/// holes clockwise) are closed sequences of point ids whose edges are the segments of L with
/// their `line_id`, real constraint edges of every level, and every data point inside or on
/// them has the height `height` exactly.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FlatArea {
    pub height: f64,
    pub rings: Vec<Ring>,
}

/// Axis-aligned bounds of the data points.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Bounds {
    pub min_x: f64,
    pub min_y: f64,
    pub min_z: f64,
    pub max_x: f64,
    pub max_y: f64,
    pub max_z: f64,
}

/// Everything that is not geometry: where the data came from and how it was built.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Meta {
    /// The CRS of the input, as found (WKT, EPSG code or URN), if any.
    pub crs: Option<String>,
    /// The input files, as given on the command line.
    pub sources: Vec<String>,
    /// The build parameters (levels as asked, duplicates policy, ...), as JSON.
    pub build_params: serde_json::Value,
}

/// A whole constrained Delaunay pyramid in memory.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Pyramid {
    pub levels: Vec<LevelInfo>,
    pub bounds: Bounds,
    pub meta: Meta,
    /// All data points of S, vertices or not.
    pub points: Vec<Point3>,
    /// For each point, the first level it is a vertex of, or `None` if it never is.
    pub point_first_level: Vec<Option<u32>>,
    pub triangles: Vec<Triangle>,
    pub edges: Vec<ConstraintEdge>,
    /// Sorted by (parent, child).
    pub links: Vec<Link>,
    /// The breakline segments L (after splitting at points of S and at crossings).
    #[serde(default)]
    pub segments: Vec<Segment>,
    /// The footprint: the rings that bound the surface of every level (empty: the surface
    /// is the convex hull of the points). Triangles outside them are not stored.
    #[serde(default)]
    pub footprint: Vec<Ring>,
    /// The replace areas (flat water), each flat at its height at every level.
    #[serde(default)]
    pub flat: Vec<FlatArea>,
}

impl Pyramid {
    /// The ids of the triangles of level `k`.
    pub fn level_triangles(&self, k: u32) -> impl Iterator<Item = u32> + '_ {
        self.triangles
            .iter()
            .enumerate()
            .filter(move |(_, t)| t.first_level <= k && k <= t.last_level)
            .map(|(i, _)| i as u32)
    }
}
