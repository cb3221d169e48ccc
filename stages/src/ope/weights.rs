//! Importance weights, computed the way the authors' `wis_ope` does.
//!
//! For trajectory `i` of length `T_i`, `rho_{i,t} = pi_e(a_t|s_t) / pi_b(a_t|s_t)` and the
//! cumulative weight is `w_{i,t} = clip(prod_{k<=t} rho_{i,k}, lo, hi)`. Details checked in
//! the authors' code (`envs/sepsis/ope.py` and `pmdp/OPE.py` of StanfordAI4HI/Split-select-retrain):
//! - the running product is **not** clipped while it is formed: the whole
//!   `(n, horizon)` matrix of unclipped products is clipped element-wise at the end, so a
//!   product that rose above `hi` and fell back below it keeps its true value;
//! - past a trajectory's end the last weight is carried (`weights[i, T_i:] = weights[i, T_i - 1]`),
//!   so per-step self-normalised estimators keep finished trajectories in their denominators;
//! - bounds `[1e-16, 1e3]`; a zero behaviour probability of a logged action is an error
//!   (their code asserts it).

use crate::data::{Dataset, Policy};
use crate::{Error, Result};

/// Element-wise clipping bounds of cumulative importance weights, `(lo, hi)`.
pub type Clip = (f64, f64);

/// The authors' bounds.
pub const DEFAULT_CLIP: Clip = (1e-16, 1e3);

/// Per-step quantities of one pass of the evaluation policy over a dataset.
///
/// Shapes: `n` trajectories; `weights[i]` has length `horizon` (the longest trajectory),
/// entries at `t >= len[i]` carry the last weight; `rewards[i]` has length `len[i]`;
/// `pi[i]` is `len[i] * n_actions` row-major evaluation probabilities at every step.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct PolicyPass {
    /// Clipped cumulative weights, `n x horizon`.
    pub weights: Vec<Vec<f64>>,
    /// Rewards per trajectory and step.
    pub rewards: Vec<Vec<f64>>,
    /// Evaluation-policy probabilities of all actions at every step, `len[i] * n_actions`.
    pub pi: Vec<Vec<f64>>,
    /// Longest trajectory.
    pub horizon: usize,
    /// Number of actions.
    pub n_actions: usize,
}

/// Kish's effective sample size of the final importance weights of `policy` on `data`,
/// `(sum_i w_{i,T})^2 / sum_i w_{i,T}^2`, with the authors' clipped weights: how many
/// trajectories an importance-sampling estimate effectively rests on (1 when one
/// trajectory carries all the weight; `n` for the behaviour policy itself).
pub fn effective_sample_size(data: &Dataset, policy: &Policy) -> Result<f64> {
    let pass = policy_pass(data, policy, DEFAULT_CLIP)?;
    let last = |w: &Vec<f64>| w.last().copied().unwrap_or(0.0);
    let sum: f64 = pass.weights.iter().map(last).sum();
    let sq: f64 = pass.weights.iter().map(|w| last(w).powi(2)).sum();
    Ok(if sq > 0.0 { sum * sum / sq } else { 0.0 })
}

/// Runs the policy once over every step of `data` and forms the clipped cumulative weights.
/// Errors on an invalid policy (wrong action count, rows not distributions), an empty
/// dataset, an empty trajectory, behaviour probabilities of the wrong length, a non-finite
/// reward, or a non-positive behaviour probability of a logged action.
pub(crate) fn policy_pass(data: &Dataset, policy: &Policy, clip: Clip) -> Result<PolicyPass> {
    check_clip(clip)?;
    if data.trajectories.is_empty() {
        return Err(Error::Data(
            "off-policy evaluation needs at least one trajectory".into(),
        ));
    }
    let na = data.n_actions();
    policy.validate(na)?;
    let horizon = data
        .trajectories
        .iter()
        .map(|t| t.steps.len())
        .max()
        .unwrap_or(0);
    let mut buf = vec![0.0; na];
    let n = data.trajectories.len();
    let mut out = PolicyPass {
        weights: Vec::with_capacity(n),
        rewards: Vec::with_capacity(n),
        pi: Vec::with_capacity(n),
        horizon,
        n_actions: na,
    };
    for traj in &data.trajectories {
        if traj.steps.is_empty() {
            return Err(Error::Data(format!("trajectory {} has no steps", traj.id)));
        }
        let mut w = Vec::with_capacity(horizon);
        let mut pis = Vec::with_capacity(traj.steps.len() * na);
        let mut prod = 1.0;
        for (t, step) in traj.steps.iter().enumerate() {
            let a = step.action as usize;
            if step.behavior.len() != na || a >= na {
                return Err(Error::ShapeMismatch {
                    what: "behaviour probabilities / action",
                    expected: format!("{na} probabilities and an action below {na}"),
                    got: format!(
                        "{} probabilities, action {a} (trajectory {}, step {t})",
                        step.behavior.len(),
                        traj.id
                    ),
                });
            }
            if !step.reward.is_finite() {
                return Err(Error::Data(format!(
                    "reward {} at trajectory {}, step {t}",
                    step.reward, traj.id
                )));
            }
            let pb = step.behavior[a];
            if !(pb > 0.0 && pb.is_finite()) {
                return Err(Error::Data(format!(
                    "behaviour probability {pb} of the logged action at trajectory {}, step {t}",
                    traj.id
                )));
            }
            policy.probs_into(step.obs, &step.features, &mut buf)?;
            prod *= buf[a] / pb;
            w.push(prod);
            pis.extend_from_slice(&buf);
        }
        let last = *w.last().expect("trajectory has at least one step");
        w.resize(horizon, last);
        for x in &mut w {
            *x = x.clamp(clip.0, clip.1);
        }
        out.weights.push(w);
        out.rewards
            .push(traj.steps.iter().map(|s| s.reward).collect());
        out.pi.push(pis);
    }
    Ok(out)
}

/// `sum_t gamma^t r_t` of one reward sequence.
pub(crate) fn discounted(rewards: &[f64], gamma: f64) -> f64 {
    let mut disc = 1.0;
    let mut total = 0.0;
    for r in rewards {
        total += disc * r;
        disc *= gamma;
    }
    total
}

fn check_clip(clip: Clip) -> Result<()> {
    if !(clip.0 > 0.0 && clip.0 <= clip.1 && clip.1.is_finite()) {
        return Err(Error::Param {
            field: "clip".into(),
            msg: format!("need 0 < lo <= hi < inf, got [{}, {}]", clip.0, clip.1),
        });
    }
    Ok(())
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::data::{DomainKind, Step, Trajectory};

    /// A chain-domain step (2 actions) at observation `obs`.
    pub(crate) fn step(obs: u32, action: u32, reward: f64, behavior: [f64; 2]) -> Step {
        Step {
            obs,
            features: vec![],
            action,
            reward,
            behavior: behavior.to_vec(),
            full_state: None,
        }
    }

    /// Two trajectories of 2 actions, behaviour 0.5/0.5:
    /// traj 0: (s0,a0,r0) (s1,a1,r1); traj 1: (s0,a1,r0)
    pub(crate) fn tiny() -> Dataset {
        Dataset {
            domain: DomainKind::Chain,
            trajectories: vec![
                Trajectory {
                    id: 0,
                    steps: vec![step(0, 0, 0.0, [0.5, 0.5]), step(1, 1, 1.0, [0.5, 0.5])],
                },
                Trajectory {
                    id: 1,
                    steps: vec![step(0, 1, 2.0, [0.5, 0.5])],
                },
            ],
        }
    }

    /// pi(a0|s) = 0.8 in every state of the chain.
    pub(crate) fn pi_08() -> Policy {
        Policy::Table {
            n_obs: 6,
            n_actions: 2,
            probs: [0.8, 0.2].repeat(6),
        }
    }

    /// The Sepsis-POMDP file `marginalized_sepsis_200_w_noise_05.csv` through the real
    /// importer, or `None` when the shared data are absent.
    pub(crate) fn sepsis_200(test: &str) -> Option<Dataset> {
        let dir = crate::testutil::ssr_data(test)?;
        let path = dir.join("marginalized_sepsis_200_w_noise_05.csv");
        Some(
            crate::data::csv::read(&path, crate::data::csv::Format::SsrSepsis)
                .expect("shipped file imports"),
        )
    }

    #[test]
    fn effective_sample_size_counts_the_trajectories_the_weights_rest_on() {
        // The behaviour policy weighs both trajectories 1: ESS = n.
        let ess = |pi: &Policy| effective_sample_size(&tiny(), pi).unwrap();
        assert!((ess(&Policy::uniform_table(6, 2)) - 2.0).abs() < 1e-12);
        // pi_08: final weights 0.64 and 0.4: (1.04)^2 / (0.64^2 + 0.4^2).
        let want = 1.04f64.powi(2) / (0.64f64.powi(2) + 0.4f64.powi(2));
        assert!((ess(&pi_08()) - want).abs() < 1e-12);
        // A deterministic policy that only traj 0 follows: everything on one trajectory.
        let mut probs = [0.0, 1.0].repeat(6);
        probs[0] = 1.0;
        probs[1] = 0.0;
        let det = Policy::Table {
            n_obs: 6,
            n_actions: 2,
            probs,
        };
        assert!((ess(&det) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn weights_are_products_carried_and_clipped() {
        let p = policy_pass(&tiny(), &pi_08(), DEFAULT_CLIP).unwrap();
        assert_eq!(p.horizon, 2);
        // traj 0: 1.6, 1.6 * 0.4 = 0.64; traj 1: 0.4 carried to t = 1.
        let close = |a: &[f64], b: &[f64]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-12);
        assert!(close(&p.weights[0], &[1.6, 0.64]));
        assert!(close(&p.weights[1], &[0.4, 0.4]));
        // Clip at [0.5, 1.0]: the running product is not clipped, only the stored weights.
        let p = policy_pass(&tiny(), &pi_08(), (0.5, 1.0)).unwrap();
        assert!(close(&p.weights[0], &[1.0, 0.64]));
        assert!(close(&p.weights[1], &[0.5, 0.5]));
    }

    #[test]
    fn zero_behaviour_probability_is_an_error() {
        let mut d = tiny();
        d.trajectories[1].steps[0].behavior = vec![1.0, 0.0];
        assert!(matches!(
            policy_pass(&d, &pi_08(), DEFAULT_CLIP),
            Err(Error::Data(_))
        ));
        assert!(policy_pass(&tiny(), &pi_08(), (1.0, 0.5)).is_err());
        let mut d = tiny();
        d.trajectories[0].steps[1].reward = f64::NAN;
        assert!(policy_pass(&d, &pi_08(), DEFAULT_CLIP).is_err());
        // A 3-action table on a 2-action domain.
        assert!(policy_pass(&tiny(), &Policy::uniform_table(6, 3), DEFAULT_CLIP).is_err());
    }
}
