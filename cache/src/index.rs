use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Duration;

use rusqlite::{Connection, OptionalExtension, TransactionBehavior, params};

use crate::error::{Error, Result};
use crate::owner::now;
use crate::{ContentHash, Owner, TaskKey};

/// Seconds without a heartbeat after which a claim held on another host is taken over.
/// Claims on this host are judged by whether their process still runs.
pub const STALE_AFTER_SECS: f64 = 120.0;

/// A task as the planner registered it: enough to run it anywhere, given the cache.
#[derive(Debug, Clone, PartialEq)]
pub struct TaskRow {
    /// The task's key.
    pub key: TaskKey,
    /// Stage kind.
    pub stage: String,
    /// Readable label.
    pub label: String,
    /// The AH pair the task belongs to, if one.
    pub ah: Option<String>,
    /// The canonical fingerprint as JSON (stage, version, params, inputs).
    pub fingerprint: String,
}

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

/// The outcome of trying to claim a task.
#[derive(Debug, Clone, PartialEq)]
pub enum Claim {
    /// The caller now owns the task and must compute it, then [`Index::record`] or
    /// [`Index::release`].
    Acquired,
    /// Someone already finished it.
    Done,
    /// A live process is computing it.
    HeldBy(Owner),
}

/// The SQLite index (`index.sqlite`), shared safely by several processes: WAL journal,
/// a busy timeout, and claims taken in `IMMEDIATE` transactions.
#[derive(Debug)]
pub struct Index {
    path: PathBuf,
    conn: Mutex<Connection>,
}

const SCHEMA: &str = "
CREATE TABLE IF NOT EXISTS tasks (
    key TEXT PRIMARY KEY, stage TEXT NOT NULL, label TEXT NOT NULL, ah TEXT, fingerprint TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS results (
    key TEXT PRIMARY KEY, stage TEXT NOT NULL, label TEXT NOT NULL, artifact TEXT NOT NULL,
    size INTEGER NOT NULL, started REAL NOT NULL, finished REAL NOT NULL, host TEXT NOT NULL, pid INTEGER NOT NULL);
CREATE TABLE IF NOT EXISTS claims (
    key TEXT PRIMARY KEY, host TEXT NOT NULL, pid INTEGER NOT NULL, start INTEGER NOT NULL, heartbeat REAL NOT NULL);
CREATE TABLE IF NOT EXISTS executions (
    key TEXT NOT NULL, stage TEXT NOT NULL, host TEXT NOT NULL, pid INTEGER NOT NULL,
    started REAL NOT NULL, finished REAL NOT NULL);
";

impl Index {
    /// Opens (creating) the index at `path`.
    pub fn open(path: &Path) -> Result<Index> {
        // Switching a fresh database to WAL can fail with SQLITE_BUSY without consulting the
        // busy handler when another process opens it at the same moment: retry a while.
        let mut attempt = 0;
        loop {
            match Self::try_open(path) {
                Err(rusqlite::Error::SqliteFailure(e, _))
                    if matches!(
                        e.code,
                        rusqlite::ErrorCode::DatabaseBusy | rusqlite::ErrorCode::DatabaseLocked
                    ) && attempt < 200 =>
                {
                    attempt += 1;
                    std::thread::sleep(Duration::from_millis(50));
                }
                Err(source) => {
                    return Err(Error::Sql {
                        path: path.to_path_buf(),
                        source,
                    });
                }
                Ok(conn) => {
                    return Ok(Index {
                        path: path.to_path_buf(),
                        conn: Mutex::new(conn),
                    });
                }
            }
        }
    }

    fn try_open(path: &Path) -> rusqlite::Result<Connection> {
        let conn = Connection::open(path)?;
        conn.busy_timeout(Duration::from_secs(60))?;
        conn.pragma_update(None, "journal_mode", "WAL")?;
        conn.pragma_update(None, "synchronous", "FULL")?;
        conn.execute_batch(SCHEMA)?;
        Ok(conn)
    }

    fn with<T>(&self, f: impl FnOnce(&mut Connection) -> rusqlite::Result<T>) -> Result<T> {
        let mut conn = self.conn.lock().unwrap_or_else(|p| p.into_inner());
        f(&mut conn).map_err(|source| Error::Sql {
            path: self.path.clone(),
            source,
        })
    }

    /// Records task fingerprints (idempotent).
    pub fn register(&self, rows: &[TaskRow]) -> Result<()> {
        self.with(|c| {
            let tx = c.transaction_with_behavior(TransactionBehavior::Immediate)?;
            {
                let mut st = tx.prepare_cached(
                    "INSERT OR IGNORE INTO tasks (key, stage, label, ah, fingerprint) VALUES (?1, ?2, ?3, ?4, ?5)",
                )?;
                for r in rows {
                    st.execute(params![r.key.to_hex(), r.stage, r.label, r.ah, r.fingerprint])?;
                }
            }
            tx.commit()
        })
    }

    /// A registered task.
    pub fn task(&self, key: &TaskKey) -> Result<Option<TaskRow>> {
        let row = self.with(|c| {
            c.query_row(
                "SELECT key, stage, label, ah, fingerprint FROM tasks WHERE key = ?1",
                [key.to_hex()],
                |r| {
                    Ok((
                        r.get::<_, String>(0)?,
                        r.get(1)?,
                        r.get(2)?,
                        r.get(3)?,
                        r.get(4)?,
                    ))
                },
            )
            .optional()
        })?;
        row.map(|(k, stage, label, ah, fingerprint)| {
            Ok(TaskRow {
                key: parse_key(&k)?,
                stage,
                label,
                ah,
                fingerprint,
            })
        })
        .transpose()
    }

    /// Every registered task.
    pub fn all_tasks(&self) -> Result<Vec<TaskRow>> {
        let raw: Vec<(String, String, String, Option<String>, String)> = self.with(|c| {
            let mut st =
                c.prepare("SELECT key, stage, label, ah, fingerprint FROM tasks ORDER BY key")?;
            st.query_map([], |r| {
                Ok((r.get(0)?, r.get(1)?, r.get(2)?, r.get(3)?, r.get(4)?))
            })?
            .collect()
        })?;
        raw.into_iter()
            .map(|(k, stage, label, ah, fingerprint)| {
                Ok(TaskRow {
                    key: parse_key(&k)?,
                    stage,
                    label,
                    ah,
                    fingerprint,
                })
            })
            .collect()
    }

    /// Resolves a key prefix (at least 6 hex digits) to the unique registered task key.
    pub fn resolve_prefix(&self, prefix: &str) -> Result<TaskKey> {
        let p = prefix.to_ascii_lowercase();
        if p.len() < 6 || !p.chars().all(|c| c.is_ascii_hexdigit()) {
            return Err(Error::BadKey(prefix.to_string()));
        }
        let keys: Vec<String> = self.with(|c| {
            let mut st = c.prepare("SELECT key FROM tasks WHERE key >= ?1 AND key < ?2 LIMIT 2")?;
            let hi = format!("{p}g");
            st.query_map(params![p, hi], |r| r.get(0))?.collect()
        })?;
        match keys.as_slice() {
            [one] => parse_key(one),
            _ => Err(Error::BadKey(prefix.to_string())),
        }
    }

    /// The recorded result of a task.
    pub fn result(&self, key: &TaskKey) -> Result<Option<ResultRow>> {
        let rows = self.results_where("WHERE key = ?1", &[&key.to_hex()])?;
        Ok(rows.into_iter().next())
    }

    /// Every recorded result.
    pub fn all_results(&self) -> Result<Vec<ResultRow>> {
        self.results_where("ORDER BY key", &[])
    }

    fn results_where(&self, clause: &str, args: &[&dyn rusqlite::ToSql]) -> Result<Vec<ResultRow>> {
        let raw: Vec<RawResult> = self.with(|c| {
            let mut st = c.prepare(&format!(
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

    /// Which of `keys` have a recorded result.
    pub fn done_among(&self, keys: &[TaskKey]) -> Result<std::collections::HashSet<TaskKey>> {
        let all: Vec<String> = self.with(|c| {
            let mut st = c.prepare("SELECT key FROM results")?;
            st.query_map([], |r| r.get(0))?.collect()
        })?;
        let all: std::collections::HashSet<String> = all.into_iter().collect();
        Ok(keys
            .iter()
            .filter(|k| all.contains(&k.to_hex()))
            .copied()
            .collect())
    }

    /// Tries to claim `key` for `owner`. A claim whose holder is dead (same host) or silent
    /// for [`STALE_AFTER_SECS`] (other hosts) is taken over.
    pub fn claim(&self, key: &TaskKey, owner: &Owner) -> Result<Claim> {
        let k = key.to_hex();
        self.with(|c| {
            let tx = c.transaction_with_behavior(TransactionBehavior::Immediate)?;
            let done: Option<i64> = tx.query_row("SELECT 1 FROM results WHERE key = ?1", [&k], |r| r.get(0)).optional()?;
            if done.is_some() {
                return Ok(Claim::Done);
            }
            let held: Option<(String, i64, i64, f64)> = tx
                .query_row("SELECT host, pid, start, heartbeat FROM claims WHERE key = ?1", [&k], |r| {
                    Ok((r.get(0)?, r.get(1)?, r.get(2)?, r.get(3)?))
                })
                .optional()?;
            if let Some((host, pid, start, heartbeat)) = held {
                let holder = Owner { host, pid: pid as u32, start: start as u64 };
                // Same host: the process table is the truth (a long task without heartbeats is
                // alive). Other hosts: only the heartbeat can tell.
                let stale = if holder.host == crate::owner::hostname() {
                    holder.is_dead_locally()
                } else {
                    now() - heartbeat > STALE_AFTER_SECS
                };
                if holder != *owner && !stale {
                    return Ok(Claim::HeldBy(holder));
                }
                if holder != *owner {
                    tracing::info!(task = %key.short(), holder = ?holder, "taking over a dead claim");
                }
            }
            tx.execute(
                "INSERT OR REPLACE INTO claims (key, host, pid, start, heartbeat) VALUES (?1, ?2, ?3, ?4, ?5)",
                params![k, owner.host, owner.pid, owner.start as i64, now()],
            )?;
            tx.commit()?;
            Ok(Claim::Acquired)
        })
    }

    /// Gives a claim back without a result (the task failed or the run was interrupted).
    pub fn release(&self, key: &TaskKey, owner: &Owner) -> Result<()> {
        self.with(|c| {
            c.execute(
                "DELETE FROM claims WHERE key = ?1 AND host = ?2 AND pid = ?3",
                params![key.to_hex(), owner.host, owner.pid],
            )
            .map(drop)
        })
    }

    /// Refreshes the heartbeat of every claim `owner` holds.
    pub fn heartbeat(&self, owner: &Owner) -> Result<()> {
        self.with(|c| {
            c.execute(
                "UPDATE claims SET heartbeat = ?1 WHERE host = ?2 AND pid = ?3",
                params![now(), owner.host, owner.pid],
            )
            .map(drop)
        })
    }

    /// Records a finished task and drops its claim, in one transaction. Call only after the
    /// artifact is durably in the store.
    pub fn record(&self, row: &ResultRow) -> Result<()> {
        self.with(|c| {
            let tx = c.transaction_with_behavior(TransactionBehavior::Immediate)?;
            tx.execute(
                "INSERT OR REPLACE INTO results (key, stage, label, artifact, size, started, finished, host, pid)
                 VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9)",
                params![
                    row.key.to_hex(),
                    row.stage,
                    row.label,
                    row.artifact.to_hex(),
                    row.size as i64,
                    row.started,
                    row.finished,
                    row.host,
                    row.pid
                ],
            )?;
            tx.execute(
                "INSERT INTO executions (key, stage, host, pid, started, finished) VALUES (?1, ?2, ?3, ?4, ?5, ?6)",
                params![row.key.to_hex(), row.stage, row.host, row.pid, row.started, row.finished],
            )?;
            // Only our own claim: a process that took over a claim it judged stale keeps it.
            tx.execute(
                "DELETE FROM claims WHERE key = ?1 AND host = ?2 AND pid = ?3",
                params![row.key.to_hex(), row.host, row.pid],
            )?;
            tx.commit()
        })
    }

    /// Forgets a result (its artifact was found corrupt or missing), so it is recomputed.
    pub fn forget(&self, key: &TaskKey) -> Result<()> {
        self.with(|c| {
            c.execute("DELETE FROM results WHERE key = ?1", [key.to_hex()])
                .map(drop)
        })
    }

    /// How many times each key was computed, over the cache's whole life: the evidence
    /// that concurrent runs never compute a task twice.
    pub fn execution_counts(&self) -> Result<Vec<(TaskKey, u64)>> {
        let raw: Vec<(String, i64)> = self.with(|c| {
            let mut st =
                c.prepare("SELECT key, COUNT(*) FROM executions GROUP BY key ORDER BY key")?;
            st.query_map([], |r| Ok((r.get(0)?, r.get(1)?)))?.collect()
        })?;
        raw.into_iter()
            .map(|(k, n)| Ok((parse_key(&k)?, n as u64)))
            .collect()
    }
}

/// A results row as SQLite returns it, before parsing keys.
type RawResult = (String, String, String, String, i64, f64, f64, String, i64);

fn parse_key(s: &str) -> Result<TaskKey> {
    s.parse().map_err(|_| Error::Metadata {
        key: s.to_string(),
        msg: "bad task key".into(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(key: TaskKey) -> ResultRow {
        ResultRow {
            key,
            stage: "s".into(),
            label: "l".into(),
            artifact: ContentHash::of(b"a"),
            size: 1,
            started: 1.0,
            finished: 2.0,
            host: "h".into(),
            pid: 1,
        }
    }

    #[test]
    fn many_openers_of_a_fresh_index_all_succeed() {
        for _ in 0..20 {
            let dir = tempfile::tempdir().unwrap();
            let path = dir.path().join("index.sqlite");
            std::thread::scope(|s| {
                for _ in 0..6 {
                    s.spawn(|| Index::open(&path).unwrap());
                }
            });
        }
    }

    #[test]
    fn silent_claims_expire_only_for_other_hosts() {
        let dir = tempfile::tempdir().unwrap();
        let ix = Index::open(&dir.path().join("index.sqlite")).unwrap();
        let me = Owner::current();
        let neighbour = Owner {
            pid: 1,
            start: 0,
            host: me.host.clone(),
        };
        let remote = Owner {
            pid: 7,
            start: 7,
            host: "node-b".into(),
        };
        let (k1, k2) = (TaskKey::of(b"long"), TaskKey::of(b"remote"));
        assert_eq!(ix.claim(&k1, &me).unwrap(), Claim::Acquired);
        assert_eq!(ix.claim(&k2, &remote).unwrap(), Claim::Acquired);
        ix.with(|c| c.execute("UPDATE claims SET heartbeat = 0", []).map(drop))
            .unwrap();
        // A live process on this host keeps its claim however long it is silent.
        assert!(matches!(
            ix.claim(&k1, &neighbour).unwrap(),
            Claim::HeldBy(_)
        ));
        // A silent claim from another host is taken over.
        assert_eq!(ix.claim(&k2, &me).unwrap(), Claim::Acquired);
        // The first holder's late result does not delete the new holder's claim.
        let mut late = row(k2);
        late.host = remote.host.clone();
        late.pid = remote.pid;
        ix.record(&late).unwrap();
        let held: i64 = ix
            .with(|c| {
                c.query_row(
                    "SELECT COUNT(*) FROM claims WHERE key = ?1",
                    [k2.to_hex()],
                    |r| r.get(0),
                )
            })
            .unwrap();
        assert_eq!(held, 1);
    }

    #[test]
    fn claim_record_and_take_over_dead_claims() {
        let dir = tempfile::tempdir().unwrap();
        let ix = Index::open(&dir.path().join("index.sqlite")).unwrap();
        let k = TaskKey::of(b"k");
        let me = Owner::current();
        assert_eq!(ix.claim(&k, &me).unwrap(), Claim::Acquired);
        assert_eq!(ix.claim(&k, &me).unwrap(), Claim::Acquired);
        let other = Owner {
            pid: me.pid,
            start: me.start,
            host: "other".into(),
        };
        assert!(matches!(ix.claim(&k, &other).unwrap(), Claim::HeldBy(_)));
        ix.record(&row(k)).unwrap();
        assert_eq!(ix.claim(&k, &other).unwrap(), Claim::Done);
        assert_eq!(
            ix.result(&k).unwrap().unwrap().artifact,
            ContentHash::of(b"a")
        );

        let k2 = TaskKey::of(b"k2");
        let ghost = Owner {
            pid: u32::MAX - 1,
            ..me.clone()
        };
        assert_eq!(ix.claim(&k2, &ghost).unwrap(), Claim::Acquired);
        assert_eq!(
            ix.claim(&k2, &me).unwrap(),
            Claim::Acquired,
            "dead holder is taken over"
        );
        ix.release(&k2, &me).unwrap();
        ix.forget(&k).unwrap();
        assert!(ix.result(&k).unwrap().is_none());
        assert_eq!(ix.execution_counts().unwrap(), vec![(k, 1)]);
    }

    #[test]
    fn register_and_resolve_prefix() {
        let dir = tempfile::tempdir().unwrap();
        let ix = Index::open(&dir.path().join("index.sqlite")).unwrap();
        let k = TaskKey::of(b"x");
        let t = TaskRow {
            key: k,
            stage: "s".into(),
            label: "l".into(),
            ah: None,
            fingerprint: "{}".into(),
        };
        ix.register(&[t.clone(), t.clone()]).unwrap();
        assert_eq!(ix.task(&k).unwrap().unwrap(), t);
        assert_eq!(ix.resolve_prefix(&k.to_hex()[..8]).unwrap(), k);
        assert!(ix.resolve_prefix("abc").is_err());
    }
}
