//! Recording finished tasks: one ([`Index::record`]), or several recorded and several
//! tasks claimed in one transaction.
//!
//! On pipelines of cheap tasks the index's two write transactions per task (claim, then
//! record) were most of the engine's time, and all of it behind the index's one
//! connection: each commit appends every page it touched to the WAL. A worker that
//! runs a run of cheap tasks therefore claims them together, and records what it
//! finished together with its next claims ([`Index::record_and_claim`]). The rules of
//! single records hold for each row: its artifact is durably in the store, or its bytes
//! are in the same transaction, before the row exists.

use rusqlite::{TransactionBehavior, params};

use super::results::insert_result;
use super::{Claim, Index, ResultRow};
use crate::error::Result;
use crate::{Owner, TaskKey};

/// A finished task whose result row is not written yet: a file artifact already synced
/// and renamed into the store, or small bytes that go into the index with the row. Made
/// by [`crate::Cache::stage`]; written by [`Index::record_and_claim`].
#[derive(Debug, Clone)]
pub struct Staged {
    /// The result row.
    pub row: ResultRow,
    /// The artifact's bytes, when they are kept in the index.
    pub(crate) inline: Option<Vec<u8>>,
}

impl Index {
    /// Records a finished task and drops its claim, in one transaction. Its statements are
    /// prepared once per connection, like every statement run once per task. Call only after the
    /// artifact is durably in the store. The row is visible to every process at once and
    /// survives a killed process; it survives power loss after the next [`Index::sync`],
    /// which runs here when the oldest unsynced record is [`SYNC_EVERY`](super::open::SYNC_EVERY) old.
    pub fn record(&self, row: &ResultRow) -> Result<()> {
        self.record_staged(&[Staged {
            row: row.clone(),
            inline: None,
        }])
    }

    /// Records `staged` and drops their claims, in one `IMMEDIATE` transaction.
    pub fn record_staged(&self, staged: &[Staged]) -> Result<()> {
        self.write_staged(staged, |_| Ok(()))
    }

    /// Records `staged` (dropping their claims) and then tries to claim each of `keys`
    /// for `owner`, all in one `IMMEDIATE` transaction; the claims' outcomes in order, as
    /// [`Index::claim`] gives them one at a time.
    pub fn record_and_claim(
        &self,
        staged: &[Staged],
        keys: &[TaskKey],
        owner: &Owner,
    ) -> Result<Vec<Claim>> {
        if staged.is_empty() && keys.is_empty() {
            return Ok(Vec::new());
        }
        self.write_staged(staged, |tx| {
            keys.iter().map(|k| self.claim_in(tx, k, owner)).collect()
        })
    }

    /// Inserts `staged`, then runs `then`, in one transaction; notes the commit.
    fn write_staged<T>(
        &self,
        staged: &[Staged],
        then: impl FnOnce(&rusqlite::Transaction<'_>) -> rusqlite::Result<T>,
    ) -> Result<T> {
        let out = self.with(|c| {
            let tx = c.transaction_with_behavior(TransactionBehavior::Immediate)?;
            for s in staged {
                if let Some(bytes) = &s.inline {
                    let hex = s.row.artifact.to_hex();
                    let inserted = tx
                        .prepare_cached(
                            "INSERT OR IGNORE INTO blobs (hash, bytes) VALUES (?1, ?2)",
                        )?
                        .execute(params![hex, bytes])?;
                    // Bytes this process just hashed are checked; a row that was already
                    // there (perhaps damaged) is not, and is rehashed by the next check.
                    if inserted == 1 {
                        tx.prepare_cached(
                            "INSERT OR IGNORE INTO blobs_checked (hash) VALUES (?1)",
                        )?
                        .execute([hex])?;
                    }
                }
                insert_result(&tx, &s.row, s.inline.is_some())?;
            }
            let out = then(&tx)?;
            tx.commit()?;
            Ok(out)
        })?;
        if !staged.is_empty() {
            self.committed()?;
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Cache, ContentHash};

    fn row(key: TaskKey, artifact: ContentHash, owner: &Owner) -> ResultRow {
        ResultRow {
            key,
            stage: "s".into(),
            label: "l".into(),
            artifact,
            size: 3,
            started: 0.0,
            finished: 1.0,
            host: owner.host.clone(),
            pid: owner.pid,
        }
    }

    /// One transaction records what was staged, drops those claims, and claims the next
    /// keys with the same verdicts as single claims: acquired, done, or held by another
    /// live process.
    #[test]
    fn records_and_claims_together() {
        let dir = tempfile::tempdir().unwrap();
        let cache = Cache::open(dir.path()).unwrap();
        let ix = cache.index();
        let me = Owner::current();
        let other = Owner {
            host: "node-b".into(),
            pid: 7,
            start: 7,
        };
        let k = |i: u8| TaskKey([i; 32]);
        // k(1), k(2) claimed one at a time and computed; k(3) is held by another host
        // (alive: its heartbeat is fresh); k(4) is done.
        for i in [1, 2] {
            assert_eq!(ix.claim(&k(i), &me).unwrap(), Claim::Acquired);
        }
        assert_eq!(ix.claim(&k(3), &other).unwrap(), Claim::Acquired);
        let done = cache.stage(b"four", |h| row(k(4), h, &me)).unwrap();
        ix.record_and_claim(&[done], &[], &me).unwrap();
        let small = cache.stage(b"one", |h| row(k(1), h, &me)).unwrap();
        let large_bytes = vec![7u8; crate::INLINE_MAX + 1];
        let large = cache.stage(&large_bytes, |h| row(k(2), h, &me)).unwrap();
        assert!(small.inline.is_some() && large.inline.is_none());
        let claims = ix
            .record_and_claim(&[small, large], &[k(3), k(4), k(5)], &me)
            .unwrap();
        assert_eq!(claims[0], Claim::HeldBy(other));
        assert_eq!(claims[1], Claim::Done);
        assert_eq!(claims[2], Claim::Acquired);
        // Both records are readable and hash right; their claims are gone.
        for (i, bytes) in [(1, b"one".to_vec()), (2, large_bytes)] {
            let rec = ix.artifacts_of(&[k(i)]).unwrap()[0].unwrap();
            assert_eq!(cache.read(&rec).unwrap(), bytes);
            assert_eq!(ix.claim(&k(i), &me).unwrap(), Claim::Done);
        }
    }
}
