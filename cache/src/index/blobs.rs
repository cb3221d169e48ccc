//! Small artifacts kept in the index itself, committed in the same transaction as the
//! result that names them.
//!
//! Most tasks of a grid write a few kilobytes (an evaluation, a bound, a true value), and
//! a file per artifact cost more than the task: a new inode, two fsyncs (file and shard
//! directory) and a rename, per task. In the index the bytes and their result row are one
//! commit: a killed process loses neither, power loss loses both or neither (the WAL keeps
//! a prefix of commits), and no row can name bytes that are not there. Larger artifacts
//! (datasets, subsets, most trainings) stay files, read without holding the index.
//!
//! Readers rehash inline bytes exactly as they rehash files, except that a run's check
//! trusts those it has hashed right before and nothing has written since
//! (`blobs_checked`, see `schema.rs`), as it trusts a file whose stamp is unchanged;
//! `flow verify` rehashes both.

use rusqlite::OptionalExtension;

use super::{Index, walk_pays};
use crate::ContentHash;
use crate::error::{Error, Result};

/// Artifacts up to this size are kept in the index by [`crate::Cache::record`]. A run's
/// scan rehashes inline artifacts (they have no file, hence no stamp), so the bound keeps
/// that small: evaluations, bounds and true values (a few kilobytes) are inline; tabular
/// trainings of the paper's grid (20 to 360 KB) mostly stay files.
pub const INLINE_MAX: usize = 16 * 1024;

impl Index {
    /// The bytes of an inline artifact, unchecked; `None` if it is not inline. An index
    /// made before inline artifacts existed, opened read-only, has none.
    pub fn blob(&self, hash: &ContentHash) -> Result<Option<Vec<u8>>> {
        let found = self.with(|c| {
            c.prepare_cached("SELECT bytes FROM blobs WHERE hash = ?1")?
                .query_row([hash.to_hex()], |r| r.get::<_, Vec<u8>>(0))
                .optional()
        });
        no_table_as(found, || None)
    }

    /// [`Index::blob`] of many, in one transaction with one prepared statement: a run's
    /// scan of its plan reads tens of thousands, and one implicit transaction each was
    /// most of a no-op rerun.
    pub fn blobs_of(&self, hashes: &[ContentHash]) -> Result<Vec<Option<Vec<u8>>>> {
        if hashes.is_empty() {
            return Ok(Vec::new());
        }
        self.with(|c| {
            let tx = c.transaction()?;
            let found = {
                let mut st = tx.prepare_cached("SELECT bytes FROM blobs WHERE hash = ?1")?;
                hashes
                    .iter()
                    .map(|h| {
                        st.query_row([h.to_hex().as_str()], |r| r.get::<_, Vec<u8>>(0))
                            .optional()
                    })
                    .collect::<rusqlite::Result<Vec<_>>>()?
            };
            tx.commit()?;
            Ok(found)
        })
    }

    /// Whether reading `asked` inline artifacts pays as one walk of the table
    /// ([`Index::scan_blobs`]): when they are most of it (see `walk_pays`). An index made
    /// before inline artifacts has none to walk.
    pub fn blobs_walk_pays(&self, asked: usize) -> Result<bool> {
        no_table_as(self.with(|c| walk_pays(c, "blobs", asked)), || false)
    }

    /// Every inline artifact in the table's own order, handed to `f` as SQLite's own
    /// buffer (no copy, no allocation per row). When a run's plan holds most of them, this
    /// is several times faster than looking each up by hash (a 180 MB table: 0.15 s
    /// against 0.56 s, in Python's `sqlite3`), since it walks the table once instead of
    /// descending two B-trees per artifact. A row whose hash does not parse is skipped
    /// (its artifact then counts as missing).
    pub fn scan_blobs(&self, mut f: impl FnMut(ContentHash, &[u8])) -> Result<()> {
        let scanned = self.with(|c| {
            let mut st = c.prepare("SELECT hash, bytes FROM blobs")?;
            let mut rows = st.query([])?;
            while let Some(row) = rows.next()? {
                let hash = row.get_ref(0)?.as_str().ok().and_then(|h| h.parse().ok());
                if let Some(hash) = hash {
                    f(hash, row.get_ref(1)?.as_blob()?);
                }
            }
            Ok(())
        });
        no_table_as(scanned, || ())
    }

    /// The inline artifacts whose bytes hashed right and have not been written since
    /// (`blobs_checked`, kept true by the schema's triggers): one walk of a table of hashes,
    /// so a run checks them without reading their bytes. An index made before the table,
    /// opened read-only, has none.
    pub fn checked_blobs(&self) -> Result<crate::KeySet<ContentHash>> {
        if let Some(s) = self.snapshot()? {
            return Ok(s.checked().clone());
        }
        // A row that does not parse is not a check: its artifact is rehashed.
        let found = self.with(|c| super::key_set(c, "SELECT hash FROM blobs_checked", 0));
        no_table_as(found, crate::KeySet::default)
    }

    /// Whether one inline artifact is in `blobs_checked` ([`Index::checked_blobs`]).
    pub fn blob_checked(&self, hash: &ContentHash) -> Result<bool> {
        let found = self.with(|c| {
            c.prepare_cached("SELECT 1 FROM blobs_checked WHERE hash = ?1")?
                .query_row([hash.to_hex()], |_| Ok(()))
                .optional()
        });
        no_table_as(found.map(|f| f.is_some()), || false)
    }

    /// Notes that the inline artifacts `hashes` were just read and hashed right, in one
    /// transaction; a hash whose row is gone is not noted. Another connection that
    /// rewrites a row between the hashing and this note goes unseen until `flow verify`
    /// (flow itself never rewrites a row; it deletes and inserts). Nothing is written to a
    /// read-only index.
    pub fn mark_blobs_checked(&self, hashes: &[ContentHash]) -> Result<()> {
        if self.read_only || hashes.is_empty() {
            return Ok(());
        }
        self.with(|c| {
            let tx = c.transaction()?;
            {
                let mut st = tx.prepare_cached(
                    "INSERT OR IGNORE INTO blobs_checked (hash) \
                     SELECT hash FROM blobs WHERE hash = ?1",
                )?;
                for h in hashes {
                    st.execute([h.to_hex()])?;
                }
            }
            tx.commit()
        })
    }

    /// Deletes an inline artifact (found corrupt). Nothing is written to a read-only index.
    pub fn remove_blob(&self, hash: &ContentHash) -> Result<()> {
        if self.read_only {
            return Ok(());
        }
        self.with(|c| {
            c.prepare_cached("DELETE FROM blobs WHERE hash = ?1")?
                .execute([hash.to_hex()])
                .map(drop)
        })
    }

    /// Every inline artifact and its size in bytes.
    pub fn blobs(&self) -> Result<Vec<(ContentHash, u64)>> {
        let rows: Vec<(String, i64)> = no_table_as(
            self.with(|c| {
                let mut st = c.prepare("SELECT hash, length(bytes) FROM blobs ORDER BY hash")?;
                st.query_map([], |r| Ok((r.get(0)?, r.get(1)?)))?.collect()
            }),
            Vec::new,
        )?;
        rows.into_iter()
            .map(|(h, n)| {
                let hash = h.parse().map_err(|_| Error::Metadata {
                    key: h.clone(),
                    msg: "bad blob hash".into(),
                })?;
                Ok((hash, n as u64))
            })
            .collect()
    }
}

/// `result`, or `empty()` if it failed because the `blobs` table does not exist: an index
/// made before inline artifacts, opened read-only (so not upgraded), holds none.
fn no_table_as<T>(result: Result<T>, empty: impl FnOnce() -> T) -> Result<T> {
    match result {
        Err(Error::Sql { error, .. }) if error.to_string().contains("no such table") => Ok(empty()),
        other => other,
    }
}
