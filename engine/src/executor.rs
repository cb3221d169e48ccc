use std::cmp::Reverse;
use std::collections::{BTreeMap, BinaryHeap, HashMap, HashSet};
use std::sync::{Condvar, Mutex};
use std::time::Duration;

use flow_cache::{KeyMap, KeySet, TaskKey};
use serde::Serialize;

use crate::counts::StageCounts;
use crate::dag::Dag;
use crate::error::{Error, Result};
use crate::events::Event;
use crate::fingerprint::TaskSpec;
use crate::runner::{CHEAP, MAX_RUN, Runner, StagedRun, Stop};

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
    /// Planned tasks never started, nor counted failed or cached: those a failure (without
    /// `--keep-going`) or an interruption left.
    pub skipped: usize,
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

    /// Adds what a later wave of the same run did (`Dag::after`): its tasks are none of
    /// this one's, so every count adds.
    pub fn absorb(&mut self, wave: RunSummary) {
        self.tasks += wave.tasks;
        for (stage, c) in wave.stages {
            let mine = self.stages.entry(stage).or_default();
            mine.cached += c.cached;
            mine.executed += c.executed;
            mine.failed += c.failed;
        }
        self.failures.extend(wave.failures);
        self.interrupted |= wave.interrupted;
        self.not_run += wave.not_run;
        self.skipped += wave.skipped;
    }

    /// What `runner` did so far on the tasks of `dag`: for a run that ended in an error
    /// (a disk full) after tasks had run, whose counts are still true.
    pub fn so_far(dag: &Dag, runner: &Runner) -> RunSummary {
        let stages = runner.counts();
        let touched: usize = stages
            .values()
            .map(|c| c.cached + c.executed + c.failed)
            .sum();
        RunSummary {
            tasks: touched.max(dag.len()),
            stages,
            failures: Vec::new(),
            interrupted: runner.cancelled(),
            not_run: dag.len() - runner.seen_among(dag),
            skipped: dag.len() - runner.seen_among(dag),
        }
    }

    /// `N tasks: X cached, Y run, Z failed`, then `, S skipped` when tasks neither ran
    /// nor were cached (the run stopped at a failure or an interruption first).
    pub fn line(&self) -> String {
        let t = self.total();
        let skipped = if self.skipped > 0 {
            format!(", {} skipped", self.skipped)
        } else {
            String::new()
        };
        format!(
            "{} tasks: {} cached, {} run, {} failed{skipped}",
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
    waiting_on: KeyMap<TaskKey, usize>,
    running: usize,
    stop: bool,
    failures: Vec<(String, String)>,
    finished: KeySet<TaskKey>,
    /// How long the last task of each stage computed here ran, in seconds.
    last_seconds: HashMap<String, f64>,
    /// `--jobs` slots taken by running tasks: a task takes [`State::weight`] of them.
    slots: usize,
    /// The tasks that take more than one slot ([`crate::TaskKind::threads`]), clamped to
    /// `--jobs`.
    heavy: KeyMap<TaskKey, usize>,
    /// Per task, how many pending tasks that read it have not finished (nor failed): at
    /// zero, the values decoded from its artifact are released (`decoded.rs`).
    readers: KeyMap<TaskKey, usize>,
}

impl State {
    fn push(&mut self, reverse: bool, pos: usize, key: TaskKey) {
        if reverse {
            self.ready_rev.push((pos, key))
        } else {
            self.ready.push(Reverse((pos, key)))
        }
    }
    /// The next task [`State::pop`] would give.
    fn peek(&self) -> Option<TaskKey> {
        self.ready
            .peek()
            .map(|Reverse((_, k))| *k)
            .or_else(|| self.ready_rev.peek().map(|(_, k)| *k))
    }

    /// How many `--jobs` slots the task takes while it runs.
    fn weight(&self, key: &TaskKey) -> usize {
        self.heavy.get(key).copied().unwrap_or(1)
    }

    fn pop(&mut self) -> Option<TaskKey> {
        self.ready
            .pop()
            .map(|Reverse((_, k))| k)
            .or_else(|| self.ready_rev.pop().map(|(_, k)| k))
    }

    /// The next ready task and, if its stage is cheap, the cheap ready tasks that follow
    /// it, up to `n` in all, in the order [`State::pop`] gives them. A stage is cheap
    /// when its last task here ran under [`CHEAP`]: an expensive task is never held in
    /// a worker's run while another worker could start it.
    fn pop_run(&mut self, dag: &Dag, reverse: bool, n: usize) -> Vec<TaskKey> {
        let cheap = |st: &State, key: &TaskKey| {
            st.weight(key) == 1
                && dag
                    .get(key)
                    .and_then(|t| st.last_seconds.get(t.stage()))
                    .is_some_and(|&s| s < CHEAP.as_secs_f64())
        };
        let mut run: Vec<TaskKey> = self.pop().into_iter().collect();
        while run.len() < n && run.first().is_some_and(|k| cheap(self, k)) {
            match self.pop() {
                Some(k) if cheap(self, &k) => run.push(k),
                Some(k) => {
                    self.push(reverse, dag.position(&k).unwrap_or(0), k);
                    break;
                }
                None => break,
            }
        }
        run
    }

    /// Notes how long a task of `stage` ran, for [`State::pop_run`].
    fn ran(&mut self, stage: &str, ran: Duration) {
        match self.last_seconds.get_mut(stage) {
            Some(s) => *s = ran.as_secs_f64(),
            None => {
                self.last_seconds
                    .insert(stage.to_string(), ran.as_secs_f64());
            }
        }
    }

    /// Task `key` reads nothing more (it finished, failed or was skipped): the inputs it
    /// was the last reader of release their decoded values.
    fn read(&mut self, dag: &Dag, runner: &Runner, key: &TaskKey) {
        let Some(t) = dag.get(key) else {
            return;
        };
        for input in distinct(&t.fingerprint.inputs) {
            if let Some(n) = self.readers.get_mut(&input) {
                *n -= 1;
                if *n == 0 {
                    self.readers.remove(&input);
                    runner.decoded.release(&input);
                }
            }
        }
    }

    fn ready_len(&self) -> usize {
        self.ready.len() + self.ready_rev.len()
    }

    /// A task is recorded: its consumers may become ready.
    fn finish(&mut self, dag: &Dag, runner: &Runner, reverse: bool, key: TaskKey) {
        self.running -= 1;
        self.finished.insert(key);
        self.read(dag, runner, &key);
        for c in dag.consumers(&key) {
            if let Some(n) = self.waiting_on.get_mut(&c) {
                *n -= 1;
                if *n == 0 {
                    self.waiting_on.remove(&c);
                    self.push(reverse, dag.position(&c).unwrap_or(0), c);
                }
            }
        }
    }
}

impl Executor for LocalExecutor {
    fn execute(&self, dag: &Dag, runner: &Runner) -> Result<RunSummary> {
        let index = runner.cache().index();
        dag.check_earlier(index)?;
        let at = std::time::Instant::now();
        dag.register(index)?;
        tracing::debug!("register: {:.3} s", at.elapsed().as_secs_f64());

        // Cached means recorded *and* the artifact still hashes right.
        let at = std::time::Instant::now();
        let tasks: Vec<&crate::TaskSpec> = dag.tasks().collect();
        let mut pending: KeySet<TaskKey> = KeySet::default();
        let cached_among = runner.cached_among(&tasks, self.jobs)?;
        tracing::debug!("scan: {:.3} s", at.elapsed().as_secs_f64());
        for (t, cached) in tasks.iter().zip(cached_among) {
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
                stage: t.stage(),
                label: &t.label,
            });
        }

        let mut state = State {
            ready: BinaryHeap::new(),
            ready_rev: BinaryHeap::new(),
            waiting_on: KeyMap::default(),
            running: 0,
            stop: false,
            failures: Vec::new(),
            finished: KeySet::default(),
            last_seconds: HashMap::new(),
            slots: 0,
            heavy: self.heavy(dag, runner, &pending),
            readers: KeyMap::default(),
        };
        for t in dag.tasks().filter(|t| pending.contains(&t.key())) {
            // Distinct inputs: the graph has one edge per input task, however often it is read.
            let inputs = distinct(&t.fingerprint.inputs);
            let n = inputs.iter().filter(|i| pending.contains(i)).count();
            for i in inputs {
                *state.readers.entry(i).or_default() += 1;
            }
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
            skipped: dag.len() - runner.seen_among(dag),
        })
    }
}

impl LocalExecutor {
    /// The pending tasks that take more than one slot, clamped to `--jobs` (so a task
    /// wanting more cores than there are still runs, alone). Tasks of one template share
    /// their parameters, which are decoded once.
    fn heavy(
        &self,
        dag: &Dag,
        runner: &Runner,
        pending: &KeySet<TaskKey>,
    ) -> KeyMap<TaskKey, usize> {
        let mut seen: HashMap<(*const (), &str), usize> = HashMap::new();
        let mut heavy = KeyMap::default();
        for t in dag.tasks().filter(|t| pending.contains(&t.key())) {
            let shared = (t.fingerprint.params.as_ptr(), t.stage());
            let w = *seen
                .entry(shared)
                .or_insert_with(|| runner.registry().threads(t));
            if w > 1 {
                heavy.insert(t.key(), w.min(self.jobs));
            }
        }
        heavy
    }

    /// Takes ready tasks until none are left. Tasks of cheap stages it takes in runs (at
    /// most [`MAX_RUN`], and no more than its share of what is ready) and batches their
    /// claims and records (`runner/batch.rs`); any other task alone, recorded as soon as
    /// it is done.
    fn worker(&self, dag: &Dag, runner: &Runner, state: &Mutex<State>, wake: &Condvar) {
        let lock = || state.lock().unwrap_or_else(|p| p.into_inner());
        let mut staged = StagedRun::default();
        // The slots this worker's tasks take: a run of cheap tasks takes one.
        let mut mine = 0;
        loop {
            let keys = {
                let mut st = lock();
                if mine > 0 {
                    st.slots -= mine;
                    if mine > 1 {
                        wake.notify_all();
                    }
                    mine = 0;
                }
                loop {
                    if st.stop || runner.cancelled() {
                        st.stop = true;
                        wake.notify_all();
                        break Vec::new();
                    }
                    // The next task waits (and so does every later one: plan order is
                    // kept) until enough slots are free.
                    let fits = st
                        .peek()
                        .is_none_or(|k| st.slots + st.weight(&k) <= self.jobs);
                    let keys = if fits {
                        let n = (st.ready_len() / self.jobs).clamp(1, MAX_RUN);
                        st.pop_run(dag, self.reverse_ready, n)
                    } else {
                        Vec::new()
                    };
                    if !keys.is_empty() {
                        mine = keys.iter().map(|k| st.weight(k)).max().unwrap_or(1);
                        st.slots += mine;
                        st.running += keys.len();
                        break keys;
                    }
                    if !staged.is_empty() {
                        break keys; // nothing ready: record what is staged first
                    }
                    if st.running == 0 && st.slots == 0 {
                        wake.notify_all();
                        return;
                    }
                    st = wake
                        .wait_timeout(st, Duration::from_millis(200))
                        .map(|r| r.0)
                        .unwrap_or_else(|p| p.into_inner().0);
                }
            };
            if keys.is_empty() {
                let stop = lock().stop;
                self.flush(dag, runner, state, wake, &mut staged);
                if stop {
                    return;
                }
                continue;
            }
            let tasks: Vec<&TaskSpec> = keys.iter().filter_map(|k| dag.get(k)).collect();
            lock().running -= keys.len() - tasks.len();
            let holds = match runner.claim_run(&tasks, &mut staged) {
                Ok((recorded, holds)) => {
                    self.finished(dag, runner, state, wake, recorded);
                    holds
                }
                Err(e) => {
                    for key in runner.abandon(&mut staged) {
                        self.failed(dag, runner, state, key, &e);
                    }
                    for t in &tasks {
                        self.failed(dag, runner, state, t.key(), &e);
                    }
                    wake.notify_all();
                    continue;
                }
            };
            let mut holds = holds.into_iter();
            for task in &tasks {
                let key = task.key();
                let hold = holds.next().flatten();
                if lock().stop || runner.cancelled() {
                    // Taken but not started: give it back.
                    if hold.is_some() {
                        drop(hold);
                        let _ = runner.cache().index().release(&key, runner.owner());
                    }
                    lock().running -= 1;
                    continue;
                }
                match hold {
                    Some(hold) => match runner.compute_claimed(task, hold, &mut staged) {
                        Ok(ran) => {
                            lock().ran(task.stage(), ran);
                            if ran >= CHEAP || staged.is_due() {
                                self.flush(dag, runner, state, wake, &mut staged);
                            }
                        }
                        Err(e) => self.failed(dag, runner, state, key, &e),
                    },
                    // Done, held by another process, or computing in another thread.
                    None => match runner.ensure(task) {
                        Ok(_) => self.finished(dag, runner, state, wake, vec![key]),
                        Err(e) => self.failed(dag, runner, state, key, &e),
                    },
                }
                wake.notify_all();
            }
        }
    }

    /// Records the worker's staged results and releases their consumers.
    fn flush(
        &self,
        dag: &Dag,
        runner: &Runner,
        state: &Mutex<State>,
        wake: &Condvar,
        staged: &mut StagedRun,
    ) {
        match runner.flush(staged) {
            Ok(recorded) => self.finished(dag, runner, state, wake, recorded),
            Err(e) => {
                for key in runner.abandon(staged) {
                    self.failed(dag, runner, state, key, &e);
                }
                wake.notify_all();
            }
        }
    }

    fn finished(
        &self,
        dag: &Dag,
        runner: &Runner,
        state: &Mutex<State>,
        wake: &Condvar,
        keys: Vec<TaskKey>,
    ) {
        if keys.is_empty() {
            return;
        }
        let mut st = state.lock().unwrap_or_else(|p| p.into_inner());
        for key in keys {
            st.finish(dag, runner, self.reverse_ready, key);
        }
        wake.notify_all();
    }

    /// A task failed (or was interrupted): reported, and its dependents skipped.
    fn failed(&self, dag: &Dag, runner: &Runner, state: &Mutex<State>, key: TaskKey, e: &Error) {
        let mut st = state.lock().unwrap_or_else(|p| p.into_inner());
        st.running -= 1;
        st.read(dag, runner, &key);
        if matches!(e, Error::Interrupted) {
            st.stop = true;
            return;
        }
        let task = dag.get(&key);
        let label = task.map(|t| t.label.clone()).unwrap_or_default();
        let stage = task.map(|t| t.stage().to_string()).unwrap_or_default();
        let msg = match e {
            Error::Stage { source, .. } => source.chain(),
            other => other.to_string(),
        };
        tracing::error!(task = %key.short(), label = %label, "{}", headline(&msg));
        runner.count(key, &stage, |c| c.failed += 1);
        runner.reporter().event(&Event::Failed {
            key,
            stage: &stage,
            label: &label,
            error: &msg,
        });
        st.failures.push((label.clone(), msg));
        skip_dependents(dag, runner, &mut st, key, &label);
        if !self.keep_going {
            st.stop = true;
        }
    }
}

/// The distinct keys of `inputs`, in order: most tasks have one to three inputs, which a
/// scan deduplicates; a score table has tens of thousands.
fn distinct(inputs: &[TaskKey]) -> Vec<TaskKey> {
    let mut out: Vec<TaskKey> = Vec::with_capacity(inputs.len());
    if inputs.len() <= 8 {
        for k in inputs {
            if !out.contains(k) {
                out.push(*k);
            }
        }
    } else {
        let mut seen = HashSet::with_capacity(inputs.len());
        out.extend(inputs.iter().filter(|k| seen.insert(**k)));
    }
    out
}

/// The first line of a failure's message, for the log line written when it happens: the
/// whole message (a command's standard error, say) is in [`RunSummary::failures`], which
/// the binary prints once at the end.
pub(crate) fn headline(msg: &str) -> String {
    let mut lines = msg.lines();
    let first = lines.next().unwrap_or_default();
    if lines.next().is_some() {
        format!("{first} (the whole message follows at the end of the run)")
    } else {
        first.to_string()
    }
}

/// Marks every task downstream of a failed one as failed, so it never becomes ready.
fn skip_dependents(dag: &Dag, runner: &Runner, st: &mut State, failed: TaskKey, label: &str) {
    let mut stack = dag.consumers(&failed);
    while let Some(k) = stack.pop() {
        if st.waiting_on.remove(&k).is_some() {
            st.read(dag, runner, &k);
            if let Some(t) = dag.get(&k) {
                runner.count(k, t.stage(), |c| c.failed += 1);
                runner.reporter().event(&Event::Failed {
                    key: k,
                    stage: t.stage(),
                    label: &t.label,
                    error: &format!("skipped: input `{label}` failed"),
                });
            }
            stack.extend(dag.consumers(&k));
        }
    }
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use serde_json::{Value, json};

    use super::*;
    use crate::{Dep, Fingerprint, NullReporter, StageError, StageRegistry, TaskContext, TaskKind};

    /// Emits its `value` parameter.
    struct Const;
    impl TaskKind for Const {
        const NAME: &'static str = "const";
        const VERSION: &'static str = "1";
        type Params = Value;
        type Inputs = ();
        type Output = Value;
        fn run(&self, p: Value, _: (), _: &TaskContext<'_>) -> Result<Value, StageError> {
            Ok(p["value"].clone())
        }
    }

    /// Sums its inputs, read through `get_shared`, `get` and `bytes` in turn.
    struct Sum;
    impl TaskKind for Sum {
        const NAME: &'static str = "sum";
        const VERSION: &'static str = "1";
        type Params = Value;
        type Inputs = Vec<Dep<Value>>;
        type Output = Value;
        fn run(
            &self,
            _: Value,
            inputs: Vec<Dep<Value>>,
            ctx: &TaskContext<'_>,
        ) -> Result<Value, StageError> {
            let mut sum = 0;
            for (i, d) in inputs.iter().enumerate() {
                sum += match i % 3 {
                    0 => ctx.get_shared(d)?.as_u64(),
                    1 => ctx.get(d)?.as_u64(),
                    _ => String::from_utf8_lossy(ctx.bytes(d)?).parse().ok(),
                }
                .ok_or_else(|| StageError::msg("not a number"))?;
            }
            Ok(json!(sum))
        }
    }

    fn task(stage: &str, params: Value, inputs: Vec<TaskKey>) -> TaskSpec {
        TaskSpec::new(Fingerprint::new(stage, "1", params, inputs), stage)
    }

    /// A task of more than `EAGER_MAX` inputs reads each when asked, with the same values;
    /// and once the last reader of a task is done, what was decoded from it is released.
    #[test]
    fn many_inputs_are_read_on_demand_and_decoded_values_go_with_their_last_reader() {
        let mut registry = StageRegistry::new();
        registry.register(Const).register(Sum);
        let mut dag = Dag::new();
        let consts: Vec<TaskKey> = (0..20u64)
            .map(|i| {
                dag.add(task("const", json!({ "value": i }), vec![]))
                    .unwrap()
            })
            .collect();
        let few = dag
            .add(task("sum", json!(1), consts[..3].to_vec()))
            .unwrap();
        let many = dag.add(task("sum", json!(2), consts.clone())).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let cache = Arc::new(flow_cache::Cache::open(dir.path()).unwrap());
        let runner = Runner::new(cache, Arc::new(registry), Arc::new(NullReporter));
        let s = LocalExecutor::builder()
            .jobs(2)
            .build()
            .execute(&dag, &runner)
            .unwrap();
        assert_eq!((s.total().executed, s.not_run), (22, 0), "{s:?}");
        let out = |k: &TaskKey| runner.cached_artifact(k, "sum").unwrap().unwrap();
        assert_eq!(out(&few), b"3");
        assert_eq!(out(&many), b"190");
        assert_eq!(runner.decoded.len(), 0, "every reader is done");
    }

    /// A wave runs after the waves it reads: one whose earlier task has no result is
    /// refused before anything runs; once that task is cached it runs, reading it from the
    /// cache, and counts only its own tasks.
    #[test]
    fn a_wave_reads_earlier_waves_from_the_cache_and_refuses_to_run_before_them() {
        let mut registry = StageRegistry::new();
        registry.register(Const).register(Sum);
        let registry = Arc::new(registry);
        let dir = tempfile::tempdir().unwrap();
        let cache = Arc::new(flow_cache::Cache::open(dir.path()).unwrap());
        // A runner per wave, as `flow run` has.
        let runner = || Runner::new(cache.clone(), registry.clone(), Arc::new(NullReporter));
        let run = |dag: &Dag| {
            LocalExecutor::builder()
                .jobs(2)
                .build()
                .execute(dag, &runner())
        };

        let mut first = Dag::new();
        let seven = first
            .add(task("const", json!({ "value": 7 }), vec![]))
            .unwrap();
        let mut second = Dag::after(Arc::new(first.key_set()));
        // The shared task added again is the first wave's, not a node of this one.
        assert_eq!(
            second
                .add(task("const", json!({ "value": 7 }), vec![]))
                .unwrap(),
            seven
        );
        let sum = second
            .add(task("sum", json!(1), vec![seven, seven]))
            .unwrap();
        assert_eq!(second.len(), 1);
        match run(&second) {
            Err(Error::EarlierWave { count: 1, first }) => assert_eq!(first, seven.short()),
            other => panic!("ran before the wave it reads: {other:?}"),
        }
        assert_eq!(run(&first).unwrap().total().executed, 1);
        let s = run(&second).unwrap();
        assert_eq!((s.tasks, s.total().executed, s.not_run), (1, 1, 0), "{s:?}");
        assert_eq!(
            runner().cached_artifact(&sum, "sum").unwrap().unwrap(),
            b"14"
        );
    }
}
