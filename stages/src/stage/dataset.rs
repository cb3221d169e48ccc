use flow_engine::{Stage, StageError, TaskContext};
use serde::Deserialize;

use crate::data::DomainKind;

/// The pipeline's data: simulated from a seed, or imported from ingested file bytes.
pub(crate) struct DatasetStage;

#[derive(Deserialize)]
#[serde(untagged)]
enum Params {
    Sim {
        env: DomainKind,
        trajectories: usize,
        policy: String,
        epsilon: f64,
        seed: u64,
    },
    Csv {
        format: String,
    },
}

impl Stage for DatasetStage {
    fn kind(&self) -> &'static str {
        super::kinds::DATASET.0
    }
    fn version(&self) -> &'static str {
        super::kinds::DATASET.1
    }
    fn run(&self, ctx: &TaskContext<'_>) -> Result<Vec<u8>, StageError> {
        let data = match ctx.params::<Params>()? {
            Params::Sim {
                env,
                trajectories,
                policy,
                epsilon,
                seed,
            } => super::bridge::sample(env, &policy, epsilon, trajectories, seed)
                .map_err(super::fail)?,
            Params::Csv { format } => {
                super::bridge::read_csv_bytes(ctx.input(0)?, &format, "ingested file")
                    .map_err(super::fail)?
            }
        };
        super::to_json(&data)
    }
}
