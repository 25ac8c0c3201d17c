//! The footprint rings of a pyramid (table `footprint`, format 3): one row per ring vertex.

use rusqlite::{Connection, Transaction};

use crate::{bulk, StoreError};
use cdp_pyramid::Ring;

/// Writes the rings of `rings`, one row (line_id, seq, point) per vertex.
pub(crate) fn write(tx: &Transaction, rings: &[Ring]) -> Result<(), StoreError> {
    let rows: Vec<(i64, usize, u32)> = rings
        .iter()
        .flat_map(|r| r.points.iter().enumerate().map(|(i, &p)| (r.line_id, i, p)))
        .collect();
    bulk::insert(
        tx,
        "footprint",
        &["line_id", "seq", "point"],
        bulk::Ids::Bound,
        rows.len(),
        |r, i| {
            let (line_id, seq, point) = rows[i];
            r.bind(line_id)?;
            r.bind(seq as i64)?;
            r.bind(point)
        },
        |_| {},
    )?;
    Ok(())
}

/// The rings, by line id, each vertex in order (seq from 0 without gaps).
pub(crate) fn read(conn: &Connection) -> Result<Vec<Ring>, StoreError> {
    let mut st =
        conn.prepare_cached("SELECT line_id, seq, point FROM footprint ORDER BY line_id, seq")?;
    let mut rows = st.query([])?;
    let mut rings: Vec<Ring> = Vec::new();
    while let Some(r) = rows.next()? {
        let (line_id, seq, point): (i64, i64, u32) = (r.get(0)?, r.get(1)?, r.get(2)?);
        if !matches!(rings.last(), Some(g) if g.line_id == line_id) {
            rings.push(Ring {
                line_id,
                points: Vec::new(),
            });
        }
        let ring = rings.last_mut().expect("a ring");
        if seq != ring.points.len() as i64 {
            return Err(StoreError::Corrupt(format!(
                "footprint ring {line_id}: vertex {seq} where {} was expected",
                ring.points.len()
            )));
        }
        ring.points.push(point);
    }
    Ok(rings)
}
