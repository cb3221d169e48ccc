use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;

use flow_cache::TaskKey;
use rand::SeedableRng;
use rand_chacha::ChaCha20Rng;
use serde::de::DeserializeOwned;

use crate::error::{Error, StageError};
use crate::fingerprint::TaskSpec;
use crate::runner::Runner;

/// One kind of task. A stage's output must be a pure function of its parameters, its
/// inputs' bytes and the randomness of [`TaskContext::rng`]; bump [`Stage::version`]
/// whenever the output for the same fingerprint would change.
pub trait Stage: Send + Sync {
    /// The kind name that appears in fingerprints, e.g. `train`.
    fn kind(&self) -> &'static str;
    /// The implementation version, part of every key of this stage.
    fn version(&self) -> &'static str;
    /// Computes the artifact bytes.
    fn run(&self, ctx: &TaskContext<'_>) -> Result<Vec<u8>, StageError>;
}

/// The stages a binary knows, by kind.
#[derive(Default, Clone)]
pub struct StageRegistry {
    stages: BTreeMap<&'static str, Arc<dyn Stage>>,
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

    /// Registers a stage under its kind (replacing one of the same kind).
    pub fn register(&mut self, stage: impl Stage + 'static) -> &mut Self {
        self.stages.insert(stage.kind(), Arc::new(stage));
        self
    }

    /// The stage of a kind.
    pub fn get(&self, kind: &str) -> Result<&Arc<dyn Stage>, Error> {
        self.stages
            .get(kind)
            .ok_or_else(|| Error::UnknownStage(kind.to_string()))
    }

    /// The current version of a stage kind, for planners building fingerprints.
    pub fn version(&self, kind: &str) -> Result<&'static str, Error> {
        self.get(kind).map(|s| s.version())
    }
}

/// What a running stage sees: its parameters, its inputs' bytes, a seeded random stream,
/// and a way to ask for further tasks whose identity is only known at run time.
pub struct TaskContext<'a> {
    pub(crate) spec: &'a TaskSpec,
    pub(crate) inputs: Vec<Arc<Vec<u8>>>,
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

    /// The canonical parameters.
    pub fn params_value(&self) -> &serde_json::Value {
        &self.spec.fingerprint.params
    }

    /// The parameters decoded into a stage's own type.
    pub fn params<T: DeserializeOwned>(&self) -> Result<T, StageError> {
        serde_json::from_value(self.spec.fingerprint.params.clone())
            .map_err(|e| StageError::wrap("bad stage parameters", e))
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
        let p = self.runner.cache().root().join("work").join(format!(
            "{}-{}",
            self.key().short(),
            std::process::id()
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
