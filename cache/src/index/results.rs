//! Finished tasks' rows: artifact, size, timings, host, and the stamp of the artifact's
//! file when it last hashed right.

use rusqlite::{OptionalExtension, TransactionBehavior, params};
use std::sync::atomic::Ordering;

use super::{Index, parse_key, walk_pays};
use crate::error::{Error, Result};
use crate::owner::now;
use crate::{ContentHash, FileStamp, TaskKey};

/// A finished task's record.
#[derive(Debug, Clone, PartialEq)]
pub struct ResultRow {
    /// The task's key.
    pub key: TaskKey,
    /// Stage kind.
    pub stage: String,
    /// Readable label.
    pub label: String,
    /// Hash of the artifact bytes.
    pub artifact: ContentHash,
    /// Artifact size in bytes.
    pub size: u64,
    /// Start, Unix seconds.
    pub started: f64,
    /// End, Unix seconds.
    pub finished: f64,
    /// Host that computed it.
    pub host: String,
    /// Process that computed it.
    pub pid: u32,
}

/// A result's artifact as [`Index::artifacts_of`] finds it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Recorded {
    /// Hash of the artifact bytes.
    pub artifact: ContentHash,
    /// The stamp of its file when it last hashed right, if remembered.
    pub stamp: Option<FileStamp>,
    /// Whether the bytes are in the index (`blobs`), not in a file of the store.
    pub inline: bool,
}

/// The result row, its execution log entry and the end of its claim, inside `tx`.
/// `inline` says the artifact's bytes are in the `blobs` table rather than a file.
pub(super) fn insert_result(
    tx: &rusqlite::Transaction<'_>,
    row: &ResultRow,
    inline: bool,
) -> rusqlite::Result<()> {
    let key = row.key.to_hex();
    tx.prepare_cached(
        "INSERT OR REPLACE INTO results (key, stage, label, artifact, size, started, finished, host, pid, recorded, inline)
         VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11)",
    )?
    .execute(params![
        key,
        row.stage,
        row.label,
        row.artifact.to_hex(),
        row.size as i64,
        row.started,
        row.finished,
        row.host,
        row.pid,
        now(),
        inline.then_some(1i64)
    ])?;
    tx.prepare_cached(
        "INSERT INTO executions (key, stage, host, pid, started, finished) VALUES (?1, ?2, ?3, ?4, ?5, ?6)",
    )?
    .execute(params![key, row.stage, row.host, row.pid, row.started, row.finished])?;
    // Only our own claim: a process that took over a claim it judged stale keeps it.
    tx.prepare_cached("DELETE FROM claims WHERE key = ?1 AND host = ?2 AND pid = ?3")?
        .execute(params![key, row.host, row.pid])?;
    Ok(())
}

/// A [`FileStamp`] as stored: five little-endian 64-bit words.
fn stamp_bytes(s: &FileStamp) -> Vec<u8> {
    [s.dev, s.ino, s.size, s.mtime_ns as u64, s.ctime_ns as u64]
        .iter()
        .flat_map(|w| w.to_le_bytes())
        .collect()
}

/// The stamp stored as [`stamp_bytes`] wrote it.
fn stamp_from(b: &[u8]) -> Option<FileStamp> {
    if b.len() != 40 {
        return None;
    }
    let w = |i: usize| u64::from_le_bytes(b[i * 8..i * 8 + 8].try_into().unwrap_or_default());
    Some(FileStamp {
        dev: w(0),
        ino: w(1),
        size: w(2),
        mtime_ns: w(3) as i64,
        ctime_ns: w(4) as i64,
    })
}

/// A result's artifact as its row holds it: the hash (`None` if it does not parse, an
/// error for whoever asks), the stamp, whether inline. Parsed in place from SQLite's
/// buffers: two allocations per key were a third of a rerun's lookup.
pub(super) type RawRecord = (Option<ContentHash>, Option<FileStamp>, bool);

/// The [`RawRecord`] in columns `at..at + 3` (artifact, stamp, inline) of `r`.
fn parse_record(r: &rusqlite::Row<'_>, at: usize) -> rusqlite::Result<RawRecord> {
    let artifact = r.get_ref(at)?.as_str().ok().and_then(|a| a.parse().ok());
    let stamp = r.get_ref(at + 1)?.as_blob_or_null()?.and_then(stamp_from);
    let inline = r.get::<_, Option<i64>>(at + 2)?.is_some_and(|i| i != 0);
    Ok((artifact, stamp, inline))
}

/// Calls `f` with every result row whose key parses, in one walk of the table.
pub(super) fn walk_results(
    c: &rusqlite::Connection,
    mut f: impl FnMut(TaskKey, RawRecord),
) -> rusqlite::Result<()> {
    let mut st = c.prepare("SELECT key, artifact, stamp, inline FROM results")?;
    let mut rows = st.query([])?;
    while let Some(r) = rows.next()? {
        if let Some(k) = r.get_ref(0)?.as_str().ok().and_then(|k| k.parse().ok()) {
            f(k, parse_record(r, 1)?);
        }
    }
    Ok(())
}

impl Index {
    /// The recorded result of a task.
    pub fn result(&self, key: &TaskKey) -> Result<Option<ResultRow>> {
        let rows = self.results_where("WHERE key = ?1", &[&key.to_hex()])?;
        Ok(rows.into_iter().next())
    }

    /// The recorded artifact of each of `keys` that has a result, with the stamp its file
    /// had when it last hashed right, if remembered: what a run's scan of its plan needs,
    /// in one transaction with one prepared statement.
    pub fn artifacts_of(&self, keys: &[TaskKey]) -> Result<Vec<Option<Recorded>>> {
        let raw: Vec<Option<RawRecord>> = match self.snapshot()? {
            // Read while the pipeline expanded, and nothing written since.
            Some(s) => keys.iter().map(|k| s.result(k)).collect(),
            None => self.with(|c| {
                let tx = c.transaction()?;
                let found = if walk_pays(&tx, "results", keys.len())? {
                    // Most results are asked for (a rerun of a plan): one walk of the table.
                    let at: crate::KeyMap<TaskKey, usize> =
                        keys.iter().enumerate().map(|(i, k)| (*k, i)).collect();
                    let mut found = vec![None; keys.len()];
                    walk_results(&tx, |k, raw| {
                        if let Some(&i) = at.get(&k) {
                            found[i] = Some(raw);
                        }
                    })?;
                    found
                } else {
                    let mut st = tx.prepare_cached(
                        "SELECT artifact, stamp, inline FROM results WHERE key = ?1",
                    )?;
                    keys.iter()
                        .map(|k| {
                            let hex = blake3::Hash::from_bytes(k.0).to_hex();
                            st.query_row([hex.as_str()], |r| parse_record(r, 0))
                                .optional()
                        })
                        .collect::<rusqlite::Result<Vec<_>>>()?
                };
                tx.commit()?;
                Ok(found)
            })?,
        };
        raw.into_iter()
            .zip(keys)
            .map(|(row, k)| {
                let Some((artifact, stamp, inline)) = row else {
                    return Ok(None);
                };
                let artifact = artifact.ok_or_else(|| Error::Metadata {
                    key: k.to_hex(),
                    msg: "bad artifact hash".into(),
                })?;
                Ok(Some(Recorded {
                    artifact,
                    stamp,
                    inline,
                }))
            })
            .collect()
    }

    /// Remembers that each task's artifact hashed right while its file had this stamp
    /// (see [`crate::stamp`]), on the task's result if it still names that artifact.
    /// Nothing is written to a read-only index.
    pub fn remember_verified(&self, stamps: &[(TaskKey, ContentHash, FileStamp)]) -> Result<()> {
        if self.read_only || stamps.is_empty() {
            return Ok(());
        }
        self.with(|c| {
            let tx = c.transaction_with_behavior(TransactionBehavior::Immediate)?;
            {
                let mut st = tx.prepare_cached(
                    "UPDATE results SET stamp = ?3 WHERE key = ?1 AND artifact = ?2",
                )?;
                for (k, a, s) in stamps {
                    st.execute(params![k.to_hex(), a.to_hex(), stamp_bytes(s)])?;
                }
            }
            tx.commit()
        })
    }

    /// Every recorded result.
    pub fn all_results(&self) -> Result<Vec<ResultRow>> {
        self.results_where("ORDER BY key", &[])
    }

    fn results_where(&self, clause: &str, args: &[&dyn rusqlite::ToSql]) -> Result<Vec<ResultRow>> {
        let raw: Vec<RawResult> = self.with(|c| {
            let mut st = c.prepare_cached(&format!(
                "SELECT key, stage, label, artifact, size, started, finished, host, pid FROM results {clause}"
            ))?;
            st.query_map(args, |r| {
                Ok((r.get(0)?, r.get(1)?, r.get(2)?, r.get(3)?, r.get(4)?, r.get(5)?, r.get(6)?, r.get(7)?, r.get(8)?))
            })?
            .collect()
        })?;
        raw.into_iter()
            .map(|(k, stage, label, a, size, started, finished, host, pid)| {
                Ok(ResultRow {
                    key: parse_key(&k)?,
                    stage,
                    label,
                    artifact: a.parse().map_err(|_| Error::Metadata {
                        key: k.clone(),
                        msg: "bad artifact hash".into(),
                    })?,
                    size: size as u64,
                    started,
                    finished,
                    host,
                    pid: pid as u32,
                })
            })
            .collect()
    }

    /// Every key with a recorded result: for asking of many graphs in turn (the waves of a
    /// plan) with one read of the index.
    pub fn done_keys(&self) -> Result<crate::KeySet<TaskKey>> {
        self.with(|c| {
            let rows = super::rows_at_most(c, "results")?;
            super::key_set(c, "SELECT key FROM results", rows)
        })
    }

    /// Which of `keys` have a recorded result.
    pub fn done_among(&self, keys: &[TaskKey]) -> Result<std::collections::HashSet<TaskKey>> {
        let all = self.done_keys()?;
        Ok(keys.iter().filter(|k| all.contains(k)).copied().collect())
    }

    /// Forgets a result (its artifact was found corrupt or missing), so it is recomputed.
    /// A read-only index only says, once, that it repairs nothing.
    pub fn forget(&self, key: &TaskKey) -> Result<()> {
        if self.read_only {
            if !self.said_read_only.swap(true, Ordering::Relaxed) {
                tracing::warn!(
                    "{} is read-only: damaged entries are reported, not forgotten",
                    self.path.display()
                );
            }
            return Ok(());
        }
        self.with(|c| {
            c.execute("DELETE FROM results WHERE key = ?1", [key.to_hex()])
                .map(drop)
        })
    }
}

/// A results row as SQLite returns it, before parsing keys.
type RawResult = (String, String, String, String, i64, f64, f64, String, i64);

#[cfg(test)]
mod tests {
    use super::*;
    use crate::index::fixtures::row;

    #[test]
    fn artifacts_of_answers_per_key_in_order() {
        let dir = tempfile::tempdir().unwrap();
        let ix = Index::open(&dir.path().join("index.sqlite")).unwrap();
        let (a, b, c) = (TaskKey::of(b"a"), TaskKey::of(b"b"), TaskKey::of(b"c"));
        let own = |k: TaskKey| ResultRow {
            artifact: ContentHash::of(&k.0),
            ..row(k)
        };
        let rec = |k: TaskKey, stamp| Recorded {
            artifact: own(k).artifact,
            stamp,
            inline: false,
        };
        ix.record(&own(a)).unwrap();
        ix.record(&own(c)).unwrap();
        let found = ix.artifacts_of(&[c, b, a]).unwrap();
        assert_eq!(found, vec![Some(rec(c, None)), None, Some(rec(a, None))]);
        assert!(ix.artifacts_of(&[]).unwrap().is_empty());
        let stamp = FileStamp {
            dev: 1,
            ino: u64::MAX,
            size: 3,
            mtime_ns: -4,
            ctime_ns: 5,
        };
        // A stamp for an artifact the result no longer names is not kept.
        ix.remember_verified(&[(a, own(a).artifact, stamp), (c, own(a).artifact, stamp)])
            .unwrap();
        let found = ix.artifacts_of(&[a, c]).unwrap();
        assert_eq!(found, vec![Some(rec(a, Some(stamp))), Some(rec(c, None))]);
        // Recording the result again forgets the stamp: the file is another one.
        ix.record(&own(a)).unwrap();
        assert_eq!(ix.artifacts_of(&[a]).unwrap(), vec![Some(rec(a, None))]);
    }

    /// A plan that asks for most results reads them in one walk of the table, a small
    /// one looks each up: both give what a lookup of each key alone gives.
    #[test]
    fn artifacts_of_many_keys_or_few_agree_with_one_at_a_time() {
        let dir = tempfile::tempdir().unwrap();
        let ix = Index::open(&dir.path().join("index.sqlite")).unwrap();
        let keys: Vec<TaskKey> = (0..100u32).map(|i| TaskKey::of(&i.to_le_bytes())).collect();
        for (i, k) in keys.iter().enumerate() {
            let mut r = row(*k);
            r.artifact = ContentHash::of(&[i as u8]);
            ix.record(&r).unwrap();
        }
        let unknown: Vec<TaskKey> = (0..5u8).map(|i| TaskKey::of(&[b'u', i])).collect();
        let one = |k: &TaskKey| {
            ix.artifacts_of(std::slice::from_ref(k))
                .unwrap()
                .pop()
                .unwrap()
        };
        // Many (the walk): every recorded key and a few unknown ones, interleaved.
        let mut many: Vec<TaskKey> = keys.clone();
        for (i, u) in unknown.iter().enumerate() {
            many.insert(i * 20, *u);
        }
        // Few (lookups): three recorded and one unknown.
        let few = vec![keys[3], unknown[0], keys[50], keys[99]];
        for asked in [many, few] {
            let got = ix.artifacts_of(&asked).unwrap();
            assert_eq!(got.len(), asked.len());
            for (k, g) in asked.iter().zip(&got) {
                assert_eq!(*g, one(k));
                assert_eq!(g.is_some(), !unknown.contains(k));
            }
        }
    }
}
