//! `command`: a user's own training program. Not implemented yet.

use std::path::PathBuf;

use super::params::CommandParams;
use crate::data::{Dataset, Policy};
use crate::error::{Error, Result};

/// Where an external command runs and how its AH pair is named in errors.
#[derive(Debug, Clone)]
pub struct CommandContext {
    /// A fresh scratch directory owned by this task.
    pub workdir: PathBuf,
    /// The AH pair's label, for error messages.
    pub ah_label: String,
    /// Seed derived from the task key, offered to the command as `{seed}`.
    pub seed: u64,
}

/// Runs the user's command on `data` and reads back its policy.
pub fn train_command(_p: &CommandParams, _data: &Dataset, _ctx: &CommandContext) -> Result<Policy> {
    Err(Error::Algo {
        algo: "command",
        msg: "not implemented yet".into(),
    })
}
