use flow_engine::{Dep, StageError, TaskContext, TaskKind};
use serde::{Deserialize, Serialize};

use super::artifact::Bound;
use super::evaluate::EvalArtifact;

/// BCa bootstrap lower bound of an evaluation, resampling trajectories with the task's
/// random stream.
pub(crate) struct BcaStage;

/// `bca: {resamples: 100, alpha: 0.05}` in a pipeline file, and the stage's parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BcaParams {
    /// Bootstrap resamples B.
    #[serde(default = "default_resamples")]
    pub resamples: usize,
    /// One-sided level of the lower bound.
    #[serde(default = "default_alpha")]
    pub alpha: f64,
}

fn default_resamples() -> usize {
    100
}
fn default_alpha() -> f64 {
    0.05
}

impl Default for BcaParams {
    fn default() -> Self {
        BcaParams {
            resamples: default_resamples(),
            alpha: default_alpha(),
        }
    }
}

impl TaskKind for BcaStage {
    const NAME: &'static str = "bca";
    /// 2: the bound reads the bootstrap quantile by linear interpolation, as the
    /// authors' `np.quantile` does (was the nearest rank).
    const VERSION: &'static str = "2";
    type Params = BcaParams;
    /// The evaluation whose contributions are resampled.
    type Inputs = Dep<EvalArtifact>;
    type Output = Bound;

    /// Milliseconds: a cluster run computes it in its coordinating process.
    fn local(_: &BcaParams) -> bool {
        true
    }

    fn run(
        &self,
        p: BcaParams,
        ev: Dep<EvalArtifact>,
        ctx: &TaskContext<'_>,
    ) -> Result<Bound, StageError> {
        let ev = ctx.get(&ev)?;
        let lb =
            super::bridge::bca_lower_bound(&ev.contributions, p.resamples, p.alpha, &mut ctx.rng())
                .map_err(super::fail)?;
        Ok(Bound(lb))
    }
}
