//! `bc`: behaviour cloning with the paper's safety threshold.
//!
//! The network predicts the behaviour policy's action distribution. Following the paper
//! (appendix "Sepsis-POMDP and Sepsis-MDP Experiment Details", BC), actions with
//! `pi_b(a|s) < safety` are masked out of the target, which is renormalised. We fit the
//! masked distribution with the soft-target cross-entropy rather than the paper's squared
//! error: both are minimised by the same target distribution, and cross-entropy through a
//! softmax does not saturate. For tabular domains the trained network is tabulated over
//! every observation and the mask is applied again per observation, using the mean
//! behaviour probabilities logged at that observation (unseen observations keep the
//! unmasked network output). TutorBot gets the unmasked network.
//!
//! Version 3: the fit is a `pretrain` task ([`pretraining`], `super::pretrain`), the
//! same one `bc_pois` and `bc_mini_pois` of the same widths, epochs, safety and learning
//! rate start from; its random stream is that task's.

use ndarray::Array2;
use serde::{Deserialize, Serialize};

use super::hyperparams::{self as hp, Hyperparams, batch_64, hidden_64, lr_default};
use super::pretrain::{Pretraining, Targets};
use super::recipe::Recipe;
use super::softmax::allowed;
use crate::data::{Dataset, Policy};
use crate::error::{Error, Result};
use crate::nn::{Mlp, Transitions, obs_feature_matrix, table_policy, tabulate_probs};

/// Behaviour cloning (paper grid: hidden [32,32]/[64,64]/[128,128], epochs 15/20/25,
/// safety 0/0.01/0.05).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BcParams {
    /// Hidden layer widths.
    #[serde(default = "hidden_64")]
    pub hidden: Vec<usize>,
    /// Passes over the data.
    #[serde(default = "BcParams::epochs_default")]
    pub epochs: usize,
    /// Actions whose behaviour probability is below this are masked out.
    #[serde(default = "BcParams::safety_default")]
    pub safety: f64,
    /// Adam learning rate.
    #[serde(default = "lr_default")]
    pub lr: f64,
    /// Minibatch size in transitions.
    #[serde(default = "batch_64")]
    pub batch: usize,
    /// Trained as the paper's text says (default) or as the authors' code does
    /// ([`Recipe`]: there the safety mask is computed and never applied).
    #[serde(default, skip_serializing_if = "Recipe::is_paper")]
    pub recipe: Recipe,
}
impl BcParams {
    pub(crate) fn epochs_default() -> usize {
        20
    }
    pub(crate) fn safety_default() -> f64 {
        0.01
    }
}

impl Hyperparams for BcParams {
    fn check(&self) -> Result<()> {
        hp::hidden(&self.hidden)?;
        hp::epochs(self.epochs)?;
        hp::prob("safety", self.safety)?;
        hp::pos("lr", self.lr > 0.0, "must be positive")?;
        hp::batch(self.batch, false)
    }
}

/// Mean logged behaviour row per tabular observation, `(n_obs, n_actions)`, and whether
/// each observation was seen.
pub(crate) fn observed_behavior(tr: &Transitions, n_obs: usize) -> (Array2<f64>, Vec<bool>) {
    let mut sum = Array2::zeros((n_obs, tr.n_actions));
    let mut count = vec![0usize; n_obs];
    for (i, &o) in tr.obs.iter().enumerate() {
        let mut row = sum.row_mut(o as usize);
        row += &tr.behavior.row(i);
        count[o as usize] += 1;
    }
    for (mut row, &c) in sum.rows_mut().into_iter().zip(&count) {
        if c > 0 {
            row /= c as f64;
        }
    }
    (sum, count.iter().map(|&c| c > 0).collect())
}

/// The final policy of a softmax network trained under a safety mask: tabular domains
/// get the tabulated softmax with, at every observation seen in `tr`, actions whose mean
/// logged behaviour probability is below `safety` removed and the rest renormalised;
/// continuous domains get the network itself.
pub(crate) fn masked_policy(
    net: &Mlp,
    data: &Dataset,
    tr: &Transitions,
    safety: f64,
) -> Result<Policy> {
    let Some(n_obs) = data.n_obs() else {
        return Ok(Policy::Network(net.to_network_policy(1.0)));
    };
    let x = obs_feature_matrix(data.domain)?;
    let mut probs = tabulate_probs(net, x.view(), 1.0)?;
    let (beh, seen) = observed_behavior(tr, n_obs);
    for ((mut p, b), &s) in probs.rows_mut().into_iter().zip(beh.rows()).zip(&seen) {
        if !s {
            continue;
        }
        let keep = |k: usize| allowed(b[k], safety);
        let kept: f64 = (0..p.len()).filter(|&k| keep(k)).map(|k| p[k]).sum();
        let n_keep = (0..p.len()).filter(|&k| keep(k)).count();
        if n_keep == 0 {
            continue;
        }
        for k in 0..p.len() {
            p[k] = match (keep(k), kept > 0.0) {
                (false, _) => 0.0,
                (true, true) => p[k] / kept,
                (true, false) => 1.0 / n_keep as f64,
            };
        }
    }
    Ok(table_policy(probs))
}

/// `policy` if it is a valid distribution for `data`'s domain, else an [`Error::Algo`]
/// (a diverged training run, e.g. non-finite probabilities).
pub(crate) fn checked(policy: Policy, data: &Dataset, algo: &'static str) -> Result<Policy> {
    policy.validate(data.n_actions()).map_err(|e| Error::Algo {
        algo,
        msg: format!("training produced an invalid policy: {e}"),
    })?;
    Ok(policy)
}

/// Trains `bc` on `data`.
/// BC's softmax fit: towards the safe behaviour probabilities, BC's own batch.
pub(crate) fn pretraining(p: &BcParams, seed: u32) -> Pretraining {
    Pretraining {
        targets: Targets::Behavior {
            safety: p.recipe.safety(p.safety),
        },
        hidden: p.hidden.clone(),
        epochs: p.epochs,
        lr: p.lr,
        batch: p.batch,
        seed,
    }
}

/// BC is its [`pretraining`] masked: the network comes fitted.
pub(crate) fn train(p: &BcParams, data: &Dataset, net: Mlp) -> Result<Policy> {
    let tr = Transitions::from_dataset(data, "bc")?;
    let policy = masked_policy(&net, data, &tr, p.recipe.safety(p.safety))?;
    checked(policy, data, "bc")
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::algo::softmax::safe_behavior;
    use crate::data::{DomainKind, Step, Trajectory};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha20Rng;

    /// BC in one random stream: the fit drawn from `rng`, as `algo::train` runs it.
    fn train(p: &BcParams, data: &Dataset, rng: &mut ChaCha20Rng) -> Result<Policy> {
        super::train(p, data, pretraining(p, 0).fit(data, rng)?)
    }

    /// Behaviour of the synthetic two-state problem: state 0 prefers action 0 (0.7),
    /// state 1 prefers action 1 (0.8) and rarely takes action 0 (0.005).
    pub(crate) fn chain_behavior(obs: u32) -> Vec<f64> {
        if obs == 0 {
            vec![0.7, 0.3]
        } else {
            vec![0.005, 0.995]
        }
    }

    /// Synthetic chain-domain data over observations 0 and 1: each trajectory starts in
    /// 0 or 1 (fair coin), takes `len` steps moving to the other state, acts with
    /// `behavior(obs)`; step `t` pays `reward(is_last, obs, action)`.
    pub(crate) fn synthetic(
        n: usize,
        len: usize,
        behavior: impl Fn(u32) -> Vec<f64>,
        reward: impl Fn(bool, u32, u32) -> f64,
        seed: u64,
    ) -> Dataset {
        let mut rng = ChaCha20Rng::seed_from_u64(seed);
        let trajectories = (0..n as u32)
            .map(|id| {
                let mut obs: u32 = rng.random_range(0..2);
                let steps = (0..len)
                    .map(|t| {
                        let b = behavior(obs);
                        let u: f64 = rng.random();
                        let action = if u < b[0] { 0 } else { 1 };
                        let s = Step {
                            obs,
                            features: crate::nn::obs_features(DomainKind::Chain, obs),
                            action,
                            reward: reward(t + 1 == len, obs, action),
                            behavior: b,
                            full_state: None,
                        };
                        obs = 1 - obs;
                        s
                    })
                    .collect();
                Trajectory { id, steps }
            })
            .collect();
        Dataset {
            domain: DomainKind::Chain,
            trajectories,
        }
    }

    fn row(p: &Policy, o: u32) -> Vec<f64> {
        p.probs(o, &[], 2).unwrap()
    }

    #[test]
    fn the_authors_recipe_clones_the_unmasked_behaviour_at_any_safety() {
        let data = synthetic(300, 4, chain_behavior, |_, _, _| 0.0, 1);
        let p = |safety: f64, recipe: Recipe| BcParams {
            hidden: vec![16, 16],
            epochs: 30,
            safety,
            lr: 3e-3,
            batch: 32,
            recipe,
        };
        let run = |p: &BcParams| train(p, &data, &mut ChaCha20Rng::seed_from_u64(2)).unwrap();
        // The paper masks state 1's action 0 (0.005 < 0.05); the authors' code does not.
        let paper = run(&p(0.05, Recipe::Paper));
        assert_eq!(row(&paper, 1)[0], 0.0);
        let authors = run(&p(0.05, Recipe::Authors));
        assert!(row(&authors, 1)[0] > 0.0);
        assert_eq!(authors, run(&p(0.0, Recipe::Paper)));
        assert_eq!(
            pretraining(&p(0.05, Recipe::Authors), 0),
            pretraining(&p(0.0, Recipe::Paper), 0)
        );
    }

    #[test]
    fn clones_the_behaviour_probabilities() {
        let data = synthetic(300, 4, chain_behavior, |_, _, _| 0.0, 1);
        let p = BcParams {
            hidden: vec![16, 16],
            epochs: 30,
            safety: 0.0,
            lr: 3e-3,
            batch: 32,
            recipe: Recipe::Paper,
        };
        let pol = train(&p, &data, &mut ChaCha20Rng::seed_from_u64(2)).unwrap();
        pol.validate(2).unwrap();
        let r0 = row(&pol, 0);
        let r1 = row(&pol, 1);
        assert!((r0[0] - 0.7).abs() < 0.03, "state 0: {r0:?}");
        assert!((r1[1] - 0.995).abs() < 0.01, "state 1: {r1:?}");
        // With a safety threshold of 0.01 the rare action at state 1 is masked out.
        let safe = train(
            &BcParams {
                safety: 0.01,
                ..p.clone()
            },
            &data,
            &mut ChaCha20Rng::seed_from_u64(2),
        )
        .unwrap();
        assert_eq!(row(&safe, 1), vec![0.0, 1.0]);
        assert!((row(&safe, 0)[0] - 0.7).abs() < 0.03);
        // Unseen observations are rows of the unmasked network.
        let unseen = row(&safe, 4);
        assert!(unseen.iter().all(|&q| q > 0.0), "{unseen:?}");
    }

    #[test]
    fn same_seed_gives_identical_policy() {
        let data = synthetic(50, 4, chain_behavior, |_, _, _| 0.0, 5);
        let p = BcParams {
            hidden: vec![8, 8],
            epochs: 3,
            safety: 0.01,
            lr: 1e-3,
            batch: 16,
            recipe: Recipe::Paper,
        };
        let a = train(&p, &data, &mut ChaCha20Rng::seed_from_u64(9)).unwrap();
        let b = train(&p, &data, &mut ChaCha20Rng::seed_from_u64(9)).unwrap();
        let c = train(&p, &data, &mut ChaCha20Rng::seed_from_u64(10)).unwrap();
        assert_eq!(a, b);
        assert_ne!(a, c);
    }

    /// Synthetic data of Sepsis-POMDP shape: `n` trajectories of `len` steps over random
    /// observations, 8 actions, a random behaviour row per observation, reward +-1 at the
    /// end favouring action 3 at the last step.
    pub(crate) fn sepsis_like(n: usize, len: usize, seed: u64) -> Dataset {
        let mut rng = ChaCha20Rng::seed_from_u64(seed);
        let beh: Vec<Vec<f64>> = (0..144)
            .map(|_| {
                let raw: Vec<f64> = (0..8).map(|_| rng.random::<f64>().powi(3)).collect();
                let s: f64 = raw.iter().sum();
                raw.iter().map(|v| v / s).collect()
            })
            .collect();
        let trajectories = (0..n as u32)
            .map(|id| {
                let steps = (0..len)
                    .map(|t| {
                        let obs: u32 = rng.random_range(0..144);
                        let b = beh[obs as usize].clone();
                        let u: f64 = rng.random();
                        let mut acc = 0.0;
                        let action = b
                            .iter()
                            .position(|p| {
                                acc += p;
                                u < acc
                            })
                            .unwrap_or(7) as u32;
                        Step {
                            obs,
                            features: crate::nn::obs_features(DomainKind::SepsisPomdp, obs),
                            action,
                            reward: if t + 1 == len {
                                if action == 3 { 1.0 } else { -0.2 }
                            } else {
                                0.0
                            },
                            behavior: b,
                            full_state: None,
                        }
                    })
                    .collect();
                Trajectory { id, steps }
            })
            .collect();
        Dataset {
            domain: DomainKind::SepsisPomdp,
            trajectories,
        }
    }

    #[test]
    fn timing_on_sepsis_shaped_data() {
        let data = sepsis_like(500, 13, 3);
        let p = crate::algo::AlgoConfig::from_params("bc", &Default::default()).unwrap();
        let crate::algo::AlgoConfig::Bc(p) = p else {
            panic!()
        };
        let t = std::time::Instant::now();
        let pol = train(&p, &data, &mut ChaCha20Rng::seed_from_u64(1)).unwrap();
        println!(
            "bc default params on {} transitions: {:.3} s",
            data.transitions(),
            t.elapsed().as_secs_f64()
        );
        pol.validate(8).unwrap();
    }

    /// A shipped Sepsis CSV through the real importer: `full` reads the `_full_states`
    /// file as Sepsis-MDP, otherwise the POMDP file.
    pub(crate) fn read_sepsis_csv(path: &std::path::Path, full: bool) -> Dataset {
        let format = if full {
            crate::data::csv::Format::SsrSepsisFull
        } else {
            crate::data::csv::Format::SsrSepsis
        };
        crate::data::csv::read(path, format).unwrap()
    }

    #[test]
    fn clones_the_shipped_sepsis_behaviour() {
        let Some(dir) = crate::testutil::ssr_data("clones_the_shipped_sepsis_behaviour") else {
            return;
        };
        let data = read_sepsis_csv(&dir.join("marginalized_sepsis_200_w_noise_05.csv"), false);
        assert_eq!(data.transitions(), 2571);
        let p = BcParams {
            hidden: vec![64, 64],
            epochs: 20,
            safety: 0.01,
            lr: 1e-3,
            batch: 64,
            recipe: Recipe::Paper,
        };
        let pol = train(&p, &data, &mut ChaCha20Rng::seed_from_u64(0)).unwrap();
        pol.validate(8).unwrap();
        // Mean over logged transitions of the total-variation distance between the policy
        // and the safety-masked logged behaviour row.
        let mut tv = 0.0;
        let mut tv_uniform = 0.0;
        let mut target = ndarray::Array1::zeros(8);
        for s in data.trajectories.iter().flat_map(|t| &t.steps) {
            safe_behavior(
                ndarray::ArrayView1::from(&s.behavior),
                0.01,
                target.view_mut(),
            );
            let q = pol.probs(s.obs, &s.features, 8).unwrap();
            tv += 0.5
                * q.iter()
                    .zip(&target)
                    .map(|(a, b)| (a - b).abs())
                    .sum::<f64>();
            tv_uniform += 0.5 * target.iter().map(|b| (0.125 - b).abs()).sum::<f64>();
        }
        let n = data.transitions() as f64;
        println!(
            "bc on sepsis N=200: mean TV {:.4} (uniform {:.4})",
            tv / n,
            tv_uniform / n
        );
        assert!(tv / n < 0.05, "mean TV {}", tv / n);
    }

    #[test]
    fn every_algorithm_trains_on_the_shipped_sepsis_data() {
        let Some(dir) =
            crate::testutil::ssr_data("every_algorithm_trains_on_the_shipped_sepsis_data")
        else {
            return;
        };
        for (file, full, n_obs) in [
            ("marginalized_sepsis_200_w_noise_05.csv", false, 144),
            (
                "marginalized_sepsis_200_w_noise_05_full_states.csv",
                true,
                1440,
            ),
        ] {
            let data = read_sepsis_csv(&dir.join(file), full);
            assert_eq!(data.transitions(), 2571);
            let tr = Transitions::from_dataset(&data, "test").unwrap();
            let (beh, seen) = observed_behavior(&tr, n_obs);
            for name in ["bc", "bcq", "mbsqi", "pois", "bc_pois", "bc_mini_pois"] {
                let cfg = crate::algo::AlgoConfig::from_params(name, &Default::default()).unwrap();
                let pol =
                    crate::algo::train(&cfg, &data, &mut ChaCha20Rng::seed_from_u64(0)).unwrap();
                let Policy::Table {
                    n_obs: rows, probs, ..
                } = &pol
                else {
                    panic!("{name}: not a table")
                };
                assert_eq!(*rows, n_obs);
                // Mass the policy puts on actions the behaviour takes with probability
                // >= 0.01, averaged over the observations in the data.
                let (mut inside, mut count) = (0.0, 0.0);
                for o in (0..n_obs).filter(|&o| seen[o]) {
                    inside += (0..8)
                        .filter(|&a| beh[[o, a]] >= 0.01)
                        .map(|a| probs[o * 8 + a])
                        .sum::<f64>();
                    count += 1.0;
                }
                // Training-set WIS of the policy (weights clipped to [1e-16, 1e3]).
                let (mut sw, mut swg) = (0.0, 0.0);
                for traj in &data.trajectories {
                    let lw: f64 = traj
                        .steps
                        .iter()
                        .map(|s| {
                            let pe = probs[s.obs as usize * 8 + s.action as usize];
                            (pe / s.behavior[s.action as usize]).ln()
                        })
                        .sum();
                    let w = lw.clamp(1e-16f64.ln(), 1e3f64.ln()).exp();
                    sw += w;
                    swg += w * traj.ret();
                }
                let wis = swg / sw;
                let mean_ret = data.trajectories.iter().map(|t| t.ret()).sum::<f64>()
                    / data.trajectories.len() as f64;
                println!(
                    "{file} {name}: mean in-support mass {:.4}, train WIS {wis:.3} (behaviour {mean_ret:.3})",
                    inside / count
                );
                // The BC-initialised POIS variants improve their own training objective.
                if name.starts_with("bc_") {
                    assert!(wis > mean_ret, "{name} on {file}: WIS {wis}");
                }
                assert!(
                    inside / count > 0.95,
                    "{name} on {file}: {}",
                    inside / count
                );
            }
        }
    }
}
