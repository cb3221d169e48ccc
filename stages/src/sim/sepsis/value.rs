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

/// Exact value of any Sepsis policy (20-step horizon, undiscounted).
pub fn exact_value(policy: &Policy) -> Result<f64> {
    let table = full_state_table(policy)?;
    Ok(exact_value_table(
        SepsisModel::cached(),
        &table,
        super::state::HORIZON,
    ))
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
