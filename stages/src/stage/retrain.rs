use flow_engine::{StageError, TaskContext, TaskKind};
use serde::{Deserialize, Serialize};

use super::artifact::{RetrainResult, SelectArtifact};
use super::train::{TrainParams, train_task};
use super::truth::truth_task;
use crate::algo::AlgoConfig;
use crate::data::DomainKind;
use crate::select::Selector;
use crate::sim::Truth;

/// Links a selector's choice to the train tasks of that AH pair on all data, one per
/// retrain seed, and to their true values. All are ordinary tasks asked for at run time:
/// one set per distinct choice, shared by every selector that picks it and with the
/// oracle's own trainings. The deployed policy is the retraining with seed 0; the mean
/// and spread over seeds say how much the retraining's own randomness moves its value.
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
    /// Number of all-data retrainings (`retrain.seeds`).
    pub seeds: u32,
}

impl TaskKind for RetrainStage {
    const NAME: &'static str = "retrain";
    const VERSION: &'static str = "2";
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
            seed: 0,
        };
        let mut deployed = None;
        let mut true_values = Vec::new();
        for seed in 0..p.seeds.max(1) {
            let tasks = train_task(&p_train.with_seed(seed), all, "all")?;
            if let Some(fit) = tasks.pretrain {
                ctx.require(fit)?;
            }
            let train = tasks.train;
            ctx.require(train.clone())?;
            if p.truth != Truth::None {
                let task = truth_task(p.truth, p.domain, &train)?;
                let v = serde_json::from_slice::<Option<f64>>(&ctx.require(task)?)
                    .map_err(|e| StageError::wrap("decoding true value", e))?;
                true_values.push(v);
            }
            deployed.get_or_insert(train);
        }
        let train = deployed.expect("at least one retraining");
        // A retraining without a number (NaN, sent as null) leaves the mean undefined.
        let true_value = true_values
            .iter()
            .copied()
            .collect::<Option<Vec<f64>>>()
            .filter(|v| !v.is_empty())
            .map(|v| v.iter().sum::<f64>() / v.len() as f64);
        super::to_json(&RetrainResult {
            selector: p.selector.to_string(),
            ah: choice.ah,
            algo: choice.algo,
            params: choice.params,
            score: choice.score,
            tied: choice.tied,
            true_value,
            true_values,
            policy_task: train.key().to_hex(),
        })
    }
}
