use flow_engine::{StageError, TaskContext, TaskKind};
use serde::{Deserialize, Serialize};

use crate::data::DomainKind;
use crate::data::csv::Format;
use crate::sim::NamedPolicy;

/// The pipeline's data: simulated from a seed, or imported from ingested file bytes.
pub(crate) struct DatasetStage;

named! {
    /// The policy that logs a simulated dataset (`dataset.behavior.policy`). The names are
    /// those of `flow env value --policy`, so both mean the same policy.
    pub enum BehaviorPolicy ("behaviour policy") {
        /// The paper's behaviour policy: the optimal policy with `epsilon` noise,
        /// marginalised to observations for Sepsis ([`NamedPolicy::Behavior`]).
        Behavior = "behavior",
        /// Uniform over actions.
        Uniform = "uniform",
    }
}

impl BehaviorPolicy {
    /// The simulator's policy of this name.
    pub fn named(self) -> NamedPolicy {
        match self {
            BehaviorPolicy::Behavior => NamedPolicy::Behavior,
            BehaviorPolicy::Uniform => NamedPolicy::Uniform,
        }
    }
}

/// Where the data come from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase", deny_unknown_fields)]
pub enum DatasetParams {
    /// Simulated by `flow`.
    Simulate {
        /// Domain.
        env: DomainKind,
        /// Number of trajectories.
        trajectories: usize,
        /// Behaviour policy.
        policy: BehaviorPolicy,
        /// Its noise.
        epsilon: f64,
        /// Root seed of the pipeline.
        seed: u64,
    },
    /// Parsed from the input file's bytes.
    Import {
        /// The file's layout.
        format: Format,
    },
}

impl TaskKind for DatasetStage {
    const NAME: &'static str = "dataset";
    const VERSION: &'static str = "1";
    type Params = DatasetParams;

    fn run(&self, p: DatasetParams, ctx: &TaskContext<'_>) -> Result<Vec<u8>, StageError> {
        let data = match p {
            DatasetParams::Import { format } => {
                super::bridge::read_csv_bytes(ctx.input(0)?, format, "ingested file")
            }
            DatasetParams::Simulate {
                env,
                trajectories,
                policy,
                epsilon,
                seed,
            } => crate::sim::sample(env, policy.named(), epsilon, trajectories, seed),
        }
        .map_err(super::fail)?;
        super::to_json(&data)
    }
}
