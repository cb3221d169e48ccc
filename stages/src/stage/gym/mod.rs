//! The continuous-control task kinds (gymnasium environments, d3rlpy algorithms, FQE,
//! rollout truth). Each runs one verb of flow's Python worker (`crate::python`,
//! `docs/continuous-protocol.md`) except the split and the subsets, which are flow's own
//! and share their code with the tabular kinds. Their outputs meet the tabular pipeline
//! at the score table: an FQE evaluation is an [`EvalArtifact`](super::evaluate::EvalArtifact),
//! a rollout truth a [`TrueValue`](super::artifact::TrueValue), so every selector, the
//! figure procedure and the report run on them unchanged.
//!
//! Every kind that runs the worker is versioned `<kind version>+worker.<hash of the
//! worker's source>` and carries the libraries' versions (`library`) in its parameters, so
//! a new worker or a new d3rlpy reruns exactly these tasks.

pub(crate) mod coverage;
pub(crate) mod data;
pub(crate) mod fqe;
pub(crate) mod retrain;
pub(crate) mod split;
pub(crate) mod subset;
pub(crate) mod train;
pub(crate) mod truth;

use std::borrow::Cow;
use std::path::Path;
use std::time::Duration;

use flow_engine::{Artifact, StageError, TaskContext};

use crate::data::Episodes;
use crate::python::{self, WorkerError};

/// Largest file the worker may hand back (a dataset of 1,000,000 steps of a 30-dimensional
/// task is about 250 MB).
pub(crate) const MAX_OUTPUT: u64 = 4 << 30;

/// How long one worker call may run before its group is killed.
pub(crate) const TIMEOUT: Duration = Duration::from_secs(24 * 3600);

/// `<version>+worker.<hash>`.
pub(crate) fn versioned(version: &str) -> Cow<'static, str> {
    Cow::Owned(format!("{version}+worker.{}", python::worker_version()))
}

/// The 32-bit seed an external program gets: the low 32 bits of the task's seed, as a
/// `command`'s `{seed32}`.
pub(crate) fn seed32(ctx: &TaskContext<'_>) -> u32 {
    ctx.seed() as u32
}

/// Runs `verb` in the task's scratch folder; a cancelled worker is an interruption.
pub(crate) fn run(
    ctx: &TaskContext<'_>,
    verb: &str,
    request: &serde_json::Value,
) -> Result<(), StageError> {
    let dir = ctx.scratch_dir()?;
    python::run_verb(verb, request, &dir, TIMEOUT, &|| ctx.cancelled()).map_err(|e| match e {
        WorkerError::Cancelled => flow_engine::Error::Interrupted.into(),
        e => StageError::msg(e.to_string()),
    })
}

/// Writes `bytes` to `name` in the task's scratch folder; its absolute path.
pub(crate) fn put(
    ctx: &TaskContext<'_>,
    name: &str,
    bytes: &[u8],
) -> Result<std::path::PathBuf, StageError> {
    let path = std::path::absolute(ctx.scratch_dir()?.join(name))
        .map_err(|e| StageError::wrap(format!("writing {name}"), e))?;
    std::fs::write(&path, bytes).map_err(|e| StageError::wrap(format!("writing {name}"), e))?;
    Ok(path)
}

/// The absolute path of `name` in the task's scratch folder (for an output).
pub(crate) fn out_path(
    ctx: &TaskContext<'_>,
    name: &str,
) -> Result<std::path::PathBuf, StageError> {
    std::path::absolute(ctx.scratch_dir()?.join(name))
        .map_err(|e| StageError::wrap(format!("the path of {name}"), e))
}

/// Reads an output file the worker wrote.
pub(crate) fn get(what: &str, path: &Path) -> Result<Vec<u8>, StageError> {
    python::read_output(what, path, MAX_OUTPUT).map_err(|e| StageError::msg(e.to_string()))
}

/// Episodes are stored as their file (`docs/continuous-protocol.md`), checked on read.
impl Artifact for Episodes {
    fn encode(&self) -> Result<Vec<u8>, StageError> {
        Ok(self.to_bytes())
    }
    fn decode(bytes: &[u8]) -> Result<Self, StageError> {
        Episodes::parse(bytes).map_err(|e| StageError::msg(e.to_string()))
    }
}

/// A trained continuous-control policy: the worker's policy file, as it wrote it (a
/// d3rlpy learnable or the protocol's JSON network).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PolicyFile(pub Vec<u8>);

impl Artifact for PolicyFile {
    fn encode(&self) -> Result<Vec<u8>, StageError> {
        Ok(self.0.clone())
    }
    fn decode(bytes: &[u8]) -> Result<Self, StageError> {
        Ok(PolicyFile(bytes.to_vec()))
    }
}
