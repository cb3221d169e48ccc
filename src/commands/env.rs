use super::{Failure, Outcome};
use crate::cli::EnvCommand;

/// `flow env value|sample|stats`.
pub fn env(_cmd: EnvCommand) -> Outcome {
    Err(Failure::Other(anyhow::anyhow!(
        "the simulators are not in this build yet"
    )))
}
