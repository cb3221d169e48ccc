//! A Sepsis policy as the simulator reads it: its action probabilities at every full
//! state, whatever form the policy takes.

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
