//! `mopo`: Model-based Offline Policy Optimisation (Yu et al. 2020), adapted to tabular
//! domains without neural networks.
//!
//! What MOPO does, and what this file does instead:
//!
//! 1. **Dynamics ensemble.** MOPO trains `ensembles` probabilistic networks, each
//!    predicting `(s', r)` as a Gaussian `N(mu_i(s,a), Sigma_i(s,a))`, on bootstrap
//!    resamples of the transitions. Here member `i` is fitted on its own bootstrap resample
//!    (as many draws with replacement as there are transitions) *per (observation,
//!    action)*: its Gaussian over the target `y = [next features, done, reward]` (next
//!    features are zeros after the last step; targets keep their units, as MOPO's networks
//!    normalise inputs but not outputs) has the sample mean and a diagonal variance
//!    shrunk towards the pooled variance `v0` of all transitions with one pseudo-count,
//!    `var_j = (sum (y_j - mean_j)^2 + v0_j) / (n + 1)`, so pairs with few samples look
//!    uncertain (as a network's variance head does off the data) and a member that drew no
//!    sample of `(s,a)` has `var = v0`. To *generate* transitions, member `i` draws one of
//!    its own samples of `(s,a)` (its empirical joint law of next observation and reward,
//!    the maximum-likelihood model for discrete outcomes) rather than drawing Gaussian
//!    features and snapping them to an observation; a member with no sample of `(s,a)`
//!    draws from all logged samples of it.
//! 2. **Penalty.** As in MOPO, `r~ = r - lambda * max_i ||Sigma_i(s,a)||_F` (Frobenius
//!    norm of the diagonal covariance). An `(s,a)` never logged has no model at all: it
//!    halts the rollout MoREL-style in an absorbing state that keeps paying the worst
//!    penalised reward, `Q = (r_min - lambda * ||diag(v0)||_F) / (1 - gamma)`, `r_min` the
//!    smallest logged reward. (A one-off halting reward made stopping early the cheapest
//!    way to avoid per-step penalties: larger `lambda` then chose unlogged actions.)
//! 3. **Policy optimisation.** MOPO runs SAC on short model rollouts (length 1-5) started
//!    from dataset states, mixing 5% real data into each batch. Here each of the
//!    `iterations` updates (a) runs `batch` rollouts of [`ROLLOUT_LEN`] steps from the
//!    observations of uniformly drawn logged transitions, acting with the current policy
//!    `softmax(Q / alpha)` and drawing a member uniformly at every step (as MOPO does),
//!    adding every model transition to a buffer of counts; the buffer starts with the real
//!    transitions (unpenalised rewards) once, about 1% of it at the defaults; then
//!    (b) does one Bellman sweep `Q(s,a) = r_buf(s,a) + gamma sum_s' p_buf(s'|s,a)
//!    max_a' Q(s',a')` over the buffer's empirical model, gamma 0.99. The acting and the
//!    trained policy is `softmax(Q / alpha)`, `alpha` = [`ALPHA`], over every observation
//!    (never-logged observations get the uniform row). SAC's entropy bonus is left out of
//!    the backup: with a fixed temperature it pays `alpha log A` per step survived, which in
//!    these terminating domains (Sepsis ends at death or discharge) rewards *delaying* the
//!    end and, in tests, turned the optimal action around.
//!
//! Measured on Sepsis-POMDP behaviour data (`cargo bench -p flow-stages --bench
//! algo_reports -- mopo`, exact values; behaviour -0.082; the greedy values below came from
//! an earlier form of that report, which read the Q table inside this module): this MOPO is weak, -0.38 to -0.60 at N=1000 and 5000 for lambda 0-1. With
//! lambda 0 it is the plain observation-level MLE planner (its greedy policy, -0.417 at
//! N=1000, was exactly that of P-MDP version 1 with one model and beta 0 planned to the
//! discounted fixed point; P-MDP's models are now bootstrap draws), which chases rarely logged actions that happened to end well: deaths
//! rise from 0.33 to about 0.6. The penalty
//! does not single those out: `max_i ||Sigma_i||` is mostly the aleatoric spread of the
//! next observation, done flag and reward: a once-logged pair costs at most
//! `lambda * ||diag(v0)||_F`, the pooled spread, which common pairs with varied outcomes
//! approach, and the actions that sometimes discharge (a spread-out outcome) pay most;
//! at lambda 1 the greedy policy almost never discharges (0.001). The fixed softmax
//! `alpha = 0.1` costs another 0.1-0.2, as randomised treatment does in Sepsis (the
//! behaviour policy's own most likely action scores 0.117). No defect was found.
//!
//! `hidden` and `lr` have no role in this tabular version (they still enter the AH pair's
//! identity); `batch` is the number of rollouts per iteration. Continuous domains
//! (TutorBot) are not supported and return [`Error::Algo`].

use rand::Rng;
use rand_chacha::ChaCha20Rng;
use serde::{Deserialize, Serialize};

use super::hyperparams::{self as hp, Hyperparams, batch_64, hidden_64, lr_default};
use super::pmdp::{check_indices, softmax_table};
use crate::data::{Dataset, Policy};
use crate::error::{Error, Result};

/// MOPO (paper grid: hidden [32,32]/[64,64]/[128,128], iterations 1000/2000/3000,
/// lambda 0/0.1/0.2, ensembles 3/4/5).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MopoParams {
    /// Hidden layer widths of the policy and dynamics networks.
    #[serde(default = "hidden_64")]
    pub hidden: Vec<usize>,
    /// Policy-optimisation iterations.
    #[serde(default = "MopoParams::iterations_default")]
    pub iterations: usize,
    /// Uncertainty penalty.
    #[serde(default = "MopoParams::lambda_default")]
    pub lambda: f64,
    /// Dynamics models in the ensemble.
    #[serde(default = "MopoParams::ensembles_default")]
    pub ensembles: usize,
    /// Adam learning rate.
    #[serde(default = "lr_default")]
    pub lr: f64,
    /// Minibatch size in transitions.
    #[serde(default = "batch_64")]
    pub batch: usize,
}
impl MopoParams {
    fn iterations_default() -> usize {
        2000
    }
    fn lambda_default() -> f64 {
        0.1
    }
    fn ensembles_default() -> usize {
        4
    }
}

impl Hyperparams for MopoParams {
    const TABULAR_ONLY: bool = true;
    fn check(&self) -> Result<()> {
        hp::hidden(&self.hidden)?;
        hp::iterations(self.iterations)?;
        hp::pos("lambda", self.lambda >= 0.0, "must be non-negative")?;
        hp::ensembles(self.ensembles)?;
        hp::pos("lr", self.lr > 0.0, "must be positive")?;
        hp::batch(self.batch, false)
    }
}

/// Model rollout length (MOPO uses 1 or 5).
pub(crate) const ROLLOUT_LEN: usize = 5;
/// Temperature of the acting and final softmax policy.
pub(crate) const ALPHA: f64 = 0.1;
/// Discount of the policy optimisation.
const GAMMA: f64 = 0.99;

/// One logged transition as the dynamics models see it.
struct Transition {
    /// Row-major pair index `obs * n_actions + action`.
    pair: usize,
    /// Next observation, `n_obs` for the episode end.
    next: u32,
    reward: f64,
    /// Regression target `[next features, done, reward]`, length `dim`.
    target: Vec<f64>,
}

/// Empirical model built from rollouts: per pair the weight, the reward sum and the
/// sorted sparse successor weights (terminal = `n_obs`).
struct Buffer {
    weight: Vec<f64>,
    reward_sum: Vec<f64>,
    next: Vec<Vec<(u32, f64)>>,
}

impl Buffer {
    fn add(&mut self, pair: usize, reward: f64, next: u32) {
        self.weight[pair] += 1.0;
        self.reward_sum[pair] += reward;
        let list = &mut self.next[pair];
        match list.binary_search_by_key(&next, |e| e.0) {
            Ok(k) => list[k].1 += 1.0,
            Err(k) => list.insert(k, (next, 1.0)),
        }
    }
}

/// Trains `mopo` on `data`: a [`Policy::Table`] of `(n_obs, n_actions)`.
pub(crate) fn train(p: &MopoParams, data: &Dataset, rng: &mut ChaCha20Rng) -> Result<Policy> {
    let (q, n_obs, n_actions) = q_values(p, data, rng)?;
    Ok(softmax_table(&q, n_obs, n_actions, ALPHA))
}

/// The learned `Q`, row-major `(n_obs, n_actions)`, with `n_obs` and `n_actions`.
fn q_values(
    p: &MopoParams,
    data: &Dataset,
    rng: &mut ChaCha20Rng,
) -> Result<(Vec<f64>, usize, usize)> {
    let Some(n_obs) = data.n_obs() else {
        return Err(Error::Algo {
            algo: "mopo",
            msg: format!(
                "domain {} has continuous observations; this MOPO is tabular only",
                data.domain.name()
            ),
        });
    };
    if p.ensembles == 0 {
        return Err(Error::Param {
            field: "ensembles".into(),
            msg: "must be positive".into(),
        });
    }
    let n_actions = data.n_actions();
    let pairs = n_obs * n_actions;
    check_indices(data, n_obs, n_actions)?;
    let trans = transitions(data, n_obs, n_actions)?;
    let dim = trans[0].target.len();

    // Pooled per-pair sample lists and the pooled target variance v0.
    let mut pooled: Vec<Vec<u32>> = vec![Vec::new(); pairs];
    for (k, t) in trans.iter().enumerate() {
        pooled[t.pair].push(k as u32);
    }
    let v0 = variance(
        trans.iter().map(|t| t.target.as_slice()),
        dim,
        &vec![0.0; dim],
        0.0,
    );

    // Ensemble: bootstrap resamples, per-pair sample lists and uncertainty.
    let mut members: Vec<Vec<Vec<u32>>> = Vec::with_capacity(p.ensembles);
    let mut uncertainty = vec![0.0f64; pairs];
    for _ in 0..p.ensembles {
        let mut lists: Vec<Vec<u32>> = vec![Vec::new(); pairs];
        for _ in 0..trans.len() {
            let k = rng.random_range(0..trans.len());
            lists[trans[k].pair].push(k as u32);
        }
        for (pair, list) in lists.iter().enumerate() {
            if pooled[pair].is_empty() {
                continue;
            }
            let var = variance(
                list.iter().map(|&k| trans[k as usize].target.as_slice()),
                dim,
                &v0,
                1.0,
            );
            let frob = var.iter().map(|v| v * v).sum::<f64>().sqrt();
            uncertainty[pair] = uncertainty[pair].max(frob);
        }
        members.push(lists);
    }
    let r_min = trans.iter().map(|t| t.reward).fold(f64::INFINITY, f64::min);
    let halt = (r_min - p.lambda * v0.iter().map(|v| v * v).sum::<f64>().sqrt()) / (1.0 - GAMMA);

    // Q: never-logged pairs are fixed at the halting value.
    let mut q: Vec<f64> = (0..pairs)
        .map(|pair| if pooled[pair].is_empty() { halt } else { 0.0 })
        .collect();
    let mut buf = Buffer {
        weight: vec![0.0; pairs],
        reward_sum: vec![0.0; pairs],
        next: vec![Vec::new(); pairs],
    };
    for t in &trans {
        buf.add(t.pair, t.reward, t.next);
    }
    let logged: Vec<usize> = (0..pairs).filter(|&i| !pooled[i].is_empty()).collect();

    let mut v = vec![0.0; n_obs];
    let mut pi = vec![0.0; n_actions];
    // Work for issue 25's accounting (`nn::count`): rollout steps and sweep terms.
    let (mut steps, mut terms) = (0usize, 0usize);
    for _ in 0..p.iterations {
        for _ in 0..p.batch {
            let mut s = data_obs(&trans, rng, n_actions);
            for _ in 0..ROLLOUT_LEN {
                steps += 1;
                policy_row(&q[s * n_actions..(s + 1) * n_actions], &mut pi);
                let a = crate::data::categorical::draw(&pi, rng);
                let pair = s * n_actions + a;
                if pooled[pair].is_empty() {
                    break;
                }
                let member = &members[rng.random_range(0..members.len())][pair];
                let list = if member.is_empty() {
                    &pooled[pair]
                } else {
                    member
                };
                let t = &trans[list[rng.random_range(0..list.len())] as usize];
                buf.add(pair, t.reward - p.lambda * uncertainty[pair], t.next);
                if t.next as usize == n_obs {
                    break;
                }
                s = t.next as usize;
            }
        }
        for (row, vs) in q.chunks(n_actions).zip(v.iter_mut()) {
            *vs = row.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        }
        for &pair in &logged {
            terms += buf.next[pair].len();
            let w = buf.weight[pair];
            let future: f64 = buf.next[pair]
                .iter()
                .filter(|(s2, _)| (*s2 as usize) < n_obs)
                .map(|&(s2, c)| c * v[s2 as usize])
                .sum();
            q[pair] = (buf.reward_sum[pair] + GAMMA * future) / w;
        }
    }
    // A rollout step: the softmax row (max, subtract, divide, exp, sum, normalise: 6 per
    // action, an exp counted as one) and the categorical draw (one per action); it reads
    // the Q row and writes the probabilities. A sweep term is a multiply-add over a
    // (next observation, count) entry of 12 bytes; each sweep also takes every row's max.
    let sweeps = p.iterations * (n_obs * n_actions + 3 * logged.len());
    crate::nn::count::add(
        7 * n_actions * steps + 2 * terms + sweeps,
        16 * n_actions * steps + 12 * terms + 8 * sweeps,
    );
    Ok((q, n_obs, n_actions))
}

/// The logged transitions with their regression targets. Errors if feature lengths differ.
fn transitions(data: &Dataset, n_obs: usize, n_actions: usize) -> Result<Vec<Transition>> {
    let d = data
        .trajectories
        .iter()
        .flat_map(|t| t.steps.first())
        .map(|s| s.features.len())
        .next()
        .unwrap_or(0);
    let mut out = Vec::with_capacity(data.transitions());
    for t in &data.trajectories {
        for (k, s) in t.steps.iter().enumerate() {
            if s.features.len() != d {
                return Err(Error::Data(format!(
                    "trajectory {} step {k} has {} features, expected {d}",
                    t.id,
                    s.features.len()
                )));
            }
            let mut target = Vec::with_capacity(d + 2);
            let next = match t.steps.get(k + 1) {
                Some(n) => {
                    target.extend_from_slice(&n.features);
                    target.push(0.0);
                    n.obs
                }
                None => {
                    target.resize(d, 0.0);
                    target.push(1.0);
                    n_obs as u32
                }
            };
            target.push(s.reward);
            out.push(Transition {
                pair: s.obs as usize * n_actions + s.action as usize,
                next,
                reward: s.reward,
                target,
            });
        }
    }
    Ok(out)
}

/// Diagonal variance of `rows` (each of length `dim`) shrunk towards `prior` with
/// `prior_count` pseudo-samples: `(sum (y - mean)^2 + prior_count * prior) / (n +
/// prior_count)`. With no rows it is `prior` (or zeros when `prior_count` is 0).
fn variance<'a>(
    rows: impl Iterator<Item = &'a [f64]> + Clone,
    dim: usize,
    prior: &[f64],
    prior_count: f64,
) -> Vec<f64> {
    let mut mean = vec![0.0; dim];
    let mut n = 0.0;
    for r in rows.clone() {
        n += 1.0;
        for (m, x) in mean.iter_mut().zip(r) {
            *m += x;
        }
    }
    if n > 0.0 {
        for m in &mut mean {
            *m /= n;
        }
    }
    let mut ss = vec![0.0; dim];
    for r in rows {
        for ((s, x), m) in ss.iter_mut().zip(r).zip(&mean) {
            *s += (x - m) * (x - m);
        }
    }
    let denom = n + prior_count;
    ss.iter()
        .zip(prior)
        .map(|(s, p)| {
            if denom > 0.0 {
                (s + prior_count * p) / denom
            } else {
                0.0
            }
        })
        .collect()
}

/// The observation of a uniformly drawn logged transition (rollout start).
fn data_obs(trans: &[Transition], rng: &mut ChaCha20Rng, n_actions: usize) -> usize {
    trans[rng.random_range(0..trans.len())].pair / n_actions
}

/// Below this, `exp` is exactly `+0.0` (the smallest subnormal is `exp(-744.44)`, and
/// everything under `-745.14` rounds to zero); glibc reaches that answer through a slow
/// underflow path, which the halting value of never-logged actions hit at every step.
const EXP_ZERO_BELOW: f64 = -746.0;

/// `exp(x)`, skipping the library call where the answer is `+0.0` anyway.
fn exp_or_zero(x: f64) -> f64 {
    if x < EXP_ZERO_BELOW { 0.0 } else { x.exp() }
}

/// `softmax(q / ALPHA)` into `out`; `q` and `out` have length `n_actions`.
fn policy_row(q: &[f64], out: &mut [f64]) {
    let max = q.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let mut sum = 0.0;
    for (o, x) in out.iter_mut().zip(q) {
        *o = exp_or_zero((x - max) / ALPHA);
        sum += *o;
    }
    for o in out.iter_mut() {
        *o /= sum;
    }
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;

    use super::*;
    use crate::algo::pmdp::tests::{
        good_action_rate, sepsis_good, sepsis_shaped, small_mdp_data, small_mdp_value, step,
    };
    use crate::data::{DomainKind, Trajectory};

    fn params(lambda: f64, iterations: usize) -> MopoParams {
        MopoParams {
            hidden: vec![64, 64],
            iterations,
            lambda,
            ensembles: 4,
            lr: 1e-3,
            batch: 64,
        }
    }

    #[test]
    fn beats_behaviour_on_a_known_mdp() {
        let data = small_mdp_data(500, 1);
        let policy = train(&params(0.0, 300), &data, &mut ChaCha20Rng::seed_from_u64(4)).unwrap();
        policy.validate(2).unwrap();
        let behaviour = small_mdp_value(&Policy::uniform_table(6, 2));
        let learned = small_mdp_value(&policy);
        for s in 0..5 {
            let pr = policy.probs(s, &[], 2).unwrap();
            assert!(pr[1] > 0.5, "state {s}: {pr:?}");
        }
        // Behaviour 0.18, optimal 1.0; the softmax policy (alpha 0.1) stays soft.
        assert!(
            learned > behaviour + 0.4,
            "learned {learned}, behaviour {behaviour}"
        );
        assert_eq!(policy.probs(5, &[], 2).unwrap(), vec![0.5, 0.5]);
    }

    /// Observation 0: action 0 (40 times) pays 0.5; action 1 (4 times) pays 0 or 2.2,
    /// mean 1.1 but uncertain. Both end the episode.
    fn noisy_data() -> Dataset {
        let mut trajectories = Vec::new();
        for id in 0..44u32 {
            let (a, r) = if id < 40 {
                (0, 0.5)
            } else {
                (1, if id % 2 == 0 { 0.0 } else { 2.2 })
            };
            trajectories.push(Trajectory {
                id,
                steps: vec![step(0, a, r)],
            });
        }
        Dataset {
            domain: DomainKind::Chain,
            trajectories,
        }
    }

    #[test]
    fn penalty_prefers_certain_actions() {
        let data = noisy_data();
        let bold = train(&params(0.0, 50), &data, &mut ChaCha20Rng::seed_from_u64(1)).unwrap();
        let careful = train(&params(2.0, 50), &data, &mut ChaCha20Rng::seed_from_u64(1)).unwrap();
        let b = bold.probs(0, &[], 2).unwrap();
        let c = careful.probs(0, &[], 2).unwrap();
        // lambda 0: Q(0,1) is a sample mean of 0 and 2.2 payoffs, near 1.1 > 0.5.
        assert!(b[1] > 0.9, "{b:?}");
        // lambda 2: the reward variance (about 1.2 at n = 4) costs more than 0.6.
        assert!(c[0] > 0.9, "{c:?}");
    }

    #[test]
    fn same_rng_gives_identical_policy_and_tutorbot_is_refused() {
        let data = sepsis_shaped(100, 3);
        let p = params(0.1, 30);
        let a = train(&p, &data, &mut ChaCha20Rng::seed_from_u64(9)).unwrap();
        let b = train(&p, &data, &mut ChaCha20Rng::seed_from_u64(9)).unwrap();
        let c = train(&p, &data, &mut ChaCha20Rng::seed_from_u64(10)).unwrap();
        a.validate(8).unwrap();
        assert_eq!(a, b);
        assert_ne!(a, c);
        let mut t = data;
        t.domain = DomainKind::Tutorbot;
        let e = train(&p, &t, &mut ChaCha20Rng::seed_from_u64(9)).unwrap_err();
        assert!(matches!(e, Error::Algo { algo: "mopo", .. }), "{e}");
    }

    #[test]
    fn penalty_steers_towards_the_rewarded_action_on_sepsis_shaped_data() {
        // The logged 5% exploration leaves most non-behaviour actions with one sample,
        // usually "reward 0, episode goes on", which the unpenalised MLE rates above the
        // behaviour action (whose samples include the 5% chance of ending at -1/+1).
        // Observed: lambda 0 -> 0.38, lambda 0.1 -> 0.89 (P-MDP: above 0.9).
        let data = sepsis_shaped(470, 11);
        let good = sepsis_good(11);
        let rate = |lambda| {
            let policy = train(
                &params(lambda, 300),
                &data,
                &mut ChaCha20Rng::seed_from_u64(1),
            )
            .unwrap();
            good_action_rate(&policy, &data, &good)
        };
        let (bare, penalised) = (rate(0.0), rate(0.1));
        assert!(
            bare < 0.6 && penalised > 0.8,
            "good-action rate: lambda 0 {bare}, lambda 0.1 {penalised}"
        );
    }

    #[test]
    fn exp_or_zero_has_the_bits_of_exp() {
        for i in 0..20_000 {
            let x = -800.0 + i as f64 * 0.005;
            assert_eq!(exp_or_zero(x).to_bits(), x.exp().to_bits(), "x = {x}");
        }
        assert_eq!(exp_or_zero(-1e300).to_bits(), 0.0f64.to_bits());
    }

    #[test]
    fn variance_shrinks_towards_the_prior() {
        let rows = [[1.0, 0.0], [3.0, 0.0]];
        let v = variance(rows.iter().map(|r| r.as_slice()), 2, &[4.0, 1.0], 1.0);
        // (sum of squares 2 + 4) / 3 and (0 + 1) / 3.
        assert!(
            (v[0] - 2.0).abs() < 1e-12 && (v[1] - 1.0 / 3.0).abs() < 1e-12,
            "{v:?}"
        );
        let empty: [[f64; 2]; 0] = [];
        let v = variance(empty.iter().map(|r| r.as_slice()), 2, &[4.0, 1.0], 1.0);
        assert_eq!(v, vec![4.0, 1.0]);
    }
}
