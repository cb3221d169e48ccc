use std::borrow::Cow;

use flow_engine::{StageError, TaskContext, TaskKey, TaskKind, TaskSpec};

use crate::algo::{self, AlgoConfig, CommandContext};
use crate::data::{Dataset, Policy};

/// Trains one AH pair on one subset. The output is a [`Policy`] (a full table for tabular
/// domains), checked before it is stored. Versioned per algorithm:
/// `<stage version>+<algo>.<algo version>`.
pub(crate) struct TrainStage;

impl TaskKind for TrainStage {
    const NAME: &'static str = "train";
    const VERSION: &'static str = "1";
    /// The complete configuration, `{"algo": NAME, ...parameters}`.
    type Params = AlgoConfig;

    fn version(cfg: &AlgoConfig) -> Cow<'static, str> {
        Cow::Owned(format!(
            "{}+{}.{}",
            Self::VERSION,
            cfg.name(),
            cfg.version()
        ))
    }

    fn run(&self, cfg: AlgoConfig, ctx: &TaskContext<'_>) -> Result<Vec<u8>, StageError> {
        cfg.check().map_err(super::fail)?;
        let data: Dataset = ctx.input_json(0)?;
        let policy: Policy = match &cfg {
            AlgoConfig::Command(c) => {
                let cctx = CommandContext {
                    workdir: ctx.scratch_dir()?,
                    ah_label: cfg.id(),
                    seed: ctx.seed(),
                };
                algo::train_command(c, &data, &cctx)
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

/// The train task of an AH pair on a subset. The planner and the retrain stage both build
/// train tasks through here, so a selector's retraining is the very task the oracle plans.
pub fn train_task(
    cfg: &AlgoConfig,
    subset: TaskKey,
    subset_label: &str,
) -> flow_engine::Result<TaskSpec> {
    let id = cfg.id();
    Ok(TrainStage::task(cfg, vec![subset], format!("train {id} on {subset_label}"))?.with_ah(id))
}

pub use super::truth::truth_task;
