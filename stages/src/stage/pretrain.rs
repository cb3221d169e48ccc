use flow_engine::{Dep, StageError, TaskContext, TaskKind};

use crate::algo::Pretraining;
use crate::algo::pretrain::to_artifact;
use crate::data::{Dataset, NetworkPolicy};

/// Fits the softmax network that several AH pairs start from (`algo::pretrain`): BC's
/// fit, the BC initialisation of `bc_pois` and `bc_mini_pois`, BCQ's and MBS-QI's G.
/// Input: the subset. Output: the network as a [`crate::data::NetworkPolicy`] (logits,
/// temperature 1). Its key holds only what the fit depends on, so every pair that starts
/// from the same fit on the same subset reads this one task.
pub(crate) struct PretrainStage;

impl TaskKind for PretrainStage {
    const NAME: &'static str = "pretrain";
    const VERSION: &'static str = "1";
    type Params = Pretraining;
    /// The subset it fits.
    type Inputs = Dep<Dataset>;
    type Output = NetworkPolicy;

    fn run(
        &self,
        p: Pretraining,
        data: Dep<Dataset>,
        ctx: &TaskContext<'_>,
    ) -> Result<NetworkPolicy, StageError> {
        let data = ctx.get_shared(&data)?;
        let net = p.fit(&data, &mut ctx.rng()).map_err(super::fail)?;
        Ok(to_artifact(&net))
    }
}
