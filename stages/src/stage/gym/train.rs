use std::borrow::Cow;

use flow_engine::{
    Bytes, Dep, Inputs, KeyReader, StageError, Task, TaskContext, TaskKey, TaskKind,
};
use serde::{Deserialize, Serialize};

use super::PolicyFile;
use crate::algo::{self, AlgoConfig, CommandContext, CommandOutcome, CommandParams};
use crate::data::Episodes;
use crate::python::WorkerError;
use crate::stage::train::{TrainParams, file_task};

/// Trains one continuous-control AH pair on one episodes subset: a d3rlpy algorithm in the
/// Python worker, or a user's `command` (its policy file then checked by the worker's
/// `check`); the output is the policy file. Versioned per algorithm and worker:
/// `<kind version>+<algo>.<algo version>+worker.<hash>`.
pub(crate) struct GymTrainStage;

/// The pair, the libraries it is trained with and the threads it may use.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct GymTrainParams {
    /// The AH pair as the score table and the selectors know it.
    pub pair: TrainParams,
    /// The libraries' versions (`python::Libraries::key`).
    pub library: String,
    /// torch's threads (a `command` pair's own `threads`). Part of the key: a reduction
    /// split over more threads may round differently.
    pub threads: usize,
}

/// What a training reads: the subset, and one `file` task per entry of
/// [`TrainParams::files`] (a `command` pair's `script` and `deps`), in order.
#[derive(Debug, Clone)]
pub(crate) struct GymTrainInputs {
    /// The training subset.
    pub data: Dep<Episodes>,
    /// The user files' bytes.
    pub files: Vec<Dep<Bytes>>,
}

impl Inputs<GymTrainParams> for GymTrainInputs {
    fn keys(&self, out: &mut Vec<TaskKey>) {
        out.push(self.data.key());
        out.extend(self.files.iter().map(|f| f.key()));
    }
    fn read(p: &GymTrainParams, r: &mut KeyReader<'_>) -> Result<Self, String> {
        Ok(GymTrainInputs {
            data: r.dep()?,
            files: r.deps(p.pair.files.len())?,
        })
    }
}

impl TaskKind for GymTrainStage {
    const NAME: &'static str = "gym-train";
    const VERSION: &'static str = "1";
    type Params = GymTrainParams;
    /// The training subset and the user files.
    type Inputs = GymTrainInputs;
    type Output = PolicyFile;

    /// torch's threads, as many `--jobs` slots.
    fn threads(p: &GymTrainParams) -> usize {
        p.threads
    }

    /// The algorithm, for resources per algorithm (`gym-train.d3rlpy-bcq`).
    fn variant(p: &GymTrainParams) -> Option<String> {
        Some(p.pair.algo.name().to_string())
    }

    fn version(p: &GymTrainParams) -> Cow<'static, str> {
        Cow::Owned(format!(
            "{}+{}.{}{}",
            Self::VERSION,
            p.pair.algo.name(),
            p.pair.algo.version(),
            &super::versioned("")[..]
        ))
    }

    fn run(
        &self,
        p: GymTrainParams,
        inputs: GymTrainInputs,
        ctx: &TaskContext<'_>,
    ) -> Result<PolicyFile, StageError> {
        if let AlgoConfig::Command(c) = &p.pair.algo {
            return train_command(&p, c, &inputs, ctx);
        }
        let data = inputs.data;
        let (algo, params) = worker_algo(&p.pair.algo)?;
        let dataset = super::put(ctx, "train.episodes", ctx.bytes(&data)?)?;
        let out = super::out_path(ctx, "policy.d3")?;
        let request = serde_json::json!({
            "algo": algo,
            "params": params,
            "steps": steps(&p.pair.algo),
            "dataset": dataset,
            "seed": super::seed32(ctx),
            "threads": p.threads,
            "out": out,
        });
        super::run(ctx, "train", &request)?;
        Ok(PolicyFile(super::get("the policy", &out)?))
    }
}

/// A `command` pair: the user's program on the subset as `.npz`, then the policy file it
/// wrote checked by the worker (it must load, fit the data's widths and act finitely). A
/// refused file fails the task naming the file's field, with the command's stderr tail.
fn train_command(
    p: &GymTrainParams,
    c: &CommandParams,
    inputs: &GymTrainInputs,
    ctx: &TaskContext<'_>,
) -> Result<PolicyFile, StageError> {
    let data = ctx.get_shared(&inputs.data)?;
    let deps = p
        .pair
        .files
        .iter()
        .zip(&inputs.files)
        .map(|(f, bytes)| Ok((f.path.clone(), ctx.bytes(bytes)?)))
        .collect::<Result<Vec<_>, StageError>>()?;
    let ah = p.pair.algo.id();
    let cctx = CommandContext {
        workdir: ctx.scratch_dir()?.join("command"),
        ah_label: ah.clone(),
        seed: ctx.seed(),
        python: crate::python::interpreter(),
        deps,
        cancelled: &|| ctx.cancelled(),
    };
    let written = match algo::train_command_episodes(c, &data, &cctx) {
        Ok(CommandOutcome::Trained(w)) => w,
        Ok(CommandOutcome::Cancelled) => return Err(flow_engine::Error::Interrupted.into()),
        Err(e) => return Err(crate::stage::fail(e)),
    };
    let policy = super::put(ctx, "policy.out", &written.bytes)?;
    let dataset = super::put(ctx, "train.episodes", ctx.bytes(&inputs.data)?)?;
    let request = serde_json::json!({
        "policy": policy,
        "dataset": dataset,
        "seed": super::seed32(ctx),
        "threads": p.threads,
    });
    let dir = ctx.scratch_dir()?;
    let timeout = std::time::Duration::from_secs(3600);
    match crate::python::run_verb("check", &request, &dir, timeout, &|| ctx.cancelled()) {
        Ok(()) => Ok(PolicyFile(written.bytes)),
        Err(WorkerError::Cancelled) => Err(flow_engine::Error::Interrupted.into()),
        Err(e) => {
            let at = match &e {
                WorkerError::Input {
                    field: Some(field), ..
                } => format!(" at `{field}`"),
                _ => String::new(),
            };
            let msg = match e {
                WorkerError::Input { message, .. } => message,
                other => other.to_string(),
            };
            Err(crate::stage::fail(crate::Error::Command {
                ah,
                msg: format!("the policy file it wrote (`{{policy}}`) is refused{at}: {msg}"),
                stderr: written.stderr,
            }))
        }
    }
}

/// The worker's algorithm name and d3rlpy parameters of a pair.
fn worker_algo(cfg: &AlgoConfig) -> Result<(&'static str, serde_json::Value), StageError> {
    let (name, p) = match cfg {
        AlgoConfig::D3rlpyBcq(p) => ("bcq", p),
        AlgoConfig::D3rlpyCql(p) => ("cql", p),
        AlgoConfig::D3rlpyAwac(p) => ("awac", p),
        other => {
            return Err(StageError::msg(format!(
                "`{}` is not a continuous-control algorithm",
                other.name()
            )));
        }
    };
    let mut params = serde_json::json!({
        "actor_hidden": p.hidden,
        "actor_learning_rate": p.lr,
        "batch_size": p.batch,
    });
    if let Some(n) = p.action_samples {
        params["n_action_samples"] = serde_json::json!(n);
    }
    Ok((name, params))
}

fn steps(cfg: &AlgoConfig) -> usize {
    match cfg {
        AlgoConfig::D3rlpyBcq(p) | AlgoConfig::D3rlpyCql(p) | AlgoConfig::D3rlpyAwac(p) => p.steps,
        _ => 0,
    }
}

/// The training of `pair` (shown as `shown`) on `data` (the subset `label`), with torch's
/// `threads` (a `command` pair runs with its own `threads` setting); the task names its AH
/// pair, for the planner's and a retrain's tasks alike.
pub(crate) fn gym_train_task(
    pair: &TrainParams,
    shown: &str,
    library: &str,
    threads: usize,
    data: Dep<Episodes>,
    label: &str,
) -> flow_engine::Result<Task<GymTrainStage>> {
    let threads = match &pair.algo {
        AlgoConfig::Command(c) => c.threads,
        _ => threads,
    };
    let p = GymTrainParams {
        pair: pair.clone(),
        library: library.to_string(),
        threads,
    };
    let files = pair
        .files
        .iter()
        .map(|f| file_task(f).map(|t| t.dep()))
        .collect::<flow_engine::Result<_>>()?;
    let inputs = GymTrainInputs { data, files };
    let seed = match pair.seed {
        0 => String::new(),
        s => format!(" (seed {s})"),
    };
    Ok(
        GymTrainStage::task(&p, &inputs, format!("{shown} on {label}{seed}"))?
            .with_ah(pair.algo.id()),
    )
}
