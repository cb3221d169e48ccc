use std::borrow::Cow;

use flow_engine::{Dep, StageError, TaskContext, TaskKind};
use serde::{Deserialize, Serialize};

use super::PolicyFile;
use crate::data::Episodes;
use crate::ope::{Contributions, Estimator, Terms};
use crate::stage::evaluate::EvalArtifact;

/// Scores one continuous-control policy on one episodes subset with d3rlpy's FQE in the
/// worker: the estimate is the mean over the subset's episodes of `Q(s_0, pi(s_0))`, each
/// episode's value its contribution, so the BCa bound resamples episodes as it does for
/// the tabular estimators.
pub(crate) struct GymFqeStage;

/// FQE's settings (`fqe:` in the pipeline file) and the libraries.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct GymFqeParams {
    /// FQE's own hyperparameters.
    pub fqe: FqeSettings,
    /// The libraries' versions.
    pub library: String,
    /// torch's threads (in the key, as a training's).
    pub threads: usize,
}

/// FQE's hyperparameters. The defaults are d3rlpy's `FQEConfig` (learning rate 1e-4,
/// batch 100) with a [256, 256] Q network and 5,000 steps.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FqeSettings {
    /// Gradient steps.
    #[serde(default = "FqeSettings::steps_default")]
    pub steps: usize,
    /// Learning rate.
    #[serde(default = "FqeSettings::lr_default")]
    pub lr: f64,
    /// Hidden widths of the Q network.
    #[serde(default = "FqeSettings::hidden_default")]
    pub hidden: Vec<usize>,
    /// Minibatch size.
    #[serde(default = "FqeSettings::batch_default")]
    pub batch: usize,
    /// Discount.
    #[serde(default = "FqeSettings::gamma_default")]
    pub gamma: f64,
}

impl FqeSettings {
    fn steps_default() -> usize {
        5_000
    }
    fn lr_default() -> f64 {
        1e-4
    }
    fn hidden_default() -> Vec<usize> {
        vec![256, 256]
    }
    fn batch_default() -> usize {
        100
    }
    fn gamma_default() -> f64 {
        0.99
    }

    /// Range checks, at load time, with the algorithms' own limits; a field is named as
    /// the algorithms' are (`hidden`), and the pipeline check puts it under `fqe.`.
    pub fn check(&self) -> crate::Result<()> {
        use crate::algo::hyperparams as hp;
        hp::pos(
            "steps",
            (1..=crate::algo::d3rlpy::MAX_STEPS).contains(&self.steps),
            &format!("must be in 1..={}", crate::algo::d3rlpy::MAX_STEPS),
        )?;
        hp::pos(
            "lr",
            self.lr.is_finite() && self.lr > 0.0 && self.lr <= 1.0,
            "must be in (0, 1]",
        )?;
        hp::hidden(&self.hidden)?;
        hp::batch(self.batch, false)?;
        hp::pos(
            "gamma",
            self.gamma > 0.0 && self.gamma <= 1.0,
            "must be in (0, 1]",
        )
    }
}

impl Default for FqeSettings {
    fn default() -> Self {
        FqeSettings {
            steps: Self::steps_default(),
            lr: Self::lr_default(),
            hidden: Self::hidden_default(),
            batch: Self::batch_default(),
            gamma: Self::gamma_default(),
        }
    }
}

/// What the worker's `fqe` writes.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Estimate {
    estimate: f64,
    contributions: Vec<f64>,
}

impl TaskKind for GymFqeStage {
    const NAME: &'static str = "gym-fqe";
    const VERSION: &'static str = "1";
    type Params = GymFqeParams;
    /// The policy, and the subset it is scored on.
    type Inputs = (Dep<PolicyFile>, Dep<Episodes>);
    type Output = EvalArtifact;

    /// torch's threads, as many `--jobs` slots.
    fn threads(p: &GymFqeParams) -> usize {
        p.threads
    }

    fn version(_: &GymFqeParams) -> Cow<'static, str> {
        super::versioned(Self::VERSION)
    }

    fn run(
        &self,
        p: GymFqeParams,
        (policy, data): Self::Inputs,
        ctx: &TaskContext<'_>,
    ) -> Result<EvalArtifact, StageError> {
        let policy = super::put(ctx, "policy.d3", ctx.bytes(&policy)?)?;
        let dataset = super::put(ctx, "valid.episodes", ctx.bytes(&data)?)?;
        let out = super::out_path(ctx, "estimate.json")?;
        let request = serde_json::json!({
            "policy": policy,
            "dataset": dataset,
            "params": {
                "learning_rate": p.fqe.lr,
                "batch_size": p.fqe.batch,
                "hidden": p.fqe.hidden,
            },
            "steps": p.fqe.steps,
            "gamma": p.fqe.gamma,
            "seed": super::seed32(ctx),
            "threads": p.threads,
            "out": out,
        });
        super::run(ctx, "fqe", &request)?;
        let e: Estimate = serde_json::from_slice(&super::get("the estimate", &out)?)
            .map_err(|e| StageError::wrap("the worker's estimate file", e))?;
        if !e.estimate.is_finite() || e.contributions.iter().any(|c| !c.is_finite()) {
            return Err(StageError::msg(
                "FQE's estimate is not finite (it diverged)",
            ));
        }
        let n = e.contributions.len() as f64;
        Ok(EvalArtifact {
            estimate: e.estimate,
            contributions: Contributions {
                estimator: Estimator::Fqe,
                terms: Terms::Mean {
                    values: e.contributions,
                },
            },
            // FQE weighs every episode alike.
            ess: n,
        })
    }
}
