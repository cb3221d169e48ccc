use flow_engine::{Bytes, Dep, Inputs, KeyReader, StageError, TaskContext, TaskKey, TaskKind};
use serde::{Deserialize, Serialize};

use crate::data::csv::Format;
use crate::data::{Dataset, DomainKind};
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
        /// Chain only: exactly this many optimal (always-up) episodes, the rest drawn
        /// uniformly among the others (Theorem 1's dataset).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        optimal_episodes: Option<usize>,
        /// Dataset replicate `r` of `replicates: N`; 0 is the pipeline's own dataset and is
        /// left out of the key.
        #[serde(default, skip_serializing_if = "is_zero")]
        replicate: u32,
    },
    /// Parsed from the input file's bytes.
    Import {
        /// The file's layout.
        format: Format,
    },
}

fn is_zero(x: &u32) -> bool {
    *x == 0
}

/// The simulator seed of replicate `r`: the root seed itself for `r = 0`, else the first
/// 8 bytes of `blake3("flow dataset replicate", seed, r)`, so replicates are independent
/// draws and no replicate equals another seed's replicate 0.
pub(crate) fn replicate_seed(seed: u64, r: u32) -> u64 {
    if r == 0 {
        return seed;
    }
    let mut h = blake3::Hasher::new();
    h.update(b"flow dataset replicate");
    h.update(&seed.to_le_bytes());
    h.update(&r.to_le_bytes());
    let b = h.finalize();
    u64::from_le_bytes(b.as_bytes()[..8].try_into().expect("8 bytes"))
}

impl TaskKind for DatasetStage {
    const NAME: &'static str = "dataset";
    const VERSION: &'static str = "1";
    type Params = DatasetParams;
    type Inputs = DatasetInputs;
    type Output = Dataset;

    fn run(
        &self,
        p: DatasetParams,
        inputs: DatasetInputs,
        ctx: &TaskContext<'_>,
    ) -> Result<Dataset, StageError> {
        match p {
            DatasetParams::Import { format } => {
                let file = inputs
                    .file
                    .ok_or_else(|| StageError::msg("an imported dataset reads its file"))?;
                super::bridge::read_csv_bytes(ctx.bytes(&file)?, format, "ingested file")
            }
            DatasetParams::Simulate {
                env,
                trajectories,
                policy,
                epsilon,
                seed,
                optimal_episodes,
                replicate,
            } => {
                let seed = replicate_seed(seed, replicate);
                match optimal_episodes {
                    Some(k) => crate::sim::chain::generate_with_optimal(trajectories, k, seed),
                    None => crate::sim::sample(env, policy.named(), epsilon, trajectories, seed),
                }
            }
        }
        .map_err(super::fail)
    }
}

/// What a dataset reads: the `file` task of an imported CSV, nothing for a simulator's.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct DatasetInputs {
    /// The ingested file (`import` only).
    pub file: Option<Dep<Bytes>>,
}

impl Inputs<DatasetParams> for DatasetInputs {
    fn keys(&self, out: &mut Vec<TaskKey>) {
        out.extend(self.file.map(|d| d.key()));
    }
    fn read(p: &DatasetParams, r: &mut KeyReader<'_>) -> Result<Self, String> {
        let file = r.dep_if(matches!(p, DatasetParams::Import { .. }))?;
        Ok(DatasetInputs { file })
    }
}
