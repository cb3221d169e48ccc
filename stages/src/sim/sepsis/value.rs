//! Exact finite-horizon values and Monte-Carlo rollouts of Sepsis policies.

use rand::SeedableRng;
use rand_chacha::ChaCha20Rng;
use rayon::prelude::*;

use super::model::SepsisModel;
use super::state::{N_ACTIONS, N_FULL, N_OBS, State};
use crate::data::Policy;
use crate::error::{Error, Result};

/// A Sepsis policy's action probabilities at every full state: row `s` of a `(1440, 8)`
/// row-major table. A 144-row table is read through each state's observation; a 1440-row
/// table directly; a network is queried with the POMDP features (6 inputs) or the MDP
/// features (8 inputs), whichever its first layer takes.
pub fn full_state_table(policy: &Policy) -> Result<Vec<f64>> {
    policy.validate(N_ACTIONS)?;
    let mut out = vec![0.0; N_FULL * N_ACTIONS];
    match policy {
        Policy::Table { n_obs, .. } if *n_obs != N_OBS && *n_obs != N_FULL => {
            return Err(Error::ShapeMismatch {
                what: "sepsis policy table",
                expected: format!("{N_OBS} or {N_FULL} rows"),
                got: format!("{n_obs} rows"),
            });
        }
        _ => {}
    }
    let net_inputs = match policy {
        Policy::Network(net) => net.layers.first().map(|l| l.inp).unwrap_or(0),
        Policy::Table { .. } => 0,
    };
    for s in 0..N_FULL {
        let st = State::from_full(s);
        let row = &mut out[s * N_ACTIONS..(s + 1) * N_ACTIONS];
        match policy {
            Policy::Table { n_obs, .. } => {
                let idx = if *n_obs == N_OBS { st.obs_index() } else { s };
                policy.probs_into(idx as u32, &[], row)?;
            }
            Policy::Network(_) => {
                let f = if net_inputs == 6 {
                    st.pomdp_features()
                } else {
                    st.mdp_features()
                };
                policy.probs_into(0, &f, row)?;
            }
        }
    }
    Ok(out)
}

/// Exact expected undiscounted return over `horizon` steps from the initial distribution,
/// stopping at the first non-zero reward. `table` is `(1440, 8)` row-major (see
/// [`full_state_table`]).
pub fn exact_value_table(model: &SepsisModel, table: &[f64], horizon: usize) -> f64 {
    debug_assert_eq!(table.len(), N_FULL * N_ACTIONS);
    // v[s] = expected return with k steps left from (non-terminal) state s.
    let mut v = vec![0.0; N_FULL];
    let mut nv = vec![0.0; N_FULL];
    for _ in 0..horizon {
        for (s, out) in nv.iter_mut().enumerate() {
            let mut acc = 0.0;
            for a in 0..N_ACTIONS {
                let pa = table[s * N_ACTIONS + a];
                if pa == 0.0 {
                    continue;
                }
                let (next, prob) = model.row(s, a);
                let mut q = 0.0;
                for (&j, &p) in next.iter().zip(prob) {
                    let j = j as usize;
                    let r = model.reward[j];
                    q += p * if r != 0.0 { r } else { v[j] };
                }
                acc += pa * q;
            }
            *out = acc;
        }
        std::mem::swap(&mut v, &mut nv);
    }
    model.initial.iter().zip(&v).map(|(p, x)| p * x).sum()
}

/// Exact episode statistics of a `(1440, 8)` table over `horizon` steps:
/// `(P(death), P(discharge), expected length)`, by propagating the state distribution.
pub fn exact_outcomes(model: &SepsisModel, table: &[f64], horizon: usize) -> (f64, f64, f64) {
    debug_assert_eq!(table.len(), N_FULL * N_ACTIONS);
    let mut d = model.initial.clone();
    let mut nd = vec![0.0; N_FULL];
    let (mut death, mut disch, mut len) = (0.0, 0.0, 0.0);
    for _ in 0..horizon {
        len += d.iter().sum::<f64>();
        nd.iter_mut().for_each(|x| *x = 0.0);
        for (s, &ps) in d.iter().enumerate() {
            if ps == 0.0 {
                continue;
            }
            for a in 0..N_ACTIONS {
                let pa = ps * table[s * N_ACTIONS + a];
                if pa == 0.0 {
                    continue;
                }
                let (next, prob) = model.row(s, a);
                for (&j, &p) in next.iter().zip(prob) {
                    let j = j as usize;
                    let r = model.reward[j];
                    if r < 0.0 {
                        death += pa * p;
                    } else if r > 0.0 {
                        disch += pa * p;
                    } else {
                        nd[j] += pa * p;
                    }
                }
            }
        }
        std::mem::swap(&mut d, &mut nd);
    }
    (death, disch, len)
}

/// The model's rows with identical `(next states, probabilities)` stored once, built once
/// per process: many `(s, a)` rows coincide (states that differ only in what the next
/// step overrides), and [`Evaluator::value`] computes each distinct row's expectation
/// once per sweep instead of once per `(s, a)`.
#[derive(Debug)]
struct Evaluator {
    /// Distinct row of each `(s, a)`, `s * 8 + a`.
    row_of: Vec<u32>,
    /// Row `k` spans `next[offsets[k]..offsets[k + 1]]`.
    offsets: Vec<usize>,
    next: Vec<u32>,
    prob: Vec<f64>,
}

impl Evaluator {
    fn build(model: &SepsisModel) -> Evaluator {
        let mut seen: std::collections::HashMap<(Vec<u32>, Vec<u64>), u32> =
            std::collections::HashMap::new();
        let mut ev = Evaluator {
            row_of: Vec::with_capacity(N_FULL * N_ACTIONS),
            offsets: vec![0],
            next: Vec::new(),
            prob: Vec::new(),
        };
        for s in 0..N_FULL {
            for a in 0..N_ACTIONS {
                let (next, prob) = model.row(s, a);
                let key = (next.to_vec(), prob.iter().map(|p| p.to_bits()).collect());
                let k = ev.offsets.len() as u32 - 1;
                let id = *seen.entry(key).or_insert(k);
                if id == k {
                    ev.next.extend_from_slice(next);
                    ev.prob.extend_from_slice(prob);
                    ev.offsets.push(ev.next.len());
                }
                ev.row_of.push(id);
            }
        }
        ev
    }

    fn cached() -> &'static Evaluator {
        static EV: std::sync::OnceLock<Evaluator> = std::sync::OnceLock::new();
        EV.get_or_init(|| Evaluator::build(SepsisModel::cached()))
    }

    fn rows(&self) -> usize {
        self.offsets.len() - 1
    }

    /// [`exact_value_table`] with the same products and sums in the same order, hence the
    /// same bits: `q(s, a) = sum_j p_j x_j` with `x_j` the reward of a terminal `j`, else
    /// `v(j)`, computed once per distinct row the policy uses.
    fn value(&self, model: &SepsisModel, table: &[f64], horizon: usize) -> f64 {
        debug_assert_eq!(table.len(), N_FULL * N_ACTIONS);
        let mut used = vec![false; self.rows()];
        for (i, &pa) in table.iter().enumerate() {
            if pa != 0.0 {
                used[self.row_of[i] as usize] = true;
            }
        }
        let used: Vec<usize> = (0..self.rows()).filter(|&k| used[k]).collect();
        let mut v = vec![0.0; N_FULL];
        let mut x = vec![0.0; N_FULL];
        let mut q = vec![0.0; self.rows()];
        for _ in 0..horizon {
            for ((xj, &r), &vj) in x.iter_mut().zip(&model.reward).zip(&v) {
                *xj = if r != 0.0 { r } else { vj };
            }
            for &k in &used {
                let (lo, hi) = (self.offsets[k], self.offsets[k + 1]);
                let mut acc = 0.0;
                for (&j, &p) in self.next[lo..hi].iter().zip(&self.prob[lo..hi]) {
                    acc += p * x[j as usize];
                }
                q[k] = acc;
            }
            for (s, out) in v.iter_mut().enumerate() {
                let mut acc = 0.0;
                for a in 0..N_ACTIONS {
                    let pa = table[s * N_ACTIONS + a];
                    if pa == 0.0 {
                        continue;
                    }
                    acc += pa * q[self.row_of[s * N_ACTIONS + a] as usize];
                }
                *out = acc;
            }
        }
        model.initial.iter().zip(&v).map(|(p, x)| p * x).sum()
    }
}

/// Exact value of any Sepsis policy (20-step horizon, undiscounted); bit-identical to
/// [`exact_value_table`] on the cached model, faster by sharing identical model rows.
pub fn exact_value(policy: &Policy) -> Result<f64> {
    let table = full_state_table(policy)?;
    Ok(Evaluator::cached().value(SepsisModel::cached(), &table, super::state::HORIZON))
}

/// Mean return of `n` simulated patients under `policy` (rule simulator, horizon 20), one
/// ChaCha stream per patient (`seed`, stream = patient index), so the result does not
/// depend on the thread count.
pub fn rollout_value(policy: &Policy, n: usize, seed: u64) -> Result<f64> {
    if n == 0 {
        return Err(Error::Param {
            field: "n".into(),
            msg: "need at least one rollout".into(),
        });
    }
    let table = full_state_table(policy)?;
    let returns: Vec<f64> = (0..n)
        .into_par_iter()
        .map(|i| {
            let mut rng = ChaCha20Rng::seed_from_u64(seed);
            rng.set_stream(i as u64);
            super::generate::simulate_episode(&table, &mut rng, |_, _, _| {})
        })
        .collect();
    Ok(returns.iter().sum::<f64>() / n as f64)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn shared_rows_give_the_same_bits_as_the_full_sweep() {
        let model = SepsisModel::cached();
        let ev = Evaluator::cached();
        println!(
            "{} model rows, {} distinct; {} of {} transitions stored",
            N_FULL * N_ACTIONS,
            ev.rows(),
            ev.next.len(),
            model.nnz()
        );
        let mut rng = rand_chacha::ChaCha20Rng::seed_from_u64(5);
        let mut tables = vec![
            full_state_table(&super::super::pomdp_behavior(0.05)).unwrap(),
            full_state_table(&super::super::full_state_behavior(0.0)).unwrap(),
        ];
        for sparse in [false, true] {
            let mut t: Vec<f64> = (0..N_FULL * N_ACTIONS)
                .map(|_| {
                    let u: f64 = rng.random();
                    if sparse && u < 0.5 { 0.0 } else { u }
                })
                .collect();
            for row in t.chunks_mut(N_ACTIONS) {
                let s: f64 = row.iter().sum();
                if s == 0.0 {
                    row[0] = 1.0;
                } else {
                    row.iter_mut().for_each(|p| *p /= s);
                }
            }
            tables.push(t);
        }
        for t in &tables {
            for h in [1, 5, 20] {
                let a = exact_value_table(model, t, h);
                let b = ev.value(model, t, h);
                assert_eq!(a.to_bits(), b.to_bits(), "horizon {h}: {a} vs {b}");
            }
        }
        // Timing, printed only.
        let t0 = std::time::Instant::now();
        for t in &tables {
            std::hint::black_box(exact_value_table(model, t, 20));
        }
        let full = t0.elapsed().as_secs_f64() / tables.len() as f64;
        let t0 = std::time::Instant::now();
        for t in &tables {
            std::hint::black_box(ev.value(model, t, 20));
        }
        let shared = t0.elapsed().as_secs_f64() / tables.len() as f64;
        println!(
            "exact value: full sweep {:.3} ms, shared rows {:.3} ms",
            full * 1e3,
            shared * 1e3
        );
    }
}
