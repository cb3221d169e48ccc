//! The chain MDP of Theorem 1 (paper appendix, proof of Theorem 1).
//!
//! Six states `s1..s6` (indices `0..6`), two actions: [`DOWN`] (`a1`) moves one state down
//! (staying in `s1`), [`UP`] (`a2`) one state up (staying in `s6`). Every episode starts in
//! `s1` and takes [`HORIZON`] = 6 decisions. The reward is a function of the state,
//! `R(s1) = 1/6`, `R(s6) = 201`, 0 elsewhere, and step `t` logs the reward of the state
//! it decides in, `R(s_t)`: the return is `sum_{t<6} R(s_t)`. Always-up earns
//! `1/6 + 201`; staying in `s1` earns `6 * 1/6 = 1`, the best any other policy gets. An
//! `h`-step planner (`pi_h(s) = argmax_a [r(s) + ...]` over `h` states, the paper's
//! `A_h`) picks up at `s1` only for `h = 6`.
//!
//! The paper's optimal trajectory `tau_h` takes up at all 6 decisions (probability
//! `1/64` under the uniform behaviour policy). The other episodes of the theorem's
//! dataset return at most 1; [`generate_with_optimal`] builds such a dataset with an
//! exact number of `tau_h` episodes.

use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha20Rng;

use crate::data::{Dataset, DomainKind, Policy, Step, Trajectory};
use crate::error::{Error, Result};

/// Number of states.
pub const N_STATES: usize = 6;
/// Number of actions.
pub const N_ACTIONS: usize = 2;
/// Decisions per episode (`H`).
pub const HORIZON: usize = 6;
/// The start state `s1`.
pub const START: usize = 0;
/// `a1`: one state down (stays in `s1`).
pub const DOWN: usize = 0;
/// `a2`: one state up (stays in `s6`).
pub const UP: usize = 1;
/// `R(s)` for each state.
pub const REWARD: [f64; N_STATES] = [1.0 / 6.0, 0.0, 0.0, 0.0, 0.0, 201.0];

/// The deterministic transition: `next_state(s, a)` for `s < 6`, `a < 2`.
pub fn next_state(s: usize, a: usize) -> usize {
    if a == UP {
        (s + 1).min(N_STATES - 1)
    } else {
        s.saturating_sub(1)
    }
}

/// One-hot features of a state (length 6).
pub fn features(s: usize) -> Vec<f64> {
    let mut f = vec![0.0; N_STATES];
    f[s] = 1.0;
    f
}

/// The uniform behaviour policy, a `(6, 2)` table.
pub fn uniform_policy() -> Policy {
    Policy::uniform_table(N_STATES, N_ACTIONS)
}

/// Always up: the optimal policy, a `(6, 2)` table.
pub fn optimal_policy() -> Policy {
    let mut probs = vec![0.0; N_STATES * N_ACTIONS];
    for s in 0..N_STATES {
        probs[s * N_ACTIONS + UP] = 1.0;
    }
    Policy::Table {
        n_obs: N_STATES,
        n_actions: N_ACTIONS,
        probs,
    }
}

fn table(policy: &Policy) -> Result<Vec<f64>> {
    policy.validate(N_ACTIONS)?;
    let mut out = vec![0.0; N_STATES * N_ACTIONS];
    for s in 0..N_STATES {
        policy.probs_into(
            s as u32,
            &features(s),
            &mut out[s * N_ACTIONS..(s + 1) * N_ACTIONS],
        )?;
    }
    Ok(out)
}

/// Exact expected return of a policy (a `(6, 2)` table, or a network over the one-hot
/// features) from `s1` over [`HORIZON`] decisions.
pub fn exact_value(policy: &Policy) -> Result<f64> {
    let t = table(policy)?;
    let mut d = [0.0; N_STATES];
    d[START] = 1.0;
    let mut value = 0.0;
    for _ in 0..HORIZON {
        let mut nd = [0.0; N_STATES];
        for s in 0..N_STATES {
            value += d[s] * REWARD[s];
            for a in 0..N_ACTIONS {
                nd[next_state(s, a)] += d[s] * t[s * N_ACTIONS + a];
            }
        }
        d = nd;
    }
    Ok(value)
}

fn episode<R: Rng>(t: &[f64], rng: &mut R) -> Vec<Step> {
    let mut s = START;
    let mut steps = Vec::with_capacity(HORIZON);
    for _ in 0..HORIZON {
        let row = &t[s * N_ACTIONS..(s + 1) * N_ACTIONS];
        let a = if rng.random::<f64>() < row[0] { 0 } else { 1 };
        steps.push(Step {
            obs: s as u32,
            features: features(s),
            action: a as u32,
            reward: REWARD[s],
            behavior: row.to_vec(),
            full_state: None,
        });
        s = next_state(s, a);
    }
    steps
}

/// `n` episodes under `policy`, trajectory `i` from ChaCha stream `i` of `seed`.
pub fn generate(policy: &Policy, n: usize, seed: u64) -> Result<Dataset> {
    let t = table(policy)?;
    let trajectories = (0..n)
        .map(|i| {
            let mut rng = ChaCha20Rng::seed_from_u64(seed);
            rng.set_stream(i as u64);
            Trajectory {
                id: i as u32,
                steps: episode(&t, &mut rng),
            }
        })
        .collect();
    Ok(Dataset {
        domain: DomainKind::Chain,
        trajectories,
    })
}

/// True for the paper's `tau_h`: up at every decision.
pub fn is_tau_h(t: &Trajectory) -> bool {
    t.steps.len() == HORIZON && t.steps.iter().all(|s| s.action as usize == UP)
}

/// The theorem's dataset: `n` uniform-behaviour episodes of which exactly `n_optimal`
/// are `tau_h` (at positions drawn at random) and the others are uniform episodes
/// conditioned on returning at most 1 (never reaching `s6`). Behaviour probabilities are
/// the uniform 0.5.
pub fn generate_with_optimal(n: usize, n_optimal: usize, seed: u64) -> Result<Dataset> {
    if n_optimal > n {
        return Err(Error::Param {
            field: "n_optimal".into(),
            msg: format!("{n_optimal} optimal episodes among {n}"),
        });
    }
    let mut rng = ChaCha20Rng::seed_from_u64(seed);
    let mut is_opt = vec![false; n];
    is_opt[..n_optimal].iter_mut().for_each(|x| *x = true);
    is_opt.shuffle(&mut rng);
    let t = table(&uniform_policy())?;
    let trajectories = is_opt
        .iter()
        .enumerate()
        .map(|(i, &opt)| {
            let steps = if opt {
                let mut s = START;
                (0..HORIZON)
                    .map(|_| {
                        let step = Step {
                            obs: s as u32,
                            features: features(s),
                            action: UP as u32,
                            reward: REWARD[s],
                            behavior: vec![0.5, 0.5],
                            full_state: None,
                        };
                        s = next_state(s, UP);
                        step
                    })
                    .collect()
            } else {
                loop {
                    let steps = episode(&t, &mut rng);
                    if steps.iter().all(|s| s.obs as usize != N_STATES - 1) {
                        break steps;
                    }
                }
            };
            Trajectory {
                id: i as u32,
                steps,
            }
        })
        .collect();
    Ok(Dataset {
        domain: DomainKind::Chain,
        trajectories,
    })
}

/// Exact probability that a random split with `n_train` of `n` episodes in training
/// puts all `n_optimal` optimal episodes on one side (training or validation), the
/// theorem's failure event. `(200, 3, 100)` gives 0.2462.
pub fn single_split_failure_probability(n: usize, n_optimal: usize, n_train: usize) -> f64 {
    let all_in = |side: usize| -> f64 {
        (0..n_optimal)
            .map(|i| side.saturating_sub(i) as f64 / (n - i) as f64)
            .product()
    };
    all_in(n_train) + all_in(n - n_train)
}

/// The same probability by simulation: `reps` random splits (ChaCha `seed`).
pub fn simulate_split_failure(
    n: usize,
    n_optimal: usize,
    n_train: usize,
    reps: usize,
    seed: u64,
) -> f64 {
    let mut rng = ChaCha20Rng::seed_from_u64(seed);
    let mut idx: Vec<usize> = (0..n).collect();
    let mut fails = 0usize;
    for _ in 0..reps {
        idx.shuffle(&mut rng);
        let in_train = idx[..n_train].iter().filter(|&&i| i < n_optimal).count();
        if in_train == 0 || in_train == n_optimal {
            fails += 1;
        }
    }
    fails as f64 / reps as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_of_the_theorem() {
        assert!((exact_value(&optimal_policy()).unwrap() - (201.0 + 1.0 / 6.0)).abs() < 1e-12);
        let mut stay = vec![0.0; 12];
        (0..6).for_each(|s| stay[s * 2 + DOWN] = 1.0);
        let stay = Policy::Table {
            n_obs: 6,
            n_actions: 2,
            probs: stay,
        };
        assert!((exact_value(&stay).unwrap() - 1.0).abs() < 1e-12);
        // Uniform: 201 w.p. 1/32 (five ups first) plus the s1 rewards.
        let v = exact_value(&uniform_policy()).unwrap();
        let d = generate(&uniform_policy(), 20_000, 3).unwrap();
        let mc = d.trajectories.iter().map(|t| t.ret()).sum::<f64>() / 20_000.0;
        // Returns range to 201; the standard error is about 35 / sqrt(20000) = 0.25.
        assert!((mc - v).abs() < 1.0, "mc {mc} exact {v}");
        assert!((v - (201.0 / 32.0 + 0.5)).abs() < 0.2, "{v}");
    }

    #[test]
    fn failure_probability_is_0_246() {
        let p = single_split_failure_probability(200, 3, 100);
        assert!((p - 0.2462).abs() < 1e-4, "{p}");
        let sim = simulate_split_failure(200, 3, 100, 20_000, 5);
        // Binomial standard error sqrt(0.246 * 0.754 / 20000) = 0.003.
        assert!((sim - p).abs() < 0.012, "{sim}");
    }

    #[test]
    fn theorem_dataset_has_exactly_k_optimal_episodes() {
        let d = generate_with_optimal(200, 3, 1).unwrap();
        assert_eq!(d.trajectories.iter().filter(|t| is_tau_h(t)).count(), 3);
        for t in &d.trajectories {
            assert_eq!(t.steps.len(), HORIZON);
            if !is_tau_h(t) {
                assert!(t.ret() <= 1.0 + 1e-12);
            }
            for w in t.steps.windows(2) {
                assert_eq!(
                    w[1].obs as usize,
                    next_state(w[0].obs as usize, w[0].action as usize)
                );
            }
        }
    }
}
