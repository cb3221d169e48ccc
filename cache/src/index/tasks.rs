//! Registered tasks: each fingerprint, so any process can run a task given its key.

use rusqlite::{OptionalExtension, TransactionBehavior, params};

use super::{Index, parse_key, walk_pays};
use crate::TaskKey;
use crate::error::{Error, Result};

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

impl Index {
    /// Records task fingerprints (idempotent). While a [`LiveRun`](super::LiveRun) of this index is in
    /// progress the tasks also join its root set.
    pub fn register(&self, rows: &[TaskRow]) -> Result<()> {
        let keys: Vec<TaskKey> = rows.iter().map(|r| r.key).collect();
        self.register_with(&keys, |i| rows[i].clone())
    }

    /// [`Index::register`] for `keys`, building the row of `keys[i]` with `row(i)` only
    /// if the index does not hold it yet: a rerun of a large plan finds every task
    /// registered, and building and inserting 54,612 fingerprints to have them ignored
    /// was a third of its time.
    pub fn register_with(&self, keys: &[TaskKey], row: impl Fn(usize) -> TaskRow) -> Result<()> {
        // A write, even when every task is known: a read-only cache cannot hold a run.
        if self.read_only {
            return Err(Error::ReadOnly {
                path: self.path.clone(),
            });
        }
        let snapshot = self.snapshot()?;
        let mut live = self.live.lock().unwrap_or_else(|p| p.into_inner());
        self.with(|c| {
            let tx = c.transaction_with_behavior(TransactionBehavior::Immediate)?;
            {
                // Many keys (a plan): which are known, in one walk of the table (or none,
                // when a prefetch read it while nothing was written since); few, a lookup
                // each.
                let walked: Option<crate::KeySet<TaskKey>> =
                    if snapshot.is_none() && walk_pays(&tx, "tasks", keys.len())? {
                        Some(super::key_set(&tx, "SELECT key FROM tasks", keys.len())?)
                    } else {
                        None
                    };
                let known_set = snapshot.as_deref().map(|s| s.tasks()).or(walked.as_ref());
                let mut known = tx.prepare_cached("SELECT 1 FROM tasks WHERE key = ?1")?;
                let mut st = tx.prepare_cached(
                    "INSERT OR IGNORE INTO tasks (key, stage, label, ah, fingerprint) VALUES (?1, ?2, ?3, ?4, ?5)",
                )?;
                for (i, k) in keys.iter().enumerate() {
                    let hex = k.to_hex();
                    let is_known = match known_set {
                        Some(set) => set.contains(k),
                        None => known.exists([&hex])?,
                    };
                    if !is_known {
                        let r = row(i);
                        st.execute(params![hex, r.stage, r.label, r.ah, r.fingerprint])?;
                    }
                }
                let mut root =
                    tx.prepare_cached("INSERT OR IGNORE INTO run_roots (run, key) VALUES (?1, ?2)")?;
                for run in live.iter_mut() {
                    for k in keys {
                        if run.roots.insert(*k) {
                            root.execute(params![run.id, k.to_hex()])?;
                        }
                    }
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
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::index::fixtures::task;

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

    /// Registering a plan that holds most known tasks (one walk of the table) and a few
    /// keys (lookups) both insert exactly the unknown ones.
    #[test]
    fn register_inserts_only_unknown_tasks_for_many_keys_or_few() {
        let dir = tempfile::tempdir().unwrap();
        let ix = Index::open(&dir.path().join("index.sqlite")).unwrap();
        let keys: Vec<TaskKey> = (0..150u32).map(|i| TaskKey::of(&i.to_le_bytes())).collect();
        let built = std::cell::Cell::new(0);
        let row = |k: TaskKey| {
            built.set(built.get() + 1);
            task(k)
        };
        ix.register_with(&keys[..100], |i| row(keys[i])).unwrap();
        assert_eq!(built.replace(0), 100);
        ix.register_with(&keys, |i| row(keys[i])).unwrap(); // 150 keys: the walk
        assert_eq!(built.replace(0), 50);
        let few: Vec<TaskKey> = (0..3u8).map(|i| TaskKey::of(&[b'f', i])).collect();
        let asked = [few.clone(), keys[..2].to_vec()].concat(); // 5 keys: lookups
        ix.register_with(&asked, |i| row(asked[i])).unwrap();
        assert_eq!(built.get(), 3);
        assert_eq!(ix.all_tasks().unwrap().len(), 153);
    }
}
