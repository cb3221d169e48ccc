use flow_engine::{Stage, StageError, TaskContext};
use serde::Deserialize;

use super::artifact::{RetrainResult, SelectArtifact};
use crate::algo::AlgoConfig;
use crate::data::DomainKind;
use crate::pipeline::{Truth, train_task, truth_task};

/// Links a selector's choice to the train task of that AH pair on all data, and to its
/// true value. Both are ordinary tasks asked for at run time: one per distinct choice,
/// shared by every selector that picks it and with the oracle's own trainings.
pub(crate) struct RetrainStage;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Params {
    selector: String,
    truth: Truth,
    domain: DomainKind,
}

impl Stage for RetrainStage {
    fn kind(&self) -> &'static str {
        super::kinds::RETRAIN.0
    }
    fn version(&self) -> &'static str {
        super::kinds::RETRAIN.1
    }
    fn run(&self, ctx: &TaskContext<'_>) -> Result<Vec<u8>, StageError> {
        let p: Params = ctx.params()?;
        let choice: SelectArtifact = ctx.input_json(0)?;
        let all = ctx
            .input_key(1)
            .ok_or_else(|| StageError::msg("retrain needs the `all` subset"))?;
        let params = choice.params.as_object().cloned().unwrap_or_default();
        let cfg = AlgoConfig::from_params(&choice.algo, &params).map_err(super::fail)?;
        let train = train_task(&cfg, all, "all");
        ctx.require(train.clone())?;
        let true_value = match p.truth {
            Truth::None => None,
            t => serde_json::from_slice::<Option<f64>>(
                &ctx.require(truth_task(t, p.domain, &train))?,
            )
            .map_err(|e| StageError::wrap("decoding true value", e))?,
        };
        super::to_json(&RetrainResult {
            selector: p.selector,
            ah: choice.ah,
            algo: choice.algo,
            params: choice.params,
            score: choice.score,
            true_value,
            policy_task: train.key().to_hex(),
        })
    }
}
