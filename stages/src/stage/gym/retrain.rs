use flow_engine::{Dep, StageError, TaskContext, TaskKind};
use serde::{Deserialize, Serialize};

use super::train::gym_train_task;
use super::truth::{GymTruthParams, GymTruthStage};
use crate::data::Episodes;
use crate::select::Selector;
use crate::stage::artifact::{RetrainResult, SelectArtifact};

/// The continuous-control twin of the `retrain` kind: links a selector's choice to the
/// pair's all-data trainings (one per retrain seed) and their rollout values, asked for at
/// run time and shared with the oracle's. Its own kind because its trainings read episodes,
/// not a tabular dataset.
pub(crate) struct GymRetrainStage;

/// The selector, the retrain seeds, and how trainings and true values are made.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct GymRetrainParams {
    /// The selector whose choice this retrains.
    pub selector: Selector,
    /// Number of all-data retrainings (`retrain.seeds`).
    pub seeds: u32,
    /// The libraries' versions.
    pub library: String,
    /// torch's threads of a training.
    pub threads: usize,
    /// The rollouts of the true value (none without truth).
    pub truth: Option<GymTruthParams>,
    /// The training seed of the first retraining (retrain seed `s` is trained with
    /// `first_seed + s`): 0, or the replicate's own for a replicate of imported episodes
    /// (`Pipeline::first_all_data_seed`). Left out of the key at 0.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub first_seed: u32,
}

fn is_zero(x: &u32) -> bool {
    *x == 0
}

impl TaskKind for GymRetrainStage {
    const NAME: &'static str = "gym-retrain";
    const VERSION: &'static str = "2";
    type Params = GymRetrainParams;
    /// The selector's choice, and all the data.
    type Inputs = (Dep<SelectArtifact>, Dep<Episodes>);
    type Output = RetrainResult;

    fn run(
        &self,
        p: GymRetrainParams,
        (choice, all): Self::Inputs,
        ctx: &TaskContext<'_>,
    ) -> Result<RetrainResult, StageError> {
        let choice = ctx.get(&choice)?;
        let mut deployed = None;
        let mut true_values = Vec::new();
        for seed in 0..p.seeds.max(1) {
            let pair = choice.choice.with_seed(p.first_seed + seed);
            let train = gym_train_task(&pair, &pair.algo.id(), &p.library, p.threads, all, "all")?;
            ctx.ensure(&train)?;
            if let Some(t) = &p.truth {
                let label = format!("{} on all{}", pair.algo.id(), train_suffix(seed));
                let task = GymTruthStage::task(t, &train.dep(), label)?;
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

fn train_suffix(seed: u32) -> String {
    match seed {
        0 => String::new(),
        s => format!(" (seed {s})"),
    }
}
