//! Live runs: a `flow run` registers itself and its plan's keys (its root set) before it
//! reads anything, so `flow gc` spares what it holds; tasks a stage asks for at run time
//! join the root set as they are registered.

use rusqlite::{TransactionBehavior, params};

use super::Index;
use super::claims::alive;
use crate::error::Result;
use crate::owner::now;
use crate::{Owner, TaskKey};

/// What this process knows of the root set of one of its live runs, so registering a
/// task it already holds writes nothing.
#[derive(Debug)]
pub(super) struct LiveRoots {
    pub(super) id: i64,
    pub(super) roots: crate::KeySet<TaskKey>,
}

/// A `flow run` in progress, registered in the index so that `flow gc` spares every
/// result it holds. Dropping it (at the end of the run) releases the root set; a run that
/// is killed leaves its row behind, and gc judges it dead the way claims are judged.
#[derive(Debug)]
pub struct LiveRun<'a> {
    index: &'a Index,
    id: i64,
}

impl LiveRun<'_> {
    /// The run's row id.
    pub fn id(&self) -> i64 {
        self.id
    }
}

impl Drop for LiveRun<'_> {
    fn drop(&mut self) {
        if let Err(e) = self.index.end_run(self.id) {
            tracing::warn!("releasing the run's hold on the cache: {e}");
        }
    }
}

impl Index {
    /// Registers a run in progress with `keys` (its plan) as its root set, before it reads
    /// anything: from then on `flow gc` forgets none of those results, nor any task this
    /// index registers until the returned guard is dropped. The plan is stored as one
    /// value of concatenated keys in the run's row, not a row per key: a rerun of the
    /// paper's grid inserted and then deleted 54,612 rows for it.
    pub fn begin_run(&self, owner: &Owner, keys: &[TaskKey]) -> Result<LiveRun<'_>> {
        let roots: crate::KeySet<TaskKey> = keys.iter().copied().collect();
        let blob: Vec<u8> = keys.iter().flat_map(|k| k.0).collect();
        let id = self.with(|c| {
            let tx = c.transaction_with_behavior(TransactionBehavior::Immediate)?;
            sweep_dead_runs(&tx)?;
            let t = now();
            tx.execute(
                "INSERT INTO runs (host, pid, start, started, heartbeat, roots) VALUES (?1, ?2, ?3, ?4, ?4, ?5)",
                params![owner.host, owner.pid, owner.start as i64, t, blob],
            )?;
            let id = tx.last_insert_rowid();
            tx.commit()?;
            Ok(id)
        })?;
        self.live
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .push(LiveRoots { id, roots });
        Ok(LiveRun { index: self, id })
    }

    fn end_run(&self, id: i64) -> Result<()> {
        self.live
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .retain(|r| r.id != id);
        self.with(|c| {
            let tx = c.transaction_with_behavior(TransactionBehavior::Immediate)?;
            tx.execute("DELETE FROM run_roots WHERE run = ?1", [id])?;
            tx.execute("DELETE FROM runs WHERE id = ?1", [id])?;
            tx.commit()
        })
    }

    /// The runs registered as in progress whose process is alive, with their start times.
    pub fn live_runs(&self) -> Result<Vec<(Owner, f64)>> {
        let rows: Vec<(String, i64, i64, f64, f64)> = self.with(|c| {
            let mut st =
                c.prepare("SELECT host, pid, start, started, heartbeat FROM runs ORDER BY id")?;
            st.query_map([], |r| {
                Ok((r.get(0)?, r.get(1)?, r.get(2)?, r.get(3)?, r.get(4)?))
            })?
            .collect()
        })?;
        Ok(rows
            .into_iter()
            .map(|(host, pid, start, started, heartbeat)| {
                (
                    Owner {
                        host,
                        pid: pid as u32,
                        start: start as u64,
                    },
                    started,
                    heartbeat,
                )
            })
            .filter(|(o, _, hb)| alive(o, *hb))
            .map(|(o, started, _)| (o, started))
            .collect())
    }
}

/// Deletes the rows of runs whose process is gone, and their root sets.
pub(super) fn sweep_dead_runs(tx: &rusqlite::Transaction<'_>) -> rusqlite::Result<()> {
    let rows: Vec<(i64, String, i64, i64, f64)> = {
        let mut st = tx.prepare("SELECT id, host, pid, start, heartbeat FROM runs")?;
        st.query_map([], |r| {
            Ok((r.get(0)?, r.get(1)?, r.get(2)?, r.get(3)?, r.get(4)?))
        })?
        .collect::<rusqlite::Result<_>>()?
    };
    for (id, host, pid, start, heartbeat) in rows {
        let owner = Owner {
            host,
            pid: pid as u32,
            start: start as u64,
        };
        if !alive(&owner, heartbeat) {
            tracing::debug!(?owner, "forgetting the hold of a run that is gone");
            tx.execute("DELETE FROM run_roots WHERE run = ?1", [id])?;
            tx.execute("DELETE FROM runs WHERE id = ?1", [id])?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use std::collections::HashSet;

    use super::*;
    use crate::index::fixtures::row;

    #[test]
    fn runs_whose_process_is_gone_or_whose_host_is_silent_hold_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let ix = Index::open(&dir.path().join("index.sqlite")).unwrap();
        let me = Owner::current();
        let ghost = Owner {
            pid: u32::MAX - 1,
            ..me.clone()
        };
        let remote = Owner {
            host: "node-b".into(),
            pid: 7,
            start: 7,
        };
        let [a, b] = [b"a", b"b"].map(|x| TaskKey::of(x));
        ix.record(&row(a)).unwrap();
        ix.record(&row(b)).unwrap();
        std::mem::forget(ix.begin_run(&ghost, &[a]).unwrap()); // killed: never released
        let remote_run = ix.begin_run(&remote, &[b]).unwrap();
        ix.live.lock().unwrap().clear(); // these "runs" belong to other processes
        let live: Vec<Owner> = ix.live_runs().unwrap().into_iter().map(|r| r.0).collect();
        assert_eq!(live, vec![remote.clone()], "the dead local run is not live");
        let f = ix
            .forget_unreachable(&HashSet::new(), &Default::default(), now() + 1.0)
            .unwrap();
        assert_eq!((f.dropped, f.held, f.live_runs), (1, 1, 1), "{f:?}");
        // The remote run stops sending heartbeats.
        ix.with(|c| c.execute("UPDATE runs SET heartbeat = 0", []).map(drop))
            .unwrap();
        let f = ix
            .forget_unreachable(&HashSet::new(), &Default::default(), now() + 1.0)
            .unwrap();
        assert_eq!((f.dropped, f.live_runs), (1, 0), "{f:?}");
        drop(remote_run);
        // A heartbeat of this process refreshes its run.
        let mine = ix.begin_run(&me, &[]).unwrap();
        ix.with(|c| c.execute("UPDATE runs SET heartbeat = 0", []).map(drop))
            .unwrap();
        ix.heartbeat(&me).unwrap();
        let hb: f64 = ix
            .with(|c| {
                c.query_row(
                    "SELECT heartbeat FROM runs WHERE id = ?1",
                    [mine.id()],
                    |r| r.get(0),
                )
            })
            .unwrap();
        assert!(now() - hb < 60.0);
    }
}
