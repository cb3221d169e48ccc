//! The tables a run's scan reads, read on a thread of their own while the pipeline
//! expands, and used only if nothing was written to them since.
//!
//! A no-op rerun of a large grid spends a sixth of its CPU reading the index (every
//! result, every registered task, every inline artifact already checked) and a third
//! expanding the pipeline, one after the other: the reads need the plan's keys only to
//! pick rows, not to walk the tables. [`Prefetch`] walks them on another core meanwhile;
//! [`Index::adopt`] hands the [`Snapshot`] to the index, whose reads answer from it while
//! the index's `generation` (kept by triggers, `schema.rs`) is the one the snapshot was
//! read with, and from SQLite again after the first write to those tables by anyone.

use std::path::Path;
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;

use rusqlite::InterruptHandle;

use super::results::{RawRecord, walk_results};
use super::{Index, key_set, rows_at_most, schema};
use crate::error::Result;
use crate::{ContentHash, KeyMap, KeySet, TaskKey};

/// Every row a run's scan reads, as they all were at one moment.
#[derive(Debug)]
pub struct Snapshot {
    /// The index's generation when the snapshot was read.
    generation: i64,
    results: KeyMap<TaskKey, RawRecord>,
    tasks: KeySet<TaskKey>,
    checked: KeySet<ContentHash>,
}

impl Snapshot {
    /// Reads the snapshot in one read transaction on `conn`; `None` if the index does not
    /// keep its generation (a cache no `flow` with the triggers has written yet).
    fn read(conn: &mut rusqlite::Connection) -> rusqlite::Result<Option<Snapshot>> {
        let tx = conn.transaction()?;
        if !schema::generation_kept(&tx)? {
            return Ok(None);
        }
        let Some(generation) = schema::generation(&tx)? else {
            return Ok(None);
        };
        let mut results = KeyMap::default();
        results.reserve(rows_at_most(&tx, "results")?);
        walk_results(&tx, |k, raw| {
            results.insert(k, raw);
        })?;
        let tasks = key_set(&tx, "SELECT key FROM tasks", rows_at_most(&tx, "tasks")?)?;
        // `blobs_checked` has no rowid; it holds at most a row per blob.
        let checked = key_set(
            &tx,
            "SELECT hash FROM blobs_checked",
            rows_at_most(&tx, "blobs")?,
        )?;
        tx.commit()?;
        Ok(Some(Snapshot {
            generation,
            results,
            tasks,
            checked,
        }))
    }

    /// The result row of `key`, if it had one.
    pub(super) fn result(&self, key: &TaskKey) -> Option<RawRecord> {
        self.results.get(key).copied()
    }

    /// The registered tasks.
    pub(super) fn tasks(&self) -> &KeySet<TaskKey> {
        &self.tasks
    }

    /// The inline artifacts that had hashed right.
    pub(super) fn checked(&self) -> &KeySet<ContentHash> {
        &self.checked
    }
}

/// A [`Snapshot`] being read on a thread of its own.
pub struct Prefetch {
    thread: Option<JoinHandle<Option<Snapshot>>>,
    /// How the thread's read is stopped when the snapshot is not wanted any more.
    stop: Arc<Mutex<Stop>>,
}

/// Between the thread and [`Prefetch::take`]: whichever comes second acts, so a read is
/// stopped even when `take` comes before the thread has its connection.
enum Stop {
    /// The thread has no connection yet, and nobody asked it to stop.
    NotYet,
    /// The thread is reading through this connection.
    Reading(InterruptHandle),
    /// Not wanted any more: the thread reads nothing (more).
    Stopped,
}

impl Prefetch {
    /// Starts reading the index of the cache at `root`, if it has one, on a read-only
    /// connection: nothing is created or written, and a cache that does not exist yet is
    /// left alone (there is nothing to read).
    pub fn start(root: &Path) -> Prefetch {
        let path = root.join("index.sqlite");
        let stop = Arc::new(Mutex::new(Stop::NotYet));
        if !path.is_file() {
            return Prefetch { thread: None, stop };
        }
        let state = stop.clone();
        let thread = std::thread::Builder::new()
            .name("flow-prefetch".into())
            .spawn(move || {
                let mut conn = Index::try_open_read_only(&path).ok()?;
                {
                    let mut st = state.lock().unwrap_or_else(|p| p.into_inner());
                    if matches!(*st, Stop::Stopped) {
                        return None;
                    }
                    *st = Stop::Reading(conn.get_interrupt_handle());
                }
                match Snapshot::read(&mut conn) {
                    Ok(s) => s,
                    Err(e) => {
                        tracing::debug!("prefetch of {}: {e}", path.display());
                        None
                    }
                }
            })
            .ok();
        Prefetch { thread, stop }
    }

    /// The snapshot, if it has been read by now. A read still going on is stopped, not
    /// waited for: the scan then reads the index itself, as it would without a prefetch
    /// (a cache much larger than the plan takes longer to walk than the plan to expand).
    pub fn take(self) -> Option<Snapshot> {
        let thread = self.thread?;
        if thread.is_finished() {
            return thread.join().ok().flatten();
        }
        let mut st = self.stop.lock().unwrap_or_else(|p| p.into_inner());
        if let Stop::Reading(h) = std::mem::replace(&mut *st, Stop::Stopped) {
            h.interrupt();
        }
        tracing::debug!("prefetch of the index not done: stopped");
        None
    }
}

impl Index {
    /// Answers the reads of a run's scan from `snapshot` for as long as the index's
    /// generation is the one it was read with.
    pub fn adopt(&self, snapshot: Snapshot) {
        *self.snapshot.lock().unwrap_or_else(|p| p.into_inner()) = Some(Arc::new(snapshot));
    }

    /// The adopted snapshot if nothing it holds has changed since it was read; otherwise
    /// it is dropped (for good: generations only grow) and `None` returned.
    pub(super) fn snapshot(&self) -> Result<Option<Arc<Snapshot>>> {
        let held = self
            .snapshot
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .clone();
        let Some(s) = held else { return Ok(None) };
        // An error reading it (a table dropped by hand) counts as a change: the reads
        // that follow go to SQLite and report what is wrong.
        if self.with(|c| schema::generation(c)).ok().flatten() == Some(s.generation) {
            return Ok(Some(s));
        }
        tracing::debug!("the index changed since its prefetch: reading it again");
        *self.snapshot.lock().unwrap_or_else(|p| p.into_inner()) = None;
        Ok(None)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::index::fixtures::{row, task};
    use crate::index::{Recorded, ResultRow};

    /// The prefetch of `dir`, waited for (a run never waits; a test must).
    fn prefetched(dir: &Path) -> Option<Snapshot> {
        let p = Prefetch::start(dir);
        while p.thread.as_ref().is_some_and(|t| !t.is_finished()) {
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
        p.take()
    }

    fn result(n: u8) -> ResultRow {
        ResultRow {
            artifact: ContentHash::of(&[n]),
            ..row(TaskKey::of(&[n]))
        }
    }

    fn recorded(n: u8) -> Option<Recorded> {
        Some(Recorded {
            artifact: ContentHash::of(&[n]),
            stamp: None,
            inline: false,
        })
    }

    /// An index of four results and their tasks, and one checked inline artifact (its
    /// bytes do not matter here).
    fn index(dir: &Path) -> Index {
        let ix = Index::open(&dir.join("index.sqlite")).unwrap();
        for n in 0..4 {
            ix.record(&result(n)).unwrap();
            ix.register(&[task(TaskKey::of(&[n]))]).unwrap();
        }
        let blob = ContentHash::of(b"blob");
        ix.with(|c| {
            c.execute(
                "INSERT INTO blobs (hash, bytes) VALUES (?1, x'00')",
                [blob.to_hex()],
            )
        })
        .unwrap();
        ix.mark_blobs_checked(&[blob]).unwrap();
        ix
    }

    #[test]
    fn a_snapshot_answers_as_the_index_until_another_connection_writes() {
        let dir = tempfile::tempdir().unwrap();
        let ix = index(dir.path());
        let keys: Vec<TaskKey> = (0..6).map(|n| TaskKey::of(&[n])).collect();
        let before = ix.artifacts_of(&keys).unwrap();
        assert_eq!(
            before[..4],
            [recorded(0), recorded(1), recorded(2), recorded(3)]
        );
        assert_eq!(before[4..], [None, None]);

        ix.adopt(prefetched(dir.path()).expect("a snapshot of a current index"));
        assert!(ix.snapshot().unwrap().is_some());
        assert_eq!(ix.artifacts_of(&keys).unwrap(), before);
        assert_eq!(
            ix.checked_blobs().unwrap(),
            [ContentHash::of(b"blob")].into_iter().collect()
        );
        // It answers from what it read, not from a second walk: a row deleted with its
        // trigger out of the way (which nothing but this test does) is still found.
        ix.with(|c| {
            c.execute_batch(
                "DROP TRIGGER generation_on_delete_results; \
                 DELETE FROM results WHERE rowid = 4;",
            )?;
            super::schema::create_or_upgrade(c)
        })
        .unwrap();
        assert!(ix.snapshot().unwrap().is_some());
        assert_eq!(ix.artifacts_of(&keys).unwrap(), before);

        // Another process forgets one result and records another: the snapshot is
        // dropped, and the index is read again (the row deleted above is gone now).
        let other = Index::open(&dir.path().join("index.sqlite")).unwrap();
        other.forget(&keys[1]).unwrap();
        other.record(&result(4)).unwrap();
        assert!(ix.snapshot().unwrap().is_none());
        assert_eq!(
            ix.artifacts_of(&keys).unwrap(),
            [recorded(0), None, recorded(2), None, recorded(4), None]
        );
    }

    #[test]
    fn every_watched_write_drops_the_snapshot() {
        let writes: [&str; 6] = [
            "DELETE FROM results WHERE rowid = 1",
            "UPDATE results SET stamp = NULL WHERE rowid = 2",
            "DELETE FROM tasks WHERE rowid = 1",
            "INSERT INTO blobs (hash, bytes) VALUES ('x', x'00')",
            "DELETE FROM blobs_checked",
            "UPDATE tasks SET label = 'm' WHERE rowid = 2",
        ];
        for write in writes {
            let dir = tempfile::tempdir().unwrap();
            let ix = index(dir.path());
            ix.adopt(prefetched(dir.path()).unwrap());
            let other = rusqlite::Connection::open(dir.path().join("index.sqlite")).unwrap();
            other.execute(write, []).unwrap();
            assert!(ix.snapshot().unwrap().is_none(), "{write} left it in use");
        }
    }

    #[test]
    fn a_task_deleted_since_the_snapshot_is_registered_again() {
        let dir = tempfile::tempdir().unwrap();
        let ix = index(dir.path());
        ix.adopt(prefetched(dir.path()).unwrap());
        let gone = TaskKey::of(&[2]);
        let other = rusqlite::Connection::open(dir.path().join("index.sqlite")).unwrap();
        other
            .execute("DELETE FROM tasks WHERE key = ?1", [gone.to_hex()])
            .unwrap();
        let keys: Vec<TaskKey> = (0..4).map(|n| TaskKey::of(&[n])).collect();
        ix.register_with(&keys, |i| task(keys[i])).unwrap();
        let known: i64 = other
            .query_row(
                "SELECT COUNT(*) FROM tasks WHERE key = ?1",
                [gone.to_hex()],
                |r| r.get(0),
            )
            .unwrap();
        assert_eq!(known, 1);
    }

    #[test]
    fn an_index_without_the_triggers_or_no_index_gives_no_snapshot() {
        let dir = tempfile::tempdir().unwrap();
        drop(index(dir.path()));
        let raw = rusqlite::Connection::open(dir.path().join("index.sqlite")).unwrap();
        raw.execute("DROP TRIGGER generation_on_delete_results", [])
            .unwrap();
        assert!(prefetched(dir.path()).is_none());

        let none = dir.path().join("never-made");
        assert!(prefetched(&none).is_none());
        assert!(!none.exists(), "the prefetch made a cache");
    }
}
