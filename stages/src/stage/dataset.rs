use flow_engine::{Stage, StageError, TaskContext};
use serde::Deserialize;

use crate::data::DomainKind;

/// The pipeline's data: simulated from a seed, or imported from ingested file bytes.
pub(crate) struct DatasetStage;

/// A simulated dataset's parameters; an imported one has only `format` (and the file as
/// its input). The planner writes one shape or the other.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Params {
    env: Option<DomainKind>,
    trajectories: Option<usize>,
    policy: Option<String>,
    epsilon: Option<f64>,
    seed: Option<u64>,
    format: Option<String>,
}

impl Stage for DatasetStage {
    fn kind(&self) -> &'static str {
        super::kinds::DATASET.0
    }
    fn version(&self) -> &'static str {
        super::kinds::DATASET.1
    }
    fn run(&self, ctx: &TaskContext<'_>) -> Result<Vec<u8>, StageError> {
        let p: Params = ctx.params()?;
        let data = match (p.format, p.env, p.trajectories, p.policy, p.epsilon, p.seed) {
            (Some(format), None, ..) => {
                super::bridge::read_csv_bytes(ctx.input(0)?, &format, "ingested file")
                    .map_err(super::fail)?
            }
            (None, Some(env), Some(n), Some(policy), Some(epsilon), Some(seed)) => {
                super::bridge::sample(env, &policy, epsilon, n, seed).map_err(super::fail)?
            }
            _ => {
                return Err(StageError::msg(
                    "dataset parameters are neither a simulation nor an import",
                ));
            }
        };
        super::to_json(&data)
    }
}
