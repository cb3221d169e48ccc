use std::collections::BTreeMap;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

use flow_cache::{Cache, Checked, Claim, ContentHash, KeySet, Owner, ResultRow, Staged, TaskKey};

use crate::context::{Host, TaskContext};
use crate::counts::StageCounts;
use crate::error::{Error, Result};
use crate::events::{Event, Reporter};
use crate::fingerprint::TaskSpec;
use crate::registry::StageRegistry;

mod batch;
pub(crate) use batch::{CHEAP, MAX_RUN, StagedRun};

/// How a task's artifact was obtained.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    /// Read from the cache (possibly after waiting for another process to finish it).
    Cached,
    /// Computed by this process.
    Executed,
}

/// Computes single tasks against a cache: the piece every executor shares, and all a
/// `flow worker` process needs.
pub struct Runner {
    cache: Arc<Cache>,
    registry: Arc<StageRegistry>,
    owner: Owner,
    cancel: Arc<AtomicBool>,
    reporter: Arc<dyn Reporter>,
    counts: Mutex<Counts>,
    /// Keys some thread of this process is computing: claims in the index tell processes
    /// apart, this tells threads apart (two retrains may ask for one training at once).
    in_flight: Mutex<KeySet<TaskKey>>,
    in_flight_done: Condvar,
    /// When set, tasks asked for at run time that are not cached are not computed here but
    /// collected, and the asking task fails with [`Error::Deferred`]: a cluster worker
    /// hands them back to its coordinator, which runs them and then the task again.
    deferred: Option<Mutex<Vec<TaskSpec>>>,
    /// Inputs decoded once per process ([`crate::TaskContext::get_shared`]).
    pub(crate) decoded: crate::decoded::Decoded,
    /// Results computed here and staged, not yet recorded (`runner/batch.rs`), with
    /// their hashes: what this process's other threads read meanwhile.
    unrecorded: Mutex<batch::Unrecorded>,
}

#[derive(Default)]
struct Counts {
    seen: KeySet<TaskKey>,
    per_stage: BTreeMap<String, StageCounts>,
}

impl std::fmt::Debug for Runner {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Runner")
            .field("cache", &self.cache.root())
            .field("owner", &self.owner)
            .finish()
    }
}

/// How often a waiting process polls for a task another process is computing.
const POLL: Duration = Duration::from_millis(100);

/// How often a running process refreshes its claims.
const HEARTBEAT: Duration = Duration::from_secs(10);

/// Tells a [`Runner::keep_claims_fresh`] loop to end.
#[derive(Debug, Default)]
pub struct Stop {
    stopped: Mutex<bool>,
    signal: Condvar,
}

impl Stop {
    /// Ends the loop now.
    pub fn stop(&self) {
        *self.stopped.lock().unwrap_or_else(|p| p.into_inner()) = true;
        self.signal.notify_all();
    }

    /// Waits up to `timeout`; whether the loop should end.
    fn wait(&self, timeout: Duration) -> bool {
        let stopped = self.stopped.lock().unwrap_or_else(|p| p.into_inner());
        let (stopped, _) = self
            .signal
            .wait_timeout_while(stopped, timeout, |s| !*s)
            .unwrap_or_else(|p| p.into_inner());
        *stopped
    }
}

impl Runner {
    /// A runner for this process.
    pub fn new(
        cache: Arc<Cache>,
        registry: Arc<StageRegistry>,
        reporter: Arc<dyn Reporter>,
    ) -> Runner {
        crate::context::sweep_dead_scratch(cache.root());
        Runner {
            cache,
            registry,
            owner: Owner::current(),
            cancel: Arc::new(AtomicBool::new(false)),
            reporter,
            counts: Mutex::new(Counts::default()),
            in_flight: Mutex::new(KeySet::default()),
            in_flight_done: Condvar::new(),
            deferred: None,
            decoded: Default::default(),
            unrecorded: Default::default(),
        }
    }

    /// Defers tasks asked for at run time that are not cached instead of computing them
    /// (see [`Runner::deferred`]).
    pub fn deferring_dynamic(mut self) -> Runner {
        self.deferred = Some(Mutex::new(Vec::new()));
        self
    }

    /// The tasks deferred so far, in the order they were asked for.
    pub fn deferred(&self) -> Vec<TaskSpec> {
        self.deferred.as_ref().map_or_else(Vec::new, |d| {
            d.lock().unwrap_or_else(|p| p.into_inner()).clone()
        })
    }

    /// Uses an external cancellation flag (set by a Ctrl-C handler).
    pub fn with_cancel(mut self, cancel: Arc<AtomicBool>) -> Runner {
        self.cancel = cancel;
        self
    }

    /// Uses another claim identity (tests simulate a second process with it).
    pub fn with_owner(mut self, owner: Owner) -> Runner {
        self.owner = owner;
        self
    }

    /// The cache.
    pub fn cache(&self) -> &Cache {
        &self.cache
    }

    /// The registry.
    pub fn registry(&self) -> &StageRegistry {
        &self.registry
    }

    /// The process identity used for claims.
    pub fn owner(&self) -> &Owner {
        &self.owner
    }

    /// Whether cancellation was requested.
    pub fn cancelled(&self) -> bool {
        self.cancel.load(Ordering::SeqCst)
    }

    pub(crate) fn reporter(&self) -> &dyn Reporter {
        self.reporter.as_ref()
    }

    pub(crate) fn count(&self, key: TaskKey, stage: &str, f: impl FnOnce(&mut StageCounts)) {
        let mut c = self.counts.lock().unwrap_or_else(|p| p.into_inner());
        if c.seen.insert(key) {
            // The name is allocated once per stage, not once per task.
            if !c.per_stage.contains_key(stage) {
                c.per_stage
                    .insert(stage.to_string(), StageCounts::default());
            }
            if let Some(counts) = c.per_stage.get_mut(stage) {
                f(counts);
            }
        }
    }

    /// How many tasks of `dag` were counted (cached, run or failed).
    pub(crate) fn seen_among(&self, dag: &crate::Dag) -> usize {
        let c = self.counts.lock().unwrap_or_else(|p| p.into_inner());
        dag.tasks().filter(|t| c.seen.contains(&t.key())).count()
    }

    pub(crate) fn counts(&self) -> BTreeMap<String, StageCounts> {
        self.counts
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .per_stage
            .clone()
    }

    /// Runs the task registered under `key` in the index: what `flow worker KEY` does.
    pub fn run_key(&self, key: &TaskKey) -> Result<Outcome> {
        let row = self
            .cache
            .index()
            .task(key)?
            .ok_or_else(|| Error::UnknownTask(key.short()))?;
        let spec = TaskSpec::from_row(&row)?;
        self.ensure(&spec).map(|(_, o)| o)
    }

    /// Refreshes this process's claims every [`HEARTBEAT`] until `stop` is signalled, so
    /// other hosts do not take them over. Run it on a thread of its own beside any
    /// computation; it returns as soon as `stop` is signalled, so a run that has
    /// nothing to compute does not wait out a poll.
    pub fn keep_claims_fresh(&self, stop: &Stop) {
        while !stop.wait(HEARTBEAT) {
            if let Err(e) = self.cache.index().heartbeat(&self.owner) {
                tracing::warn!("heartbeat: {e}");
            }
        }
    }

    /// Records bytes from outside the cache (a data file) as the artifact of `spec`, with
    /// the same write-sync-rename-record path as computed artifacts. A no-op when a
    /// verified artifact is already recorded.
    pub fn ingest(&self, spec: &TaskSpec, bytes: &[u8]) -> Result<()> {
        self.cache.index().register(&[spec.to_row()])?;
        if self.cached_artifact(&spec.key(), &spec.label)?.is_some() {
            return Ok(());
        }
        let now = flow_cache::now();
        self.cache.record(bytes, |artifact| ResultRow {
            key: spec.key(),
            stage: spec.stage().to_string(),
            label: spec.label.clone(),
            artifact,
            size: bytes.len() as u64,
            started: now,
            finished: now,
            host: self.owner.host.clone(),
            pid: self.owner.pid,
        })?;
        Ok(())
    }

    /// A task a stage asked for at run time: registered, reported, then ensured.
    pub(crate) fn ensure_dynamic(&self, spec: &TaskSpec) -> Result<(Arc<Vec<u8>>, Outcome)> {
        self.cache.index().register(&[spec.to_row()])?;
        if let Some(deferred) = &self.deferred
            && self.cached_artifact(&spec.key(), &spec.label)?.is_none()
        {
            deferred
                .lock()
                .unwrap_or_else(|p| p.into_inner())
                .push(spec.clone());
            return Err(Error::Deferred(spec.label.clone()));
        }
        self.reporter.event(&Event::Discovered { key: spec.key() });
        self.ensure(spec)
    }

    /// The artifact of a finished task, verified. `None` if there is no result, or if the
    /// artifact is corrupt or missing (then the result is forgotten so it is recomputed).
    pub fn cached_artifact(&self, key: &TaskKey, label: &str) -> Result<Option<Vec<u8>>> {
        Ok(self.cached_artifact_hashed(key, label)?.map(|(_, b)| b))
    }

    /// [`Runner::cached_artifact`] with the hash the bytes were just checked against.
    fn cached_artifact_hashed(
        &self,
        key: &TaskKey,
        label: &str,
    ) -> Result<Option<(ContentHash, Vec<u8>)>> {
        if let Some((hash, bytes)) = self.unrecorded_artifact(key) {
            return Ok(Some((hash, bytes.as_ref().clone())));
        }
        let Some(recorded) = self.cache.index().artifacts_of(&[*key])?.pop().flatten() else {
            return Ok(None);
        };
        match self.cache.read(&recorded) {
            Ok(bytes) => Ok(Some((recorded.artifact, bytes))),
            Err(e) => self
                .discard(key, label, &recorded.artifact, e)
                .map(|()| None),
        }
    }

    /// Which of `tasks` are cached: recorded, with an artifact that still hashes right.
    /// The same verdict as [`Runner::cached_artifact`] per task, at scale: one index query
    /// per task in a single transaction, artifacts checked on `jobs` threads, and an
    /// artifact whose file is unchanged since it last hashed right not read again
    /// (`flow_cache::stamp`). Corrupt or missing ones are then forgotten in plan order, as
    /// `cached_artifact` would, so the outcome does not depend on the thread count.
    pub fn cached_among(&self, tasks: &[&TaskSpec], jobs: usize) -> Result<Vec<bool>> {
        let keys: Vec<TaskKey> = tasks.iter().map(|t| t.key()).collect();
        let at = std::time::Instant::now();
        let recorded = self.cache.index().artifacts_of(&keys)?;
        tracing::debug!("scan, results: {:.3} s", at.elapsed().as_secs_f64());
        let checks = self
            .cache
            .check_many(&recorded, jobs, std::time::SystemTime::now())?;
        tracing::debug!(
            "scan, artifacts checked: {:.3} s",
            at.elapsed().as_secs_f64()
        );
        let mut cached = Vec::with_capacity(tasks.len());
        let mut stamps = Vec::new();
        for ((task, row), check) in tasks.iter().zip(&recorded).zip(checks) {
            cached.push(match (row, check) {
                (Some(r), Some(Ok(checked))) => {
                    if let Checked::Hashed(Some(stamp)) = checked {
                        stamps.push((task.key(), r.artifact, stamp));
                    }
                    true
                }
                (Some(r), Some(Err(e))) => {
                    self.discard(&task.key(), &task.label, &r.artifact, e)?;
                    false
                }
                _ => false,
            });
        }
        self.cache.index().remember_verified(&stamps)?;
        Ok(cached)
    }

    /// Forgets a result whose artifact is corrupt or missing, so it is recomputed; any
    /// other error (the disk failing to read) is passed on.
    fn discard(
        &self,
        key: &TaskKey,
        label: &str,
        artifact: &flow_cache::ContentHash,
        e: flow_cache::Error,
    ) -> Result<()> {
        match e {
            flow_cache::Error::Corrupt { .. } | flow_cache::Error::Missing(_) => {
                tracing::warn!(task = %key.short(), %label, "{e}; recomputing");
                self.reporter.event(&Event::Corrupt { key: *key, label });
                self.cache.index().forget(key)?;
                self.cache.remove(artifact)?;
                Ok(())
            }
            e => Err(e.into()),
        }
    }

    /// Returns the task's artifact, computing it if needed. Safe to call from several
    /// threads and processes at once: exactly one computes, the others wait for its result.
    pub fn ensure(&self, spec: &TaskSpec) -> Result<(Arc<Vec<u8>>, Outcome)> {
        let key = spec.key();
        let mut waited = false;
        loop {
            if let Some(bytes) = self.cached_artifact(&key, &spec.label)? {
                self.count(key, spec.stage(), |c| c.cached += 1);
                if waited {
                    self.reporter.event(&Event::Cached {
                        key,
                        stage: spec.stage(),
                        label: &spec.label,
                    });
                }
                return Ok((Arc::new(bytes), Outcome::Cached));
            }
            if self.cancelled() {
                return Err(Error::Interrupted);
            }
            let Some(_mine) = self.start_local(key) else {
                waited = true;
                continue; // another thread finished (or gave up); look again
            };
            match self.cache.index().claim(&key, &self.owner)? {
                Claim::Done => continue,
                Claim::HeldBy(holder) => {
                    if !waited {
                        tracing::debug!(task = %key.short(), ?holder, "waiting for another process");
                    }
                    waited = true;
                    std::thread::sleep(POLL);
                }
                Claim::Acquired => {
                    let result = self.compute(spec);
                    if result.is_err() {
                        self.cache.index().release(&key, &self.owner)?;
                    }
                    return result.map(|b| (b, Outcome::Executed));
                }
            }
        }
    }

    /// Marks `key` as being computed by this thread, unless another thread already is.
    fn try_start_local(&self, key: TaskKey) -> Option<InFlight<'_>> {
        let mut set = self.in_flight.lock().unwrap_or_else(|p| p.into_inner());
        set.insert(key).then_some(InFlight { runner: self, key })
    }

    /// Marks `key` as being computed by this thread. If another thread already is, waits
    /// until it stops and returns `None`.
    fn start_local(&self, key: TaskKey) -> Option<InFlight<'_>> {
        let mut set = self.in_flight.lock().unwrap_or_else(|p| p.into_inner());
        if set.contains(&key) {
            while set.contains(&key) {
                set = self
                    .in_flight_done
                    .wait(set)
                    .unwrap_or_else(|p| p.into_inner());
            }
            return None;
        }
        set.insert(key);
        Some(InFlight { runner: self, key })
    }

    /// Input `key` of `consumer`, verified, with its content hash.
    fn input_bytes(
        &self,
        key: &TaskKey,
        consumer: &TaskSpec,
    ) -> Result<(ContentHash, Arc<Vec<u8>>)> {
        if let Some((hash, bytes)) = self.cached_artifact_hashed(key, &consumer.label)? {
            return Ok((hash, Arc::new(bytes)));
        }
        // The input vanished or was corrupt: recompute it from its registered fingerprint.
        let row = self
            .cache
            .index()
            .task(key)?
            .ok_or_else(|| Error::UnknownInput {
                task: consumer.label.clone(),
                input: key.short(),
            })?;
        let spec = TaskSpec::from_row(&row)?;
        self.ensure(&spec).map(|(b, _)| (ContentHash::of(&b), b))
    }

    fn compute(&self, spec: &TaskSpec) -> Result<Arc<Vec<u8>>> {
        let done = self.run_stage(spec)?;
        self.cache
            .index()
            .record_staged(std::slice::from_ref(&done.staged))?;
        self.finished(spec, done.seconds);
        Ok(done.bytes)
    }

    /// Loads the task's inputs, runs its stage, and stages its result: a large artifact
    /// is durably in the store when this returns; its row is not written yet.
    fn run_stage(&self, spec: &TaskSpec) -> Result<Done> {
        let key = spec.key();
        if !self.registry.contains(spec.stage()) {
            return Err(Error::UnknownStage(spec.stage().to_string()));
        }
        // A task of many inputs reads each when its stage asks (`TaskContext::new`).
        let keys = &spec.fingerprint.inputs;
        let inputs = if keys.len() <= crate::context::EAGER_MAX {
            keys.iter()
                .map(|k| self.input_bytes(k, spec))
                .collect::<Result<Vec<_>>>()?
        } else {
            Vec::new()
        };
        let span = tracing::info_span!("task", key = %key.short(), stage = spec.stage());
        let _guard = span.enter();
        self.reporter.event(&Event::Started {
            key,
            stage: spec.stage(),
            label: &spec.label,
        });
        let started_wall = flow_cache::now();
        let t0 = Instant::now();
        let ctx = TaskContext::new(spec, inputs, self);
        let out = catch_unwind(AssertUnwindSafe(|| self.registry.run(&ctx))).unwrap_or_else(|p| {
            Err(crate::StageError::msg(format!(
                "stage panicked: {}",
                panic_message(&p)
            )))
        });
        if let Some(dir) = ctx.scratch() {
            let _ = std::fs::remove_dir_all(dir);
        }
        let bytes = out.map_err(|source| {
            if source.is_interrupted() {
                Error::Interrupted
            } else {
                Error::Stage {
                    label: spec.label.clone(),
                    source,
                }
            }
        })?;
        let seconds = t0.elapsed().as_secs_f64();
        let staged = self.cache.stage(&bytes, |artifact| ResultRow {
            key,
            stage: spec.stage().to_string(),
            label: spec.label.clone(),
            artifact,
            size: bytes.len() as u64,
            started: started_wall,
            finished: started_wall + seconds,
            host: self.owner.host.clone(),
            pid: self.owner.pid,
        })?;
        Ok(Done {
            bytes: Arc::new(bytes),
            staged,
            seconds,
        })
    }

    /// Counts and reports a task whose result is recorded.
    fn finished(&self, spec: &TaskSpec, seconds: f64) {
        self.finished_as(spec.key(), spec.stage(), spec.label.clone(), seconds);
    }

    fn finished_as(&self, key: TaskKey, stage: &str, label: String, seconds: f64) {
        tracing::debug!(task = %key.short(), seconds, "finished");
        self.count(key, stage, |c| c.executed += 1);
        self.reporter.event(&Event::Finished {
            key,
            stage,
            label: &label,
            seconds,
        });
    }
}

/// A task this process computed, with its result staged for the index.
struct Done {
    bytes: Arc<Vec<u8>>,
    staged: Staged,
    seconds: f64,
}

/// Removes a key from the in-flight set when the computing thread is done with it.
pub(crate) struct InFlight<'a> {
    runner: &'a Runner,
    key: TaskKey,
}

impl Drop for InFlight<'_> {
    fn drop(&mut self) {
        let mut set = self
            .runner
            .in_flight
            .lock()
            .unwrap_or_else(|p| p.into_inner());
        set.remove(&self.key);
        self.runner.in_flight_done.notify_all();
    }
}

fn panic_message(p: &Box<dyn std::any::Any + Send>) -> String {
    p.downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| p.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic".into())
}

impl Host for Runner {
    fn ensure_dynamic(&self, spec: &TaskSpec) -> Result<Arc<Vec<u8>>> {
        Runner::ensure_dynamic(self, spec).map(|(bytes, _)| bytes)
    }
    fn cancelled(&self) -> bool {
        Runner::cancelled(self)
    }
    fn cache_root(&self) -> &std::path::Path {
        self.cache.root()
    }
    fn owner(&self) -> &Owner {
        &self.owner
    }
    fn decoded(&self) -> &crate::decoded::Decoded {
        &self.decoded
    }
    fn input(&self, key: &TaskKey, consumer: &TaskSpec) -> Result<crate::context::Input> {
        self.input_bytes(key, consumer)
    }
}
