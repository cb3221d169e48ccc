//! The coordinator: plans as the local executor does, but each ready task becomes an
//! element of a Slurm job array running `flow worker KEY`. Only this process opens the
//! index; it learns of finished work from completion markers and of the jobs' fate from
//! the queue.

use std::collections::{BTreeMap, HashMap, HashSet};
use std::time::{Duration, Instant};

use flow_cache::{Claim, JobRow, ResultRow, TaskKey};

use super::config::SlurmConfig;
use super::files::{Marker, Outcome, SlurmDir, TaskDescription, write_atomic};
use super::queue::{JobState, Queue, Seen, Submission, Terminal};
use crate::dag::Dag;
use crate::error::{Error, Result};
use crate::events::Event;
use crate::executor::{Executor, RunSummary};
use crate::fingerprint::TaskSpec;
use crate::runner::Runner;

/// Runs a task graph on a Slurm cluster: ready tasks are submitted with `sbatch` in job
/// arrays of up to [`SlurmConfig::array_size`], each element running
/// [`SlurmConfig::worker_command`] with its task key. The cache directory must be on a
/// filesystem every node sees; the index is opened only here.
///
/// - A task is done when its completion marker names an artifact that is in the store and
///   hashes right, never because the queue says `COMPLETED`.
/// - The queue (`squeue`, then `sacct`, then the job-completion log) tells whether a job
///   is alive. Each terminal state is reported by its Slurm name; a job that ends without
///   a marker is retried up to [`SlurmConfig::retries`] times, then its task fails.
/// - Job ids are journaled in the index: a coordinator killed and started again re-attaches
///   to the jobs still queued or running and records those that finished meanwhile.
/// - On cancellation (Ctrl-C) this run's jobs are cancelled with `scancel`.
#[derive(Debug, Clone)]
pub struct SlurmExecutor {
    cfg: SlurmConfig,
}

impl SlurmExecutor {
    /// An executor with this configuration.
    pub fn new(cfg: SlurmConfig) -> SlurmExecutor {
        SlurmExecutor { cfg }
    }
}

/// How often the coordinator looks for completion markers.
const TICK: Duration = Duration::from_millis(250);
/// How long a job may be absent from the queue and from accounting, without a marker,
/// before it is taken for lost.
const LOST_AFTER: Duration = Duration::from_secs(15);
/// How many times one task may hand back tasks it asked for before it is failed.
const MAX_ROUNDS: u32 = 64;

impl Executor for SlurmExecutor {
    fn execute(&self, dag: &Dag, runner: &Runner) -> Result<RunSummary> {
        Queue::check_available()?;
        let mut c = Coordinator::new(&self.cfg, dag, runner)?;
        let claims = crate::runner::Stop::default();
        let result = std::thread::scope(|s| {
            s.spawn(|| runner.keep_claims_fresh(&claims));
            let r = c.run();
            claims.stop();
            r
        });
        if let Err(e) = result {
            c.cancel_all();
            return Err(e);
        }
        Ok(c.summary(dag))
    }
}

/// A submitted task.
#[derive(Debug)]
struct Job {
    id: String,
    attempt: u32,
    started: bool,
    absent_since: Option<Instant>,
    warned: bool,
}

struct Coordinator<'a> {
    cfg: &'a SlurmConfig,
    runner: &'a Runner,
    dir: SlurmDir,
    queue: Queue,
    /// Every task this run manages: the plan, then tasks asked for at run time.
    specs: HashMap<TaskKey, TaskSpec>,
    /// Submission order: plan order, then discovery order.
    order: Vec<TaskKey>,
    planned: HashSet<TaskKey>,
    pending: HashSet<TaskKey>,
    done: HashSet<TaskKey>,
    failed: HashSet<TaskKey>,
    /// Tasks each task asked for at run time; its description lists their artifacts.
    needs: HashMap<TaskKey, Vec<TaskKey>>,
    dependents: HashMap<TaskKey, Vec<TaskKey>>,
    rounds: HashMap<TaskKey, u32>,
    jobs: HashMap<TaskKey, Job>,
    /// The attempt the next submission of a task is.
    next_attempt: HashMap<TaskKey, u32>,
    /// Claimed by another process: wait for its result.
    external: HashSet<TaskKey>,
    /// Jobs of a coordinator before this one, not yet re-attached.
    journal: HashMap<TaskKey, JobRow>,
    failures: Vec<(String, String)>,
    stop: bool,
    last_poll: Option<Instant>,
    last_submit: Option<Instant>,
    batch_seq: u32,
}

impl<'a> Coordinator<'a> {
    fn new(cfg: &'a SlurmConfig, dag: &Dag, runner: &'a Runner) -> Result<Coordinator<'a>> {
        let index = runner.cache().index();
        dag.check_earlier(index)?;
        dag.register(index)?;
        let dir = SlurmDir::new(runner.cache().root());
        dir.create()?;
        let mut c = Coordinator {
            cfg,
            runner,
            dir,
            queue: Queue::default(),
            specs: HashMap::new(),
            order: Vec::new(),
            planned: HashSet::new(),
            pending: HashSet::new(),
            done: HashSet::new(),
            failed: HashSet::new(),
            needs: HashMap::new(),
            dependents: HashMap::new(),
            rounds: HashMap::new(),
            jobs: HashMap::new(),
            next_attempt: HashMap::new(),
            external: HashSet::new(),
            journal: index
                .journaled_jobs()?
                .into_iter()
                .map(|r| (r.key, r))
                .collect(),
            failures: Vec::new(),
            stop: false,
            last_poll: None,
            last_submit: None,
            batch_seq: 0,
        };
        // The tasks of earlier waves it reads have results (checked above).
        c.done.extend(dag.earlier().copied());
        let mut cached = Vec::new();
        let tasks: Vec<&TaskSpec> = dag.tasks().collect();
        let verdicts = runner.cached_among(&tasks, scan_threads())?;
        for (t, is_cached) in tasks.into_iter().zip(verdicts) {
            c.planned.insert(t.key());
            if is_cached {
                runner.count(t.key(), t.stage(), |n| n.cached += 1);
                c.done.insert(t.key());
                cached.push(t);
            } else {
                c.pending.insert(t.key());
            }
            c.add_spec(t.clone());
        }
        runner.reporter().event(&Event::Planned {
            total: dag.len(),
            cached: cached.len(),
        });
        for t in cached {
            runner.reporter().event(&Event::Cached {
                key: t.key(),
                stage: t.stage(),
                label: &t.label,
            });
        }
        Ok(c)
    }

    fn add_spec(&mut self, spec: TaskSpec) {
        let key = spec.key();
        for i in &spec.fingerprint.inputs {
            self.dependents.entry(*i).or_default().push(key);
        }
        self.order.push(key);
        self.specs.insert(key, spec);
    }

    fn run(&mut self) -> Result<()> {
        loop {
            if self.runner.cancelled() {
                self.cancel_all();
                return Ok(());
            }
            self.reattach()?;
            self.harvest()?;
            self.wait_external()?;
            let poll_due = self
                .last_poll
                .is_none_or(|t| t.elapsed() >= self.cfg.poll_interval);
            if poll_due && !self.jobs.is_empty() {
                self.last_poll = Some(Instant::now());
                self.poll()?;
            }
            let submitted = if self.stop { 0 } else { self.submit_ready()? };
            if self.jobs.is_empty() && self.external.is_empty() && submitted == 0 {
                // Nothing queued, nothing running: harvest once more, then stop.
                return Ok(());
            }
            std::thread::sleep(TICK);
        }
    }

    fn ready(&self, key: &TaskKey) -> bool {
        self.pending.contains(key)
            && !self.jobs.contains_key(key)
            && !self.external.contains(key)
            && self.specs[key]
                .fingerprint
                .inputs
                .iter()
                .chain(self.needs.get(key).into_iter().flatten())
                .all(|i| self.done.contains(i))
    }

    /// Takes over the journaled jobs of ready tasks: a coordinator before this one
    /// submitted them, and they may still be queued, running or finished.
    fn reattach(&mut self) -> Result<()> {
        if self.journal.is_empty() {
            return Ok(());
        }
        let keys: Vec<TaskKey> = self
            .journal
            .keys()
            .filter(|k| self.ready(k))
            .copied()
            .collect();
        for key in keys {
            let Some(row) = self.journal.remove(&key) else {
                continue;
            };
            if !self.claim(&key)? {
                continue;
            }
            tracing::info!(
                task = %key.short(),
                label = %self.specs[&key].label,
                "re-attached to Slurm job {}",
                row.job
            );
            self.next_attempt.insert(key, row.attempt + 1);
            self.jobs.insert(
                key,
                Job {
                    id: row.job,
                    attempt: row.attempt,
                    started: false,
                    absent_since: None,
                    warned: false,
                },
            );
        }
        Ok(())
    }

    /// Claims a task in the index before it is submitted, so another `flow run` on this
    /// cache does not compute it too. `false` if it is done or someone else computes it.
    fn claim(&mut self, key: &TaskKey) -> Result<bool> {
        let index = self.runner.cache().index();
        match index.claim(key, self.runner.owner())? {
            Claim::Acquired => Ok(true),
            Claim::Done => {
                self.finish_cached(key)?;
                Ok(false)
            }
            Claim::HeldBy(holder) => {
                tracing::debug!(task = %key.short(), ?holder, "computed by another process");
                self.external.insert(*key);
                Ok(false)
            }
        }
    }

    fn finish_cached(&mut self, key: &TaskKey) -> Result<()> {
        let spec = &self.specs[key];
        if self.runner.cached_artifact(key, &spec.label)?.is_none() {
            return Ok(()); // forgotten as corrupt: stays pending
        }
        self.runner.count(*key, spec.stage(), |c| c.cached += 1);
        self.runner.reporter().event(&Event::Cached {
            key: *key,
            stage: spec.stage(),
            label: &spec.label,
        });
        self.pending.remove(key);
        self.done.insert(*key);
        Ok(())
    }

    fn wait_external(&mut self) -> Result<()> {
        let keys: Vec<TaskKey> = self.external.iter().copied().collect();
        for key in keys {
            let index = self.runner.cache().index();
            if index.result(&key)?.is_some() {
                self.external.remove(&key);
                self.finish_cached(&key)?;
            } else if let Claim::Acquired = index.claim(&key, self.runner.owner())? {
                self.external.remove(&key); // its holder died: ours to submit
                index.release(&key, self.runner.owner())?;
            }
        }
        Ok(())
    }

    /// Reads the completion markers of submitted tasks. Done and handed-back tasks are
    /// taken at once; a failure waits for the queue to say how the job ended.
    fn harvest(&mut self) -> Result<()> {
        let keys: Vec<TaskKey> = self.jobs.keys().copied().collect();
        for key in keys {
            if let Some(m) = self.marker_of(&key)?
                && !matches!(m.outcome, Outcome::Failed { .. })
            {
                self.take_marker(&key, m)?;
            }
        }
        Ok(())
    }

    /// The marker of a submitted task, if it is this job's.
    fn marker_of(&self, key: &TaskKey) -> Result<Option<Marker>> {
        let Some(m) = self.dir.read_marker(key)? else {
            return Ok(None);
        };
        let job = &self.jobs[key];
        match &m.job {
            // Another job of the task finished it (one a killed coordinator submitted and
            // never journaled): its verified result is the task's result.
            Some(j)
                if *j != job.id
                    && matches!(&m.outcome, Outcome::Done { artifact, .. }
                        if self.runner.cache().get(artifact).is_ok()) =>
            {
                tracing::debug!(task = %key.short(), "job {j} finished the task of job {}", job.id);
                Ok(Some(m))
            }
            Some(j) if *j != job.id => {
                tracing::debug!(task = %key.short(), "ignoring the marker of job {j}, not {}", job.id);
                Ok(None)
            }
            _ => Ok(Some(m)),
        }
    }

    fn take_marker(&mut self, key: &TaskKey, m: Marker) -> Result<()> {
        let Some(job) = self.jobs.remove(key) else {
            return Ok(());
        };
        let spec = self.specs[key].clone();
        let index = self.runner.cache().index();
        match m.outcome {
            Outcome::Done {
                artifact,
                size,
                started,
                finished,
            } => {
                if let Err(e) = self.runner.cache().get(&artifact) {
                    self.jobs.insert(*key, job);
                    let id = self.jobs[key].id.clone();
                    return self.job_failed(
                        key,
                        &format!("job {id} wrote a completion marker, but its artifact: {e}"),
                    );
                }
                index.record(&ResultRow {
                    key: *key,
                    stage: spec.stage().to_string(),
                    label: spec.label.clone(),
                    artifact,
                    size,
                    started,
                    finished,
                    host: m.host,
                    pid: m.pid,
                })?;
                index.release(key, self.runner.owner())?;
                index.unjournal_jobs(&[*key])?;
                self.dir.clear(key);
                if !job.started {
                    self.started_event(&spec);
                }
                self.runner.count(*key, spec.stage(), |c| c.executed += 1);
                self.runner.reporter().event(&Event::Finished {
                    key: *key,
                    stage: spec.stage(),
                    label: &spec.label,
                    seconds: (finished - started).max(0.0),
                });
                self.pending.remove(key);
                self.done.insert(*key);
            }
            Outcome::Needs { tasks } => {
                index.unjournal_jobs(&[*key])?;
                self.dir.clear_marker(key);
                let round = self.rounds.entry(*key).or_default();
                *round += 1;
                if *round > MAX_ROUNDS {
                    return self.fail(
                        key,
                        format!("asked for tasks at run time more than {MAX_ROUNDS} times"),
                    );
                }
                for t in tasks {
                    let need = t.spec();
                    self.add_needed(key, need)?;
                }
            }
            Outcome::Failed { error } => {
                self.jobs.insert(*key, job);
                let id = self.jobs[key].id.clone();
                self.job_failed(key, &format!("Slurm job {id}: {error}"))?;
            }
        }
        Ok(())
    }

    /// A task `parent` asked for at run time: registered (so the live run holds it),
    /// scheduled unless it is cached, and listed in `parent`'s next description.
    fn add_needed(&mut self, parent: &TaskKey, need: TaskSpec) -> Result<()> {
        let key = need.key();
        let index = self.runner.cache().index();
        index.register(&[need.to_row()])?;
        self.needs.entry(*parent).or_default().push(key);
        self.dependents.entry(key).or_default().push(*parent);
        if self.specs.contains_key(&key) {
            return Ok(());
        }
        self.runner.reporter().event(&Event::Discovered { key });
        // Its own inputs: done, or known to the index (then scheduled too).
        let inputs = need.fingerprint.inputs.clone();
        self.add_spec(need.clone());
        if self.runner.cached_artifact(&key, &need.label)?.is_some() {
            self.runner.count(key, need.stage(), |c| c.cached += 1);
            self.done.insert(key);
            return Ok(());
        }
        self.pending.insert(key);
        for i in inputs {
            if self.specs.contains_key(&i) {
                continue;
            }
            match index.task(&i)? {
                Some(row) => {
                    let spec = TaskSpec::from_row(&row)?;
                    self.add_needed(&key, spec)?;
                }
                None => {
                    return self.fail(&key, format!("needs input {}, which is unknown", i.short()));
                }
            }
        }
        Ok(())
    }

    /// Asks the queue about every submitted task without a marker.
    fn poll(&mut self) -> Result<()> {
        let ids: Vec<String> = self.jobs.values().map(|j| j.id.clone()).collect();
        let states = self.queue.states(&ids)?;
        let keys: Vec<TaskKey> = self.jobs.keys().copied().collect();
        for key in keys {
            let id = self.jobs[&key].id.clone();
            match states.get(&id) {
                Some(Seen {
                    state: JobState::Running,
                    ..
                }) => {
                    let job = self.jobs.get_mut(&key).expect("job");
                    job.absent_since = None;
                    if !job.started {
                        job.started = true;
                        let spec = self.specs[&key].clone();
                        self.started_event(&spec);
                    }
                }
                Some(Seen {
                    state: JobState::Queued(_),
                    ..
                }) => {
                    self.jobs.get_mut(&key).expect("job").absent_since = None;
                }
                Some(Seen {
                    state: JobState::Unknown(s),
                    ..
                }) => {
                    let job = self.jobs.get_mut(&key).expect("job");
                    job.absent_since = None;
                    if !job.warned {
                        job.warned = true;
                        tracing::warn!(
                            "Slurm job {id} is in state `{s}`, which flow does not know; \
                             waiting for it to end"
                        );
                    }
                }
                Some(Seen {
                    state: JobState::Ended(t),
                    exit,
                }) => {
                    let (t, exit) = (*t, exit.clone());
                    self.ended(&key, t, exit.as_deref())?;
                }
                None => {
                    let job = self.jobs.get_mut(&key).expect("job");
                    let since = *job.absent_since.get_or_insert_with(Instant::now);
                    if since.elapsed() >= LOST_AFTER.max(self.cfg.poll_interval * 3) {
                        if let Some(m) = self.marker_of(&key)? {
                            self.ended_with_marker(&key, m, None, None)?;
                        } else {
                            self.job_failed(
                                &key,
                                &format!(
                                    "Slurm job {id} is in neither the queue nor accounting, \
                                     and left no completion marker (state unknown)"
                                ),
                            )?;
                        }
                    }
                }
            }
        }
        Ok(())
    }

    /// A job the queue says ended: its marker decides, whatever the state.
    fn ended(&mut self, key: &TaskKey, t: Terminal, exit: Option<&str>) -> Result<()> {
        let id = self.jobs[key].id.clone();
        match self.marker_of(key)? {
            Some(m) => self.ended_with_marker(key, m, Some(t), exit),
            None => {
                let what = match t {
                    Terminal::Completed => "but left no completion marker".to_string(),
                    _ => format!("before its task finished{}", exit_text(exit)),
                };
                self.job_failed(key, &format!("Slurm job {id} {} {what}", t.name()))
            }
        }
    }

    fn ended_with_marker(
        &mut self,
        key: &TaskKey,
        m: Marker,
        t: Option<Terminal>,
        exit: Option<&str>,
    ) -> Result<()> {
        let id = self.jobs[key].id.clone();
        match &m.outcome {
            Outcome::Failed { error } => {
                let state = t.map_or("ended", Terminal::name);
                self.job_failed(
                    key,
                    &format!("Slurm job {id} {state}{}: {error}", exit_text(exit)),
                )
            }
            _ => self.take_marker(key, m),
        }
    }

    /// One attempt failed: submit again while retries last, else fail the task.
    fn job_failed(&mut self, key: &TaskKey, msg: &str) -> Result<()> {
        let Some(job) = self.jobs.remove(key) else {
            return Ok(());
        };
        let index = self.runner.cache().index();
        index.unjournal_jobs(&[*key])?;
        self.dir.clear_marker(key);
        let label = self.specs[key].label.clone();
        if let Some(gone) = self.missing_input(key)? {
            // Another attempt would read the same missing bytes: fail once, and forget
            // the input's result so the next run computes it again.
            index.forget(&gone)?;
            let what = self
                .specs
                .get(&gone)
                .map_or_else(|| gone.short(), |s| format!("`{}`", s.label));
            return self.fail(
                key,
                format!(
                    "{msg}; its input {what} ({}) is no longer in the cache's store (deleted, \
                     or corrupt), so the job was not submitted again; run again to compute \
                     the input anew",
                    gone.short()
                ),
            );
        }
        let tries = self.cfg.retries + 1;
        if job.attempt < tries {
            tracing::warn!(
                task = %key.short(),
                "`{label}`: {msg}; submitting it again (attempt {} of {tries})",
                job.attempt + 1
            );
            self.next_attempt.insert(*key, job.attempt + 1);
            return Ok(());
        }
        let attempts = if tries > 1 {
            format!(" (after {tries} attempts)")
        } else {
            String::new()
        };
        let log = self.dir.log(&job.id);
        let log = if log.is_file() {
            format!("; its log: {}", log.display())
        } else {
            format!("; it left no log at {}", log.display())
        };
        self.fail(key, format!("{msg}{attempts}{log}"))
    }

    /// The first input of `key` (planned or asked for) whose recorded artifact is not in
    /// the store, or no longer hashes right.
    fn missing_input(&self, key: &TaskKey) -> Result<Option<TaskKey>> {
        let index = self.runner.cache().index();
        for i in self.specs[key]
            .fingerprint
            .inputs
            .iter()
            .chain(self.needs.get(key).into_iter().flatten())
        {
            let Some(row) = index.result(i)? else {
                return Ok(Some(*i));
            };
            match self.runner.cache().get(&row.artifact) {
                Ok(_) => {}
                Err(flow_cache::Error::Missing(_) | flow_cache::Error::Corrupt { .. }) => {
                    return Ok(Some(*i));
                }
                Err(e) => return Err(e.into()),
            }
        }
        Ok(None)
    }

    /// Fails a task for good, and everything that needs it.
    fn fail(&mut self, key: &TaskKey, msg: String) -> Result<()> {
        let spec = self.specs[key].clone();
        let index = self.runner.cache().index();
        index.release(key, self.runner.owner())?;
        tracing::error!(task = %key.short(), label = %spec.label, "{}", crate::executor::headline(&msg));
        self.runner.count(*key, spec.stage(), |c| c.failed += 1);
        self.runner.reporter().event(&Event::Failed {
            key: *key,
            stage: spec.stage(),
            label: &spec.label,
            error: &msg,
        });
        self.failures.push((spec.label.clone(), msg));
        self.pending.remove(key);
        self.failed.insert(*key);
        let mut stack: Vec<TaskKey> = self.dependents.get(key).cloned().unwrap_or_default();
        while let Some(k) = stack.pop() {
            if !self.pending.contains(&k) || self.jobs.contains_key(&k) {
                continue;
            }
            let t = self.specs[&k].clone();
            self.pending.remove(&k);
            self.failed.insert(k);
            self.runner.count(k, t.stage(), |c| c.failed += 1);
            self.runner.reporter().event(&Event::Failed {
                key: k,
                stage: t.stage(),
                label: &t.label,
                error: &format!("skipped: input `{}` failed", spec.label),
            });
            stack.extend(self.dependents.get(&k).cloned().unwrap_or_default());
        }
        if !self.cfg.keep_going {
            self.stop = true;
        }
        Ok(())
    }

    fn started_event(&self, spec: &TaskSpec) {
        self.runner.reporter().event(&Event::Started {
            key: spec.key(),
            stage: spec.stage(),
            label: &spec.label,
        });
    }

    /// Submits ready tasks, grouped by stage into job arrays, as room under
    /// [`SlurmConfig::max_jobs`] allows. Returns how many tasks were submitted.
    fn submit_ready(&mut self) -> Result<usize> {
        let room = self.cfg.max_jobs.saturating_sub(self.jobs.len());
        if room == 0 {
            return Ok(0);
        }
        let ready: Vec<TaskKey> = self
            .order
            .iter()
            .filter(|k| self.ready(k))
            .copied()
            .collect();
        let mut by_stage: BTreeMap<Group, Vec<TaskKey>> = BTreeMap::new();
        let mut taken = 0;
        let mut local = Vec::new();
        for key in ready {
            if self.runner.registry().local(&self.specs[&key]) {
                local.push(key);
                continue;
            }
            if taken == room {
                break;
            }
            // A marker of a job this run never journaled (killed between sbatch and the
            // journal): its finished work counts.
            if let Some(m) = self.dir.read_marker(&key)?
                && let Outcome::Done { artifact, .. } = &m.outcome
                && self.runner.cache().get(artifact).is_ok()
                && self.claim(&key)?
            {
                self.jobs.insert(
                    key,
                    Job {
                        id: m.job.clone().unwrap_or_default(),
                        attempt: 1,
                        started: false,
                        absent_since: None,
                        warned: false,
                    },
                );
                self.take_marker(&key, m)?;
                continue;
            }
            if !self.claim(&key)? {
                continue;
            }
            let spec = &self.specs[&key];
            let registry = self.runner.registry();
            let group = Group {
                stage: spec.stage().to_string(),
                variant: registry.variant(spec),
                threads: registry.threads(spec),
            };
            by_stage.entry(group).or_default().push(key);
            taken += 1;
        }
        let mut submitted = 0;
        for key in local {
            if self.stop || self.runner.cancelled() {
                break;
            }
            self.run_local(&key)?;
            submitted += 1;
        }
        for (stage, keys) in by_stage {
            for chunk in keys.chunks(self.cfg.array_size.max(1)) {
                if self.stop {
                    for k in chunk {
                        self.runner
                            .cache()
                            .index()
                            .release(k, self.runner.owner())?;
                    }
                    continue;
                }
                submitted += self.submit(&stage, chunk)?;
            }
        }
        Ok(submitted)
    }

    /// Computes a cheap task ([`crate::TaskKind::local`]) in this process, as Snakemake
    /// runs its `localrules`: a job of its own would cost more than the task.
    fn run_local(&mut self, key: &TaskKey) -> Result<()> {
        let spec = self.specs[key].clone();
        match self.runner.ensure(&spec) {
            Ok(_) => {
                self.pending.remove(key);
                self.done.insert(*key);
                Ok(())
            }
            Err(Error::Interrupted) => Ok(()),
            Err(Error::Stage { source, .. }) => self.fail(key, source.chain()),
            Err(e) => self.fail(key, e.to_string()),
        }
    }

    fn description(&self, key: &TaskKey) -> Result<TaskDescription> {
        let spec = &self.specs[key];
        let index = self.runner.cache().index();
        let mut artifacts = BTreeMap::new();
        for i in spec
            .fingerprint
            .inputs
            .iter()
            .chain(self.needs.get(key).into_iter().flatten())
        {
            let row = index.result(i)?.ok_or_else(|| {
                Error::Slurm(format!(
                    "input {} of `{}` has no result",
                    i.short(),
                    spec.label
                ))
            })?;
            // The worker reads its inputs from the shared store's files.
            self.runner.cache().to_file(&row.artifact)?;
            artifacts.insert(*i, row.artifact);
        }
        Ok(TaskDescription {
            key: *key,
            label: spec.label.clone(),
            ah: spec.ah.clone(),
            fingerprint: spec.fingerprint.clone(),
            artifacts,
        })
    }

    /// One job array for `keys` (all of one stage, variant and thread count).
    fn submit(&mut self, group: &Group, keys: &[TaskKey]) -> Result<usize> {
        let stage = match &group.variant {
            Some(v) => format!("{}.{v}", group.stage),
            None => group.stage.clone(),
        };
        let stage = stage.as_str();
        for k in keys {
            let d = self.description(k)?;
            self.dir.write_description(&d)?;
            self.dir.clear_marker(k);
        }
        self.batch_seq += 1;
        let me = self.runner.owner();
        let batch = format!(
            "{}-{}-{}-{}",
            stage,
            me.pid,
            flow_cache::now() as u64,
            self.batch_seq
        );
        let list = self.dir.batches().join(format!("{batch}.keys"));
        let script = self.dir.batches().join(format!("{batch}.sh"));
        let lines: String = keys.iter().map(|k| k.to_hex() + "\n").collect();
        write_atomic(&list, lines.as_bytes())?;
        write_atomic(
            &script,
            job_script(&self.cfg.worker_command, &list, stage, keys.len()).as_bytes(),
        )?;
        if let Some(t) = self.last_submit {
            let wait = self.cfg.submit_interval.saturating_sub(t.elapsed());
            std::thread::sleep(wait);
        }
        self.last_submit = Some(Instant::now());
        let mut resources = self
            .cfg
            .resources_of_variant(&group.stage, group.variant.as_deref());
        if resources.cpus.is_none() && group.threads > 1 {
            // A task of several threads ([`crate::TaskKind::threads`]) gets its cores.
            resources.cpus = u32::try_from(group.threads).ok();
        }
        let output = self.dir.log_pattern();
        let name = format!("flow-{stage}");
        let submitted = self.queue.submit(&Submission {
            name: &name,
            script: &script,
            n: keys.len(),
            output: &output,
            partition: self.cfg.partition.as_deref(),
            account: self.cfg.account.as_deref(),
            resources: &resources,
            extra: &self.cfg.sbatch_args,
        });
        let base = match submitted {
            Ok(id) => id,
            Err(e) => {
                let msg = e.to_string();
                for k in keys {
                    self.fail(k, msg.clone())?;
                }
                self.stop = true;
                return Ok(0);
            }
        };
        let rows: Vec<JobRow> = keys
            .iter()
            .enumerate()
            .map(|(i, k)| JobRow {
                key: *k,
                job: format!("{base}_{i}"),
                attempt: self.next_attempt.get(k).copied().unwrap_or(1),
            })
            .collect();
        self.runner.cache().index().journal_jobs(&rows)?;
        tracing::info!(
            "submitted {} `{stage}` task{} as Slurm job array {base}",
            keys.len(),
            if keys.len() == 1 { "" } else { "s" }
        );
        for r in rows {
            self.jobs.insert(
                r.key,
                Job {
                    id: r.job,
                    attempt: r.attempt,
                    started: false,
                    absent_since: None,
                    warned: false,
                },
            );
        }
        Ok(keys.len())
    }

    /// Ctrl-C: `scancel` this run's jobs and give their tasks back.
    fn cancel_all(&mut self) {
        if self.jobs.is_empty() {
            return;
        }
        let ids: Vec<String> = self.jobs.values().map(|j| j.id.clone()).collect();
        tracing::warn!("cancelling {} Slurm jobs of this run", ids.len());
        self.queue.cancel(&ids);
        let keys: Vec<TaskKey> = self.jobs.keys().copied().collect();
        let index = self.runner.cache().index();
        let _ = index.unjournal_jobs(&keys);
        for k in &keys {
            let _ = index.release(k, self.runner.owner());
        }
        self.jobs.clear();
    }

    fn summary(&self, dag: &Dag) -> RunSummary {
        let stages = self.runner.counts();
        let touched: usize = stages
            .values()
            .map(|c| c.cached + c.executed + c.failed)
            .sum();
        RunSummary {
            tasks: touched.max(dag.len()),
            stages,
            failures: self.failures.clone(),
            interrupted: self.runner.cancelled(),
            not_run: self
                .planned
                .iter()
                .filter(|k| !self.done.contains(k) && !self.failed.contains(k))
                .count(),
            skipped: dag.len() - self.runner.seen_among(dag),
        }
    }
}

/// Tasks submitted in one job array: one stage, one resource variant, one thread count.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
struct Group {
    stage: String,
    variant: Option<String>,
    threads: usize,
}

fn exit_text(exit: Option<&str>) -> String {
    match exit {
        Some(e) if e != "0:0" => format!(" (exit code {e})"),
        _ => String::new(),
    }
}

/// The batch script of one job array: element `i` runs the worker on line `i + 1` of the
/// key list.
fn job_script(worker: &[String], list: &std::path::Path, stage: &str, n: usize) -> String {
    let cmd: Vec<String> = worker.iter().map(|w| shell_quote(w)).collect();
    format!(
        "#!/bin/sh\n\
         # flow: {n} `{stage}` task(s), one per array element\n\
         key=$(sed -n \"$((${{SLURM_ARRAY_TASK_ID:-0}} + 1))p\" {list})\n\
         exec {cmd} \"$key\"\n",
        list = shell_quote(&list.display().to_string()),
        cmd = cmd.join(" ")
    )
}

fn shell_quote(s: &str) -> String {
    if !s.is_empty()
        && s.bytes()
            .all(|b| b.is_ascii_alphanumeric() || b"/._-=+:,@".contains(&b))
    {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', "'\\''"))
    }
}

/// Threads for the scan of what is cached: the coordinator's own machine checks the
/// shared store, so as many as it has cores.
fn scan_threads() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

#[cfg(test)]
mod tests {
    use super::super::config::Resources;
    use super::*;

    #[test]
    fn the_job_script_picks_its_line_and_quotes_paths() {
        let s = job_script(
            &["/opt/my flow/flow".into(), "worker".into()],
            std::path::Path::new("/c/slurm/batches/b.keys"),
            "train",
            3,
        );
        assert!(
            s.contains("sed -n \"$((${SLURM_ARRAY_TASK_ID:-0} + 1))p\" /c/slurm/batches/b.keys"),
            "{s}"
        );
        assert!(
            s.contains("exec '/opt/my flow/flow' worker \"$key\""),
            "{s}"
        );
        assert_eq!(shell_quote("it's"), "'it'\\''s'");
    }

    /// `--cache cs3 --sbatch-arg=--chdir=/tmp`: the job starts in another folder, so the
    /// key list its script reads, the script and its log must all be absolute.
    #[test]
    fn a_relative_cache_gives_a_job_only_absolute_paths() {
        let dir = SlurmDir::new(std::path::Path::new("cs3"));
        let root = std::env::current_dir().unwrap().join("cs3").join("slurm");
        let list = dir.batches().join("b.keys");
        let script = dir.batches().join("b.sh");
        let s = job_script(
            &[
                "/opt/flow".into(),
                "worker".into(),
                "--cache".into(),
                "/abs/cs3".into(),
            ],
            &list,
            "train",
            2,
        );
        let sed = s
            .lines()
            .find(|l| l.starts_with("key="))
            .unwrap_or_else(|| panic!("no key line in {s}"));
        let quoted = shell_quote(&root.join("batches/b.keys").display().to_string());
        assert!(sed.ends_with(&format!("p\" {quoted})")), "{s}");
        let extra = ["--chdir=/tmp".to_string()];
        let args = Queue::sbatch_args(&Submission {
            name: "flow-train",
            script: &script,
            n: 2,
            output: &dir.log_pattern(),
            partition: None,
            account: None,
            resources: &Resources::default(),
            extra: &extra,
        });
        let output = format!("--output={}", root.join("logs/%A_%a.out").display());
        assert!(args.contains(&output), "{args:?}");
        assert_eq!(
            args.last(),
            Some(&root.join("batches/b.sh").display().to_string())
        );
        assert_eq!(dir.log("12_3"), root.join("logs/12_3.out"));
    }
}
