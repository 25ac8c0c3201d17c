//! Multi-row INSERTs for the bulk writes.
//!
//! Executing one prepared statement per row costs far more than SQLite's own work on the
//! row (reset, bind, step, and a fresh b-tree descent from the root, since resetting the
//! statement closes its cursor). One `INSERT ... VALUES (..),(..),...` of many rows pays
//! that once per batch, and keeps the cursor open across the batch: rows inserted in key
//! order are then appended without descending the tree.

use rusqlite::{Result, Statement, ToSql, Transaction};

/// Rows per statement. A power of 2 dividing 65536, so that the row counts at which
/// progress is reported (multiples of 65536) are batch ends. SQLite's limit of 32766
/// parameters per statement allows up to 4095 rows of 8 columns.
pub(crate) const BATCH: usize = 256;

/// The parameters of one row, bound left to right.
pub(crate) struct Row<'s, 'c> {
    st: &'s mut Statement<'c>,
    next: usize,
}

impl Row<'_, '_> {
    /// Binds the row's next column.
    #[inline]
    pub(crate) fn bind<T: ToSql>(&mut self, v: T) -> Result<()> {
        self.st.raw_bind_parameter(self.next, v)?;
        self.next += 1;
        Ok(())
    }
}

/// `INSERT INTO table(columns) VALUES (?,..),..` with `rows` rows.
fn sql(table: &str, columns: &[&str], rows: usize) -> String {
    let one = format!("({})", vec!["?"; columns.len()].join(","));
    let mut s = format!("INSERT INTO {table}({}) VALUES ", columns.join(", "));
    s.reserve(rows * (one.len() + 1));
    for i in 0..rows {
        if i > 0 {
            s.push(',');
        }
        s.push_str(&one);
    }
    s
}

/// The row ids of a table [`insert`] fills.
#[derive(Clone, Copy, PartialEq, Eq)]
pub(crate) enum Ids {
    /// The columns include the key, if any; `bind` binds them all.
    Bound,
    /// The table's `INTEGER PRIMARY KEY` of this name (not among the columns, nor bound
    /// by `bind`) of row `i` is `i`. Row 0 is inserted with its id; the others leave it
    /// to SQLite, which gives a new row the largest id + 1 (that `OP_NewRowid` path
    /// appends to the b-tree, where an explicit id first costs a descent from the root to
    /// check that it is free).
    Dense(&'static str),
}

/// Inserts `n` rows into the empty `table`, up to `BATCH` per statement, in batches that
/// end at multiples of `BATCH`: `bind(row, i)` binds the `columns` of row `i` in order;
/// `done(k)` is called after each statement with the number of rows inserted so far.
pub(crate) fn insert(
    tx: &Transaction,
    table: &str,
    columns: &[&str],
    ids: Ids,
    n: usize,
    mut bind: impl FnMut(&mut Row, usize) -> Result<()>,
    mut done: impl FnMut(u64),
) -> Result<()> {
    let mut start = 0;
    if let (Ids::Dense(key), true) = (ids, n > 0) {
        let with_id: Vec<&str> = std::iter::once(key)
            .chain(columns.iter().copied())
            .collect();
        let mut st = tx.prepare(&sql(table, &with_id, 1))?;
        st.raw_bind_parameter(1, 0i64)?;
        let mut row = Row {
            st: &mut st,
            next: 2,
        };
        bind(&mut row, 0)?;
        debug_assert_eq!(row.next, with_id.len() + 1, "every column bound");
        st.raw_execute()?;
        start = 1;
        done(1);
    }
    let mut full: Option<Statement> = None;
    while start < n {
        let end = n.min((start / BATCH + 1) * BATCH);
        let rows = end - start;
        let mut part;
        let st = if rows == BATCH {
            if full.is_none() {
                full = Some(tx.prepare(&sql(table, columns, BATCH))?);
            }
            full.as_mut().expect("prepared")
        } else {
            part = tx.prepare(&sql(table, columns, rows))?;
            &mut part
        };
        let mut row = Row { st, next: 1 };
        for i in start..end {
            bind(&mut row, i)?;
        }
        debug_assert_eq!(row.next, rows * columns.len() + 1, "every column bound");
        row.st.raw_execute()?;
        start = end;
        done(end as u64);
    }
    if let Ids::Dense(key) = ids {
        debug_assert_eq!(
            tx.query_row(
                &format!("SELECT count(*), max({key}) FROM {table}"),
                [],
                |r| { Ok((r.get::<_, i64>(0)?, r.get::<_, Option<i64>>(1)?)) }
            )?,
            (n as i64, n.checked_sub(1).map(|m| m as i64)),
            "{table}: ids 0..{n}"
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use rusqlite::Connection;

    #[test]
    fn sql_lists_the_rows() {
        assert_eq!(
            sql("t", &["a", "b"], 3),
            "INSERT INTO t(a, b) VALUES (?,?),(?,?),(?,?)"
        );
    }

    #[test]
    fn rows_and_batches() {
        for n in [0, 1, 2, BATCH - 1, BATCH, BATCH + 1, 3 * BATCH + 7] {
            for ids in [Ids::Bound, Ids::Dense("id")] {
                let mut c = Connection::open_in_memory().unwrap();
                let tx = c.transaction().unwrap();
                tx.execute_batch("CREATE TABLE t(id INTEGER PRIMARY KEY, a INTEGER, b TEXT)")
                    .unwrap();
                let cols: &[&str] = match ids {
                    Ids::Bound => &["id", "a", "b"],
                    Ids::Dense(_) => &["a", "b"],
                };
                let mut ends = Vec::new();
                insert(
                    &tx,
                    "t",
                    cols,
                    ids,
                    n,
                    |r, i| {
                        if ids == Ids::Bound {
                            r.bind(i as i64)?;
                        }
                        r.bind(3 * i as i64)?;
                        r.bind(format!("r{i}"))
                    },
                    |d| ends.push(d),
                )
                .unwrap();
                let rows: Vec<(i64, i64, String)> = tx
                    .prepare("SELECT id, a, b FROM t ORDER BY id")
                    .unwrap()
                    .query_map([], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)))
                    .unwrap()
                    .collect::<rusqlite::Result<_>>()
                    .unwrap();
                let want: Vec<(i64, i64, String)> = (0..n)
                    .map(|i| (i as i64, 3 * i as i64, format!("r{i}")))
                    .collect();
                assert_eq!(rows, want, "{n} rows");
                // Every batch but the last ends at a multiple of BATCH.
                assert_eq!(ends.last().copied(), (n > 0).then_some(n as u64), "{n}");
                assert!(ends.windows(2).all(|w| w[0] < w[1]), "{ends:?}");
                for &e in ends.iter().rev().skip(1) {
                    assert!((e as usize).is_multiple_of(BATCH) || (e == 1 && ids != Ids::Bound));
                }
            }
        }
    }
}
