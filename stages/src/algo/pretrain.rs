//! The softmax fit that several AH pairs start from, computed once per subset and shared.
//!
//! Five algorithms begin with the same step, a softmax network fitted by minibatch Adam
//! to per-row action targets ([`super::softmax::fit_softmax_distinct`]):
//! - `bc` is that fit towards the safe behaviour probabilities (then masked);
//! - `bc_pois` and `bc_mini_pois` start POIS from it (the BC initialisation, minibatches of
//!   [`super::pois::BC_BATCH`] transitions);
//! - `bcq` and `mbsqi` fit their generative model G to the logged actions this way before
//!   Q is trained.
//!
//! The fit depends only on what [`Pretraining`] holds (targets, widths, epochs, learning
//! rate, batch, the training's retrain seed) and on the subset, not on the parameters of
//! the later phase (`ess_penalty`, `batch` of mini-POIS, `threshold`, `beta`). So a
//! pipeline runs it as a `pretrain` task of its own, keyed by exactly those, and every
//! training that starts from it takes it as an input: in the paper's Sepsis grid one BC
//! fit serves a BC pair, 3 BC+POIS and 3 BC+mini-POIS pairs, and one G fit 3 BCQ and 9
//! MBS-QI pairs.
//!
//! Its random stream is seeded from the `pretrain` task's key, the later phase's from the
//! training's. Pairs that share a fit therefore start from the same network. That is what
//! the authors' code does: `pois/offline_pg.py` calls `set_random_seed(seed)` with one
//! fixed seed before each AH pair's BC pretraining, so pairs differing only in the POIS
//! phase's parameters are pretrained identically. Difference: there, pairs of different BC
//! parameters share the seed too; here their fits are seeded apart, by their keys.
//!
//! [`super::train`] (benches, tests) runs the fit from the training's own stream and
//! continues with it, as the one-task trainings before version 3 of these algorithms
//! did.

use rand_chacha::ChaCha20Rng;
use serde::{Deserialize, Serialize};

use super::softmax::{fit_softmax_distinct, safe_behavior};
use crate::data::{Dataset, NetworkPolicy};
use crate::error::Result;
use crate::nn::{Mlp, Transitions};

/// What the softmax network is fitted towards, per logged row.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase", deny_unknown_fields)]
pub enum Targets {
    /// The logged behaviour probabilities with actions below `safety` removed and the
    /// rest renormalised (BC, and the BC initialisation of POIS).
    Behavior {
        /// The safety threshold.
        safety: f64,
    },
    /// One-hot of the logged action (BCQ's and MBS-QI's generative model G).
    Actions,
}

/// A shared softmax fit, complete: equal values give the same network on the same data.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Pretraining {
    /// The per-row targets.
    pub targets: Targets,
    /// Hidden layer widths.
    pub hidden: Vec<usize>,
    /// Passes over the data.
    pub epochs: usize,
    /// Adam learning rate.
    pub lr: f64,
    /// Minibatch size in transitions.
    pub batch: usize,
    /// The retrain seed of the trainings it serves (see `TrainParams::seed`): the
    /// `retrain.seeds` all-data trainings of a pair must not share their start. Left out
    /// of the key when 0.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub seed: u32,
}

fn is_zero(x: &u32) -> bool {
    *x == 0
}

impl Pretraining {
    /// A short name for labels: `behavior{hidden=[64,64],epochs=20,safety=0.01}`.
    pub fn id(&self) -> String {
        let hidden: Vec<String> = self.hidden.iter().map(usize::to_string).collect();
        let mut parts = vec![
            format!("hidden=[{}]", hidden.join(",")),
            format!("epochs={}", self.epochs),
            format!("lr={}", self.lr),
            format!("batch={}", self.batch),
        ];
        let name = match self.targets {
            Targets::Behavior { safety } => {
                parts.push(format!("safety={safety}"));
                "behavior"
            }
            Targets::Actions => "actions",
        };
        if self.seed > 0 {
            parts.push(format!("seed={}", self.seed));
        }
        format!("{name}{{{}}}", parts.join(","))
    }

    /// Fits the network on `data` (logits over actions).
    pub fn fit(&self, data: &Dataset, rng: &mut ChaCha20Rng) -> Result<Mlp> {
        let tr = Transitions::from_dataset(data, "pretrain")?;
        Ok(self.fit_transitions(&tr, rng))
    }

    /// [`Pretraining::fit`] on transitions already built.
    pub(crate) fn fit_transitions(&self, tr: &Transitions, rng: &mut ChaCha20Rng) -> Mlp {
        fit_softmax_distinct(
            &self.targets(tr),
            &self.hidden,
            self.epochs,
            self.lr,
            self.batch,
            tr,
            rng,
        )
    }

    /// The per-row targets of the fit on `tr`, `(n, n_actions)`.
    pub(crate) fn targets(&self, tr: &Transitions) -> ndarray::Array2<f64> {
        let mut targets = ndarray::Array2::zeros((tr.len(), tr.n_actions));
        match self.targets {
            Targets::Behavior { safety } => {
                for (b, t) in tr.behavior.rows().into_iter().zip(targets.rows_mut()) {
                    safe_behavior(b, safety, t);
                }
            }
            Targets::Actions => {
                for (i, &a) in tr.actions.iter().enumerate() {
                    targets[[i, a]] = 1.0;
                }
            }
        }
        targets
    }
}

/// A fitted network as an artifact (plain data, floats exact through JSON).
pub fn to_artifact(net: &Mlp) -> NetworkPolicy {
    net.to_network_policy(1.0)
}

/// The network of a `pretrain` artifact.
pub fn from_artifact(p: &NetworkPolicy) -> Result<Mlp> {
    Mlp::from_network_policy(p)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::algo::bc::tests::sepsis_like;
    use crate::algo::{AlgoConfig, train, train_from};
    use rand::SeedableRng;

    fn fit() -> Pretraining {
        Pretraining {
            targets: Targets::Behavior { safety: 0.01 },
            hidden: vec![8, 8],
            epochs: 2,
            lr: 1e-3,
            batch: 16,
            seed: 0,
        }
    }

    #[test]
    fn the_artifact_gives_back_the_network_bit_for_bit() {
        let data = sepsis_like(60, 13, 2);
        let net = fit()
            .fit(&data, &mut ChaCha20Rng::seed_from_u64(4))
            .unwrap();
        let bytes = serde_json::to_vec(&to_artifact(&net)).unwrap();
        let back = from_artifact(&serde_json::from_slice(&bytes).unwrap()).unwrap();
        assert_eq!(back, net);
    }

    #[test]
    fn a_training_from_the_fit_equals_the_one_stream_training() {
        // `algo::train` fits from the training's stream and goes on with it; a pipeline
        // fits in its own task. Given the same fitted network and the stream where the fit
        // left it, both are the same training.
        let data = sepsis_like(60, 13, 2);
        for name in ["bc", "bc_pois", "bc_mini_pois", "bcq", "mbsqi"] {
            let mut params = serde_json::Map::new();
            params.insert("epochs".into(), 2.into());
            params.insert("hidden".into(), serde_json::json!([8, 8]));
            let cfg = AlgoConfig::from_params(name, &params).unwrap();
            let one = train(&cfg, &data, &mut ChaCha20Rng::seed_from_u64(5)).unwrap();
            let mut rng = ChaCha20Rng::seed_from_u64(5);
            let net = cfg.pretraining(0).unwrap().fit(&data, &mut rng).unwrap();
            let net = from_artifact(&to_artifact(&net)).unwrap();
            let two = train_from(&cfg, &data, Some(net), &mut rng).unwrap();
            assert_eq!(one, two, "{name}");
        }
    }

    #[test]
    fn a_pretrained_network_goes_only_where_a_fit_is_declared() {
        let data = sepsis_like(30, 13, 2);
        let mut rng = ChaCha20Rng::seed_from_u64(1);
        let bc = AlgoConfig::from_params("bc", &Default::default()).unwrap();
        let err = train_from(&bc, &data, None, &mut rng).unwrap_err();
        assert!(err.to_string().contains("none was given"), "{err}");
        let pois = AlgoConfig::from_params("pois", &Default::default()).unwrap();
        assert!(pois.pretraining(0).is_none());
        let net = fit().fit(&data, &mut rng).unwrap();
        let err = train_from(&pois, &data, Some(net), &mut rng).unwrap_err();
        assert!(err.to_string().contains("has no pretraining"), "{err}");
    }

    #[test]
    fn retrain_seeds_and_targets_are_part_of_the_fit() {
        let bc = AlgoConfig::from_params("bc", &Default::default()).unwrap();
        let bcq = AlgoConfig::from_params("bcq", &Default::default()).unwrap();
        assert_ne!(bc.pretraining(0), bc.pretraining(1));
        assert_eq!(
            bc.pretraining(0).unwrap().targets,
            Targets::Behavior { safety: 0.01 }
        );
        assert_eq!(bcq.pretraining(2).unwrap().targets, Targets::Actions);
        let json = serde_json::to_value(bc.pretraining(0).unwrap()).unwrap();
        assert!(
            json.get("seed").is_none(),
            "seed 0 stays out of the key: {json}"
        );
    }
}
