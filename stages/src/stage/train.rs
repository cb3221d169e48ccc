use std::borrow::Cow;

use flow_engine::{StageError, TaskContext, TaskKey, TaskKind, TaskSpec};
use serde::{Deserialize, Serialize};

use super::file::{FileParams, FileStage};
use super::pretrain::pretrain_task;
use crate::algo::pretrain::from_artifact;
use crate::algo::{self, AlgoConfig, CommandContext, CommandOutcome};
use crate::data::{Dataset, NetworkPolicy, Policy};

/// A user file a training reads (a `command` pair's `script` and `deps`): where it goes
/// in the work directory, and its content's identity. Its bytes are the `file` task input
/// of the same position.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FileRef {
    /// Path relative to the pipeline file's folder.
    pub path: String,
    /// The `file` task's parameters.
    pub file: FileParams,
}

/// An AH pair as trained: its configuration and the user files it reads. Inputs: the
/// subset, then the `pretrain` task of the pair's [`AlgoConfig::pretraining`] if it has
/// one, then one `file` task per entry of `files`, in order (only `command` pairs have
/// files, and they have no pretraining).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainParams {
    /// The complete configuration, `{"algo": NAME, ...parameters}`.
    pub algo: AlgoConfig,
    /// Files the training reads, by content.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub files: Vec<FileRef>,
    /// Which of the `retrain.seeds` all-data trainings this is. It only enters the key,
    /// hence the random stream; 0 (the first, and every split training) is left out of the
    /// key, so a pipeline without retrain seeds keys its trainings as before.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub seed: u32,
}

fn is_zero(x: &u32) -> bool {
    *x == 0
}

impl TrainParams {
    /// The same pair, for retrain seed `seed`.
    pub fn with_seed(&self, seed: u32) -> TrainParams {
        TrainParams {
            seed,
            ..self.clone()
        }
    }
}

/// Trains one AH pair on one subset. The output is a [`Policy`] (a full table for tabular
/// domains), checked before it is stored. Versioned per algorithm:
/// `<stage version>+<algo>.<algo version>`.
pub(crate) struct TrainStage;

impl TaskKind for TrainStage {
    const NAME: &'static str = "train";
    const VERSION: &'static str = "1";
    type Params = TrainParams;

    fn version(p: &TrainParams) -> Cow<'static, str> {
        Cow::Owned(format!(
            "{}+{}.{}",
            Self::VERSION,
            p.algo.name(),
            p.algo.version()
        ))
    }

    fn run(&self, p: TrainParams, ctx: &TaskContext<'_>) -> Result<Vec<u8>, StageError> {
        let cfg = p.algo;
        cfg.check().map_err(super::fail)?;
        let data = ctx.input_shared::<Dataset>(0)?;
        let has_fit = cfg.pretraining(p.seed).is_some();
        let first_file = 1 + usize::from(has_fit);
        let pretrained = match has_fit {
            true => {
                let net = ctx.input_shared::<NetworkPolicy>(1)?;
                Some(from_artifact(&net).map_err(super::fail)?)
            }
            false => None,
        };
        let policy: Policy = match &cfg {
            AlgoConfig::Command(c) => {
                let deps = p
                    .files
                    .iter()
                    .enumerate()
                    .map(|(i, f)| Ok((f.path.clone(), ctx.input(first_file + i)?)))
                    .collect::<Result<Vec<_>, StageError>>()?;
                let cctx = CommandContext {
                    workdir: ctx.scratch_dir()?,
                    ah_label: cfg.id(),
                    seed: ctx.seed(),
                    deps,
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
            _ => algo::train_from(&cfg, &data, pretrained, &mut ctx.rng()),
        }
        .map_err(super::fail)?;
        policy
            .validate(data.n_actions())
            .map_err(|e| StageError::msg(format!("{}: {e}", cfg.name())))?;
        super::to_json(&policy)
    }
}

/// The train task of an AH pair on a subset, and the `pretrain` task it reads (input 1)
/// when the pair has one. Add `pretrain` to a DAG before `train`.
#[derive(Debug, Clone)]
pub struct TrainTasks {
    /// The shared softmax fit the training starts from.
    pub pretrain: Option<TaskSpec>,
    /// The training.
    pub train: TaskSpec,
}

/// The train task of an AH pair on a subset. The planner and the retrain stage both build
/// train tasks through here, so a selector's retraining is the very task the oracle plans.
pub fn train_task(
    p: &TrainParams,
    subset: TaskKey,
    subset_label: &str,
) -> flow_engine::Result<TrainTasks> {
    train_task_as(p, &p.algo.id(), subset, subset_label)
}

/// [`train_task`] given the pair's id, `p.algo.id()`: the planner trains each pair on
/// every subset, and working the id out of the parameters each time was a tenth of
/// planning the paper's grid. The id names the task; it is not part of its key.
pub fn train_task_as(
    p: &TrainParams,
    id: &str,
    subset: TaskKey,
    subset_label: &str,
) -> flow_engine::Result<TrainTasks> {
    debug_assert_eq!(id, p.algo.id());
    let mut inputs = vec![subset];
    let pretrain = match p.algo.pretraining(p.seed) {
        Some(fit) => Some(pretrain_task(&fit, subset, subset_label)?),
        None => None,
    };
    if let Some(t) = &pretrain {
        inputs.push(t.key());
    }
    for f in &p.files {
        inputs.push(file_task(f)?.key());
    }
    let label = format!("train {id} on {subset_label}");
    Ok(TrainTasks {
        pretrain,
        train: TrainStage::task(p, inputs, label)?.with_ah(id),
    })
}

/// The `file` task holding a training's user file, ingested by `flow run`.
pub fn file_task(f: &FileRef) -> flow_engine::Result<TaskSpec> {
    FileStage::task(&f.file, vec![], format!("file {}", f.path))
}
