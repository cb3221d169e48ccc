//! `d3rlpy-bcq`, `d3rlpy-cql`, `d3rlpy-awac`: d3rlpy's continuous-action BCQ, CQL and
//! AWAC, the paper's algorithms for D4RL (appendix "D4RL-Hopper Experiment Details").
//! They are trained by the `gym-train` kind in flow's Python worker
//! (`docs/continuous-protocol.md`), never in Rust: their registry line refuses to train
//! a tabular dataset, and the pipeline check keeps them to gymnasium datasets.
//!
//! The paper varies the policy network's sizes and its learning rate only:
//! BCQ [512,512] / [64,64], CQL [256,256,256] / [64,64,64], AWAC [256,256,256,256] /
//! [64,64,64,64], each at 1e-3 and 1e-4. Everything else is d3rlpy's default for the
//! algorithm (its critic sizes and learning rates, its batch size), except `steps`, the
//! number of gradient steps, which the paper does not state; flow's default is small
//! (5,000) so that a pipeline on two cores finishes, and the paper pipelines set it.
//!
//! The version of d3rlpy (and of torch) is part of every training's key: the pipeline
//! check asks the worker for them and puts them in the task's parameters.

use rand_chacha::ChaCha20Rng;
use serde::{Deserialize, Serialize};

use super::hyperparams::{self as hp, Hyperparams};
use crate::data::{Dataset, Policy};
use crate::error::{Error, Result};
use crate::nn::Mlp;

/// Most gradient steps of a d3rlpy training.
pub const MAX_STEPS: usize = 10_000_000;

/// The hyperparameters of a d3rlpy training.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct D3rlpyParams {
    /// Hidden widths of the policy (actor) network.
    #[serde(default = "D3rlpyParams::hidden_default")]
    pub hidden: Vec<usize>,
    /// The policy's learning rate.
    pub lr: f64,
    /// Gradient steps.
    #[serde(default = "D3rlpyParams::steps_default")]
    pub steps: usize,
    /// Minibatch size in transitions.
    pub batch: usize,
    /// Actions sampled per state (d3rlpy's `n_action_samples`: BCQ's candidates, CQL's
    /// log-sum-exp samples, AWAC's advantage samples); left out, d3rlpy's default. BCQ's
    /// cost grows with it (100 by default, 10 makes a step about 4-7 times cheaper).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub action_samples: Option<usize>,
}

impl D3rlpyParams {
    fn hidden_default() -> Vec<usize> {
        vec![256, 256]
    }
    fn steps_default() -> usize {
        5_000
    }
}

impl Hyperparams for D3rlpyParams {
    const CONTINUOUS: bool = true;
    fn check(&self) -> Result<()> {
        hp::hidden(&self.hidden)?;
        hp::pos(
            "lr",
            self.lr.is_finite() && self.lr > 0.0 && self.lr <= 1.0,
            "must be in (0, 1]",
        )?;
        hp::pos(
            "steps",
            (1..=MAX_STEPS).contains(&self.steps),
            &format!("must be in 1..={MAX_STEPS}"),
        )?;
        hp::batch(self.batch, false)?;
        hp::pos(
            "action_samples",
            self.action_samples
                .is_none_or(|n| (1..=10_000).contains(&n)),
            "must be in 1..=10000",
        )
    }
}

/// d3rlpy's defaults for the policy's learning rate and the batch, per algorithm
/// (`BCQConfig`, `CQLConfig`, `AWACConfig` of d3rlpy 2).
fn defaults(lr: f64, batch: usize) -> impl Fn(&mut serde_json::Map<String, serde_json::Value>) {
    move |params| {
        params.entry("lr").or_insert_with(|| serde_json::json!(lr));
        params
            .entry("batch")
            .or_insert_with(|| serde_json::json!(batch));
    }
}

/// BCQ's defaults: `actor_learning_rate` 1e-3, `batch_size` 100.
pub(crate) fn bcq_defaults(params: &mut serde_json::Map<String, serde_json::Value>) {
    defaults(1e-3, 100)(params)
}
/// CQL's defaults: `actor_learning_rate` 1e-4, `batch_size` 256.
pub(crate) fn cql_defaults(params: &mut serde_json::Map<String, serde_json::Value>) {
    defaults(1e-4, 256)(params)
}
/// AWAC's defaults: `actor_learning_rate` 3e-4, `batch_size` 1024.
pub(crate) fn awac_defaults(params: &mut serde_json::Map<String, serde_json::Value>) {
    defaults(3e-4, 1024)(params)
}

/// A d3rlpy algorithm is trained by the `gym-train` kind on continuous data; this path
/// (tabular data) refuses it.
pub(crate) fn refuse(
    _: &D3rlpyParams,
    _: &Dataset,
    _: Option<Mlp>,
    _: &mut ChaCha20Rng,
) -> Result<Policy> {
    Err(Error::Algo {
        algo: "d3rlpy",
        msg: "a continuous-control algorithm: it trains on a gymnasium dataset only".into(),
    })
}

#[cfg(test)]
mod tests {
    use crate::algo::AlgoConfig;

    #[test]
    fn defaults_are_per_algorithm_and_ranges_are_checked() {
        let bcq = AlgoConfig::from_params("d3rlpy-bcq", &Default::default()).unwrap();
        assert!(bcq.continuous() && !bcq.tabular_only());
        assert_eq!(
            bcq.canonical_params(),
            serde_json::json!({"batch": 100, "hidden": [256, 256], "lr": 0.001, "steps": 5000})
        );
        let cql = AlgoConfig::from_params("d3rlpy-cql", &Default::default()).unwrap();
        assert_eq!(cql.canonical_params()["lr"], 1e-4);
        let bad = serde_json::json!({"lr": 0.0}).as_object().unwrap().clone();
        let e = AlgoConfig::from_params("d3rlpy-awac", &bad).unwrap_err();
        assert!(e.to_string().contains("lr"), "{e}");
    }
}
