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
//! Readers rehash inline bytes exactly as they rehash files; `flow verify` checks both.

use rusqlite::{OptionalExtension, TransactionBehavior, params};

use super::{Index, ResultRow, insert_result};
use crate::ContentHash;
use crate::error::{Error, Result};

/// Artifacts up to this size are kept in the index by [`crate::Cache::record`]. A run's
/// scan rehashes inline artifacts (they have no file, hence no stamp), so the bound keeps
/// that small: evaluations, bounds and true values (a few kilobytes) are inline; tabular
/// trainings of the paper's grid (20 to 360 KB) mostly stay files.
pub const INLINE_MAX: usize = 16 * 1024;

impl Index {
    /// Records a finished task together with its artifact's bytes, in one transaction
    /// (see [`Index::record`] for the rest).
    pub fn record_inline(&self, row: &ResultRow, bytes: &[u8]) -> Result<()> {
        self.with(|c| {
            let tx = c.transaction_with_behavior(TransactionBehavior::Immediate)?;
            tx.prepare_cached("INSERT OR IGNORE INTO blobs (hash, bytes) VALUES (?1, ?2)")?
                .execute(params![row.artifact.to_hex(), bytes])?;
            insert_result(&tx, row, true)?;
            tx.commit()
        })?;
        self.committed()
    }

    /// The bytes of an inline artifact, unchecked; `None` if it is not inline. An index
    /// made before inline artifacts existed, opened read-only, has none.
    pub fn blob(&self, hash: &ContentHash) -> Result<Option<Vec<u8>>> {
        let found = self.with(|c| {
            c.prepare_cached("SELECT bytes FROM blobs WHERE hash = ?1")?
                .query_row([hash.to_hex()], |r| r.get::<_, Vec<u8>>(0))
                .optional()
        });
        match found {
            Err(Error::Sql { error, .. }) if error.to_string().contains("no such table") => {
                Ok(None)
            }
            other => other,
        }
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

    /// How many inline artifacts the index holds (0 for an index made before them).
    pub fn blob_count(&self) -> Result<usize> {
        match self.with(|c| c.query_row("SELECT COUNT(*) FROM blobs", [], |r| r.get::<_, i64>(0))) {
            Err(Error::Sql { error, .. }) if error.to_string().contains("no such table") => Ok(0),
            other => other.map(|n| n as usize),
        }
    }

    /// Every inline artifact in the table's own order, handed to `f` `batch` at a time.
    /// When a run's plan holds most of them, this is several times faster than looking
    /// each up by hash (a 180 MB table: 0.15 s against 0.56 s, in Python's `sqlite3`),
    /// since it walks the table once instead of descending two B-trees per artifact.
    /// A row whose hash does not parse is skipped (its artifact then counts as missing).
    pub fn scan_blobs(
        &self,
        batch: usize,
        mut f: impl FnMut(Vec<(ContentHash, Vec<u8>)>),
    ) -> Result<()> {
        let scanned = self.with(|c| {
            let mut st = c.prepare("SELECT hash, bytes FROM blobs")?;
            let mut rows = st.query([])?;
            let mut next = Vec::with_capacity(batch);
            while let Some(row) = rows.next()? {
                let hash: String = row.get(0)?;
                if let Ok(hash) = hash.parse::<ContentHash>() {
                    next.push((hash, row.get::<_, Vec<u8>>(1)?));
                }
                if next.len() == batch {
                    f(std::mem::replace(&mut next, Vec::with_capacity(batch)));
                }
            }
            if !next.is_empty() {
                f(next);
            }
            Ok(())
        });
        match scanned {
            Err(Error::Sql { error, .. }) if error.to_string().contains("no such table") => Ok(()),
            other => other,
        }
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
        let rows: Vec<(String, i64)> = match self.with(|c| {
            let mut st = c.prepare("SELECT hash, length(bytes) FROM blobs ORDER BY hash")?;
            st.query_map([], |r| Ok((r.get(0)?, r.get(1)?)))?.collect()
        }) {
            Err(Error::Sql { error, .. }) if error.to_string().contains("no such table") => {
                Vec::new()
            }
            other => other?,
        };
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
