use std::borrow::Cow;

use flow_engine::{
    Bytes, Dep, Inputs, KeyReader, StageError, Task, TaskContext, TaskKey, TaskKind, TaskTemplate,
};
use serde::{Deserialize, Serialize};

use super::file::{FileParams, FileStage};
use super::pretrain::PretrainStage;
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

/// An AH pair as trained: its configuration and the user files it reads ([`TrainInputs`]
/// says what the training reads).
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
    type Inputs = TrainInputs;
    type Output = Policy;

    fn version(p: &TrainParams) -> Cow<'static, str> {
        Cow::Owned(format!(
            "{}+{}.{}",
            Self::VERSION,
            p.algo.name(),
            p.algo.version()
        ))
    }

    /// The algorithm's name: cluster resources may be set per algorithm (`train.bcq`).
    fn variant(p: &TrainParams) -> Option<String> {
        Some(p.algo.name().to_string())
    }

    /// A `command` pair's `threads` setting; flow's own algorithms use one thread.
    fn threads(p: &TrainParams) -> usize {
        match &p.algo {
            AlgoConfig::Command(c) => c.threads,
            _ => 1,
        }
    }

    fn run(
        &self,
        p: TrainParams,
        inputs: TrainInputs,
        ctx: &TaskContext<'_>,
    ) -> Result<Policy, StageError> {
        let cfg = p.algo;
        cfg.check().map_err(super::fail)?;
        let data = ctx.get_shared(&inputs.data)?;
        let pretrained = match &inputs.pretrained {
            Some(fit) => Some(from_artifact(&*ctx.get_shared(fit)?).map_err(super::fail)?),
            None => None,
        };
        let policy: Policy = match &cfg {
            AlgoConfig::Command(c) => {
                let deps = p
                    .files
                    .iter()
                    .zip(&inputs.files)
                    .map(|(f, bytes)| Ok((f.path.clone(), ctx.bytes(bytes)?)))
                    .collect::<Result<Vec<_>, StageError>>()?;
                let cctx = CommandContext {
                    workdir: ctx.scratch_dir()?,
                    ah_label: cfg.id(),
                    seed: ctx.seed(),
                    python: crate::python::interpreter(),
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
        Ok(policy)
    }
}

/// What a training reads: the subset, the shared fit of the pair's
/// [`AlgoConfig::pretraining`] if it has one, and one `file` task per entry of
/// [`TrainParams::files`], in order (only `command` pairs have files, and they have no
/// pretraining).
#[derive(Debug, Clone)]
pub struct TrainInputs {
    /// The subset it trains on.
    pub data: Dep<Dataset>,
    /// The shared softmax fit it starts from.
    pub pretrained: Option<Dep<NetworkPolicy>>,
    /// Its user files' bytes.
    pub files: Vec<Dep<Bytes>>,
}

impl Inputs<TrainParams> for TrainInputs {
    fn keys(&self, out: &mut Vec<TaskKey>) {
        out.push(self.data.key());
        out.extend(self.pretrained.map(|d| d.key()));
        out.extend(self.files.iter().map(|f| f.key()));
    }
    fn read(p: &TrainParams, r: &mut KeyReader<'_>) -> Result<Self, String> {
        Ok(TrainInputs {
            data: r.dep()?,
            pretrained: r.dep_if(p.algo.pretraining(p.seed).is_some())?,
            files: r.deps(p.files.len())?,
        })
    }
}

/// The train task of an AH pair on a subset, and the `pretrain` task it reads when the
/// pair has one. Add `pretrain` to a DAG before `train`.
#[derive(Debug, Clone)]
pub(crate) struct TrainTasks {
    /// The shared softmax fit the training starts from.
    pub pretrain: Option<Task<PretrainStage>>,
    /// The training.
    pub train: Task<TrainStage>,
}

/// The train task of an AH pair on a subset. The planner and the retrain stage both build
/// train tasks through [`TrainTemplate`], so a selector's retraining is the very task the
/// oracle plans.
pub(crate) fn train_task(
    p: &TrainParams,
    subset: Dep<Dataset>,
    subset_label: &str,
) -> flow_engine::Result<TrainTasks> {
    Ok(TrainTemplate::new(p, &p.algo.id())?.tasks(subset, subset_label))
}

/// An AH pair's `train` (and `pretrain`) tasks on any subset, their parameters serialised
/// and encoded once: the planner trains each pair on every subset. Given the pair's id,
/// `p.algo.id()` or the pipeline's label of it, since working it out of the parameters
/// each time was a tenth of planning the paper's grid; it names the tasks, it is not part
/// of their keys.
#[derive(Debug, Clone)]
pub(crate) struct TrainTemplate {
    id: String,
    train: TaskTemplate<TrainStage>,
    /// The shared fit's template and its id, when the pair has one.
    pretrain: Option<(TaskTemplate<PretrainStage>, String)>,
    /// The `file` tasks of the pair's user files, read after the subset and the fit.
    files: Vec<Dep<Bytes>>,
}

impl TrainTemplate {
    /// The templates of pair `p`, named `id` (its [`AlgoConfig::id`], or the label the
    /// pipeline shows it by).
    pub(crate) fn new(p: &TrainParams, id: &str) -> flow_engine::Result<TrainTemplate> {
        let pretrain = match p.algo.pretraining(p.seed) {
            Some(fit) => Some((PretrainStage::template(&fit)?, fit.id())),
            None => None,
        };
        let files = p
            .files
            .iter()
            .map(|f| file_task(f).map(|t| t.dep()))
            .collect::<flow_engine::Result<_>>()?;
        Ok(TrainTemplate {
            id: id.to_string(),
            train: TrainStage::template(p)?,
            pretrain,
            files,
        })
    }

    /// The pair's tasks on `subset`.
    pub(crate) fn tasks(&self, subset: Dep<Dataset>, subset_label: &str) -> TrainTasks {
        let pretrain = self
            .pretrain
            .as_ref()
            .map(|(fit, fit_id)| fit.task(&subset, format!("pretrain {fit_id} on {subset_label}")));
        let inputs = TrainInputs {
            data: subset,
            pretrained: pretrain.as_ref().map(Task::dep),
            files: self.files.clone(),
        };
        let label = format!("train {} on {subset_label}", self.id);
        TrainTasks {
            pretrain,
            train: self.train.task(&inputs, label).with_ah(&self.id),
        }
    }
}

/// The `file` task holding a training's user file, ingested by `flow run`.
pub(crate) fn file_task(f: &FileRef) -> flow_engine::Result<Task<FileStage>> {
    FileStage::task(&f.file, &(), format!("file {}", f.path))
}
