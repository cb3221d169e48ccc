use std::borrow::Cow;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;

use flow_cache::TaskKey;
use rand::SeedableRng;
use rand_chacha::ChaCha20Rng;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use crate::dag::Dag;
use crate::error::{Error, StageError};
use crate::fingerprint::{Fingerprint, TaskSpec};
use crate::runner::Runner;

/// One kind of task, defined once: its name, its implementation version, the type of its
/// parameters and how it runs. The planner builds tasks with [`TaskKind::task`] and the
/// stage decodes the same [`TaskKind::Params`], so a renamed field is a compile error on
/// one side or a decoding error at plan time ([`StageRegistry::check`]), never a silent
/// default.
///
/// A stage's output must be a pure function of its parameters, its inputs' bytes and the
/// randomness of [`TaskContext::rng`]; bump the version whenever the output for the same
/// fingerprint would change.
pub trait TaskKind: Send + Sync + 'static {
    /// The kind name that appears in fingerprints, e.g. `train`.
    const NAME: &'static str;
    /// The implementation version of the kind as a whole.
    const VERSION: &'static str;
    /// The parameters, as hashed into keys. Use `#[serde(deny_unknown_fields)]`.
    type Params: Serialize + DeserializeOwned;

    /// The version of the implementation that runs these parameters. Kinds that dispatch
    /// to several implementations (one per algorithm, one per estimator) return a version
    /// per implementation, so a change to one re-runs only its own tasks.
    fn version(params: &Self::Params) -> Cow<'static, str> {
        let _ = params;
        Cow::Borrowed(Self::VERSION)
    }

    /// Computes the artifact bytes.
    fn run(&self, params: Self::Params, ctx: &TaskContext<'_>) -> Result<Vec<u8>, StageError>;

    /// A task of this kind. The only way domain code should build a [`TaskSpec`] (or,
    /// for many tasks with the same parameters, [`TaskKind::template`]).
    fn task(
        params: &Self::Params,
        inputs: Vec<TaskKey>,
        label: impl Into<String>,
    ) -> Result<TaskSpec, Error> {
        Ok(Self::template(params)?.task(inputs, label))
    }

    /// These parameters serialised and encoded once, for tasks that differ only in their
    /// inputs and labels.
    fn template(params: &Self::Params) -> Result<TaskTemplate, Error> {
        let value = serde_json::to_value(params).map_err(|e| Error::Params {
            stage: Self::NAME.to_string(),
            msg: e.to_string(),
        })?;
        let version = Self::version(params).into_owned();
        Ok(TaskTemplate {
            prefix: crate::fingerprint::prefix(Self::NAME, &version, &value),
            stage: Self::NAME,
            version,
            params: Arc::new(value),
        })
    }
}

/// A kind and its parameters, serialised and canonically encoded once: an AH pair trains
/// on every subset with the same parameters, and every evaluation of a pipeline shares
/// its estimator's. Its tasks share one copy of the parameters and hash only their inputs
/// on top of the encoded prefix; their keys are those of [`TaskKind::task`].
#[derive(Debug, Clone)]
pub struct TaskTemplate {
    stage: &'static str,
    version: String,
    params: Arc<serde_json::Value>,
    prefix: Vec<u8>,
}

impl TaskTemplate {
    /// The task with these inputs.
    pub fn task(&self, inputs: Vec<TaskKey>, label: impl Into<String>) -> TaskSpec {
        let key = crate::fingerprint::key_of(&self.prefix, &inputs);
        let fingerprint = Fingerprint::new(
            self.stage,
            self.version.clone(),
            self.params.clone(),
            inputs,
        );
        TaskSpec::with_key(fingerprint, label, key)
    }
}

/// The object-safe face of a [`TaskKind`], as the registry stores it.
trait ErasedKind: Send + Sync {
    fn version_of(&self, params: &serde_json::Value) -> Result<String, String>;
    fn run(&self, ctx: &TaskContext<'_>) -> Result<Vec<u8>, StageError>;
}

struct Erased<K>(K);

fn decode<K: TaskKind>(params: &serde_json::Value) -> Result<K::Params, String> {
    // From the borrowed tree: `from_value` would take a deep copy of it first, and the
    // plan check decodes every task of the grid.
    K::Params::deserialize(params).map_err(|e| format!("bad `{}` parameters: {e}", K::NAME))
}

impl<K: TaskKind> ErasedKind for Erased<K> {
    fn version_of(&self, params: &serde_json::Value) -> Result<String, String> {
        decode::<K>(params).map(|p| K::version(&p).into_owned())
    }
    fn run(&self, ctx: &TaskContext<'_>) -> Result<Vec<u8>, StageError> {
        let params = decode::<K>(&ctx.spec.fingerprint.params).map_err(StageError::msg)?;
        let have = K::version(&params);
        if have != ctx.spec.fingerprint.version {
            return Err(StageError::msg(format!(
                "planned with {} version {}, this binary has {have}",
                K::NAME,
                ctx.spec.fingerprint.version
            )));
        }
        self.0.run(params, ctx)
    }
}

/// The task kinds a binary knows, by name.
#[derive(Default, Clone)]
pub struct StageRegistry {
    stages: BTreeMap<&'static str, Arc<dyn ErasedKind>>,
}

impl std::fmt::Debug for StageRegistry {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_list().entries(self.stages.keys()).finish()
    }
}

impl StageRegistry {
    /// An empty registry.
    pub fn new() -> StageRegistry {
        StageRegistry::default()
    }

    /// Registers a kind under its name (replacing one of the same name).
    pub fn register<K: TaskKind>(&mut self, kind: K) -> &mut Self {
        self.stages.insert(K::NAME, Arc::new(Erased(kind)));
        self
    }

    /// Whether a kind of this name is registered.
    pub fn contains(&self, kind: &str) -> bool {
        self.stages.contains_key(kind)
    }

    /// The registered kind names.
    pub fn names(&self) -> impl Iterator<Item = &'static str> + '_ {
        self.stages.keys().copied()
    }

    fn get(&self, kind: &str) -> Result<&Arc<dyn ErasedKind>, Error> {
        self.stages
            .get(kind)
            .ok_or_else(|| Error::UnknownStage(kind.to_string()))
    }

    /// Checks that this binary can run `spec`: its kind is registered, its parameters
    /// decode into the kind's type, and its version is the one this binary implements.
    pub fn check(&self, spec: &TaskSpec) -> Result<(), Error> {
        let stage = self.get(spec.stage())?;
        let have = stage
            .version_of(&spec.fingerprint.params)
            .map_err(|msg| Error::Params {
                stage: format!("{} (task `{}`)", spec.stage(), spec.label),
                msg,
            })?;
        if have != spec.fingerprint.version {
            return Err(Error::VersionMismatch {
                key: spec.key().short(),
                stage: spec.stage().to_string(),
                planned: spec.fingerprint.version.clone(),
                have,
            });
        }
        Ok(())
    }

    /// [`StageRegistry::check`] for every task of a graph: run at plan time, so a planner
    /// and a stage that disagree fail before anything runs.
    /// The tasks are decoded on every core (the paper's grid has 54,612); the error
    /// reported is that of the earliest planned task that fails, whatever the cores.
    /// Tasks of one [`TaskTemplate`] share their parameters: once one of them passed, the
    /// others (same kind, same version, the very same parameters) are not decoded again.
    pub fn check_dag(&self, dag: &Dag) -> Result<(), Error> {
        let tasks: Vec<&TaskSpec> = dag.tasks().collect();
        let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
        let chunk = tasks.len().div_ceil(threads).max(1);
        let check_all = |c: &[&TaskSpec]| {
            let mut passed = std::collections::HashSet::new();
            c.iter().try_for_each(|t| {
                let f = &t.fingerprint;
                let shared = (Arc::as_ptr(&f.params), f.stage.as_str(), f.version.as_str());
                if !passed.contains(&shared) {
                    self.check(t)?;
                    passed.insert(shared);
                }
                Ok(())
            })
        };
        std::thread::scope(|s| {
            let checks: Vec<_> = tasks
                .chunks(chunk)
                .map(|c| s.spawn(move || check_all(c)))
                .collect();
            checks
                .into_iter()
                .map(|h| h.join().unwrap_or_else(|p| std::panic::resume_unwind(p)))
                .collect::<Result<Vec<()>, Error>>()
                .map(drop)
        })
    }

    /// Decodes the task's parameters once, checks its version and runs it.
    pub(crate) fn run(&self, ctx: &TaskContext<'_>) -> Result<Vec<u8>, StageError> {
        match self.get(ctx.spec.stage()) {
            Ok(s) => s.run(ctx),
            Err(e) => Err(StageError::msg(e.to_string())),
        }
    }
}

/// What a running stage sees: its parameters, its inputs' bytes, a seeded random stream,
/// and a way to ask for further tasks whose identity is only known at run time.
pub struct TaskContext<'a> {
    pub(crate) spec: &'a TaskSpec,
    pub(crate) inputs: Vec<Arc<Vec<u8>>>,
    /// The content hash each input's bytes were checked against.
    pub(crate) input_hashes: Vec<flow_cache::ContentHash>,
    pub(crate) runner: &'a Runner,
    pub(crate) scratch: std::sync::OnceLock<PathBuf>,
}

impl TaskContext<'_> {
    /// The task's key.
    pub fn key(&self) -> TaskKey {
        self.spec.key()
    }

    /// The task's label.
    pub fn label(&self) -> &str {
        &self.spec.label
    }

    /// Number of inputs.
    pub fn n_inputs(&self) -> usize {
        self.inputs.len()
    }

    /// Input `i`'s bytes.
    pub fn input(&self, i: usize) -> Result<&[u8], StageError> {
        self.inputs.get(i).map(|b| b.as_slice()).ok_or_else(|| {
            StageError::msg(format!(
                "stage expects input {i}, task has {}",
                self.inputs.len()
            ))
        })
    }

    /// The key of input `i`.
    pub fn input_key(&self, i: usize) -> Option<TaskKey> {
        self.spec.fingerprint.inputs.get(i).copied()
    }

    /// Input `i` decoded from JSON.
    pub fn input_json<T: DeserializeOwned>(&self, i: usize) -> Result<T, StageError> {
        serde_json::from_slice(self.input(i)?)
            .map_err(|e| StageError::wrap(format!("decoding input {i}"), e))
    }

    /// Input `i` decoded from JSON once per process: tasks that read the same bytes as
    /// the same type share one decoded value (`decoded.rs`). For inputs many tasks read,
    /// like a subset's dataset. The bytes are verified per task all the same.
    pub fn input_shared<T>(&self, i: usize) -> Result<Arc<T>, StageError>
    where
        T: DeserializeOwned + Send + Sync + 'static,
    {
        let bytes = self.input(i)?;
        let hash = self.input_hashes[i];
        self.runner
            .decoded
            .get_or_decode(hash, bytes.len(), || self.input_json::<T>(i))
    }

    /// A 64-bit seed derived from the key.
    pub fn seed(&self) -> u64 {
        let k = self.key().0;
        u64::from_le_bytes([k[0], k[1], k[2], k[3], k[4], k[5], k[6], k[7]])
    }

    /// The task's random stream: ChaCha20 seeded with the 32 key bytes. Every call returns
    /// the stream from its start.
    pub fn rng(&self) -> ChaCha20Rng {
        ChaCha20Rng::from_seed(self.key().0)
    }

    /// Runs (or reads from the cache) another task and returns its artifact. Used for work
    /// whose identity is known only at run time, like retraining a selector's choice.
    pub fn require(&self, task: TaskSpec) -> Result<Arc<Vec<u8>>, StageError> {
        self.runner
            .ensure_dynamic(&task)
            .map(|(bytes, _)| bytes)
            .map_err(StageError::from)
    }

    /// A scratch directory private to this task, removed when the task ends.
    pub fn scratch_dir(&self) -> Result<PathBuf, StageError> {
        if let Some(p) = self.scratch.get() {
            return Ok(p.clone());
        }
        let me = self.runner.owner();
        let p = self.runner.cache().root().join("work").join(format!(
            "{}-{}-{}@{}",
            self.key().short(),
            me.pid,
            me.start,
            me.host
        ));
        std::fs::create_dir_all(&p)
            .map_err(|e| StageError::wrap(format!("creating {}", p.display()), e))?;
        Ok(self.scratch.get_or_init(|| p).clone())
    }

    /// Whether the run is being interrupted; long stages may check it and stop early.
    pub fn cancelled(&self) -> bool {
        self.runner.cancelled()
    }
}

/// Removes the scratch folders (`work/<key>-<pid>-<start>@<host>`) of processes of this host
/// that are gone, e.g. killed with `kill -9` mid-task. Folders of other hosts (a shared
/// cluster cache) and of live processes are left alone.
pub(crate) fn sweep_dead_scratch(cache_root: &std::path::Path) {
    let Ok(entries) = std::fs::read_dir(cache_root.join("work")) else {
        return;
    };
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        let Some((rest, host)) = name.rsplit_once('@') else {
            continue;
        };
        let mut parts = rest.rsplitn(3, '-');
        let (Some(start), Some(pid)) = (parts.next(), parts.next()) else {
            continue;
        };
        let (Ok(start), Ok(pid)) = (start.parse::<u64>(), pid.parse::<u32>()) else {
            continue;
        };
        let owner = flow_cache::Owner {
            host: host.to_string(),
            pid,
            start,
        };
        if owner.is_dead_locally() {
            let _ = std::fs::remove_dir_all(e.path());
        }
    }
}

/// The engine's unit tests' task kind: its artifact is its parameters' JSON.
#[cfg(test)]
pub(crate) struct Echo;

#[cfg(test)]
impl TaskKind for Echo {
    const NAME: &'static str = "echo";
    const VERSION: &'static str = "1";
    type Params = serde_json::Value;
    fn run(&self, p: Self::Params, _: &TaskContext<'_>) -> Result<Vec<u8>, StageError> {
        Ok(p.to_string().into_bytes())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    /// A template's tasks are the tasks `TaskKind::task` builds, keys included (the key is
    /// hashed from the template's prefix, not from the fingerprint), and share one copy of
    /// the parameters.
    #[test]
    fn template_tasks_equal_tasks_and_share_their_parameters() {
        let p = json!({"x": -0.0, "name": "n"});
        let t = Echo::template(&p).unwrap();
        let mut seen = Vec::new();
        for inputs in [vec![], vec![TaskKey::of(b"a")], vec![TaskKey::of(b"a"); 3]] {
            let from_template = t.task(inputs.clone(), "l");
            let direct = Echo::task(&p, inputs, "l").unwrap();
            assert_eq!(from_template, direct);
            assert_eq!(from_template.key(), from_template.fingerprint.key());
            seen.push(from_template);
        }
        assert!(Arc::ptr_eq(
            &seen[0].fingerprint.params,
            &seen[2].fingerprint.params
        ));
        assert_ne!(seen[0].key(), seen[1].key());
    }

    /// A template's tasks are decoded once, but a task that shares the very parameters
    /// and claims another version is still refused, however far down the plan it is.
    #[test]
    fn check_dag_skips_only_the_twins_of_a_task_that_passed() {
        let mut registry = StageRegistry::new();
        registry.register(Echo);
        let t = Echo::template(&json!({"x": 1.0})).unwrap();
        let mut dag = Dag::new();
        let root = Echo::task(&json!({"x": 2.0}), vec![], "root").unwrap();
        let mut last = dag.add(root).unwrap();
        for i in 0..50 {
            last = dag.add(t.task(vec![last], format!("t{i}"))).unwrap();
        }
        registry.check_dag(&dag).unwrap();
        let twin = t.task(vec![last], "twin");
        let mut f = twin.fingerprint.clone();
        f.version = "0".into();
        assert!(Arc::ptr_eq(&f.params, &twin.fingerprint.params));
        dag.add(TaskSpec::new(f, "old version")).unwrap();
        let err = registry.check_dag(&dag).unwrap_err();
        assert!(matches!(err, Error::VersionMismatch { .. }), "{err}");
    }

    #[test]
    fn dead_scratch_folders_of_this_host_are_swept_and_others_kept() {
        let dir = tempfile::tempdir().unwrap();
        let work = dir.path().join("work");
        let me = flow_cache::Owner::current();
        let live = format!("aaaa-{}-{}@{}", me.pid, me.start, me.host);
        let dead = format!("bbbb-{}-1@{}", u32::MAX - 1, me.host);
        let remote = format!("cccc-{}-1@some-other-host", u32::MAX - 1);
        for n in [&live, &dead, &remote, &"not-ours".to_string()] {
            std::fs::create_dir_all(work.join(n)).unwrap();
        }
        super::sweep_dead_scratch(dir.path());
        let left: std::collections::BTreeSet<String> = std::fs::read_dir(&work)
            .unwrap()
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .collect();
        assert!(left.contains(&live) && left.contains(&remote) && left.contains("not-ours"));
        assert!(!left.contains(&dead), "{left:?}");
    }
}
