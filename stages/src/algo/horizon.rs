//! `horizon`: the planner A_h of the paper's Theorem 1 (appendix, proof of Theorem 1).
//!
//! A_h builds the maximum-likelihood model of the training data and returns the policy
//! that is greedy for the `h`-step value in that model:
//!
//! - `r(s,a)`: mean logged reward of the steps taking `a` at `s`;
//! - `p(s'|s,a)`: from the within-episode transitions only (step `t` to step `t+1`). The
//!   last step of a trajectory contributes its reward and its count `n(s,a)`, but no
//!   transition: the planner's own horizon plays the role of the episode end (the paper's
//!   `pi_2(s) = argmax_a r(s) + sum_s' p(s'|s,a) r(s')` has no termination term). A pair
//!   seen only as a last step has no future.
//! - `Q_1 = r`, `Q_k(s,a) = r(s,a) + sum_s' p(s'|s,a) V_{k-1}(s')`, undiscounted, with
//!   `V_k(s) = max over actions with n(s,a) >= 1 of Q_k(s,a)` (the proof's footnote: only
//!   tried actions are maxed over) and `V = 0` at never-seen observations.
//! - The policy at `s` is one-hot on `argmax_{a: n(s,a) >= 1} Q_h(s,a)`. The table is
//!   stationary, so ties (within 1e-12 relative) matter: in the chain, from `s3` both
//!   "down then up" and "up" reach `s6` within 6 reward terms, and a plain lowest-index
//!   rule would make the executed `A_6` policy dither between `s2` and `s3`. Ties are
//!   therefore broken by `Q_{h-1}`, then `Q_{h-2}`, ..., `Q_1` (reach the reward sooner),
//!   and only then by the lowest action index, so `A_1` picks `a1` (index 0) at `s1` as
//!   the proof says. Never-seen observations get the uniform row.
//!
//! The chain of the proof (built elsewhere in `sim/`; not used here): observations
//! `0..6` are `s1..s6`, action 0 is `a1` (down), 1 is `a2` (up), `R(s1) = 1/6`,
//! `R(s6) = 201`, 6 steps from `s1`, uniform behaviour. `h` counts reward terms, so
//! which `h` first reaches `s6` from `s1` depends on how the simulator logs rewards: if a
//! step carries the reward of the state it starts in (as the proof's `pi_2` reads,
//! `r(s)`), only `A_6` does; if it carries the reward of the state it enters, `A_5`
//! already does. The tests cover both. Any tabular domain works; continuous ones are an
//! error. The rng is not used: A_h is deterministic.

use rand_chacha::ChaCha20Rng;
use serde::{Deserialize, Serialize};

use super::hyperparams::{self as hp, Hyperparams};
use crate::data::{Dataset, Policy};
use crate::error::{Error, Result};

/// The chain MDP's horizon-h MLE planner A_h of Theorem 1.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HorizonParams {
    /// Planning horizon, 1..=6.
    #[serde(default = "HorizonParams::h_default")]
    pub h: usize,
}
impl HorizonParams {
    fn h_default() -> usize {
        6
    }
}

impl Hyperparams for HorizonParams {
    const TABULAR_ONLY: bool = true;
    fn check(&self) -> Result<()> {
        hp::pos("h", (1..=6).contains(&self.h), "must be in 1..=6")
    }
}

/// Trains `horizon` (A_h) on `data`: a one-hot [`Policy::Table`] of `(n_obs, n_actions)`.
pub(crate) fn train(p: &HorizonParams, data: &Dataset, _rng: &mut ChaCha20Rng) -> Result<Policy> {
    let Some(n_obs) = data.n_obs() else {
        return Err(Error::Algo {
            algo: "horizon",
            msg: format!(
                "domain {} has continuous observations; A_h needs a tabular domain",
                data.domain.name()
            ),
        });
    };
    if p.h == 0 {
        return Err(Error::Param {
            field: "h".into(),
            msg: "must be at least 1".into(),
        });
    }
    let n_actions = data.n_actions();
    super::pmdp::check_indices(data, n_obs, n_actions)?;
    let pairs = n_obs * n_actions;

    // Counts: visits and reward sums over all steps; transitions within episodes.
    let mut visits = vec![0u32; pairs];
    let mut reward_sum = vec![0.0; pairs];
    let mut moves = vec![0u32; pairs];
    let mut next = vec![0u32; pairs * n_obs];
    for t in &data.trajectories {
        for (k, s) in t.steps.iter().enumerate() {
            let pair = s.obs as usize * n_actions + s.action as usize;
            visits[pair] += 1;
            reward_sum[pair] += s.reward;
            if let Some(n) = t.steps.get(k + 1) {
                moves[pair] += 1;
                next[pair * n_obs + n.obs as usize] += 1;
            }
        }
    }
    let reward: Vec<f64> = (0..pairs)
        .map(|i| {
            if visits[i] > 0 {
                reward_sum[i] / f64::from(visits[i])
            } else {
                0.0
            }
        })
        .collect();

    // qs[k] = Q_{k+1}, kept for the tie-breaking below.
    let mut qs: Vec<Vec<f64>> = vec![reward.clone()];
    let mut v = vec![0.0; n_obs];
    for _ in 1..p.h {
        let q = qs.last().expect("qs starts with Q_1");
        for (s, vs) in v.iter_mut().enumerate() {
            *vs = (0..n_actions)
                .filter(|&a| visits[s * n_actions + a] > 0)
                .map(|a| q[s * n_actions + a])
                .fold(None, |m: Option<f64>, x| Some(m.map_or(x, |m| m.max(x))))
                .unwrap_or(0.0);
        }
        let q_next: Vec<f64> = (0..pairs)
            .map(|pair| {
                let future = if moves[pair] > 0 {
                    let row = &next[pair * n_obs..(pair + 1) * n_obs];
                    let total: f64 = row.iter().zip(&v).map(|(&c, vs)| f64::from(c) * vs).sum();
                    total / f64::from(moves[pair])
                } else {
                    0.0
                };
                reward[pair] + future
            })
            .collect();
        qs.push(q_next);
    }

    // Greedy on Q_h; ties go to the action that is better at shorter horizons
    // (Q_{h-1}, then Q_{h-2}, ...: reach the reward sooner), then to the lowest index.
    let mut probs = vec![0.0; pairs];
    for s in 0..n_obs {
        let row = &mut probs[s * n_actions..(s + 1) * n_actions];
        let mut best: Option<usize> = None;
        for a in (0..n_actions).filter(|&a| visits[s * n_actions + a] > 0) {
            let better = match best {
                None => true,
                Some(b) => {
                    let (x, y) = (s * n_actions + a, s * n_actions + b);
                    let mut verdict = false;
                    for q in qs.iter().rev() {
                        let tol = 1e-12 * q[y].abs().max(1.0);
                        if q[x] > q[y] + tol {
                            verdict = true;
                            break;
                        }
                        if q[x] < q[y] - tol {
                            break;
                        }
                    }
                    verdict
                }
            };
            if better {
                best = Some(a);
            }
        }
        match best {
            Some(a) => row[a] = 1.0,
            None => row.fill(1.0 / n_actions as f64),
        }
    }
    Ok(Policy::Table {
        n_obs,
        n_actions,
        probs,
    })
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;

    use super::*;
    use crate::algo::pmdp::tests::step;
    use crate::data::{DomainKind, Trajectory};

    fn state_reward(s: u32) -> f64 {
        match s {
            0 => 1.0 / 6.0,
            5 => 201.0,
            _ => 0.0,
        }
    }

    /// The proof's chain, one trajectory per action sequence `0..64` (bit `t` = action
    /// at step `t`). `entered`: log the reward of the state entered instead of the state
    /// left. `keep` filters sequences.
    fn chain_data(entered: bool, keep: impl Fn(u32) -> bool) -> Dataset {
        let trajectories = (0..64u32)
            .filter(|&seq| keep(seq))
            .map(|seq| {
                let mut s = 0u32;
                let mut steps = Vec::new();
                for t in 0..6 {
                    let a = (seq >> t) & 1;
                    let s2 = if a == 1 {
                        (s + 1).min(5)
                    } else {
                        s.saturating_sub(1)
                    };
                    let r = state_reward(if entered { s2 } else { s });
                    steps.push(step(s, a, r));
                    s = s2;
                }
                Trajectory { id: seq, steps }
            })
            .collect();
        Dataset {
            domain: DomainKind::Chain,
            trajectories,
        }
    }

    fn policy(h: usize, data: &Dataset) -> Policy {
        let p = train(
            &HorizonParams { h },
            data,
            &mut ChaCha20Rng::seed_from_u64(0),
        )
        .unwrap();
        p.validate(2).unwrap();
        p
    }

    fn action_at(p: &Policy, s: u32) -> usize {
        let pr = p.probs(s, &[], 2).unwrap();
        assert!(pr == [1.0, 0.0] || pr == [0.0, 1.0], "state {s}: {pr:?}");
        usize::from(pr[1] == 1.0)
    }

    #[test]
    fn only_the_full_horizon_goes_up_when_steps_carry_their_states_reward() {
        let data = chain_data(false, |_| true);
        for h in 1..=5 {
            assert_eq!(action_at(&policy(h, &data), 0), 0, "A_{h} at s1");
        }
        let full = policy(6, &data);
        for s in 0..5 {
            assert_eq!(action_at(&full, s), 1, "A_6 at s{}", s + 1);
        }
        // Executed from s1, A_6's stationary table walks straight up to s6 (no dithering).
        let mut s = 0u32;
        let mut ret = 0.0;
        for _ in 0..6 {
            ret += state_reward(s);
            s = if action_at(&full, s) == 1 {
                (s + 1).min(5)
            } else {
                s.saturating_sub(1)
            };
        }
        assert!((ret - (201.0 + 1.0 / 6.0)).abs() < 1e-12, "return {ret}");
        // A_2 at s1 is the proof's example: r(s1) + p r(s') is 1/3 for a1, 1/6 for a2.
        assert_eq!(action_at(&policy(2, &data), 0), 0);
    }

    #[test]
    fn without_the_high_return_trajectory_the_full_horizon_stays_down() {
        // Reaching s6 within the episode needs a2 on the first five steps.
        let data = chain_data(false, |seq| seq & 0b11111 != 0b11111);
        assert_eq!(action_at(&policy(6, &data), 0), 0);
        // One copy of the all-a2 trajectory is enough to learn the optimal action.
        let one = chain_data(false, |seq| seq & 0b11111 != 0b11111 || seq == 63);
        assert_eq!(action_at(&policy(6, &one), 0), 1);
    }

    #[test]
    fn entered_state_rewards_shift_the_horizon_by_one() {
        let data = chain_data(true, |_| true);
        assert_eq!(action_at(&policy(4, &data), 0), 0);
        assert_eq!(action_at(&policy(5, &data), 0), 1);
        assert_eq!(action_at(&policy(6, &data), 0), 1);
    }

    #[test]
    fn unseen_states_are_uniform_and_continuous_domains_refused() {
        // Only a1 from s1: s1 is the only state seen.
        let data = chain_data(false, |seq| seq == 0);
        let p = policy(6, &data);
        assert_eq!(action_at(&p, 0), 0);
        assert_eq!(p.probs(3, &[], 2).unwrap(), vec![0.5, 0.5]);
        let mut t = data;
        t.domain = DomainKind::Tutorbot;
        let e = train(
            &HorizonParams { h: 3 },
            &t,
            &mut ChaCha20Rng::seed_from_u64(0),
        );
        assert!(matches!(
            e,
            Err(Error::Algo {
                algo: "horizon",
                ..
            })
        ));
    }
}
