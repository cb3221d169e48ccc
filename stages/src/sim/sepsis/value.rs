//! Exact finite-horizon values and Monte-Carlo rollouts of Sepsis policies.

use rand::SeedableRng;
use rand_chacha::ChaCha20Rng;
use rayon::prelude::*;
use std::ops::Range;

use super::generate::simulate_episode;
use super::model::SepsisModel;
use super::state::{N_ACTIONS, N_FULL};
use super::sums::{STATE_SLOTS, Sums};
use super::table::full_state_table;
use crate::data::Policy;
use crate::error::{Error, Result};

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

/// The model laid out for [`Evaluator::value`], built once per process.
///
/// - Many `(s, a)` rows coincide (states that differ only in what the next step
///   overrides): each distinct row is stored once, and its expectation computed once a
///   sweep instead of once per `(s, a)`.
/// - A terminal state's value is never read (a transition into it earns its reward, and
///   the initial distribution gives it probability 0), so only the live states' values,
///   and the rows their actions read, are computed.
#[derive(Debug)]
struct Evaluator {
    /// Distinct row of each `(s, a)`, `s * 8 + a`.
    row_of: Vec<u32>,
    /// The non-terminal states, ascending.
    live: Vec<usize>,
    /// The distinct rows of every live `(s, a)`: `sum_j p_j x_j` over its transitions.
    live_rows: Sums,
}

impl Evaluator {
    fn build(model: &SepsisModel) -> Evaluator {
        let mut seen: std::collections::HashMap<(Vec<u32>, Vec<u64>), u32> =
            std::collections::HashMap::new();
        let mut row_of = Vec::with_capacity(N_FULL * N_ACTIONS);
        let mut terms: Vec<(f64, u16)> = Vec::new();
        let mut spans: Vec<Range<usize>> = Vec::new();
        for s in 0..N_FULL {
            for a in 0..N_ACTIONS {
                let (next, prob) = model.row(s, a);
                let key = (next.to_vec(), prob.iter().map(|p| p.to_bits()).collect());
                let k = spans.len() as u32;
                let id = *seen.entry(key).or_insert(k);
                if id == k {
                    let start = terms.len();
                    terms.extend(prob.iter().zip(next).map(|(&p, &j)| (p, j as u16)));
                    spans.push(start..terms.len());
                }
                row_of.push(id);
            }
        }
        assert!(N_FULL <= STATE_SLOTS && spans.len() <= ROW_SLOTS);
        let live: Vec<usize> = (0..N_FULL).filter(|&s| !model.is_terminal(s)).collect();
        assert!((0..N_FULL).all(|s| !model.is_terminal(s) || model.initial[s] == 0.0));
        let mut read = vec![false; spans.len()];
        for &s in &live {
            for a in 0..N_ACTIONS {
                read[row_of[s * N_ACTIONS + a] as usize] = true;
            }
        }
        let outputs = (0..spans.len())
            .filter(|&k| read[k])
            .map(|k| (k as u32, spans[k].clone()))
            .collect();
        Evaluator {
            live_rows: Sums::new(&terms, outputs),
            row_of,
            live,
        }
    }

    fn cached() -> &'static Evaluator {
        static EV: std::sync::OnceLock<Evaluator> = std::sync::OnceLock::new();
        EV.get_or_init(|| Evaluator::build(SepsisModel::cached()))
    }

    /// [`exact_value_table`] with the same products and sums in the same order, hence the
    /// same bits: `q(s, a) = sum_j p_j x_j` with `x_j` the reward of a terminal `j`, else
    /// `v(j)`, and `v(s) = sum_a pi(a | s) q(s, a)` over the actions with
    /// `pi(a | s) != 0`, in order. Every live row is summed, the policy's unused ones
    /// too (they are never read), so the rows' layout is built once per process.
    fn value(&self, model: &SepsisModel, table: &[f64], horizon: usize) -> f64 {
        debug_assert_eq!(table.len(), N_FULL * N_ACTIONS);
        let mut terms = Vec::with_capacity(self.live.len() * N_ACTIONS);
        let mut states = Vec::with_capacity(self.live.len());
        for &s in &self.live {
            let start = terms.len();
            for a in 0..N_ACTIONS {
                let pa = table[s * N_ACTIONS + a];
                if pa != 0.0 {
                    terms.push((pa, self.row_of[s * N_ACTIONS + a] as u16));
                }
            }
            states.push((s as u32, start..terms.len()));
        }
        let actions = Sums::new(&terms, states);
        let mut v = vec![0.0; N_FULL];
        let mut x = Box::new([0.0; STATE_SLOTS]);
        let mut q = Box::new([0.0; ROW_SLOTS]);
        for _ in 0..horizon {
            for ((xj, &r), &vj) in x.iter_mut().zip(&model.reward).zip(&v) {
                *xj = if r != 0.0 { r } else { vj };
            }
            self.live_rows.compute(&x, &mut q[..]);
            actions.compute(&q, &mut v);
        }
        model.initial.iter().zip(&v).map(|(p, x)| p * x).sum()
    }
}

/// Room for the model's distinct rows (a power of two above its 4,579).
const ROW_SLOTS: usize = 8192;

/// Exact value of any Sepsis policy (20-step horizon, undiscounted); bit-identical to
/// [`exact_value_table`] on the cached model, and faster (see [`Evaluator`]).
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
            simulate_episode(&table, &mut rng, |_, _, _| {})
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
            "{} of {} states live; a sweep reads {} of the model's {} transitions",
            ev.live.len(),
            N_FULL,
            ev.live_rows.terms(),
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
        let reps = 25;
        let t0 = std::time::Instant::now();
        for _ in 0..reps {
            for t in &tables {
                std::hint::black_box(exact_value_table(model, t, 20));
            }
        }
        let full = t0.elapsed().as_secs_f64() / (reps * tables.len()) as f64;
        let t0 = std::time::Instant::now();
        for _ in 0..reps {
            for t in &tables {
                std::hint::black_box(ev.value(model, t, 20));
            }
        }
        let shared = t0.elapsed().as_secs_f64() / (reps * tables.len()) as f64;
        println!(
            "exact value: full sweep {:.3} ms, shared rows {:.3} ms",
            full * 1e3,
            shared * 1e3
        );
    }
}
