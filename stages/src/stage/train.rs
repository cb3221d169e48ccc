use flow_engine::{Stage, StageError, TaskContext};
use serde::Deserialize;

use crate::algo::{self, AlgoConfig, CommandContext, CommandOutcome};
use crate::data::{Dataset, Policy};

/// Trains one AH pair on one subset. The output is a [`Policy`] (a full table for tabular
/// domains), checked before it is stored.
pub(crate) struct TrainStage;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Params {
    algo: String,
    params: serde_json::Map<String, serde_json::Value>,
}

impl Stage for TrainStage {
    fn kind(&self) -> &'static str {
        super::kinds::TRAIN.0
    }
    fn version(&self) -> &'static str {
        super::kinds::TRAIN.1
    }
    fn run(&self, ctx: &TaskContext<'_>) -> Result<Vec<u8>, StageError> {
        let p: Params = ctx.params()?;
        let cfg = AlgoConfig::from_params(&p.algo, &p.params).map_err(super::fail)?;
        let data: Dataset = ctx.input_json(0)?;
        let policy: Policy = match &cfg {
            AlgoConfig::Command(c) => {
                // Interim until the planner records `script`/`deps` as inputs: no files.
                let cctx = CommandContext {
                    workdir: ctx.scratch_dir()?,
                    ah_label: crate::pipeline::ah_id(&cfg),
                    seed: ctx.seed(),
                    deps: Vec::new(),
                    cancelled: &|| ctx.cancelled(),
                };
                match algo::train_command(c, &data, &cctx) {
                    Ok(CommandOutcome::Trained(p)) => Ok(p),
                    Ok(CommandOutcome::Cancelled) => {
                        return Err(flow_engine::Error::Interrupted.into());
                    }
                    Err(e) => Err(e),
                }
            }
            _ => algo::train(&cfg, &data, &mut ctx.rng()),
        }
        .map_err(super::fail)?;
        policy
            .validate(data.n_actions())
            .map_err(|e| StageError::msg(format!("{}: {e}", cfg.name())))?;
        super::to_json(&policy)
    }
}
