//! Forgetting results no pipeline and no live run reaches, for `flow gc`.

use std::collections::HashSet;

use rusqlite::TransactionBehavior;

use super::Index;
use super::runs::sweep_dead_runs;
use crate::TaskKey;
use crate::error::Result;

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
        inputs: &std::collections::HashMap<TaskKey, Vec<TaskKey>>,
        since: f64,
    ) -> Result<Forgotten> {
        self.with(|c| {
            let tx = c.transaction_with_behavior(TransactionBehavior::Immediate)?;
            sweep_dead_runs(&tx)?;
            let live_runs: i64 = tx.query_row("SELECT COUNT(*) FROM runs", [], |r| r.get(0))?;
            let mut held: HashSet<TaskKey> = {
                let mut st = tx.prepare("SELECT DISTINCT key FROM run_roots")?;
                st.query_map([], |r| r.get::<_, String>(0))?
                    .filter_map(|k| k.map(|k| k.parse().ok()).transpose())
                    .collect::<rusqlite::Result<_>>()?
            };
            {
                let mut st = tx.prepare("SELECT roots FROM runs WHERE roots IS NOT NULL")?;
                let blobs = st.query_map([], |r| r.get::<_, Vec<u8>>(0))?;
                for blob in blobs {
                    held.extend(blob?.chunks_exact(32).map(|c| {
                        let mut k = [0u8; 32];
                        k.copy_from_slice(c);
                        TaskKey(k)
                    }));
                }
            }
            if !held.is_empty() {
                loop {
                    let grown: Vec<TaskKey> = inputs
                        .iter()
                        .filter(|(k, ins)| {
                            !ins.is_empty()
                                && !held.contains(*k)
                                && ins.iter().all(|i| held.contains(i))
                        })
                        .map(|(k, _)| *k)
                        .collect();
                    if grown.is_empty() {
                        break;
                    }
                    held.extend(grown);
                }
            }
            let roots: HashSet<String> = held.iter().map(TaskKey::to_hex).collect();
            let keep: HashSet<String> = keep.iter().map(TaskKey::to_hex).collect();
            let rows: Vec<(String, Option<f64>)> = {
                let mut st = tx.prepare("SELECT key, recorded FROM results")?;
                st.query_map([], |r| Ok((r.get(0)?, r.get(1)?)))?
                    .collect::<rusqlite::Result<_>>()?
            };
            let (mut dropped, mut held) = (0, 0);
            {
                let mut del = tx.prepare("DELETE FROM results WHERE key = ?1")?;
                for (key, recorded) in rows {
                    if keep.contains(&key) {
                        continue;
                    }
                    if roots.contains(&key) || recorded.unwrap_or(0.0) >= since {
                        held += 1;
                        continue;
                    }
                    del.execute([&key])?;
                    dropped += 1;
                }
            }
            // Inline artifacts go with the last result naming them, in the same
            // transaction: a row and its blob are always committed together.
            tx.execute(
                "DELETE FROM blobs WHERE hash NOT IN (SELECT artifact FROM results)",
                [],
            )?;
            tx.commit()?;
            Ok(Forgotten {
                dropped,
                held,
                live_runs: live_runs as usize,
            })
        })
    }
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
}
