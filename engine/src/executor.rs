use std::cmp::Reverse;
use std::collections::{BTreeMap, BinaryHeap, HashMap, HashSet};
use std::sync::{Condvar, Mutex};
use std::time::Duration;

use flow_cache::TaskKey;
use serde::Serialize;

use crate::dag::Dag;
use crate::error::{Error, Result};
use crate::events::Event;
use crate::runner::{Runner, Stop};

/// Per-stage task counts of a run.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct StageCounts {
    /// Found in the cache.
    pub cached: usize,
    /// Computed by this run.
    pub executed: usize,
    /// Failed, or skipped because an input failed.
    pub failed: usize,
}

/// What a run did.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct RunSummary {
    /// Distinct tasks touched (planned plus discovered at run time).
    pub tasks: usize,
    /// Counts per stage.
    pub stages: BTreeMap<String, StageCounts>,
    /// `(label, error)` of each failed task, in the order they failed.
    pub failures: Vec<(String, String)>,
    /// Whether the run stopped early on a cancellation request.
    pub interrupted: bool,
    /// Tasks that neither ran nor were cached (stopped early, or `--keep-going` off).
    pub not_run: usize,
}

impl RunSummary {
    /// Sum over stages.
    pub fn total(&self) -> StageCounts {
        self.stages
            .values()
            .fold(StageCounts::default(), |a, c| StageCounts {
                cached: a.cached + c.cached,
                executed: a.executed + c.executed,
                failed: a.failed + c.failed,
            })
    }

    /// `N tasks: X cached, Y run, Z failed`.
    pub fn line(&self) -> String {
        let t = self.total();
        format!(
            "{} tasks: {} cached, {} run, {} failed",
            self.tasks, t.cached, t.executed, t.failed
        )
    }
}

/// Runs a task graph. The local executor is one; a cluster executor submits the same
/// tasks as `flow worker KEY` jobs against a shared cache.
pub trait Executor {
    /// Runs every task of `dag` that is not cached.
    fn execute(&self, dag: &Dag, runner: &Runner) -> Result<RunSummary>;
}

/// Runs tasks on a pool of threads of this process, each task as soon as its inputs are
/// done. The order ready tasks start in never changes any output (keys seed all
/// randomness); `reverse_ready` exists so tests can prove it.
#[derive(Debug, Clone)]
pub struct LocalExecutor {
    jobs: usize,
    keep_going: bool,
    reverse_ready: bool,
}

/// Builder for [`LocalExecutor`].
#[derive(Debug, Clone, Default)]
pub struct LocalExecutorBuilder {
    jobs: Option<usize>,
    keep_going: bool,
    reverse_ready: bool,
}

impl LocalExecutorBuilder {
    /// Worker threads (default: available cores).
    pub fn jobs(mut self, jobs: usize) -> Self {
        self.jobs = Some(jobs.max(1));
        self
    }

    /// Keep running independent tasks after a failure.
    pub fn keep_going(mut self, yes: bool) -> Self {
        self.keep_going = yes;
        self
    }

    /// Start ready tasks latest-planned first (for determinism tests).
    pub fn reverse_ready(mut self, yes: bool) -> Self {
        self.reverse_ready = yes;
        self
    }

    /// The executor.
    pub fn build(self) -> LocalExecutor {
        LocalExecutor {
            jobs: self.jobs.unwrap_or_else(|| {
                std::thread::available_parallelism()
                    .map(|n| n.get())
                    .unwrap_or(1)
            }),
            keep_going: self.keep_going,
            reverse_ready: self.reverse_ready,
        }
    }
}

impl LocalExecutor {
    /// A builder.
    pub fn builder() -> LocalExecutorBuilder {
        LocalExecutorBuilder::default()
    }
}

struct State {
    /// Ready tasks by plan position (a max-heap of `Reverse` pops the earliest first).
    ready: BinaryHeap<Reverse<(usize, TaskKey)>>,
    ready_rev: BinaryHeap<(usize, TaskKey)>,
    waiting_on: HashMap<TaskKey, usize>,
    running: usize,
    stop: bool,
    failures: Vec<(String, String)>,
    finished: HashSet<TaskKey>,
}

impl State {
    fn push(&mut self, reverse: bool, pos: usize, key: TaskKey) {
        if reverse {
            self.ready_rev.push((pos, key))
        } else {
            self.ready.push(Reverse((pos, key)))
        }
    }
    fn pop(&mut self) -> Option<TaskKey> {
        self.ready
            .pop()
            .map(|Reverse((_, k))| k)
            .or_else(|| self.ready_rev.pop().map(|(_, k)| k))
    }
}

impl Executor for LocalExecutor {
    fn execute(&self, dag: &Dag, runner: &Runner) -> Result<RunSummary> {
        let index = runner.cache().index();
        dag.register(index)?;

        // Cached means recorded *and* the artifact still hashes right.
        let tasks: Vec<&crate::TaskSpec> = dag.tasks().collect();
        let mut pending: HashSet<TaskKey> = HashSet::new();
        for (t, cached) in tasks.iter().zip(runner.cached_among(&tasks, self.jobs)?) {
            if cached {
                runner.count(t.key(), t.stage(), |c| c.cached += 1);
            } else {
                pending.insert(t.key());
            }
        }
        runner.reporter().event(&Event::Planned {
            total: dag.len(),
            cached: dag.len() - pending.len(),
        });
        for t in dag.tasks().filter(|t| !pending.contains(&t.key())) {
            runner.reporter().event(&Event::Cached {
                key: t.key(),
                stage: t.stage().into(),
                label: t.label.clone(),
            });
        }

        let mut state = State {
            ready: BinaryHeap::new(),
            ready_rev: BinaryHeap::new(),
            waiting_on: HashMap::new(),
            running: 0,
            stop: false,
            failures: Vec::new(),
            finished: HashSet::new(),
        };
        for t in dag.tasks().filter(|t| pending.contains(&t.key())) {
            // Distinct inputs: the graph has one edge per input task, however often it is read.
            let n = t
                .fingerprint
                .inputs
                .iter()
                .filter(|i| pending.contains(i))
                .collect::<HashSet<_>>()
                .len();
            if n == 0 {
                state.push(
                    self.reverse_ready,
                    dag.position(&t.key()).unwrap_or(0),
                    t.key(),
                );
            } else {
                state.waiting_on.insert(t.key(), n);
            }
        }
        let state = Mutex::new(state);
        let wake = Condvar::new();
        let claims = Stop::default();

        std::thread::scope(|s| {
            s.spawn(|| runner.keep_claims_fresh(&claims));
            let workers: Vec<_> = (0..self.jobs)
                .map(|_| s.spawn(|| self.worker(dag, runner, &state, &wake)))
                .collect();
            for w in workers {
                let _ = w.join();
            }
            claims.stop();
        });

        // Group commit: the run's last results become durable before it reports.
        index.sync()?;
        let state = state.into_inner().unwrap_or_else(|p| p.into_inner());
        let stages = runner.counts();
        let touched: usize = stages
            .values()
            .map(|c| c.cached + c.executed + c.failed)
            .sum();
        let planned_done = pending
            .iter()
            .filter(|k| state.finished.contains(k))
            .count();
        Ok(RunSummary {
            tasks: touched.max(dag.len()),
            stages,
            failures: state.failures,
            interrupted: runner.cancelled(),
            not_run: pending.len() - planned_done,
        })
    }
}

impl LocalExecutor {
    fn worker(&self, dag: &Dag, runner: &Runner, state: &Mutex<State>, wake: &Condvar) {
        let lock = || state.lock().unwrap_or_else(|p| p.into_inner());
        loop {
            let key = {
                let mut st = lock();
                loop {
                    if st.stop || runner.cancelled() {
                        st.stop = true;
                        wake.notify_all();
                        return;
                    }
                    if let Some(k) = st.pop() {
                        st.running += 1;
                        break k;
                    }
                    if st.running == 0 {
                        wake.notify_all();
                        return;
                    }
                    st = wake
                        .wait_timeout(st, Duration::from_millis(200))
                        .map(|r| r.0)
                        .unwrap_or_else(|p| p.into_inner().0);
                }
            };
            let Some(task) = dag.get(&key) else { continue };
            let result = runner.ensure(task);
            let mut st = lock();
            st.running -= 1;
            match result {
                Ok(_) => {
                    st.finished.insert(key);
                    for c in dag.consumers(&key) {
                        if let Some(n) = st.waiting_on.get_mut(&c) {
                            *n -= 1;
                            if *n == 0 {
                                st.waiting_on.remove(&c);
                                st.push(self.reverse_ready, dag.position(&c).unwrap_or(0), c);
                            }
                        }
                    }
                }
                Err(Error::Interrupted) => st.stop = true,
                Err(e) => {
                    let msg = match &e {
                        Error::Stage { source, .. } => source.chain(),
                        other => other.to_string(),
                    };
                    tracing::error!(task = %key.short(), label = %task.label, "{msg}");
                    runner.count(key, task.stage(), |c| c.failed += 1);
                    runner.reporter().event(&Event::Failed {
                        key,
                        stage: task.stage().into(),
                        label: task.label.clone(),
                        error: msg.clone(),
                    });
                    st.failures.push((task.label.clone(), msg));
                    skip_dependents(dag, runner, &mut st, key, &task.label);
                    if !self.keep_going {
                        st.stop = true;
                    }
                }
            }
            wake.notify_all();
        }
    }
}

/// Marks every task downstream of a failed one as failed, so it never becomes ready.
fn skip_dependents(dag: &Dag, runner: &Runner, st: &mut State, failed: TaskKey, label: &str) {
    let mut stack = dag.consumers(&failed);
    while let Some(k) = stack.pop() {
        if st.waiting_on.remove(&k).is_some() {
            if let Some(t) = dag.get(&k) {
                runner.count(k, t.stage(), |c| c.failed += 1);
                runner.reporter().event(&Event::Failed {
                    key: k,
                    stage: t.stage().into(),
                    label: t.label.clone(),
                    error: format!("skipped: input `{label}` failed"),
                });
            }
            stack.extend(dag.consumers(&k));
        }
    }
}
