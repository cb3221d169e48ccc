use std::borrow::Cow;

use flow_engine::{Dep, StageError, Task, TaskContext, TaskKind};
use serde::{Deserialize, Serialize};

use super::PolicyFile;
use crate::algo::AlgoConfig;
use crate::data::Episodes;
use crate::stage::train::TrainParams;

/// Trains one continuous-control AH pair (a d3rlpy algorithm) on one episodes subset in
/// the Python worker; the output is the worker's policy file. Versioned per algorithm and
/// worker: `<kind version>+<algo>.<algo version>+worker.<hash>`.
pub(crate) struct GymTrainStage;

/// The pair, the libraries it is trained with and the threads it may use.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct GymTrainParams {
    /// The AH pair as the score table and the selectors know it.
    pub pair: TrainParams,
    /// The libraries' versions (`python::Libraries::key`).
    pub library: String,
    /// torch's threads. Part of the key: a reduction split over more threads may round
    /// differently.
    pub threads: usize,
}

impl TaskKind for GymTrainStage {
    const NAME: &'static str = "gym-train";
    const VERSION: &'static str = "1";
    type Params = GymTrainParams;
    /// The training subset.
    type Inputs = Dep<Episodes>;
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
        data: Dep<Episodes>,
        ctx: &TaskContext<'_>,
    ) -> Result<PolicyFile, StageError> {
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

/// The training of `pair` (shown as `shown`) on `data` (the subset `label`).
pub(crate) fn gym_train_task(
    pair: &TrainParams,
    shown: &str,
    library: &str,
    threads: usize,
    data: Dep<Episodes>,
    label: &str,
) -> flow_engine::Result<Task<GymTrainStage>> {
    let p = GymTrainParams {
        pair: pair.clone(),
        library: library.to_string(),
        threads,
    };
    let seed = match pair.seed {
        0 => String::new(),
        s => format!(" (seed {s})"),
    };
    GymTrainStage::task(&p, &data, format!("{shown} on {label}{seed}"))
}
