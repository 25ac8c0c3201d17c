//! Point queries and the consistency check of the R*Tree indexes.

use crate::read::TRI_RTREE_SQL;
use crate::{rtree, Store, StoreError};
use cdp_pyramid::geom::{height_in_triangle, Point};
use rusqlite::params;

/// One R*Tree entry as read back: min_x, max_x, min_y, max_y, min_level, max_level.
type Box6 = [f64; 6];

impl Store {
    /// The height of level `level` at `(x, y)`: the linear interpolation on a triangle of
    /// the level whose closed area contains the point, or `None` if no triangle does (the
    /// point is outside the level's triangulation).
    ///
    /// Candidates come from the triangle R*Tree (a point box); containment is exact
    /// ([`cdp_pyramid::geom::height_in_triangle`], the boundary counts). Where several
    /// triangles contain the point (on a shared edge or vertex) the one with the smallest id
    /// is used; at a vertex the result is exactly the vertex's `z`.
    ///
    /// Fails with [`StoreError::NoSuchLevel`] for a level that is not in the file and with
    /// [`StoreError::InvalidPoint`] for a non-finite coordinate.
    pub fn height(&self, level: u32, x: f64, y: f64) -> Result<Option<f64>, StoreError> {
        self.level_info(level)?;
        if !(x.is_finite() && y.is_finite()) {
            return Err(StoreError::InvalidPoint { x, y });
        }
        let mut cands: Vec<(u32, [u32; 3])> = {
            let mut st = self.conn.prepare_cached(TRI_RTREE_SQL)?;
            let rows = st.query_map(params![x, y, x, y, level as i64], |r| {
                Ok((r.get(0)?, [r.get(1)?, r.get(2)?, r.get(3)?]))
            })?;
            rows.collect::<Result<_, _>>()?
        };
        cands.sort_unstable_by_key(|c| c.0);
        for (_, v) in cands {
            let t =
                [self.point(v[0])?, self.point(v[1])?, self.point(v[2])?].map(|p| [p.x, p.y, p.z]);
            if let Some(z) = height_in_triangle(t, Point::new(x, y)) {
                return Ok(Some(z));
            }
        }
        Ok(None)
    }

    /// Checks the R*Tree indexes against the tables and returns one message per problem
    /// (empty if the indexes are consistent):
    ///
    /// - every triangle (constraint edge) has exactly one entry in `triangles_rtree`
    ///   (`edges_rtree`) with its id;
    /// - the entry's box contains the xy box of its vertices, rounded outward to float32
    ///   as the writer does, and its level range equals the row's lifetime;
    /// - no entry lacks a row;
    /// - SQLite's own `rtreecheck()` accepts the tree's structure.
    ///
    /// Each message names the table and the id. Fails only if the file cannot be read.
    pub fn check_index(&self) -> Result<Vec<String>, StoreError> {
        let mut out = Vec::new();
        let c = self.info().counts;
        self.check_tree(
            "triangle",
            "triangles",
            "triangles_rtree",
            &["a", "b", "c"],
            c.triangles,
            &mut out,
        )?;
        self.check_tree(
            "edge",
            "edges",
            "edges_rtree",
            &["a", "b"],
            c.edges,
            &mut out,
        )?;
        Ok(out)
    }

    fn check_tree(
        &self,
        what: &str,
        table: &str,
        tree: &str,
        cols: &[&str],
        count: u64,
        out: &mut Vec<String>,
    ) -> Result<(), StoreError> {
        let verdict: String =
            self.conn
                .query_row(&format!("SELECT rtreecheck('{tree}')"), [], |r| r.get(0))?;
        if verdict != "ok" {
            for line in verdict.lines() {
                out.push(format!("{tree}: rtreecheck: {line}"));
            }
        }

        // The entries, by id; ids outside 0..count cannot have a row (Store::open checked
        // that the largest row id is count - 1).
        let n = count as usize;
        let mut entries: Vec<Option<Box6>> = vec![None; n];
        let mut multiplicity: Vec<u32> = vec![0; n];
        {
            let mut st = self.conn.prepare(&format!(
                "SELECT id, min_x, max_x, min_y, max_y, min_level, max_level FROM \"{tree}\""
            ))?;
            let mut rows = st.query([])?;
            while let Some(r) = rows.next()? {
                let id: i64 = r.get(0)?;
                let b: Box6 = [
                    r.get(1)?,
                    r.get(2)?,
                    r.get(3)?,
                    r.get(4)?,
                    r.get(5)?,
                    r.get(6)?,
                ];
                match usize::try_from(id).ok().filter(|&i| i < n) {
                    Some(i) => {
                        multiplicity[i] += 1;
                        entries[i].get_or_insert(b);
                    }
                    None => out.push(format!("{tree}: entry {id} has no row in {table}")),
                }
            }
        }

        let joins: String = cols
            .iter()
            .enumerate()
            .map(|(i, c)| format!(" LEFT JOIN points AS p{i} ON p{i}.id = t.{c}"))
            .collect();
        let coords: String = (0..cols.len())
            .map(|i| format!(", t.{}, p{i}.x, p{i}.y", cols[i]))
            .collect();
        let sql = format!(
            "SELECT t.id, t.first_level, t.last_level{coords} FROM \"{table}\" AS t{joins}"
        );
        let mut seen = vec![false; n];
        let mut st = self.conn.prepare(&sql)?;
        let mut rows = st.query([])?;
        while let Some(r) = rows.next()? {
            let id: i64 = r.get(0)?;
            let first: i64 = r.get(1)?;
            let last: i64 = r.get(2)?;
            let Some(i) = usize::try_from(id).ok().filter(|&i| i < n) else {
                out.push(format!(
                    "{what} {id}: id outside 0..{count} (the counts of the file)"
                ));
                continue;
            };
            seen[i] = true;
            let mut bb = [
                f64::INFINITY,
                f64::INFINITY,
                f64::NEG_INFINITY,
                f64::NEG_INFINITY,
            ];
            let mut complete = true;
            for k in 0..cols.len() {
                let v: i64 = r.get(3 + 3 * k)?;
                let x: Option<f64> = r.get(4 + 3 * k)?;
                let y: Option<f64> = r.get(5 + 3 * k)?;
                match (x, y) {
                    (Some(x), Some(y)) => {
                        bb[0] = bb[0].min(x);
                        bb[1] = bb[1].min(y);
                        bb[2] = bb[2].max(x);
                        bb[3] = bb[3].max(y);
                    }
                    _ => {
                        out.push(format!("{what} {id}: vertex {v} is not a point"));
                        complete = false;
                    }
                }
            }
            match multiplicity[i] {
                0 => {
                    out.push(format!("{what} {id}: no entry in {tree}"));
                    continue;
                }
                1 => {}
                m => out.push(format!("{what} {id}: {m} entries in {tree}, expected 1")),
            }
            let e = entries[i].expect("counted");
            if complete {
                let (Ok(f), Ok(l)) = (u32::try_from(first), u32::try_from(last)) else {
                    out.push(format!("{what} {id}: invalid lifetime [{first}, {last}]"));
                    continue;
                };
                let want = rtree::entry(id, bb, f, l).b;
                let inside = e[0] <= want[0] as f64
                    && e[1] >= want[1] as f64
                    && e[2] <= want[2] as f64
                    && e[3] >= want[3] as f64;
                if !inside {
                    out.push(format!(
                        "{what} {id}: {tree} box x [{}, {}] y [{}, {}] does not contain its vertices' box x [{}, {}] y [{}, {}]",
                        e[0], e[1], e[2], e[3], bb[0], bb[2], bb[1], bb[3]
                    ));
                }
            }
            if e[4] != first as f64 || e[5] != last as f64 {
                out.push(format!(
                    "{what} {id}: {tree} level range [{}, {}] differs from its lifetime [{first}, {last}]",
                    e[4], e[5]
                ));
            }
        }
        for (i, (&s, &m)) in seen.iter().zip(&multiplicity).enumerate() {
            if !s && m > 0 {
                out.push(format!("{tree}: entry {i} has no row in {table}"));
            }
        }
        Ok(())
    }
}
