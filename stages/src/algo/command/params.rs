//! A `command` pair's parameters, and the refusal its checks return.

use serde::{Deserialize, Serialize};

use crate::error::Error;

/// A user's own training program; the protocol is in [`crate::algo::command`]. `command`
/// is a template: `{train}`, `{policy}` and `{seed}` are filled by flow, `{script}` by the
/// `script` path, every other `{name}` by the parameter `name` of this AH pair.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CommandParams {
    /// The command line template, run by `sh -c` in the task's work directory.
    pub command: String,
    /// The program, relative to the pipeline file's folder. It is a dependency like every
    /// `deps` entry (its bytes enter the key) and `{script}` gives its path.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub script: Option<String>,
    /// Further files or folders the command reads, relative to the pipeline file's folder.
    /// Each appears at the same relative path inside the work directory.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub deps: Vec<String>,
    /// Seconds the command may run before its process group is killed. The default is
    /// left out of the canonical form, so pairs that do not set it keep a short id.
    #[serde(
        default = "CommandParams::timeout_default",
        skip_serializing_if = "CommandParams::is_default_timeout"
    )]
    pub timeout: f64,
    /// How many cores the command may use: passed to it as `OMP_NUM_THREADS`,
    /// `MKL_NUM_THREADS` and `OPENBLAS_NUM_THREADS` and as `{threads}`, and counted by
    /// the scheduler, which runs a training of `threads: 4` as four of `--jobs` (clamped
    /// to `--jobs`). 1 by default, so a torch or BLAS trainer does not take every core
    /// under `--jobs 2`.
    ///
    /// Part of the task key when it is not 1 (the default is left out, so pairs that do
    /// not set it keep their keys): unlike flow's own algorithms, a user's program may
    /// give other bits with another thread count (a multi-threaded BLAS or torch reduction
    /// sums in another order), so a cached policy is only reused for the setting it was
    /// trained with.
    #[serde(
        default = "CommandParams::threads_default",
        skip_serializing_if = "CommandParams::is_default_threads"
    )]
    pub threads: usize,
    /// The remaining parameters, substituted into the template by name.
    #[serde(flatten)]
    pub vars: std::collections::BTreeMap<String, serde_json::Value>,
}

impl CommandParams {
    /// `timeout` when the pair does not set one: one hour.
    pub const TIMEOUT_DEFAULT: f64 = 3600.0;
    /// The largest `timeout` accepted: one week. A longer run is better split or given
    /// its own tool than left to a pipeline nobody watches.
    pub const TIMEOUT_MAX: f64 = 7.0 * 24.0 * 3600.0;
    /// The largest `threads` accepted.
    pub const THREADS_MAX: usize = 1024;

    /// A pair running `command` with no script, no dependencies, no parameters and the
    /// default timeout.
    pub fn new(command: impl Into<String>) -> CommandParams {
        CommandParams {
            command: command.into(),
            script: None,
            deps: Vec::new(),
            timeout: Self::TIMEOUT_DEFAULT,
            threads: 1,
            vars: Default::default(),
        }
    }

    fn timeout_default() -> f64 {
        Self::TIMEOUT_DEFAULT
    }

    fn is_default_timeout(t: &f64) -> bool {
        *t == Self::TIMEOUT_DEFAULT
    }

    fn threads_default() -> usize {
        1
    }

    fn is_default_threads(t: &usize) -> bool {
        *t == 1
    }
}

/// A refused parameter: its YAML name and why.
#[derive(Debug, PartialEq)]
pub(super) struct Invalid {
    pub(super) field: String,
    pub(super) msg: String,
}

impl Invalid {
    pub(super) fn new(field: &str, msg: String) -> Invalid {
        Invalid {
            field: field.to_string(),
            msg,
        }
    }
}

impl From<Invalid> for Error {
    fn from(e: Invalid) -> Error {
        Error::Param {
            field: e.field,
            msg: e.msg,
        }
    }
}
