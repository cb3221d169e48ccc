//! The job journal: which cluster job computes which task, so a coordinator that is
//! killed and restarted re-attaches to its jobs instead of submitting them again.

use rusqlite::{TransactionBehavior, params};

use super::{Index, parse_key};
use crate::TaskKey;
use crate::error::Result;
use crate::owner::now;

/// A task submitted to a cluster queue and not yet recorded or given up.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct JobRow {
    /// The task.
    pub key: TaskKey,
    /// The queue's job id (`1234_5` for an array element).
    pub job: String,
    /// Which attempt at the task this job is (1 for the first).
    pub attempt: u32,
}

impl Index {
    /// Journals submitted jobs, replacing any earlier job of the same tasks.
    pub fn journal_jobs(&self, rows: &[JobRow]) -> Result<()> {
        self.with(|c| {
            let tx = c.transaction_with_behavior(TransactionBehavior::Immediate)?;
            {
                let mut st = tx.prepare_cached(
                    "INSERT OR REPLACE INTO jobs (key, job, attempt, submitted) VALUES (?1, ?2, ?3, ?4)",
                )?;
                let t = now();
                for r in rows {
                    st.execute(params![r.key.to_hex(), r.job, r.attempt, t])?;
                }
            }
            tx.commit()
        })
    }

    /// Every journaled job.
    pub fn journaled_jobs(&self) -> Result<Vec<JobRow>> {
        let raw: Vec<(String, String, i64)> = self.with(|c| {
            let mut st = c.prepare("SELECT key, job, attempt FROM jobs ORDER BY key")?;
            st.query_map([], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)))?
                .collect()
        })?;
        raw.into_iter()
            .map(|(k, job, attempt)| {
                Ok(JobRow {
                    key: parse_key(&k)?,
                    job,
                    attempt: attempt.max(0) as u32,
                })
            })
            .collect()
    }

    /// Drops the journal entries of these tasks (recorded, failed for good, or cancelled).
    pub fn unjournal_jobs(&self, keys: &[TaskKey]) -> Result<()> {
        self.with(|c| {
            let tx = c.transaction_with_behavior(TransactionBehavior::Immediate)?;
            {
                let mut st = tx.prepare_cached("DELETE FROM jobs WHERE key = ?1")?;
                for k in keys {
                    st.execute([k.to_hex()])?;
                }
            }
            tx.commit()
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jobs_are_journaled_replaced_and_dropped() {
        let dir = tempfile::tempdir().unwrap();
        let index = Index::open(&dir.path().join("i.sqlite")).unwrap();
        let (a, b) = (TaskKey::of(b"a"), TaskKey::of(b"b"));
        let row = |key, job: &str, attempt| JobRow {
            key,
            job: job.into(),
            attempt,
        };
        index
            .journal_jobs(&[row(a, "7_0", 1), row(b, "7_1", 1)])
            .unwrap();
        index.journal_jobs(&[row(a, "9_0", 2)]).unwrap();
        let mut got = index.journaled_jobs().unwrap();
        got.sort_by_key(|r| r.job.clone());
        assert_eq!(got, vec![row(b, "7_1", 1), row(a, "9_0", 2)]);
        index.unjournal_jobs(&[a, b]).unwrap();
        assert!(index.journaled_jobs().unwrap().is_empty());
    }
}
