use std::borrow::Cow;

use flow_engine::{Dep, StageError, TaskContext, TaskKind};
use serde::{Deserialize, Serialize};

use crate::data::{Dataset, Policy};
use crate::ope::{self, Contributions, Estimator, OpeConfig};

/// Scores one policy on one subset, keeping per-trajectory contributions so the BCa
/// bootstrap never re-runs the policy. Versioned per estimator:
/// `<stage version>+<estimator>.<estimator version>`.
pub(crate) struct EvaluateStage;

/// Which estimator. Inputs: the policy, then the evaluation subset.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct EvaluateParams {
    /// The OPE estimator.
    pub estimator: Estimator,
}

/// The evaluate stage's output.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub(crate) struct EvalArtifact {
    /// The estimate on the whole subset.
    pub estimate: f64,
    /// Per-trajectory terms.
    pub contributions: Contributions,
    /// Effective sample size of the final importance weights on the subset.
    pub ess: f64,
}

impl TaskKind for EvaluateStage {
    const NAME: &'static str = "evaluate";
    const VERSION: &'static str = "2";
    type Params = EvaluateParams;
    /// The policy, and the subset it is scored on.
    type Inputs = (Dep<Policy>, Dep<Dataset>);
    type Output = EvalArtifact;

    /// Milliseconds: a cluster run computes it in its coordinating process.
    fn local(_: &EvaluateParams) -> bool {
        true
    }

    fn version(p: &EvaluateParams) -> Cow<'static, str> {
        Cow::Owned(format!(
            "{}+{}.{}",
            Self::VERSION,
            p.estimator,
            p.estimator.version()
        ))
    }

    fn run(
        &self,
        p: EvaluateParams,
        (policy, data): Self::Inputs,
        ctx: &TaskContext<'_>,
    ) -> Result<EvalArtifact, StageError> {
        let policy = ctx.get(&policy)?;
        let data = ctx.get_shared(&data)?;
        let contributions = ope::contributions(p.estimator, &data, &policy, &OpeConfig::default())
            .map_err(super::fail)?;
        let ess = ope::effective_sample_size(&data, &policy).map_err(super::fail)?;
        Ok(EvalArtifact {
            estimate: contributions.estimate(),
            contributions,
            ess,
        })
    }
}

impl flow_engine::Json for EvalArtifact {}
