use flow_engine::{Stage, StageError, TaskContext};
use serde::{Deserialize, Serialize};

use crate::data::{Dataset, Policy};
use crate::ope::{self, Contributions, Estimator, OpeConfig};

/// Scores one policy on one subset, keeping per-trajectory contributions so the BCa
/// bootstrap never re-runs the policy.
pub(crate) struct EvaluateStage;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Params {
    estimator: String,
}

/// The evaluate stage's output.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub(crate) struct EvalArtifact {
    /// The estimate on the whole subset.
    pub estimate: f64,
    /// Per-trajectory terms.
    pub contributions: Contributions,
}

impl Stage for EvaluateStage {
    fn kind(&self) -> &'static str {
        super::kinds::EVALUATE.0
    }
    fn version(&self) -> &'static str {
        super::kinds::EVALUATE.1
    }
    fn run(&self, ctx: &TaskContext<'_>) -> Result<Vec<u8>, StageError> {
        let p: Params = ctx.params()?;
        let est: Estimator = p.estimator.parse().map_err(super::fail)?;
        let policy: Policy = ctx.input_json(0)?;
        let data: Dataset = ctx.input_json(1)?;
        let contributions =
            ope::contributions(est, &data, &policy, &OpeConfig::default()).map_err(super::fail)?;
        super::to_json(&EvalArtifact {
            estimate: contributions.estimate(),
            contributions,
        })
    }
}
