//! The optimal policy of the full Sepsis MDP and the behaviour policies built from it, as
//! the paper's data were made (FACTS.md section 2).

use std::sync::OnceLock;

use super::model::SepsisModel;
use super::state::{N_ACTIONS, N_FULL, N_OBS, State};
use super::sums::{STATE_SLOTS, Sums};
use crate::data::Policy;

/// Discount used for planning (reported returns are undiscounted).
pub const GAMMA: f64 = 0.99;
/// Default behaviour noise: `pi_b = (1 - eps) * pi + eps / 8`.
pub const EPSILON: f64 = 0.05;
/// Full states the original's averaging loop never reached.
const SKIPPED_IN_AVERAGE: [usize; 2] = [1438, 1439];

/// `R(s, a) = sum_s' P(s'|s,a) r(s')`, the expected reward of a step.
fn expected_reward(m: &SepsisModel, s: usize, a: usize) -> f64 {
    let (next, prob) = m.row(s, a);
    next.iter()
        .zip(prob)
        .map(|(&j, &p)| p * m.reward[j as usize])
        .sum()
}

/// `Q(s, a) = R(s, a) + gamma sum_s' P(s'|s,a) V(s')`; terminal states are not absorbing.
fn q_value(m: &SepsisModel, r_sa: &[f64], v: &[f64], s: usize, a: usize) -> f64 {
    let (next, prob) = m.row(s, a);
    let pv: f64 = next
        .iter()
        .zip(prob)
        .map(|(&j, &p)| p * v[j as usize])
        .sum();
    r_sa[s * N_ACTIONS + a] + GAMMA * pv
}

/// The first action of maximal Q (exact comparison, as `numpy.argmax`).
fn greedy(m: &SepsisModel, r_sa: &[f64], v: &[f64], s: usize) -> usize {
    let mut best = 0;
    let mut best_q = f64::NEG_INFINITY;
    for a in 0..N_ACTIONS {
        let q = q_value(m, r_sa, v, s, a);
        if q > best_q {
            best = a;
            best_q = q;
        }
    }
    best
}

/// Policy iteration on the full MDP, infinite horizon, discount [`GAMMA`], following the
/// procedure the original used (pymdptoolbox `PolicyIteration`, iterative evaluation):
/// the first policy is greedy for the immediate expected reward; each evaluation starts
/// from `V = 0` and iterates the Bellman operator until the largest change is below
/// `(1 - gamma) / gamma * 1e-4`; improvement takes the first maximising action; the loop
/// stops when the policy no longer changes. The approximate evaluation decides
/// near-ties, and with them the behaviour policy, so it is reproduced rather than
/// replaced by an exact solve. Returns the action of every full state (length 1440) and
/// the last value function.
///
/// Each evaluation sweep sums the policy's rows through [`Sums`], each row's terms in the
/// same order as the plain loop (kept in the tests, which compare the bits), so only the
/// additions of different rows overlap. Policy iteration was 0.23 s of the 0.26 s a cold
/// run's first task (simulating 200 trajectories) took; that task now takes 0.12-0.15 s.
pub fn policy_iteration(m: &SepsisModel) -> (Vec<usize>, Vec<f64>) {
    let r_sa: Vec<f64> = (0..N_FULL * N_ACTIONS)
        .map(|i| expected_reward(m, i / N_ACTIONS, i % N_ACTIONS))
        .collect();
    let zero = vec![0.0; N_FULL];
    let mut pi: Vec<usize> = (0..N_FULL).map(|s| greedy(m, &r_sa, &zero, s)).collect();
    let threshold = (1.0 - GAMMA) / GAMMA * 1e-4;
    let mut v = Box::new([0.0; STATE_SLOTS]);
    let mut nv = Box::new([0.0; STATE_SLOTS]);
    let mut pv = vec![0.0; N_FULL];
    for _iter in 0..1000 {
        let rows = policy_rows(m, &pi);
        v.fill(0.0);
        for _sweep in 0..10_000 {
            rows.compute(&v, &mut pv);
            let mut variation: f64 = 0.0;
            for s in 0..N_FULL {
                nv[s] = r_sa[s * N_ACTIONS + pi[s]] + GAMMA * pv[s];
                variation = variation.max((nv[s] - v[s]).abs());
            }
            std::mem::swap(&mut v, &mut nv);
            if variation < threshold {
                break;
            }
        }
        let next: Vec<usize> = (0..N_FULL).map(|s| greedy(m, &r_sa, &v[..], s)).collect();
        if next == pi {
            break;
        }
        pi = next;
    }
    (pi, v[..N_FULL].to_vec())
}

/// `sum_s' P(s'|s, pi(s)) x(s')` of every full state, laid out for [`Sums::compute`].
fn policy_rows(m: &SepsisModel, pi: &[usize]) -> Sums {
    let mut terms = Vec::new();
    let mut outputs = Vec::with_capacity(N_FULL);
    for (s, &a) in pi.iter().enumerate() {
        let (next, prob) = m.row(s, a);
        let start = terms.len();
        terms.extend(prob.iter().zip(next).map(|(&p, &j)| (p, j as u16)));
        outputs.push((s as u32, start..terms.len()));
    }
    Sums::new(&terms, outputs)
}

/// The optimal actions of the exact model, computed once per process (length 1440).
pub fn optimal_actions() -> &'static [usize] {
    static PI: OnceLock<Vec<usize>> = OnceLock::new();
    PI.get_or_init(|| policy_iteration(SepsisModel::cached()).0)
}

/// `(1 - eps) * onehot + eps / 8` over the 1440 full states; `eps = 0` is the optimal
/// policy itself. Table `(1440, 8)`.
pub fn full_state_behavior(epsilon: f64) -> Policy {
    let pi = optimal_actions();
    let mut probs = vec![epsilon / N_ACTIONS as f64; N_FULL * N_ACTIONS];
    for (s, &a) in pi.iter().enumerate() {
        probs[s * N_ACTIONS + a] += 1.0 - epsilon;
    }
    Policy::Table {
        n_obs: N_FULL,
        n_actions: N_ACTIONS,
        probs,
    }
}

/// The marginalised optimal policy over the 144 observations, as the original built it:
/// each observation's row averages the optimal one-hot rows of its full states, except
/// full states 1438 and 1439 (observations 142 and 143 average 9 states). Then
/// `(1 - eps) * avg + eps / 8`. Table `(144, 8)`.
pub fn pomdp_behavior(epsilon: f64) -> Policy {
    let pi = optimal_actions();
    let mut sum = vec![0.0; N_OBS * N_ACTIONS];
    let mut count = vec![0usize; N_OBS];
    for (s, &a) in pi.iter().enumerate() {
        if SKIPPED_IN_AVERAGE.contains(&s) {
            continue;
        }
        let o = State::from_full(s).obs_index();
        sum[o * N_ACTIONS + a] += 1.0;
        count[o] += 1;
    }
    let probs = sum
        .iter()
        .enumerate()
        .map(|(i, &x)| {
            (1.0 - epsilon) * x / count[i / N_ACTIONS] as f64 + epsilon / N_ACTIONS as f64
        })
        .collect();
    Policy::Table {
        n_obs: N_OBS,
        n_actions: N_ACTIONS,
        probs,
    }
}

/// Always action 0 (no treatment), over the 144 observations.
pub fn no_treatment() -> Policy {
    let mut probs = vec![0.0; N_OBS * N_ACTIONS];
    for o in 0..N_OBS {
        probs[o * N_ACTIONS] = 1.0;
    }
    Policy::Table {
        n_obs: N_OBS,
        n_actions: N_ACTIONS,
        probs,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The plain loop policy iteration ran before its sweeps went through [`Sums`].
    fn policy_iteration_plain(m: &SepsisModel) -> (Vec<usize>, Vec<f64>) {
        let r_sa: Vec<f64> = (0..N_FULL * N_ACTIONS)
            .map(|i| expected_reward(m, i / N_ACTIONS, i % N_ACTIONS))
            .collect();
        let zero = vec![0.0; N_FULL];
        let mut pi: Vec<usize> = (0..N_FULL).map(|s| greedy(m, &r_sa, &zero, s)).collect();
        let threshold = (1.0 - GAMMA) / GAMMA * 1e-4;
        let mut v = vec![0.0; N_FULL];
        for _iter in 0..1000 {
            v.iter_mut().for_each(|x| *x = 0.0);
            let mut nv = vec![0.0; N_FULL];
            for _sweep in 0..10_000 {
                let mut variation: f64 = 0.0;
                for s in 0..N_FULL {
                    nv[s] = q_value(m, &r_sa, &v, s, pi[s]);
                    variation = variation.max((nv[s] - v[s]).abs());
                }
                std::mem::swap(&mut v, &mut nv);
                if variation < threshold {
                    break;
                }
            }
            let next: Vec<usize> = (0..N_FULL).map(|s| greedy(m, &r_sa, &v, s)).collect();
            if next == pi {
                break;
            }
            pi = next;
        }
        (pi, v)
    }

    #[test]
    fn laid_out_sweeps_give_the_plain_loops_bits() {
        let m = SepsisModel::cached();
        let (pi, v) = policy_iteration(m);
        let (plain_pi, plain_v) = policy_iteration_plain(m);
        assert_eq!(pi, plain_pi);
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&v), bits(&plain_v));
    }
}
