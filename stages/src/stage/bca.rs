use flow_engine::{Stage, StageError, TaskContext};
use serde::Deserialize;

use super::evaluate::EvalArtifact;

/// BCa bootstrap lower bound of an evaluation, resampling trajectories with the task's
/// random stream.
pub(crate) struct BcaStage;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Params {
    resamples: usize,
    alpha: f64,
}

impl Stage for BcaStage {
    fn kind(&self) -> &'static str {
        super::kinds::BCA.0
    }
    fn version(&self) -> &'static str {
        super::kinds::BCA.1
    }
    fn run(&self, ctx: &TaskContext<'_>) -> Result<Vec<u8>, StageError> {
        let p: Params = ctx.params()?;
        let ev: EvalArtifact = ctx.input_json(0)?;
        let lb =
            super::bridge::bca_lower_bound(&ev.contributions, p.resamples, p.alpha, &mut ctx.rng())
                .map_err(super::fail)?;
        super::to_json(&lb)
    }
}
