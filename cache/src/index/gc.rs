//! Forgetting results no pipeline and no live run reaches, for `flow gc`.

use std::collections::{HashMap, HashSet};

use rusqlite::{Connection, TransactionBehavior};

use super::claims::alive;
use super::runs::sweep_dead_runs;
use super::{Index, parse_key};
use crate::error::Result;
use crate::{Owner, TaskKey};

/// What [`Index::forget_unreachable`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Forgotten {
    /// Results forgotten.
    pub dropped: usize,
    /// Results kept only because a live run holds them or they were recorded after the
    /// collection started.
    pub held: usize,
    /// Live runs whose root sets were honoured.
    pub live_runs: usize,
}

/// What a collection decides, inside the transaction that reads the live runs.
struct Decision {
    /// The keys (hex) of the results to forget.
    drop: Vec<String>,
    held: usize,
    live_runs: usize,
}

impl Decision {
    fn forgotten(&self) -> Forgotten {
        Forgotten {
            dropped: self.drop.len(),
            held: self.held,
            live_runs: self.live_runs,
        }
    }
}

impl Index {
    /// Forgets every result that is not in `keep`, not held by a live run and not recorded
    /// at or after `since` (when the collection started), in one transaction: a run that
    /// registers after it sees the results already gone and computes them; one registered
    /// before it keeps everything it holds.
    ///
    /// A live run holds its root set (its plan and every task it registered) and every
    /// task computed only from tasks it holds, by `inputs` (a task's input keys, from its
    /// registered fingerprint): those are what its stages may still ask for at run time,
    /// such as a retraining on all data.
    pub fn forget_unreachable(
        &self,
        keep: &HashSet<TaskKey>,
        inputs: &HashMap<TaskKey, Vec<TaskKey>>,
        since: f64,
    ) -> Result<Forgotten> {
        self.with(|c| {
            let tx = c.transaction_with_behavior(TransactionBehavior::Immediate)?;
            sweep_dead_runs(&tx)?;
            let decision = decide(&tx, keep, inputs, since)?;
            {
                let mut del = tx.prepare("DELETE FROM results WHERE key = ?1")?;
                for key in &decision.drop {
                    del.execute([key])?;
                }
            }
            // Inline artifacts go with the last result naming them, in the same
            // transaction: a row and its blob are always committed together.
            tx.execute(
                "DELETE FROM blobs WHERE hash NOT IN (SELECT artifact FROM results)",
                [],
            )?;
            tx.commit()?;
            Ok(decision.forgotten())
        })
    }

    /// What [`Index::forget_unreachable`] would forget now, and the keys of those results,
    /// writing nothing (not even the rows of dead runs, which are only ignored): for
    /// `flow gc --dry-run`, also on a read-only index.
    pub fn unreachable(
        &self,
        keep: &HashSet<TaskKey>,
        inputs: &HashMap<TaskKey, Vec<TaskKey>>,
        since: f64,
    ) -> Result<(Forgotten, Vec<TaskKey>)> {
        let decision = self.with(|c| {
            let tx = c.transaction()?;
            let decision = decide(&tx, keep, inputs, since)?;
            tx.commit()?;
            Ok(decision)
        })?;
        let keys = decision
            .drop
            .iter()
            .map(|k| parse_key(k))
            .collect::<Result<_>>()?;
        Ok((decision.forgotten(), keys))
    }
}

/// Which results to forget: see [`Index::forget_unreachable`].
fn decide(
    tx: &Connection,
    keep: &HashSet<TaskKey>,
    inputs: &HashMap<TaskKey, Vec<TaskKey>>,
    since: f64,
) -> rusqlite::Result<Decision> {
    let (held, live_runs) = held_by_live_runs(tx, inputs)?;
    let roots: HashSet<String> = held.iter().map(TaskKey::to_hex).collect();
    let keep: HashSet<String> = keep.iter().map(TaskKey::to_hex).collect();
    let rows: Vec<(String, Option<f64>)> = {
        let mut st = tx.prepare("SELECT key, recorded FROM results")?;
        st.query_map([], |r| Ok((r.get(0)?, r.get(1)?)))?
            .collect::<rusqlite::Result<_>>()?
    };
    let (mut drop, mut held) = (Vec::new(), 0);
    for (key, recorded) in rows {
        if keep.contains(&key) {
            continue;
        }
        if roots.contains(&key) || recorded.unwrap_or(0.0) >= since {
            held += 1;
            continue;
        }
        drop.push(key);
    }
    Ok(Decision {
        drop,
        held,
        live_runs,
    })
}

/// Every task a live run holds (its root set, and what is computed only from what it
/// holds, by `inputs`), and how many runs are live. Rows of dead runs are ignored here;
/// a collection deletes them first.
fn held_by_live_runs(
    tx: &Connection,
    inputs: &HashMap<TaskKey, Vec<TaskKey>>,
) -> rusqlite::Result<(HashSet<TaskKey>, usize)> {
    type RunRow = (i64, String, i64, i64, f64, Option<Vec<u8>>);
    let runs: Vec<RunRow> = {
        let mut st = tx.prepare("SELECT id, host, pid, start, heartbeat, roots FROM runs")?;
        st.query_map([], |r| {
            Ok((
                r.get(0)?,
                r.get(1)?,
                r.get(2)?,
                r.get(3)?,
                r.get(4)?,
                r.get(5)?,
            ))
        })?
        .collect::<rusqlite::Result<_>>()?
    };
    let mut live: HashSet<i64> = HashSet::new();
    let mut held: HashSet<TaskKey> = HashSet::new();
    for (id, host, pid, start, heartbeat, roots) in runs {
        let owner = Owner {
            host,
            pid: pid as u32,
            start: start as u64,
        };
        if !alive(&owner, heartbeat) {
            continue;
        }
        live.insert(id);
        held.extend(roots.unwrap_or_default().chunks_exact(32).map(|c| {
            let mut k = [0u8; 32];
            k.copy_from_slice(c);
            TaskKey(k)
        }));
    }
    {
        let mut st = tx.prepare("SELECT run, key FROM run_roots")?;
        let rows = st.query_map([], |r| Ok((r.get::<_, i64>(0)?, r.get::<_, String>(1)?)))?;
        for row in rows {
            let (run, key) = row?;
            if let (true, Ok(k)) = (live.contains(&run), key.parse()) {
                held.insert(k);
            }
        }
    }
    if !held.is_empty() {
        loop {
            let grown: Vec<TaskKey> = inputs
                .iter()
                .filter(|(k, ins)| {
                    !ins.is_empty() && !held.contains(*k) && ins.iter().all(|i| held.contains(i))
                })
                .map(|(k, _)| *k)
                .collect();
            if grown.is_empty() {
                break;
            }
            held.extend(grown);
        }
    }
    Ok((held, live.len()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Owner;
    use crate::index::fixtures::{row, task};
    use crate::owner::now;

    #[test]
    fn gc_spares_what_a_live_run_holds_and_what_was_recorded_since_it_started() {
        let dir = tempfile::tempdir().unwrap();
        let ix = Index::open(&dir.path().join("index.sqlite")).unwrap();
        let [planned, dynamic, late, kept, loose] =
            [b"planned", b"dynamic", b"late!!!", b"kept!!!", b"loose!!"].map(|b| TaskKey::of(b));
        for k in [planned, dynamic, kept, loose] {
            ix.record(&row(k)).unwrap();
        }
        let run = ix.begin_run(&Owner::current(), &[planned]).unwrap();
        // A task registered during the run (one a stage asked for) joins its root set.
        ix.register(&[task(dynamic)]).unwrap();
        assert_eq!(ix.live_runs().unwrap().len(), 1);
        let since = now();
        ix.record(&row(late)).unwrap();
        let keep: HashSet<TaskKey> = [kept].into();
        let f = ix
            .forget_unreachable(&keep, &Default::default(), since)
            .unwrap();
        assert_eq!(
            f,
            Forgotten {
                dropped: 1,
                held: 3,
                live_runs: 1
            }
        );
        let left: HashSet<TaskKey> = ix.all_results().unwrap().iter().map(|r| r.key).collect();
        assert_eq!(left, [planned, dynamic, late, kept].into());
        // Once the run ends its hold is gone.
        drop(run);
        assert!(ix.live_runs().unwrap().is_empty());
        let f = ix
            .forget_unreachable(&keep, &Default::default(), now())
            .unwrap();
        assert_eq!(f.dropped, 3);
        ix.register(&[task(loose)]).unwrap();
        let n: i64 = ix
            .with(|c| c.query_row("SELECT COUNT(*) FROM run_roots", [], |r| r.get(0)))
            .unwrap();
        assert_eq!(n, 0, "registering outside a run holds nothing");
    }

    #[test]
    fn a_live_run_holds_what_is_computed_only_from_what_it_holds() {
        let dir = tempfile::tempdir().unwrap();
        let ix = Index::open(&dir.path().join("index.sqlite")).unwrap();
        let [data, all, train_all, truth, mixed, foreign, source] =
            [b"d", b"a", b"t", b"v", b"m", b"f", b"s"].map(|b| TaskKey::of(b));
        for k in [data, all, train_all, truth, mixed, foreign, source] {
            ix.record(&row(k)).unwrap();
        }
        let inputs: std::collections::HashMap<TaskKey, Vec<TaskKey>> = [
            (all, vec![data]),
            (train_all, vec![all]),
            (truth, vec![train_all, data]),
            (mixed, vec![train_all, foreign]),
            (foreign, vec![]),
            (source, vec![]),
        ]
        .into();
        let _run = ix.begin_run(&Owner::current(), &[data, all]).unwrap();
        let f = ix
            .forget_unreachable(&HashSet::new(), &inputs, now() + 1.0)
            .unwrap();
        let left: HashSet<TaskKey> = ix.all_results().unwrap().iter().map(|r| r.key).collect();
        assert_eq!(left, [data, all, train_all, truth].into(), "{f:?}");
    }

    /// `flow gc --dry-run`: the same verdicts as the collection, and nothing written, not
    /// even the row of a dead run.
    #[test]
    fn unreachable_names_what_forget_unreachable_drops_and_writes_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let ix = Index::open(&dir.path().join("index.sqlite")).unwrap();
        let [held, kept, gone1, gone2, ghostly] =
            [b"h", b"k", b"1", b"2", b"g"].map(|b| TaskKey::of(b));
        for k in [held, kept, gone1, gone2, ghostly] {
            ix.record(&row(k)).unwrap();
        }
        let _run = ix.begin_run(&Owner::current(), &[held]).unwrap();
        let ghost = Owner {
            pid: u32::MAX - 1,
            ..Owner::current()
        };
        std::mem::forget(ix.begin_run(&ghost, &[ghostly]).unwrap());
        let keep: HashSet<TaskKey> = [kept].into();
        let inputs = Default::default();
        let since = now() + 1.0;
        let runs = |ix: &Index| -> i64 {
            ix.with(|c| c.query_row("SELECT COUNT(*) FROM runs", [], |r| r.get(0)))
                .unwrap()
        };
        let (would, mut keys) = ix.unreachable(&keep, &inputs, since).unwrap();
        keys.sort();
        assert_eq!(ix.all_results().unwrap().len(), 5, "nothing forgotten");
        assert_eq!(runs(&ix), 2, "the dead run's row is left");
        let did = ix.forget_unreachable(&keep, &inputs, since).unwrap();
        assert_eq!(would, did);
        assert_eq!((did.dropped, did.held, did.live_runs), (3, 1, 1));
        let mut gone = vec![gone1, gone2, ghostly];
        gone.sort();
        assert_eq!(keys, gone);
        let left: HashSet<TaskKey> = ix.all_results().unwrap().iter().map(|r| r.key).collect();
        assert_eq!(left, [held, kept].into());
        assert_eq!(runs(&ix), 1);
    }
}
