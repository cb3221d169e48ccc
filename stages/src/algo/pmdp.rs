//! `pmdp`: the pessimistic ensemble of tabular MDPs (paper appendix, "P-MDP"), following
//! the paper's text and, where the text is silent, the authors' `pmdp/Tabular.py`
//! (StanfordAI4HI/Split-select-retrain: `trainDynamics`, `get_MLE_model`, `get_policy`).
//!
//! 1. **Ensemble.** The paper: "We instantiate N tabular MDP models. For each epoch,
//!    each MDP model only updates on 1/N portion of the data." As in the authors'
//!    `trainDynamics`, each of the `iterations` training iterations draws `ensembles x 64`
//!    transitions uniformly with replacement from the training set, and the `i`-th block
//!    of 64 updates model `i`'s counts. Model `i` is the maximum-likelihood MDP of its
//!    `64 x iterations` draws: `P_i(s'|s,a)` over the observations plus one absorbing
//!    terminal state, and `r_i(s,a)`, the mean reward of its draws of `(s,a)`. The last
//!    step of a trajectory leads to the terminal, a trajectory cut off by the horizon
//!    (Sepsis: 20 steps, reward 0) included, as in the authors' code. So `iterations` sets
//!    how much each bootstrap model sees: few iterations give noisy models that disagree,
//!    many give models close to the full-data MLE and to each other.
//! 2. **Pessimism.** The paper's Hoeffding term, `eps(s,a) = beta sqrt(2 ln(1/delta) /
//!    N(s,a))` with `N(s,a)` "the number of times (s, a) is observed in the dataset": the
//!    count in the whole training set, not in a model's draws (the authors' `n_sa`).
//!    `delta = 0.01` (the authors'; the text gives no value). The reward a model plans
//!    with is `clip(r_i(s,a) - eps(s,a), lo, hi)`: `[-1, 1]` on Sepsis as in the paper
//!    ("it can be changed to apply to any kind of reward range"); on another domain its
//!    reward range (chain: `[0, 201]`), widened to cover every logged reward.
//! 3. **Unseen pairs** (the text is silent; the authors' code): a pair a model never drew
//!    has no successor, so the episode halts there, and reward 0 before the penalty, i.e.
//!    value `clip(-eps, lo, hi)`. A pair never logged has `N = 0`: with `beta > 0` its
//!    penalty is infinite and its value `lo` (-1 on Sepsis), MoREL's halting penalty;
//!    with `beta = 0` its value is 0, which on Sepsis beats every negative value, so at
//!    `beta = 0` never-logged actions attract the softmax where every logged one looks
//!    bad. That is what the authors' code does, and it is kept.
//! 4. **Planning.** The paper: "During policy learning time, for each timestep, we
//!    randomly sample 1 of the N MDP for the next state and reward." As in the authors'
//!    `get_policy`: value iteration from `V = 0` with gamma 0.99, where every sweep (one
//!    step of the backward recursion) draws one model uniformly with the rng and backs up
//!    every pair in that model. It stops once no value moves by more than 1e-6 between two
//!    sweeps or after 600 sweeps, and the policy is taken from the last sweep's `Q`. When
//!    the models differ the sweeps rarely meet the tolerance, so `Q` is the 600th backup
//!    and leans on the last models drawn.
//! 5. **Policy.** `softmax(Q(s,.) / temperature)` for every observation (the paper's
//!    temperature alpha); an observation never logged has equal `Q` for every action and
//!    gets the uniform row.
//!
//! Remaining differences from the authors' code:
//! - Their end state is an ordinary state whose 8 pairs get a pseudo-count of 1e8 and a
//!   self-loop in the pool, so each sweep subtracts a penalty of `beta x 3.0e-4` there and
//!   after 600 sweeps ending an episode costs about `0.03 beta` (and, with `beta > 0`,
//!   that state's own drift keeps their sweeps from meeting the tolerance for about 340
//!   sweeps at `beta = 0.1`). Our terminal is worth exactly 0. Its self-loops (one per action) stay in the pool we draw from, so the
//!   draws of logged transitions have the authors' distribution.
//! - They add 1e-8 to every count, which makes a never-logged pair's penalty finite
//!   (`beta x 30349`): for `0 < beta < 3.3e-5` their value of such a pair is above `lo`.
//!   For logged pairs the difference is below 1e-8 relative.
//! - Their reward model is a distribution over {-1, 0, 1} (other values would be
//!   mis-indexed); we keep the mean drawn reward, which is the same for Sepsis and right
//!   for any reward. They clip to [-1, 1] on every domain; they ran only Sepsis-POMDP.
//! - Their softmax is float32 (torch); ours is f64.
//! - Their randomness is numpy's global generator; ours is the task's ChaCha stream, in
//!   the same order (per iteration the draws of model 0, then 1, ...; then per sweep one
//!   model), so the distributions match but the numbers do not.
//! - They enumerate the 144 Sepsis-POMDP observations; we use the domain's observation
//!   index, so Sepsis-MDP (1440, which the paper found too slow) and chain work too.
//!
//! Remaining differences from the paper's text, where we read it as the authors coded it:
//! - "For each epoch ... 1/N portion of the data": an epoch is one training iteration of
//!   the grid, and the portion is 1/N of that iteration's `N x 64` draws with
//!   replacement, not a deal of the data into N disjoint shares.
//! - "for each timestep": one model per value-iteration sweep, shared by every pair,
//!   not one per state-action pair or per simulated step of a rollout.
//! - gamma, the stopping rule, delta, the batch of 64 and unseen pairs are not in the
//!   text; all are the authors'.
//!
//! Measured on Sepsis-POMDP behaviour data (data seed 5, exact values, behaviour -0.082;
//! `cargo bench -p flow-stages --bench algo_reports -- pmdp`; a report of what this
//! implementation gives, not used to choose it):
//! at `beta = 0` every cell of the paper's grid scores -0.51 to -0.63 at N = 1000 and
//! 5000, and the near-greedy plan (temperature 0.01, N = 5000, data seeds 1, 2, 5) -0.48
//! to -0.65, consistent with never-logged actions being worth 0 there (item 3). At `beta = 0.1`
//! the near-greedy plan scores 0.12 to 0.22 on those seeds, and the grid's cells 0.06 down
//! to -0.49, falling with the temperature (0.05 best, 0.2 worst): Sepsis punishes
//! randomised treatment. Between 1000 and 10000 `iterations` most cells move by under
//! 0.03, some by up to 0.1 (N = 5000, temperature 0.05).
//!
//! Tabular domains only: TutorBot is an error. Costs `iterations x ensembles x 64` draws
//! plus at most 600 sweeps over the distinct logged `(s, a, s')`.

use rand::Rng;
use rand_chacha::ChaCha20Rng;
use serde::{Deserialize, Serialize};

use super::hyperparams::{self as hp, Hyperparams};
use crate::data::{Dataset, DomainKind, Policy};
use crate::error::{Error, Result};

/// Pessimistic ensemble of tabular MLE MDPs (paper grid: iterations 1000/5000/10000,
/// beta 0/0.1/0.5, ensembles 3/5/7, temperature 0.05/0.1/0.2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PmdpParams {
    /// Training iterations of the ensemble: each draws 64 logged transitions per model,
    /// with replacement, into that model's counts (the authors' `trainDynamics`).
    #[serde(default = "PmdpParams::iterations_default")]
    pub iterations: usize,
    /// Hoeffding penalty coefficient `beta` of `beta sqrt(2 ln(1/delta) / N(s,a))`.
    #[serde(default = "PmdpParams::beta_default")]
    pub beta: f64,
    /// Number of MDP models; value iteration draws one of them per sweep.
    #[serde(default = "PmdpParams::ensembles_default")]
    pub ensembles: usize,
    /// Softmax temperature of the final policy.
    #[serde(default = "PmdpParams::temperature_default")]
    pub temperature: f64,
}
impl PmdpParams {
    fn iterations_default() -> usize {
        5000
    }
    fn beta_default() -> f64 {
        0.1
    }
    fn ensembles_default() -> usize {
        5
    }
    fn temperature_default() -> f64 {
        0.1
    }
}

impl Hyperparams for PmdpParams {
    const TABULAR_ONLY: bool = true;
    fn check(&self) -> Result<()> {
        hp::iterations(self.iterations)?;
        hp::pos("beta", self.beta >= 0.0, "must be non-negative")?;
        hp::ensembles(self.ensembles)?;
        hp::pos("temperature", self.temperature > 0.0, "must be positive")
    }
}

/// Confidence level of the Hoeffding penalty (the authors' `delta`).
const DELTA: f64 = 0.01;
/// Draws per model and training iteration (the authors' 64).
const DRAWS: usize = 64;
/// Discount of the planner (the authors').
const GAMMA: f64 = 0.99;
/// Most value-iteration sweeps (the authors' 600).
const MAX_SWEEPS: usize = 600;
/// Sweeps stop once the largest change of any value is at most this (the authors' 1e-6).
const TOLERANCE: f64 = 1e-6;
/// Pool entry of an absorbing self-loop: drawn like a transition, adds nothing.
const SELF_LOOP: u32 = u32::MAX;

/// Trains `pmdp` on `data`: a [`Policy::Table`] of `(n_obs, n_actions)`.
pub(crate) fn train(p: &PmdpParams, data: &Dataset, rng: &mut ChaCha20Rng) -> Result<Policy> {
    let Some(n_obs) = data.n_obs() else {
        return Err(Error::Algo {
            algo: "pmdp",
            msg: format!(
                "domain {} has continuous observations; P-MDP needs a tabular domain",
                data.domain.name()
            ),
        });
    };
    if p.ensembles == 0 || p.iterations == 0 || p.temperature <= 0.0 {
        return Err(Error::Param {
            field: "pmdp".into(),
            msg: "iterations, ensembles and temperature must be positive".into(),
        });
    }
    let n_actions = data.n_actions();
    check_indices(data, n_obs, n_actions)?;
    let pool = Pool::new(data, n_obs, n_actions);
    let counts = draw_counts(&pool, p.ensembles, p.iterations, rng);
    let models: Vec<Model> = counts.iter().map(|c| Model::new(&pool, c)).collect();
    let penalty = penalties(&pool.visits, p.beta);
    let q = plan(
        &models,
        &penalty,
        reward_bounds(data),
        n_obs,
        n_actions,
        rng,
    );
    Ok(softmax_table(&q, n_obs, n_actions, p.temperature))
}

/// Errors on an observation or action outside the domain's table, or on empty data.
pub(super) fn check_indices(data: &Dataset, n_obs: usize, n_actions: usize) -> Result<()> {
    if data.transitions() == 0 {
        return Err(Error::Data("no transitions to train on".into()));
    }
    for t in &data.trajectories {
        for (k, s) in t.steps.iter().enumerate() {
            if s.obs as usize >= n_obs || s.action as usize >= n_actions {
                return Err(Error::Data(format!(
                    "trajectory {} step {k}: observation {} / action {} outside {n_obs} x {n_actions}",
                    t.id, s.obs, s.action
                )));
            }
        }
    }
    Ok(())
}

/// The clip range of planned rewards: Sepsis's `[-1, 1]` (the paper's), chain's reward
/// range, widened to cover every logged reward (a file's rewards are the data).
fn reward_bounds(data: &Dataset) -> (f64, f64) {
    let (mut lo, mut hi) = match data.domain {
        DomainKind::SepsisPomdp | DomainKind::SepsisMdp => (-1.0, 1.0),
        DomainKind::Chain => crate::sim::chain::REWARD
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &r| {
                (l.min(r), h.max(r))
            }),
        DomainKind::Tutorbot => (0.0, f64::INFINITY),
    };
    for s in data.trajectories.iter().flat_map(|t| &t.steps) {
        lo = lo.min(s.reward);
        hi = hi.max(s.reward);
    }
    (lo, hi)
}

/// The training transitions the ensemble draws from, and the counts `N(s,a)`.
struct Pool {
    /// Distinct logged `(pair, next, reward)`, sorted; pairs are row-major
    /// `s * n_actions + a`, the terminal is `n_obs`.
    groups: Vec<(u32, u32, f64)>,
    /// The entries drawn from: per logged transition (data order) its group, then one
    /// [`SELF_LOOP`] per action for the terminal's self-loops of the authors' pool.
    entries: Vec<u32>,
    /// `N(s,a)`: logged visits of every pair, `n_obs * n_actions`.
    visits: Vec<u32>,
    /// Index of the terminal state.
    terminal: u32,
}

impl Pool {
    fn new(data: &Dataset, n_obs: usize, n_actions: usize) -> Pool {
        let terminal = n_obs as u32;
        let mut visits = vec![0u32; n_obs * n_actions];
        let mut logged: Vec<(u32, u32, f64)> = Vec::with_capacity(data.transitions());
        for t in &data.trajectories {
            for (k, s) in t.steps.iter().enumerate() {
                let pair = s.obs * n_actions as u32 + s.action;
                visits[pair as usize] += 1;
                let next = t.steps.get(k + 1).map_or(terminal, |n| n.obs);
                logged.push((pair, next, s.reward));
            }
        }
        let key = |e: &(u32, u32, f64)| (e.0, e.1, e.2.to_bits());
        let mut order: Vec<usize> = (0..logged.len()).collect();
        order.sort_by(|&i, &j| {
            let (a, b) = (logged[i], logged[j]);
            (a.0, a.1)
                .cmp(&(b.0, b.1))
                .then(a.2.total_cmp(&b.2))
                .then(i.cmp(&j))
        });
        let mut groups: Vec<(u32, u32, f64)> = Vec::new();
        let mut entries = vec![0u32; logged.len()];
        for &i in &order {
            if groups.last().map(key) != Some(key(&logged[i])) {
                groups.push(logged[i]);
            }
            entries[i] = (groups.len() - 1) as u32;
        }
        entries.extend(std::iter::repeat_n(SELF_LOOP, n_actions));
        Pool {
            groups,
            entries,
            visits,
            terminal,
        }
    }
}

/// The ensemble's draws: `iterations` times, `ensembles x DRAWS` entries of the pool
/// uniformly with replacement, block `i` to model `i`. Returns per model the number of
/// draws of each group.
fn draw_counts(
    pool: &Pool,
    ensembles: usize,
    iterations: usize,
    rng: &mut ChaCha20Rng,
) -> Vec<Vec<u64>> {
    let mut counts = vec![vec![0u64; pool.groups.len()]; ensembles];
    let n = pool.entries.len();
    for _ in 0..iterations {
        for c in counts.iter_mut() {
            for _ in 0..DRAWS {
                let g = pool.entries[rng.random_range(0..n)];
                if g != SELF_LOOP {
                    c[g as usize] += 1;
                }
            }
        }
    }
    counts
}

/// One ensemble model, the MLE of its draws. Per pair: its mean drawn reward (0 if never
/// drawn) and its successor probabilities over non-terminal observations,
/// `next[start[pair]..start[pair + 1]]` (none if never drawn: the episode halts).
struct Model {
    reward: Vec<f64>,
    start: Vec<usize>,
    next: Vec<(u32, f64)>,
}

impl Model {
    /// The model of the draw counts `counts` (one per group of `pool`).
    fn new(pool: &Pool, counts: &[u64]) -> Model {
        let pairs = pool.visits.len();
        let mut drawn = vec![0u64; pairs];
        let mut reward = vec![0.0; pairs];
        for (&(pair, _, r), &c) in pool.groups.iter().zip(counts) {
            drawn[pair as usize] += c;
            reward[pair as usize] += c as f64 * r;
        }
        for (r, &d) in reward.iter_mut().zip(&drawn) {
            if d > 0 {
                *r /= d as f64;
            }
        }
        let mut start = vec![0usize; pairs + 1];
        let mut next: Vec<(u32, f64)> = Vec::new();
        // Groups are sorted by (pair, next): sum the counts of each run of equal keys.
        let mut k = 0;
        for pair in 0..pairs {
            while k < pool.groups.len() && pool.groups[k].0 as usize == pair {
                let s2 = pool.groups[k].1;
                let mut c = 0;
                while k < pool.groups.len()
                    && pool.groups[k].0 as usize == pair
                    && pool.groups[k].1 == s2
                {
                    c += counts[k];
                    k += 1;
                }
                if c > 0 && s2 != pool.terminal {
                    next.push((s2, c as f64 / drawn[pair] as f64));
                }
            }
            start[pair + 1] = next.len();
        }
        Model {
            reward,
            start,
            next,
        }
    }
}

/// The Hoeffding penalty of every pair, `beta sqrt(2 ln(1/delta) / N(s,a))`; a pair
/// never logged gets an infinite penalty when `beta > 0` and none when `beta = 0`.
fn penalties(visits: &[u32], beta: f64) -> Vec<f64> {
    let c = (2.0 * (1.0 / DELTA).ln()).sqrt();
    visits
        .iter()
        .map(|&n| match (n, beta > 0.0) {
            (_, false) => 0.0,
            (0, true) => f64::INFINITY,
            (n, true) => beta * c / f64::from(n).sqrt(),
        })
        .collect()
}

/// Value iteration from `V = 0`, each sweep in one model drawn uniformly with `rng`,
/// until no value moves by more than [`TOLERANCE`] or [`MAX_SWEEPS`] sweeps; returns the
/// last sweep's `Q`, row-major `(n_obs, n_actions)`. A pair the drawn model never saw
/// halts with reward 0, penalised and clipped like any other.
fn plan(
    models: &[Model],
    penalty: &[f64],
    (lo, hi): (f64, f64),
    n_obs: usize,
    n_actions: usize,
    rng: &mut ChaCha20Rng,
) -> Vec<f64> {
    let mut q = vec![0.0; n_obs * n_actions];
    let mut v = vec![0.0; n_obs];
    let mut v_new = vec![0.0; n_obs];
    for _ in 0..MAX_SWEEPS {
        let m = &models[rng.random_range(0..models.len())];
        for (pair, qp) in q.iter_mut().enumerate() {
            let r = (m.reward[pair] - penalty[pair]).clamp(lo, hi);
            let future: f64 = m.next[m.start[pair]..m.start[pair + 1]]
                .iter()
                .map(|&(s2, pr)| pr * v[s2 as usize])
                .sum();
            *qp = r + GAMMA * future;
        }
        let mut change: f64 = 0.0;
        for (s, vn) in v_new.iter_mut().enumerate() {
            let row = &q[s * n_actions..(s + 1) * n_actions];
            *vn = row.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            change = change.max((*vn - v[s]).abs());
        }
        std::mem::swap(&mut v, &mut v_new);
        if change <= TOLERANCE {
            break;
        }
    }
    q
}

/// Row-wise `softmax(q / temperature)`; `q` is row-major `(n_obs, n_actions)`.
pub(super) fn softmax_table(q: &[f64], n_obs: usize, n_actions: usize, temperature: f64) -> Policy {
    debug_assert_eq!(q.len(), n_obs * n_actions);
    let mut probs = vec![0.0; n_obs * n_actions];
    for (row, out) in q.chunks(n_actions).zip(probs.chunks_mut(n_actions)) {
        let max = row.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let mut sum = 0.0;
        for (o, x) in out.iter_mut().zip(row) {
            *o = ((x - max) / temperature).exp();
            sum += *o;
        }
        for o in out.iter_mut() {
            *o /= sum;
        }
    }
    Policy::Table {
        n_obs,
        n_actions,
        probs,
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use rand::SeedableRng;

    use super::*;
    use crate::data::{DomainKind, Step, Trajectory};

    /// A step of the 6-observation, 2-action chain-shaped domain.
    pub(crate) fn step(obs: u32, action: u32, reward: f64) -> Step {
        Step {
            obs,
            features: (0..6).map(|i| f64::from(u8::from(i == obs))).collect(),
            action,
            reward,
            behavior: vec![0.5, 0.5],
            full_state: None,
        }
    }

    /// A known stochastic MDP on 6 states: action 1 moves up w.p. 0.8 (else stays),
    /// action 0 moves down w.p. 0.8. Entering state 5 pays +1 and ends; action 0 in state
    /// 0 pays -1 and ends w.p. 0.3. Start in state 2, at most 20 steps. Optimal: always 1.
    /// Returns (next state or None for the end, reward).
    fn small_mdp(s: u32, a: u32, rng: &mut ChaCha20Rng) -> (Option<u32>, f64) {
        let u: f64 = rng.random();
        if a == 1 {
            let s2 = if u < 0.8 { s + 1 } else { s };
            if s2 == 5 {
                (None, 1.0)
            } else {
                (Some(s2), 0.0)
            }
        } else if s == 0 {
            if u < 0.3 {
                (None, -1.0)
            } else {
                (Some(0), 0.0)
            }
        } else {
            (Some(if u < 0.8 { s - 1 } else { s }), 0.0)
        }
    }

    /// Exact 20-step expected return of a table policy on [`small_mdp`] from state 2.
    pub(crate) fn small_mdp_value(policy: &Policy) -> f64 {
        let mut v = [0.0; 6];
        for _ in 0..20 {
            let mut nv = [0.0; 6];
            for (s, nvs) in nv.iter_mut().enumerate().take(5) {
                let pr = policy.probs(s as u32, &[], 2).unwrap();
                let up = (s + 1).min(5);
                let q1 = 0.8 * if up == 5 { 1.0 } else { v[up] } + 0.2 * v[s];
                let q0 = if s == 0 {
                    -0.3 + 0.7 * v[0]
                } else {
                    0.8 * v[s - 1] + 0.2 * v[s]
                };
                *nvs = pr[0] * q0 + pr[1] * q1;
            }
            v = nv;
        }
        v[2]
    }

    pub(crate) fn small_mdp_data(n_traj: u32, seed: u64) -> Dataset {
        let mut rng = ChaCha20Rng::seed_from_u64(seed);
        let mut trajectories = Vec::new();
        for id in 0..n_traj {
            let mut s = 2;
            let mut steps = Vec::new();
            for _ in 0..20 {
                let a = u32::from(rng.random::<f64>() < 0.5);
                let (next, r) = small_mdp(s, a, &mut rng);
                steps.push(step(s, a, r));
                match next {
                    Some(n) => s = n,
                    None => break,
                }
            }
            trajectories.push(Trajectory { id, steps });
        }
        Dataset {
            domain: DomainKind::Chain,
            trajectories,
        }
    }

    /// A Sepsis-POMDP-shaped synthetic dataset: 144 observations, 8 actions, a
    /// near-deterministic behaviour policy (95% on a per-observation "good" action), random
    /// sparse dynamics, episodes of at most 20 steps ending with +1 or -1.
    pub(crate) fn sepsis_shaped(n_traj: u32, seed: u64) -> Dataset {
        let mut rng = ChaCha20Rng::seed_from_u64(seed);
        let good: Vec<u32> = (0..144).map(|_| rng.random_range(0..8)).collect();
        let mut trajectories = Vec::new();
        for id in 0..n_traj {
            let mut s: u32 = rng.random_range(0..144);
            let mut steps = Vec::new();
            for _ in 0..20 {
                let g = good[s as usize];
                let a = if rng.random::<f64>() < 0.95 {
                    g
                } else {
                    rng.random_range(0..8)
                };
                let mut behavior = vec![0.05 / 8.0; 8];
                behavior[g as usize] += 0.95;
                let end = rng.random::<f64>() < 0.05;
                let reward = match (end, a == g) {
                    (false, _) => 0.0,
                    (true, true) => 1.0,
                    (true, false) => -1.0,
                };
                // Sepsis-like digits: hr, bp (0..3), o2, abx, vaso, vent (0..2).
                let features = [72, 24, 12, 4, 2, 1]
                    .iter()
                    .zip([3, 3, 2, 2, 2, 2])
                    .map(|(div, base)| f64::from(s / div % base))
                    .collect();
                steps.push(Step {
                    obs: s,
                    features,
                    action: a,
                    reward,
                    behavior,
                    full_state: None,
                });
                if end {
                    break;
                }
                s = (s + 1 + a * 3 + rng.random_range(0..3)) % 144;
            }
            trajectories.push(Trajectory { id, steps });
        }
        Dataset {
            domain: DomainKind::SepsisPomdp,
            trajectories,
        }
    }

    /// The per-observation "good" action [`sepsis_shaped`] draws first from its seed.
    pub(crate) fn sepsis_good(seed: u64) -> Vec<u32> {
        let mut rng = ChaCha20Rng::seed_from_u64(seed);
        (0..144).map(|_| rng.random_range(0..8)).collect()
    }

    /// Fraction of observations whose good action was logged at least 10 times where
    /// `policy`'s most likely action is the good one.
    pub(crate) fn good_action_rate(policy: &Policy, data: &Dataset, good: &[u32]) -> f64 {
        let mut n = vec![0u32; 144];
        for t in &data.trajectories {
            for s in &t.steps {
                if s.action == good[s.obs as usize] {
                    n[s.obs as usize] += 1;
                }
            }
        }
        let covered: Vec<usize> = (0..144).filter(|&o| n[o] >= 10).collect();
        let hits = covered
            .iter()
            .filter(|&&o| {
                let pr = policy.probs(o as u32, &[], 8).unwrap();
                let best = (0..8).fold(0, |b, a| if pr[a] > pr[b] { a } else { b });
                best == good[o] as usize
            })
            .count();
        assert!(
            covered.len() > 50,
            "only {} covered observations",
            covered.len()
        );
        hits as f64 / covered.len() as f64
    }

    #[test]
    fn picks_the_rewarded_action_on_sepsis_shaped_data() {
        // The good action ends well (+1), the others badly (-1); beta 0.1, 5 models.
        let data = sepsis_shaped(470, 11);
        let p = PmdpParams {
            iterations: 5000,
            beta: 0.1,
            ensembles: 5,
            temperature: 0.1,
        };
        let policy = train(&p, &data, &mut ChaCha20Rng::seed_from_u64(1)).unwrap();
        let rate = good_action_rate(&policy, &data, &sepsis_good(11));
        assert!(rate > 0.9, "good-action rate {rate}");
    }

    fn params(beta: f64, ensembles: usize) -> PmdpParams {
        PmdpParams {
            iterations: 1000,
            beta,
            ensembles,
            temperature: 0.1,
        }
    }

    #[test]
    fn beats_behaviour_on_a_known_mdp() {
        let data = small_mdp_data(2000, 1);
        let policy = train(&params(0.0, 3), &data, &mut ChaCha20Rng::seed_from_u64(2)).unwrap();
        policy.validate(2).unwrap();
        let behaviour = small_mdp_value(&Policy::uniform_table(6, 2));
        let optimal = small_mdp_value(&Policy::Table {
            n_obs: 6,
            n_actions: 2,
            probs: [0.0, 1.0].repeat(6),
        });
        let learned = small_mdp_value(&policy);
        for s in 0..5 {
            let pr = policy.probs(s, &[], 2).unwrap();
            assert!(pr[1] > 0.6, "state {s}: {pr:?}");
        }
        // Behaviour 0.18, optimal 1.00; temperature 0.1 keeps the policy soft.
        assert!(
            learned > behaviour + 0.5,
            "learned {learned}, behaviour {behaviour}, optimal {optimal}"
        );
        // A colder softmax over the same Q is close to optimal.
        let cold = PmdpParams {
            temperature: 0.01,
            ..params(0.0, 3)
        };
        let cold = train(&cold, &data, &mut ChaCha20Rng::seed_from_u64(2)).unwrap();
        let cold = small_mdp_value(&cold);
        assert!(cold > optimal - 0.02, "cold {cold}, optimal {optimal}");
        // Never-visited state 5 gets the uniform row.
        assert_eq!(policy.probs(5, &[], 2).unwrap(), vec![0.5, 0.5]);
    }

    /// Observation 0: action 0 (50 times) pays 0.5, action 1 (twice) pays 1.0; both end.
    fn coverage_data() -> Dataset {
        let mut trajectories = Vec::new();
        for id in 0..52 {
            let a = u32::from(id >= 50);
            let r = if a == 1 { 1.0 } else { 0.5 };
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

    /// A Sepsis-POMDP step with a uniform behaviour row (P-MDP reads no features).
    fn sepsis_step(obs: u32, action: u32, reward: f64) -> Step {
        Step {
            obs,
            features: Vec::new(),
            action,
            reward,
            behavior: vec![0.125; 8],
            full_state: None,
        }
    }

    /// `sqrt(2 ln(1 / delta))` at the authors' delta 0.01.
    fn hoeffding() -> f64 {
        (2.0 * 100.0f64.ln()).sqrt()
    }

    #[test]
    fn the_hoeffding_penalty_counts_the_whole_training_set() {
        // N(0,0) = 50, N(0,1) = 2 in the data, whatever each of the 5 models drew; the
        // rewards are deterministic, so every model has r = 0.5 and 1.0 exactly and
        // Q = r - beta sqrt(2 ln 100 / N). (Per-model counts or delta 0.05 differ.)
        let data = coverage_data();
        let p = PmdpParams {
            beta: 0.3,
            ..params(0.3, 5)
        };
        let pol = train(&p, &data, &mut ChaCha20Rng::seed_from_u64(4)).unwrap();
        let (q0, q1) = (
            0.5 - 0.3 * hoeffding() / 50f64.sqrt(),
            1.0 - 0.3 * hoeffding() / 2f64.sqrt(),
        );
        let k = pol.probs(0, &[], 2).unwrap();
        let want = 1.0 / (1.0 + ((q1 - q0) / 0.1).exp());
        assert!((k[0] - want).abs() < 1e-12, "{k:?} vs {want}");
        assert!(k[0] > 0.5, "the well-covered action wins: {k:?}");
        // beta 0: Q = [0.5, 1.0] -> softmax over 0.1 gives 1 / (1 + e^-5) to action 1.
        let g = train(&params(0.0, 5), &data, &mut ChaCha20Rng::seed_from_u64(4)).unwrap();
        let g = g.probs(0, &[], 2).unwrap();
        assert!(
            (g[1] - 1.0 / (1.0 + (-5.0f64).exp())).abs() < 1e-12,
            "{g:?}"
        );
        assert_eq!(penalties(&[0, 4], 0.0), vec![0.0, 0.0]);
        assert_eq!(
            penalties(&[0, 4], 0.5),
            vec![f64::INFINITY, 0.5 * hoeffding() / 2.0]
        );
    }

    #[test]
    fn never_logged_actions_halt_at_the_reward_floor_or_at_zero_without_penalty() {
        // Sepsis-POMDP, observation 0: only action 2 is logged (10 times, -0.5, then the
        // end). The other 7 actions halt: at beta > 0 with the floor -1, at beta 0 with
        // reward 0 (the authors' code), which beats the logged -0.5.
        let data = crate::testutil::sepsis_dataset(vec![vec![sepsis_step(0, 2, -0.5)]; 10]);
        let pen = train(&params(0.1, 3), &data, &mut ChaCha20Rng::seed_from_u64(1)).unwrap();
        let q2 = -0.5 - 0.1 * hoeffding() / 10f64.sqrt();
        let row = pen.probs(0, &[], 8).unwrap();
        let want = 1.0 / (1.0 + 7.0 * ((-1.0 - q2) / 0.1).exp());
        assert!((row[2] - want).abs() < 1e-12, "{row:?} vs {want}");
        let free = train(&params(0.0, 3), &data, &mut ChaCha20Rng::seed_from_u64(1)).unwrap();
        let row = free.probs(0, &[], 8).unwrap();
        let want = (-5.0f64).exp() / ((-5.0f64).exp() + 7.0);
        assert!((row[2] - want).abs() < 1e-12, "{row:?} vs {want}");
        // An observation never logged is uniform.
        assert_eq!(pen.probs(1, &[], 8).unwrap(), vec![0.125; 8]);
    }

    #[test]
    fn a_model_backs_up_its_own_successors_and_halts_where_it_drew_nothing() {
        // 0 -(a0)-> 1 -(a0)-> end paying +1 (20 times); 0 -(a0)-> 2 -(a0)-> end paying -1
        // (10 times). One model holding exactly the logged counts is the MLE:
        // P(1 | 0, 0) = 2/3. With beta 0.1 and N from the data:
        // V(1) = 1 - e(20), V(2) = -1 (its logged action and the unseen ones agree),
        // Q(0,0) = -e(30) + gamma (2/3 V(1) + 1/3 V(2)), e(n) = 0.1 sqrt(2 ln 100 / n).
        let mut trajs = vec![vec![sepsis_step(0, 0, 0.0), sepsis_step(1, 0, 1.0)]; 20];
        trajs.extend(vec![
            vec![sepsis_step(0, 0, 0.0), sepsis_step(2, 0, -1.0)];
            10
        ]);
        let data = crate::testutil::sepsis_dataset(trajs);
        let pool = Pool::new(&data, 144, 8);
        assert_eq!(pool.entries.len(), data.transitions() + 8);
        assert_eq!(pool.groups.len(), 4);
        let mut logged = vec![0u64; pool.groups.len()];
        for &g in pool.entries.iter().filter(|&&g| g != SELF_LOOP) {
            logged[g as usize] += 1;
        }
        let e = |n: f64| 0.1 * hoeffding() / n.sqrt();
        let penalty = penalties(&pool.visits, 0.1);
        let q_of = |counts: &[u64]| {
            let model = Model::new(&pool, counts);
            plan(
                &[model],
                &penalty,
                (-1.0, 1.0),
                144,
                8,
                &mut ChaCha20Rng::seed_from_u64(0),
            )
        };
        let q = q_of(&logged);
        let v1 = 1.0 - e(20.0);
        let want = -e(30.0) + GAMMA * (2.0 / 3.0 * v1 - 1.0 / 3.0);
        assert!((q[0] - want).abs() < 1e-12, "Q(0,0) = {} vs {want}", q[0]);
        assert!((q[8] - v1).abs() < 1e-12 && q[9] == -1.0, "{:?}", &q[8..16]);
        // A model that never drew (1, a0): it halts there with reward 0 - e(20).
        let mut missing = logged.clone();
        let g1 = pool.groups.iter().position(|g| g.0 == 8).unwrap();
        missing[g1] = 0;
        let q = q_of(&missing);
        assert!((q[8] + e(20.0)).abs() < 1e-12, "{}", q[8]);
        let want = -e(30.0) + GAMMA * (2.0 / 3.0 * -e(20.0) - 1.0 / 3.0);
        assert!((q[0] - want).abs() < 1e-12, "Q(0,0) = {} vs {want}", q[0]);
    }

    #[test]
    fn every_sweep_plans_in_one_drawn_model_not_in_their_mixture() {
        // (0, a0) paid 1 once and 0 once. Model A drew only the first, model B only the
        // second: each sweep's Q(0,0) is 1 or 0, never the mixture's 0.5, and which one
        // the policy ends with depends on the rng.
        let data = Dataset {
            domain: DomainKind::Chain,
            trajectories: vec![
                Trajectory {
                    id: 0,
                    steps: vec![step(0, 0, 1.0)],
                },
                Trajectory {
                    id: 1,
                    steps: vec![step(0, 0, 0.0)],
                },
            ],
        };
        let pool = Pool::new(&data, 6, 2);
        let one = |g: usize| {
            let mut c = vec![0u64; pool.groups.len()];
            c[g] = 1;
            Model::new(&pool, &c)
        };
        let (a, b) = (
            pool.groups.iter().position(|g| g.2 == 1.0).unwrap(),
            pool.groups.iter().position(|g| g.2 == 0.0).unwrap(),
        );
        let models = [one(a), one(b)];
        let penalty = penalties(&pool.visits, 0.0);
        let mut seen = Vec::new();
        for seed in 0..16 {
            let q = plan(
                &models,
                &penalty,
                (0.0, 201.0),
                6,
                2,
                &mut ChaCha20Rng::seed_from_u64(seed),
            );
            assert!(q[0] == 0.0 || q[0] == 1.0, "Q(0,0) = {}", q[0]);
            seen.push(q[0]);
        }
        assert!(seen.contains(&0.0) && seen.contains(&1.0), "{seen:?}");
    }

    #[test]
    fn iterations_sets_how_many_transitions_each_model_draws() {
        // 52 logged transitions and 2 self-loops: each model draws 64 per iteration,
        // so 64 x iterations in all, with replacement; the 2 action-1 steps make 2/54
        // of the draws.
        let data = coverage_data();
        let pool = Pool::new(&data, 6, 2);
        assert_eq!(pool.entries.len(), 54);
        let counts = draw_counts(&pool, 3, 2000, &mut ChaCha20Rng::seed_from_u64(1));
        let g1 = pool.groups.iter().position(|g| g.0 == 1).unwrap();
        for c in &counts {
            let total: u64 = c.iter().sum();
            assert!(total <= 128_000, "{total}");
            let expect = 128_000.0 * 52.0 / 54.0;
            assert!((total as f64 - expect).abs() < 400.0, "{total} vs {expect}");
            let expect = 128_000.0 * 2.0 / 54.0;
            assert!(
                (c[g1] as f64 - expect).abs() < 300.0,
                "{} vs {expect}",
                c[g1]
            );
        }
        assert_ne!(counts[0], counts[1], "the models are separate bootstraps");
        let few = draw_counts(&pool, 3, 1, &mut ChaCha20Rng::seed_from_u64(1));
        assert!(few.iter().all(|c| c.iter().sum::<u64>() <= 64));
        // And it changes the policy: 1 iteration gives noisier models than 100.
        let data = small_mdp_data(300, 3);
        let at = |iterations| {
            let p = PmdpParams {
                iterations,
                ..params(0.1, 3)
            };
            train(&p, &data, &mut ChaCha20Rng::seed_from_u64(7)).unwrap()
        };
        assert_ne!(at(1), at(100));
    }

    #[test]
    fn same_rng_gives_identical_policy_and_tutorbot_is_refused() {
        let data = sepsis_shaped(200, 3);
        let p = PmdpParams {
            iterations: 200,
            beta: 0.1,
            ensembles: 5,
            temperature: 0.1,
        };
        let a = train(&p, &data, &mut ChaCha20Rng::seed_from_u64(9)).unwrap();
        let b = train(&p, &data, &mut ChaCha20Rng::seed_from_u64(9)).unwrap();
        let c = train(&p, &data, &mut ChaCha20Rng::seed_from_u64(10)).unwrap();
        a.validate(8).unwrap();
        assert_eq!(a, b);
        assert_ne!(a, c, "other draws should change some row");
        let mut t = data.clone();
        t.domain = DomainKind::Tutorbot;
        let e = train(&p, &t, &mut ChaCha20Rng::seed_from_u64(9)).unwrap_err();
        assert!(matches!(e, Error::Algo { algo: "pmdp", .. }), "{e}");
    }

    /// Value of `policy` in `model` without penalty: `h` undiscounted steps from the
    /// first observations of `data`'s trajectories (Sepsis-POMDP, 8 actions).
    fn model_value(model: &Model, policy: &Policy, data: &Dataset, h: usize) -> f64 {
        let (n_obs, n_actions) = (144, 8);
        let mut v = vec![0.0; n_obs];
        for _ in 0..h {
            let mut nv = vec![0.0; n_obs];
            for (s, out) in nv.iter_mut().enumerate() {
                let pr = policy.probs(s as u32, &[], n_actions).unwrap();
                for (a, pa) in pr.iter().enumerate() {
                    let pair = s * n_actions + a;
                    let f: f64 = model.next[model.start[pair]..model.start[pair + 1]]
                        .iter()
                        .map(|&(j, p)| p * v[j as usize])
                        .sum();
                    *out += pa * (model.reward[pair] + f);
                }
            }
            v = nv;
        }
        let n = data.trajectories.len() as f64;
        data.trajectories
            .iter()
            .map(|t| v[t.steps[0].obs as usize])
            .sum::<f64>()
            / n
    }

    fn sepsis_data(n: usize) -> Dataset {
        crate::sim::sample(
            DomainKind::SepsisPomdp,
            crate::sim::NamedPolicy::Behavior,
            0.05,
            n,
            5,
        )
        .unwrap()
    }

    fn exact(policy: &Policy) -> f64 {
        crate::sim::true_value(DomainKind::SepsisPomdp, policy, crate::sim::Truth::Exact, 0)
            .unwrap()
    }

    #[test]
    fn a_bootstrap_model_reproduces_the_behaviour_value_on_sepsis_pomdp() {
        // One model of 5000 x 64 draws is close to the observation-level MLE; on-policy it
        // must predict the behaviour policy's exact value (-0.082), which checks episode
        // ends (the last step goes to the absorbing end, time-outs included) and the
        // observation indexing against the real simulator.
        let data = sepsis_data(5000);
        let pool = Pool::new(&data, 144, 8);
        let counts = draw_counts(&pool, 1, 5000, &mut ChaCha20Rng::seed_from_u64(1));
        let model = Model::new(&pool, &counts[0]);
        assert!(counts[0].iter().sum::<u64>() <= 320_000);
        let behaviour = crate::sim::named_policy(
            DomainKind::SepsisPomdp,
            crate::sim::NamedPolicy::Behavior,
            0.05,
        )
        .unwrap();
        let truth = exact(&behaviour);
        let predicted = model_value(&model, &behaviour, &data, 20);
        assert!(
            (truth + 0.082).abs() < 0.002,
            "exact behaviour value {truth}"
        );
        assert!(
            (predicted - truth).abs() < 0.03,
            "model {predicted}, exact {truth}"
        );
    }
}
