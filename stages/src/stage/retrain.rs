use flow_engine::{Dep, StageError, TaskContext, TaskKind};
use serde::{Deserialize, Serialize};

use super::artifact::{RetrainResult, SelectArtifact};
use super::train::train_task;
use super::truth::truth_task;
use crate::data::{Dataset, DomainKind};
use crate::select::Selector;
use crate::sim::Truth;

/// Links a selector's choice to the train tasks of that AH pair on all data, one per
/// retrain seed, and to their true values. All are ordinary tasks asked for at run time:
/// one set per distinct choice, shared by every selector that picks it and with the
/// oracle's own trainings. The deployed policy is the retraining with seed 0; the mean
/// and spread over seeds say how much the retraining's own randomness moves its value.
pub(crate) struct RetrainStage;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RetrainParams {
    /// The selector whose choice this retrains.
    pub selector: Selector,
    /// How the retrained policy's value is computed.
    pub truth: Truth,
    /// The simulator, for the true value.
    pub domain: DomainKind,
    /// Number of all-data retrainings (`retrain.seeds`).
    pub seeds: u32,
    /// The training seed of the first retraining (retrain seed `s` is trained with
    /// `first_seed + s`): 0, or the replicate's own for a replicate of an imported
    /// dataset (`Pipeline::first_all_data_seed`). Left out of the key at 0.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub first_seed: u32,
}

fn is_zero(x: &u32) -> bool {
    *x == 0
}

impl TaskKind for RetrainStage {
    const NAME: &'static str = "retrain";
    const VERSION: &'static str = "3";
    type Params = RetrainParams;
    /// The selector's choice, and the `all` subset it is retrained on.
    type Inputs = (Dep<SelectArtifact>, Dep<Dataset>);
    type Output = RetrainResult;

    fn run(
        &self,
        p: RetrainParams,
        (choice, all): Self::Inputs,
        ctx: &TaskContext<'_>,
    ) -> Result<RetrainResult, StageError> {
        let choice = ctx.get(&choice)?;
        let mut deployed = None;
        let mut true_values = Vec::new();
        for seed in 0..p.seeds.max(1) {
            let tasks = train_task(&choice.choice.with_seed(p.first_seed + seed), all, "all")?;
            if let Some(fit) = &tasks.pretrain {
                ctx.ensure(fit)?;
            }
            let train = tasks.train;
            ctx.ensure(&train)?;
            if p.truth != Truth::None {
                let task = truth_task(p.truth, p.domain, &train)?;
                true_values.push(ctx.require(&task)?.0);
            }
            deployed.get_or_insert(train);
        }
        let train = deployed.expect("at least one retraining");
        Ok(RetrainResult::of(
            p.selector,
            choice,
            train.key(),
            true_values,
        ))
    }
}
