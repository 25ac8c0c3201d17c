#![forbid(unsafe_code)]
//! A constrained Delaunay triangulation (CDT) kernel for terrain pyramids.
//!
//! * Exact predicates ([`predicates`]), no epsilons in topology decisions.
//! * Incremental: points and constraints are inserted, constraints removed, and every
//!   mutation reports exactly which triangles it destroyed and which it created
//!   ([`ChangeReport`]). Triangle ids are stable: a freed slot is reused only by a later
//!   operation, never by the one that freed it, and nothing is ever swap-removed.
//! * Degenerate input is normal input: cocircular grids, collinear rows, duplicates.
//!
//! # Layout
//!
//! The mesh is a flat half-edge structure in the style of delaunator: triangle `t` owns the
//! half-edges `3t`, `3t + 1`, `3t + 2`, in counter-clockwise order.
//!
//! ```text
//!            c
//!           / \          half-edge 3t     : a -> b   (origin a)
//!    3t+2  /   \  3t+1   half-edge 3t + 1 : b -> c
//!         /  t  \        half-edge 3t + 2 : c -> a
//!        a ----- b       next(e) = e - e % 3 + (e + 1) % 3
//!           3t
//! ```
//!
//! The layering rule (after spade): navigation in [`Cdt`] knows nothing of coordinates;
//! every geometric question is asked of [`predicates`].

mod bulk;
mod check;
mod constraint;
mod hint;
mod insert;
mod lattice;
mod locate;
pub mod predicates;
mod vertex_edges;

pub use check::Violation;
pub use lattice::{HeightReader, Lattice, NodeHeights};
pub use locate::Location;

use hint::HintGrid;
use vertex_edges::VertexEdges;

/// "No such element": a missing twin (hull edge), constraint, or vertex edge.
pub(crate) const NONE: u32 = u32::MAX;

/// A point of the plane. Heights travel beside it, never inside predicates.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Point {
    pub x: f64,
    pub y: f64,
}

impl Point {
    pub const fn new(x: f64, y: f64) -> Self {
        Point { x, y }
    }
    fn is_finite(self) -> bool {
        self.x.is_finite() && self.y.is_finite()
    }
}

macro_rules! id_type {
    ($(#[$m:meta])* $name:ident) => {
        $(#[$m])*
        #[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
        pub struct $name(pub u32);
        impl $name {
            #[inline]
            pub fn index(self) -> usize {
                self.0 as usize
            }
        }
        impl std::fmt::Display for $name {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                write!(f, "{}", self.0)
            }
        }
    };
}

id_type!(
    /// A vertex: the index of its point in the triangulation's point store.
    VertexId
);
id_type!(
    /// A directed half-edge; `e / 3` is its triangle.
    EdgeId
);
id_type!(
    /// A triangle slot. Stable while the triangle lives.
    TriangleId
);

impl EdgeId {
    /// The triangle the half-edge belongs to: half-edge `e` is edge `e % 3` of triangle
    /// `e / 3` (the edge from its vertex `e % 3` to the next one, counter-clockwise).
    #[inline]
    pub fn triangle(self) -> TriangleId {
        TriangleId(self.0 / 3)
    }
}
id_type!(
    /// A constraint as inserted; the edges it is split into all carry this id.
    ConstraintId
);

/// What one mutation changed: the triangles that existed before and are gone, and the ones
/// that exist after and did not before. Triangles created and destroyed within the same
/// operation appear in neither list. All other triangles are untouched (same id, same
/// vertices; only their twin pointers may have been redirected to the new neighbours).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct ChangeReport {
    pub destroyed: Vec<TriangleId>,
    pub created: Vec<TriangleId>,
}

impl ChangeReport {
    fn clear(&mut self) {
        self.destroyed.clear();
        self.created.clear();
    }
    /// Appends another report of a later operation, cancelling triangles that the later
    /// operation destroyed but this one created.
    pub fn merge(&mut self, later: &ChangeReport) {
        for &t in &later.destroyed {
            if let Some(i) = self.created.iter().position(|&c| c == t) {
                self.created.swap_remove(i);
            } else {
                self.destroyed.push(t);
            }
        }
        self.created.extend_from_slice(&later.created);
    }
}

/// The outcome of a point insertion.
#[derive(Debug)]
pub struct Insertion<'a> {
    /// The vertex now at the point: the new one, or the one that was already there.
    pub vertex: VertexId,
    /// `true` when a vertex already stood at exactly this point: nothing changed.
    pub existed: bool,
    pub change: &'a ChangeReport,
}

/// Errors of the kernel. Nothing is changed when one is returned.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CdtError {
    #[error("point {index} has a non-finite coordinate ({x}, {y})")]
    NonFinite { index: usize, x: f64, y: f64 },
    #[error("vertex {0} does not exist")]
    NoSuchVertex(VertexId),
    #[error("vertex {0} is not in the triangulation")]
    VertexNotInMesh(VertexId),
    #[error("constraint {0} does not exist or was removed")]
    NoSuchConstraint(ConstraintId),
    #[error("a constraint needs two distinct vertices, got {0} twice")]
    ZeroLengthConstraint(VertexId),
    #[error("constraint {a}-{b} crosses constraint {existing} (its edge {edge_a}-{edge_b})")]
    ConstraintCrossing {
        a: VertexId,
        b: VertexId,
        existing: ConstraintId,
        edge_a: VertexId,
        edge_b: VertexId,
    },
    #[error("constraint {a}-{b} overlaps constraint {existing} along the edge {edge_a}-{edge_b}")]
    ConstraintOverlap {
        a: VertexId,
        b: VertexId,
        existing: ConstraintId,
        edge_a: VertexId,
        edge_b: VertexId,
    },
    #[error("the points are all collinear (or fewer than three distinct): no triangle exists")]
    Degenerate,
    #[error("bulk construction needs an empty triangulation")]
    NotEmpty,
    #[error("the polygon is not convex and counter-clockwise at vertex {0}")]
    NotConvex(VertexId),
}

#[derive(Clone, Copy, Debug)]
struct ConstraintRecord {
    a: VertexId,
    b: VertexId,
    alive: bool,
}

/// A constrained Delaunay triangulation over a store of points.
///
/// Points live in a store indexed by [`VertexId`]; a stored point is a vertex of the mesh
/// once it has been inserted. Points may be stored up front ([`Cdt::with_points`]) and
/// inserted later by id, which is how the pyramid keeps data-point ids as vertex ids. The
/// first points of the store may be the nodes of a [`Lattice`], held implicitly.
#[derive(Clone, Debug)]
pub struct Cdt {
    /// Points `0..nodes`: the lattice's nodes (none without a lattice).
    lattice: Lattice,
    nodes: usize,
    /// `points[v - nodes]`: the position of stored point `v` after the lattice's nodes.
    points: Vec<Point>,
    /// `heights[v - nodes]`: its height (carried, never used by predicates).
    heights: Vec<f64>,
    /// `vertex_edge[v]`: a half-edge with origin `v`, or `NONE` if `v` is not in the mesh.
    vertex_edge: VertexEdges,
    /// `tri_vertices[e]`: the origin of half-edge `e`; `NONE` in the three slots of a dead triangle.
    tri_vertices: Vec<u32>,
    /// `twins[e]`: the opposite half-edge, or `NONE` on the hull.
    twins: Vec<u32>,
    /// `constraint_ids[e]`: the constraint half-edge `e` belongs to, or `NONE`.
    /// Empty until the first constraint is inserted (it then covers every half-edge).
    constraint_ids: Vec<u32>,
    /// Dead triangle slots that later operations may reuse.
    free: Vec<u32>,
    /// Slots freed by the current operation; released to `free` when it ends.
    pending_free: Vec<u32>,
    /// The vertices stored while the mesh has no triangle yet (all collinear so far).
    pending: Vec<u32>,
    constraints: Vec<ConstraintRecord>,
    live_triangles: usize,
    mesh_vertices: usize,
    /// A live triangle to start walks from when nothing better is known.
    last_triangle: u32,
    report: ChangeReport,
    hints: HintGrid,
}

impl Default for Cdt {
    fn default() -> Self {
        Self::new()
    }
}

impl Cdt {
    /// An empty triangulation with an empty point store.
    pub fn new() -> Self {
        Cdt {
            lattice: Lattice::default(),
            nodes: 0,
            points: Vec::new(),
            heights: Vec::new(),
            vertex_edge: VertexEdges::default(),
            tri_vertices: Vec::new(),
            twins: Vec::new(),
            constraint_ids: Vec::new(),
            free: Vec::new(),
            pending_free: Vec::new(),
            pending: Vec::new(),
            constraints: Vec::new(),
            live_triangles: 0,
            mesh_vertices: 0,
            last_triangle: NONE,
            report: ChangeReport::default(),
            hints: HintGrid::default(),
        }
    }

    /// A triangulation whose store holds `points` (ids `0..n`), none of them in the mesh yet.
    /// `heights` may be empty (all zero) or have one entry per point.
    ///
    /// # Errors
    /// [`CdtError::NonFinite`] for a NaN or infinite coordinate.
    pub fn with_points(points: Vec<Point>, heights: Vec<f64>) -> Result<Self, CdtError> {
        if let Some(index) = points.iter().position(|p| !p.is_finite()) {
            let p = points[index];
            return Err(CdtError::NonFinite {
                index,
                x: p.x,
                y: p.y,
            });
        }
        let n = points.len();
        let heights = if heights.is_empty() {
            vec![0.0; n]
        } else {
            heights
        };
        assert_eq!(heights.len(), n, "one height per point");
        let mut cdt = Cdt::new();
        cdt.points = points;
        cdt.heights = heights;
        cdt.vertex_edge = VertexEdges::none(n, false);
        Ok(cdt)
    }

    /// The Delaunay triangulation of `points` (vertex `i` is `points[i]`), built in bulk.
    /// Duplicates stay in the store but not in the mesh ([`Cdt::is_in_mesh`] is false;
    /// [`Cdt::locate`] finds the kept copy).
    ///
    /// # Errors
    /// [`CdtError::NonFinite`]; [`CdtError::Degenerate`] when all points are collinear.
    pub fn bulk(points: Vec<Point>) -> Result<Self, CdtError> {
        let mut cdt = Cdt::with_points(points, Vec::new())?;
        let ids: Vec<u32> = (0..cdt.points.len() as u32).collect();
        cdt.insert_bulk(&ids)?;
        Ok(cdt)
    }

    /// The CDT of `points` and the non-crossing `segments` (pairs of point indices).
    /// Returns the triangulation and one constraint id per segment.
    pub fn bulk_with_constraints(
        points: Vec<Point>,
        segments: &[(u32, u32)],
    ) -> Result<(Self, Vec<ConstraintId>), CdtError> {
        let mut cdt = Cdt::bulk(points)?;
        let mut ids = Vec::with_capacity(segments.len());
        for &(a, b) in segments {
            let (a, b) = (
                cdt.mesh_vertex_at(VertexId(a))?,
                cdt.mesh_vertex_at(VertexId(b))?,
            );
            ids.push(cdt.insert_constraint(a, b)?.0);
        }
        Ok((cdt, ids))
    }

    /// The triangulation of a convex polygon given by vertex ids of the store in
    /// counter-clockwise order (collinear vertices allowed), made Delaunay.
    /// The pyramid starts from the convex hull of all data points this way.
    pub fn from_convex_polygon(
        points: Vec<Point>,
        heights: Vec<f64>,
        polygon: &[VertexId],
    ) -> Result<Self, CdtError> {
        Cdt::with_points(points, heights)?.with_convex_polygon(polygon)
    }

    /// [`Cdt::from_convex_polygon`] over a store of the nodes of `lattice` (ids
    /// `0..lattice.len()`, held implicitly) followed by `points` with their `heights` (one
    /// each).
    ///
    /// # Errors
    /// Those of [`Cdt::from_convex_polygon`].
    pub fn from_lattice_polygon(
        lattice: Lattice,
        points: Vec<Point>,
        heights: Vec<f64>,
        polygon: &[VertexId],
    ) -> Result<Self, CdtError> {
        Cdt::lattice_polygon(lattice, points, heights, polygon, false)
    }

    /// [`Cdt::from_lattice_polygon`] for a mesh that will hold few of the store's points
    /// (the coarse levels of a large grid): the half-edge of each vertex is kept in a map
    /// over its vertices, not in an array of 4 B a stored point. The same mesh, the same
    /// results; each lookup costs a hash.
    ///
    /// # Errors
    /// Those of [`Cdt::from_convex_polygon`].
    pub fn from_lattice_polygon_few_vertices(
        lattice: Lattice,
        points: Vec<Point>,
        heights: Vec<f64>,
        polygon: &[VertexId],
    ) -> Result<Self, CdtError> {
        Cdt::lattice_polygon(lattice, points, heights, polygon, true)
    }

    fn lattice_polygon(
        lattice: Lattice,
        points: Vec<Point>,
        heights: Vec<f64>,
        polygon: &[VertexId],
        few_vertices: bool,
    ) -> Result<Self, CdtError> {
        if !lattice.is_finite() {
            let p = lattice.point(0);
            return Err(CdtError::NonFinite {
                index: 0,
                x: p.x,
                y: p.y,
            });
        }
        let nodes = lattice.len();
        let mut cdt = Cdt::with_points(points, heights).map_err(|e| match e {
            CdtError::NonFinite { index, x, y } => CdtError::NonFinite {
                index: index + nodes,
                x,
                y,
            },
            e => e,
        })?;
        cdt.vertex_edge = VertexEdges::none(nodes + cdt.points.len(), few_vertices);
        cdt.lattice = lattice;
        cdt.nodes = nodes;
        cdt.with_convex_polygon(polygon)
    }

    /// The store's polygon `polygon` triangulated (see [`Cdt::from_convex_polygon`]).
    fn with_convex_polygon(mut self, polygon: &[VertexId]) -> Result<Self, CdtError> {
        let cdt = &mut self;
        let n = polygon.len();
        for (i, v) in polygon.iter().enumerate() {
            if v.index() >= cdt.num_points() {
                return Err(CdtError::NoSuchVertex(*v));
            }
            let (a, b, c) = (polygon[(i + n - 1) % n], *v, polygon[(i + 1) % n]);
            if predicates::orient(cdt.point(a), cdt.point(b), cdt.point(c))
                == predicates::Orientation::Clockwise
            {
                return Err(CdtError::NotConvex(*v));
            }
        }
        let ids: Vec<u32> = polygon.iter().map(|v| v.0).collect();
        cdt.insert_bulk(&ids)?;
        // A convex polygon in ccw order has exactly its own vertices on the hull.
        if cdt.hull_len() != n {
            let v = polygon[0];
            return Err(CdtError::NotConvex(v));
        }
        Ok(self)
    }

    // ----- read access -------------------------------------------------------------------

    /// The number of points in the store (vertices or not).
    pub fn num_points(&self) -> usize {
        self.nodes + self.points.len()
    }
    /// The number of the store's points that are the nodes of its [`Lattice`] (0 without).
    pub fn lattice_nodes(&self) -> usize {
        self.nodes
    }
    /// The number of vertices in the mesh.
    pub fn num_vertices(&self) -> usize {
        self.mesh_vertices
    }
    /// The number of live triangles.
    pub fn num_triangles(&self) -> usize {
        self.live_triangles
    }
    /// The number of triangle slots, live or free (an upper bound for triangle ids).
    pub fn triangle_slots(&self) -> usize {
        self.tri_vertices.len() / 3
    }
    #[inline]
    pub fn point(&self, v: VertexId) -> Point {
        self.pt(v.0)
    }
    #[inline]
    pub fn height(&self, v: VertexId) -> f64 {
        let i = v.index();
        if i < self.nodes {
            self.lattice.height(i)
        } else {
            self.heights[i - self.nodes]
        }
    }
    /// The heights of stored points `first..first + out.len()`: a run of a lattice's nodes
    /// read at once (one read of heights read on demand), the others from the list.
    #[inline]
    pub fn heights(&self, first: usize, out: &mut [f64]) {
        let k = self.nodes.saturating_sub(first).min(out.len());
        let (nodes, listed) = out.split_at_mut(k);
        if !nodes.is_empty() {
            self.lattice.heights(first, nodes);
        }
        if !listed.is_empty() {
            let from = first + k - self.nodes;
            listed.copy_from_slice(&self.heights[from..from + listed.len()]);
        }
    }
    /// Reserves room for `triangles` more triangle slots, so that growing to them moves no
    /// array.
    pub fn reserve_triangles(&mut self, triangles: usize) {
        self.tri_vertices.reserve(3 * triangles);
        self.twins.reserve(3 * triangles);
    }
    /// The stored points and their heights (indexed by vertex id), the mesh dropped; `None`
    /// over a lattice (its nodes are not a list).
    pub fn into_points(self) -> Option<(Vec<Point>, Vec<f64>)> {
        (self.nodes == 0).then_some((self.points, self.heights))
    }
    /// Whether stored point `v` is a vertex of the mesh.
    pub fn is_in_mesh(&self, v: VertexId) -> bool {
        self.vertex_edge.get(v.index()).is_some_and(|&e| e != NONE)
    }
    /// Whether triangle slot `t` holds a live triangle.
    pub fn is_live(&self, t: TriangleId) -> bool {
        self.tri_vertices
            .get(3 * t.index())
            .is_some_and(|&v| v != NONE)
    }
    /// The vertices of a live triangle, counter-clockwise.
    pub fn triangle(&self, t: TriangleId) -> [VertexId; 3] {
        let e = 3 * t.index();
        [
            VertexId(self.tri_vertices[e]),
            VertexId(self.tri_vertices[e + 1]),
            VertexId(self.tri_vertices[e + 2]),
        ]
    }
    /// All live triangles with their vertices (counter-clockwise).
    pub fn triangles(&self) -> impl Iterator<Item = (TriangleId, [VertexId; 3])> + '_ {
        (0..self.triangle_slots() as u32)
            .map(TriangleId)
            .filter(|&t| self.is_live(t))
            .map(|t| (t, self.triangle(t)))
    }
    /// The neighbour of `t` across its edge `k` (the edge from vertex `k` to vertex `k+1`).
    pub fn neighbor(&self, t: TriangleId, k: usize) -> Option<TriangleId> {
        let f = self.twins[3 * t.index() + k];
        (f != NONE).then_some(TriangleId(f / 3))
    }
    /// The constraint that edge `k` of triangle `t` belongs to, if any.
    pub fn edge_constraint(&self, t: TriangleId, k: usize) -> Option<ConstraintId> {
        self.constraint_of(3 * t.0 + k as u32).map(ConstraintId)
    }
    /// The end points of a live constraint, as inserted.
    pub fn constraint_ends(&self, c: ConstraintId) -> Option<(VertexId, VertexId)> {
        self.constraints
            .get(c.index())
            .filter(|r| r.alive)
            .map(|r| (r.a, r.b))
    }
    /// Every constraint edge of the mesh, once, with its constraint id.
    pub fn constraint_edges(
        &self,
    ) -> impl Iterator<Item = (VertexId, VertexId, ConstraintId)> + '_ {
        (0..self.constraint_ids.len() as u32).filter_map(move |e| {
            let c = self.constraint_of(e)?;
            let f = self.twins[e as usize];
            if f != NONE && f < e {
                return None;
            }
            Some((
                VertexId(self.org(e)),
                VertexId(self.dest(e)),
                ConstraintId(c),
            ))
        })
    }
    /// A live triangle with vertex `v`, if `v` is in the mesh.
    pub fn triangle_of_vertex(&self, v: VertexId) -> Option<TriangleId> {
        let e = *self.vertex_edge.get(v.index())?;
        (e != NONE).then_some(TriangleId(e / 3))
    }
    /// The live triangles with vertex `v`, counter-clockwise around it.
    pub fn triangles_around(&self, v: VertexId) -> Vec<TriangleId> {
        if !self.is_in_mesh(v) {
            return Vec::new();
        }
        self.outgoing(v.0)
            .into_iter()
            .map(|e| TriangleId(e / 3))
            .collect()
    }

    /// A mesh rebuilt from a list of counter-clockwise triangles over the store `points`
    /// (ids index it) and the constraint edges (pairs of ids), for checking a
    /// triangulation made elsewhere with [`Cdt::check`]. Every constraint edge becomes a
    /// constraint of its own.
    ///
    /// # Errors
    /// A description of the first structural defect that prevents building the half-edge
    /// structure at all (a vertex id out of range, a directed edge used twice, a constraint
    /// that is not an edge); everything else is for [`Cdt::check`] to report.
    pub fn from_triangles(
        points: Vec<Point>,
        heights: Vec<f64>,
        triangles: &[[u32; 3]],
        constraints: &[(u32, u32)],
    ) -> Result<Self, String> {
        Cdt::from_triangles_named(points, heights, triangles, constraints, &|v| v)
    }

    /// [`Cdt::from_triangles`] over a store that holds some points of a larger set: the
    /// error messages name vertex `v` as `name(v)` (its id in that set).
    pub fn from_triangles_named(
        points: Vec<Point>,
        heights: Vec<f64>,
        triangles: &[[u32; 3]],
        constraints: &[(u32, u32)],
        name: &dyn Fn(u32) -> u32,
    ) -> Result<Self, String> {
        let mut cdt = Cdt::with_points(points, heights).map_err(|e| e.to_string())?;
        let n = cdt.points.len() as u32;
        let mut directed: std::collections::HashMap<(u32, u32), u32> =
            std::collections::HashMap::with_capacity(3 * triangles.len());
        for (t, tri) in triangles.iter().enumerate() {
            for k in 0..3 {
                let (a, b) = (tri[k], tri[(k + 1) % 3]);
                if a >= n || b >= n {
                    return Err(format!(
                        "triangle {t} refers to vertex {} beyond the {n} points",
                        name(a.max(b))
                    ));
                }
                if directed.insert((a, b), (3 * t + k) as u32).is_some() {
                    return Err(format!(
                        "the directed edge {}->{} belongs to two triangles (the second is {t})",
                        name(a),
                        name(b)
                    ));
                }
            }
            cdt.tri_vertices.extend_from_slice(tri);
        }
        cdt.twins = vec![NONE; cdt.tri_vertices.len()];
        for (&(a, b), &e) in &directed {
            if let Some(&f) = directed.get(&(b, a)) {
                cdt.twins[e as usize] = f;
            }
        }
        for (e, &v) in cdt.tri_vertices.iter().enumerate() {
            cdt.vertex_edge[v as usize] = e as u32;
        }
        cdt.live_triangles = triangles.len();
        cdt.mesh_vertices = cdt.vertex_edge.vertices().len();
        for (i, &(a, b)) in constraints.iter().enumerate() {
            let e = directed
                .get(&(a, b))
                .or_else(|| directed.get(&(b, a)))
                .copied()
                .ok_or_else(|| {
                    format!(
                        "constraint {}-{} is not an edge of the triangles",
                        name(a),
                        name(b)
                    )
                })?;
            let id = i as u32;
            cdt.constraints.push(ConstraintRecord {
                a: VertexId(a),
                b: VertexId(b),
                alive: true,
            });
            cdt.set_constraint(e, id);
            let f = cdt.twins[e as usize];
            if f != NONE {
                cdt.set_constraint(f, id);
            }
        }
        Ok(cdt)
    }

    /// The change report of the last mutation.
    pub fn last_change(&self) -> &ChangeReport {
        &self.report
    }
    /// The vertices of the hull in counter-clockwise order (collinear ones included).
    pub fn hull(&self) -> Vec<VertexId> {
        let Some(start) = self.any_hull_edge() else {
            return Vec::new();
        };
        let mut out = Vec::new();
        let mut e = start;
        loop {
            out.push(VertexId(self.org(e)));
            e = self.hull_next(e);
            if e == start || out.len() > self.tri_vertices.len() {
                break;
            }
        }
        out
    }

    /// The edge `a -> b` as (triangle, k) if it exists in the mesh.
    pub fn find_edge(&self, a: VertexId, b: VertexId) -> Option<(TriangleId, usize)> {
        self.edge_between(a.0, b.0)
            .map(|e| (TriangleId(e / 3), (e % 3) as usize))
    }

    /// The stored id of the vertex at `v`'s position: `v` itself if it is in the mesh, the
    /// kept copy if `v` is a duplicate.
    pub fn mesh_vertex_at(&self, v: VertexId) -> Result<VertexId, CdtError> {
        if v.index() >= self.num_points() {
            return Err(CdtError::NoSuchVertex(v));
        }
        if self.is_in_mesh(v) {
            return Ok(v);
        }
        match self.locate(self.point(v), None) {
            Location::OnVertex(w) => Ok(w),
            _ => Err(CdtError::VertexNotInMesh(v)),
        }
    }

    // ----- navigation (topology only) ---------------------------------------------------

    #[inline]
    fn next(e: u32) -> u32 {
        if e % 3 == 2 {
            e - 2
        } else {
            e + 1
        }
    }
    #[inline]
    fn prev(e: u32) -> u32 {
        if e.is_multiple_of(3) {
            e + 2
        } else {
            e - 1
        }
    }
    #[inline]
    fn org(&self, e: u32) -> u32 {
        self.tri_vertices[e as usize]
    }
    #[inline]
    fn dest(&self, e: u32) -> u32 {
        self.tri_vertices[Self::next(e) as usize]
    }
    #[inline]
    fn apex(&self, e: u32) -> u32 {
        self.tri_vertices[Self::prev(e) as usize]
    }
    #[inline]
    fn twin(&self, e: u32) -> u32 {
        self.twins[e as usize]
    }
    #[inline]
    fn pt(&self, v: u32) -> Point {
        let i = v as usize;
        if i < self.nodes {
            self.lattice.point(i)
        } else {
            self.points[i - self.nodes]
        }
    }
    #[inline]
    fn constraint_of(&self, e: u32) -> Option<u32> {
        match self.constraint_ids.get(e as usize) {
            Some(&c) if c != NONE => Some(c),
            _ => None,
        }
    }
    #[inline]
    fn raw_constraint(&self, e: u32) -> u32 {
        self.constraint_of(e).unwrap_or(NONE)
    }
    fn set_constraint(&mut self, e: u32, c: u32) {
        if self.constraint_ids.is_empty() {
            if c == NONE {
                return;
            }
            self.constraint_ids = vec![NONE; self.tri_vertices.len()];
        }
        self.constraint_ids[e as usize] = c;
    }

    /// The next hull edge (counter-clockwise) after hull edge `e`.
    fn hull_next(&self, e: u32) -> u32 {
        let mut f = Self::next(e);
        while self.twin(f) != NONE {
            f = Self::next(self.twin(f));
        }
        f
    }
    /// The hull edge before hull edge `e`.
    fn hull_prev(&self, e: u32) -> u32 {
        let mut f = Self::prev(e);
        while self.twin(f) != NONE {
            f = Self::prev(self.twin(f));
        }
        f
    }
    fn any_hull_edge(&self) -> Option<u32> {
        (0..self.tri_vertices.len() as u32)
            .find(|&e| self.tri_vertices[e as usize] != NONE && self.twins[e as usize] == NONE)
    }
    fn hull_len(&self) -> usize {
        (0..self.tri_vertices.len())
            .filter(|&e| self.tri_vertices[e] != NONE && self.twins[e] == NONE)
            .count()
    }

    /// The half-edges leaving `v`, in counter-clockwise order as far as the mesh allows
    /// (for a hull vertex, starting at its outgoing hull edge).
    fn outgoing(&self, v: u32) -> Vec<u32> {
        let start = self.vertex_edge[v as usize];
        let mut out = Vec::with_capacity(8);
        if start == NONE {
            return out;
        }
        // Rotate clockwise until the hull or back to start, then collect counter-clockwise.
        let mut e = start;
        loop {
            let t = self.twin(e);
            if t == NONE {
                break;
            }
            let f = Self::next(t);
            if f == start {
                break;
            }
            e = f;
        }
        let first = e;
        loop {
            out.push(e);
            let p = self.twin(Self::prev(e));
            if p == NONE || p == first {
                break;
            }
            e = p;
        }
        out
    }

    /// The half-edge `a -> b`, if the mesh has it.
    fn edge_between(&self, a: u32, b: u32) -> Option<u32> {
        if !self.is_in_mesh(VertexId(a)) {
            return None;
        }
        self.outgoing(a).into_iter().find(|&e| self.dest(e) == b)
    }

    // ----- slot management -------------------------------------------------------------

    fn begin_op(&mut self) {
        self.report.clear();
    }

    fn end_op(&mut self) {
        self.free.append(&mut self.pending_free);
        if let Some(&t) = self.report.created.last() {
            self.last_triangle = t.0;
        }
    }

    /// A new triangle `(a, b, c)` (counter-clockwise) with no neighbours yet.
    fn alloc(&mut self, a: u32, b: u32, c: u32) -> u32 {
        let t = match self.free.pop() {
            Some(t) => t,
            None => {
                let t = (self.tri_vertices.len() / 3) as u32;
                self.tri_vertices.extend_from_slice(&[NONE; 3]);
                self.twins.extend_from_slice(&[NONE; 3]);
                if !self.constraint_ids.is_empty() {
                    self.constraint_ids.extend_from_slice(&[NONE; 3]);
                }
                t
            }
        };
        let e = 3 * t as usize;
        self.tri_vertices[e..e + 3].copy_from_slice(&[a, b, c]);
        self.twins[e..e + 3].copy_from_slice(&[NONE; 3]);
        if !self.constraint_ids.is_empty() {
            self.constraint_ids[e..e + 3].copy_from_slice(&[NONE; 3]);
        }
        self.vertex_edge[a as usize] = e as u32;
        self.vertex_edge[b as usize] = e as u32 + 1;
        self.vertex_edge[c as usize] = e as u32 + 2;
        self.live_triangles += 1;
        self.report.created.push(TriangleId(t));
        t
    }

    fn kill(&mut self, t: u32) {
        let e = 3 * t as usize;
        self.tri_vertices[e..e + 3].copy_from_slice(&[NONE; 3]);
        if !self.constraint_ids.is_empty() {
            self.constraint_ids[e..e + 3].copy_from_slice(&[NONE; 3]);
        }
        self.live_triangles -= 1;
        match self.report.created.iter().rposition(|&c| c.0 == t) {
            Some(i) => {
                self.report.created.swap_remove(i);
            }
            None => self.report.destroyed.push(TriangleId(t)),
        }
        self.pending_free.push(t);
    }

    /// Makes `e` the twin of `outer` (which may be `NONE`, the hull) and gives `e` the
    /// constraint id `c`.
    #[inline]
    fn attach(&mut self, e: u32, outer: u32, c: u32) {
        self.twins[e as usize] = outer;
        if outer != NONE {
            self.twins[outer as usize] = e;
        }
        self.set_constraint(e, c);
    }

    #[inline]
    fn pair(&mut self, e: u32, f: u32) {
        self.twins[e as usize] = f;
        self.twins[f as usize] = e;
    }
}
