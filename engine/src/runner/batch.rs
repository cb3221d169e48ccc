//! Runs of cheap tasks: claimed together, recorded together.
//!
//! A task costs the index two write transactions, its claim and its record, and on
//! pipelines of cheap tasks (an evaluation, a bound, a true value: tens of microseconds
//! each) those commits were most of the engine's time, all of it behind the index's one
//! connection. A [`LocalExecutor`](crate::LocalExecutor) worker that finds its last task
//! was cheap therefore takes several ready tasks at once and claims them in one
//! transaction ([`Runner::claim_run`]), computes them one after the other, and stages
//! their results ([`Runner::compute_claimed`]): a large artifact is in the store at
//! once, and its row (with the small artifacts' bytes) is written with the worker's next
//! claims or by [`Runner::flush`] — after an expensive task, after [`MAX_STAGED_FOR`],
//! or when the worker finds nothing ready.
//!
//! Until then a staged result is visible to this process's other threads (it is the
//! same bytes), and its task stays claimed in the index, so other processes wait for
//! it. A `kill -9` loses what was staged: those tasks, like the ones running, are
//! computed again by the next run; nothing recorded is lost, and no row ever names
//! bytes that are not durably there.

use std::sync::Arc;
use std::time::{Duration, Instant};

use flow_cache::{Claim, ContentHash, Staged, TaskKey};

use super::{InFlight, Runner};
use crate::error::Result;
use crate::fingerprint::TaskSpec;

/// A task whose stage ran in less than this is cheap: the worker batches around it.
pub(crate) const CHEAP: Duration = Duration::from_millis(2);

/// A staged result is written at the latest once the oldest has waited this long.
const MAX_STAGED_FOR: Duration = Duration::from_millis(5);

/// Most tasks a worker claims at once.
pub(crate) const MAX_RUN: usize = 16;

/// Results staged by this process's workers, by task, with their hashes.
pub(super) type Unrecorded = flow_cache::KeyMap<TaskKey, (ContentHash, Arc<Vec<u8>>)>;

/// One worker's staged results, in the order they finished.
#[derive(Debug, Default)]
pub(crate) struct StagedRun {
    rows: Vec<Staged>,
    done: Vec<Report>,
    since: Option<Instant>,
}

/// What is reported of a staged task once it is recorded.
#[derive(Debug)]
struct Report {
    key: TaskKey,
    stage: String,
    label: String,
    seconds: f64,
}

impl StagedRun {
    /// Whether nothing is staged.
    pub(crate) fn is_empty(&self) -> bool {
        self.done.is_empty()
    }

    /// Whether the oldest staged result has waited long enough.
    pub(crate) fn is_due(&self) -> bool {
        self.since.is_some_and(|t| t.elapsed() >= MAX_STAGED_FOR)
    }

    /// The staged tasks' keys.
    pub(crate) fn keys(&self) -> Vec<TaskKey> {
        self.done.iter().map(|d| d.key).collect()
    }
}

impl Runner {
    /// Writes `staged` and claims `tasks`, in one index transaction. Returns the keys
    /// now recorded, and per task this thread's hold on it if the claim is its own;
    /// `None` means the task is done, held by another process, or being computed by
    /// another thread here: [`Runner::ensure`] handles those.
    pub(crate) fn claim_run<'r>(
        &'r self,
        tasks: &[&TaskSpec],
        staged: &mut StagedRun,
    ) -> Result<(Vec<TaskKey>, Vec<Option<InFlight<'r>>>)> {
        let mut holds: Vec<Option<InFlight<'r>>> = tasks
            .iter()
            .map(|t| {
                let key = t.key();
                if self.unrecorded_artifact(&key).is_some() {
                    None
                } else {
                    self.try_start_local(key)
                }
            })
            .collect();
        let keys: Vec<TaskKey> = tasks
            .iter()
            .zip(&holds)
            .filter(|(_, h)| h.is_some())
            .map(|(t, _)| t.key())
            .collect();
        let claims = self
            .cache
            .index()
            .record_and_claim(&staged.rows, &keys, &self.owner)?;
        let recorded = self.recorded(staged);
        let mut claims = claims.into_iter();
        for hold in holds.iter_mut().filter(|h| h.is_some()) {
            if claims.next() != Some(Claim::Acquired) {
                *hold = None;
            }
        }
        Ok((recorded, holds))
    }

    /// Computes a task this thread claimed ([`Runner::claim_run`]) and stages its result.
    /// Returns how long its stage ran. On error the claim is given back.
    pub(crate) fn compute_claimed(
        &self,
        spec: &TaskSpec,
        hold: InFlight<'_>,
        staged: &mut StagedRun,
    ) -> Result<Duration> {
        let key = spec.key();
        let done = match self.run_stage(spec) {
            Ok(done) => done,
            Err(e) => {
                self.cache.index().release(&key, &self.owner)?;
                return Err(e);
            }
        };
        self.unrecorded
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .insert(key, (done.staged.row.artifact, done.bytes));
        drop(hold);
        staged.since.get_or_insert_with(Instant::now);
        staged.rows.push(done.staged);
        staged.done.push(Report {
            key,
            stage: spec.stage().to_string(),
            label: spec.label.clone(),
            seconds: done.seconds,
        });
        Ok(Duration::from_secs_f64(done.seconds))
    }

    /// Writes every staged result; returns their keys.
    pub(crate) fn flush(&self, staged: &mut StagedRun) -> Result<Vec<TaskKey>> {
        if staged.is_empty() {
            return Ok(Vec::new());
        }
        self.cache.index().record_staged(&staged.rows)?;
        Ok(self.recorded(staged))
    }

    /// Gives up `staged` after its rows could not be written: the copies kept for other
    /// threads are dropped and the claims given back, so the tasks count as not done.
    /// Returns their keys.
    pub(crate) fn abandon(&self, staged: &mut StagedRun) -> Vec<TaskKey> {
        let keys = staged.keys();
        *staged = StagedRun::default();
        self.forget_unrecorded(&keys);
        for key in &keys {
            if let Err(e) = self.cache.index().release(key, &self.owner) {
                tracing::warn!(task = %key.short(), "giving back a claim: {e}");
            }
        }
        keys
    }

    /// After `staged` was written: counts and reports each task, and drops the copies
    /// kept for this process's other threads.
    fn recorded(&self, staged: &mut StagedRun) -> Vec<TaskKey> {
        self.forget_unrecorded(&staged.keys());
        staged.since = None;
        staged.rows.clear();
        std::mem::take(&mut staged.done)
            .into_iter()
            .map(|d| {
                self.finished_as(d.key, &d.stage, d.label, d.seconds);
                d.key
            })
            .collect()
    }

    /// Drops the copies of staged results kept for this process's other threads.
    fn forget_unrecorded(&self, keys: &[TaskKey]) {
        let mut unrecorded = self.unrecorded.lock().unwrap_or_else(|p| p.into_inner());
        for key in keys {
            unrecorded.remove(key);
        }
    }

    /// A result this process computed and has not recorded yet.
    pub(super) fn unrecorded_artifact(&self, key: &TaskKey) -> Option<(ContentHash, Arc<Vec<u8>>)> {
        self.unrecorded
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .get(key)
            .cloned()
    }
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use flow_cache::{Cache, Claim, Owner};
    use serde_json::json;

    use super::StagedRun;
    use crate::registry::Echo;
    use crate::{Fingerprint, Runner, StageRegistry, TaskSpec};

    /// A staged result is this process's to read before its row exists; once written it
    /// is in the index; abandoned, it is gone and its claim is free for another process.
    #[test]
    fn staged_results_are_read_here_then_recorded_or_abandoned() {
        let dir = tempfile::tempdir().unwrap();
        let cache = Arc::new(Cache::open(dir.path()).unwrap());
        let mut registry = StageRegistry::new();
        registry.register(Echo);
        let runner = Runner::new(
            cache.clone(),
            Arc::new(registry),
            Arc::new(crate::NullReporter),
        );
        let task = |v: i64| TaskSpec::new(Fingerprint::new("echo", "1", json!(v), vec![]), "e");
        let (a, b) = (task(1), task(2));
        let mut staged = StagedRun::default();
        let (recorded, holds) = runner.claim_run(&[&a, &b], &mut staged).unwrap();
        assert!(recorded.is_empty());
        for (t, hold) in [&a, &b].into_iter().zip(holds) {
            runner
                .compute_claimed(t, hold.unwrap(), &mut staged)
                .unwrap();
        }
        assert_eq!(staged.keys(), vec![a.key(), b.key()]);
        for t in [&a, &b] {
            let here = runner.cached_artifact(&t.key(), &t.label).unwrap();
            assert!(
                here.is_some(),
                "visible to this process before it is recorded"
            );
            assert!(cache.index().result(&t.key()).unwrap().is_none());
        }
        let other = Owner {
            host: "node-b".into(),
            pid: 7,
            start: 7,
        };
        assert!(matches!(
            cache.index().claim(&a.key(), &other).unwrap(),
            Claim::HeldBy(_)
        ));
        // Abandoned: neither kept here nor recorded, and the claims are given back.
        assert_eq!(runner.abandon(&mut staged), vec![a.key(), b.key()]);
        assert!(staged.is_empty());
        for t in [&a, &b] {
            assert!(
                runner
                    .cached_artifact(&t.key(), &t.label)
                    .unwrap()
                    .is_none()
            );
            assert_eq!(
                cache.index().claim(&t.key(), &other).unwrap(),
                Claim::Acquired
            );
        }
        // Claimed, computed and flushed: recorded, and the claim is done.
        let c = task(3);
        let (_, holds) = runner.claim_run(&[&c], &mut staged).unwrap();
        let hold = holds.into_iter().next().flatten().unwrap();
        runner.compute_claimed(&c, hold, &mut staged).unwrap();
        assert_eq!(runner.flush(&mut staged).unwrap(), vec![c.key()]);
        assert!(cache.index().result(&c.key()).unwrap().is_some());
        assert_eq!(cache.index().claim(&c.key(), &other).unwrap(), Claim::Done);
    }
}
