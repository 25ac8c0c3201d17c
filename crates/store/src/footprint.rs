//! The footprint rings of a pyramid (table `footprint`, format 3): one row per ring vertex.

use rusqlite::Transaction;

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

/// The rings of the rows `(line_id, seq, point)` sorted by line id and place, each vertex
/// in order (seq from 0 without gaps).
pub(crate) fn rings(rows: Vec<(i64, i64, i64)>) -> Result<Vec<Ring>, StoreError> {
    let mut rings: Vec<Ring> = Vec::new();
    for (line_id, seq, point) in rows {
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
        let point = u32::try_from(point)
            .map_err(|_| StoreError::Corrupt(format!("footprint ring {line_id}: point {point}")))?;
        ring.points.push(point);
    }
    Ok(rings)
}
