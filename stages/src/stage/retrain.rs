use flow_engine::{StageError, TaskContext, TaskKind};
use serde::{Deserialize, Serialize};

use super::artifact::{RetrainResult, SelectArtifact};
use super::train::{TrainParams, train_task};
use super::truth::truth_task;
use crate::algo::AlgoConfig;
use crate::data::DomainKind;
use crate::select::Selector;
use crate::sim::Truth;

/// Links a selector's choice to the train task of that AH pair on all data, and to its
/// true value. Both are ordinary tasks asked for at run time: one per distinct choice,
/// shared by every selector that picks it and with the oracle's own trainings.
pub(crate) struct RetrainStage;

/// Inputs: the selector's choice, then the `all` subset.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RetrainParams {
    /// The selector whose choice this retrains.
    pub selector: Selector,
    /// How the retrained policy's value is computed.
    pub truth: Truth,
    /// The simulator, for the true value.
    pub domain: DomainKind,
}

impl TaskKind for RetrainStage {
    const NAME: &'static str = "retrain";
    const VERSION: &'static str = "1";
    type Params = RetrainParams;

    fn run(&self, p: RetrainParams, ctx: &TaskContext<'_>) -> Result<Vec<u8>, StageError> {
        let choice: SelectArtifact = ctx.input_json(0)?;
        let all = ctx
            .input_key(1)
            .ok_or_else(|| StageError::msg("retrain needs the `all` subset"))?;
        let params = choice.params.as_object().cloned().unwrap_or_default();
        let cfg = AlgoConfig::from_params(&choice.algo, &params).map_err(super::fail)?;
        let p_train = TrainParams {
            algo: cfg,
            files: choice.files.clone(),
        };
        let train = train_task(&p_train, all, "all")?;
        ctx.require(train.clone())?;
        let true_value = match p.truth {
            Truth::None => None,
            t => {
                let task = truth_task(t, p.domain, &train)?;
                serde_json::from_slice::<Option<f64>>(&ctx.require(task)?)
                    .map_err(|e| StageError::wrap("decoding true value", e))?
            }
        };
        super::to_json(&RetrainResult {
            selector: p.selector.to_string(),
            ah: choice.ah,
            algo: choice.algo,
            params: choice.params,
            score: choice.score,
            true_value,
            policy_task: train.key().to_hex(),
        })
    }
}
