//! How a trained Q network becomes the deployed policy (`bcq`, `mbsqi`): the `export`
//! hyperparameter (issue 24, the Sepsis level gap).
//!
//! The paper's text says only that BCQ and MBS-QI maximise over the allowed actions, so the
//! default is the greedy policy over them (`export: greedy`, what flow always did). The
//! authors' training code for these two is not public; their policy-gradient code stores
//! every policy as softmax probabilities over all states and samples from them
//! (`save_policy_to_csv` in pois/sepsis_offline_pg.py), so a Q-learner they exported the
//! same way would deploy `pi(a|s) ∝ exp(Q(s, a) / tau)`. `export: {softmax: tau}` is that
//! policy, over the same allowed (and, for MBS-QI, familiar) actions the greedy one
//! maximises over, so the BCQ constraint still holds at deployment. It is a parameter of the
//! pair, in its key when set, so a pipeline can hold both forms side by side; the greedy
//! default serialises as before, so no existing key changed.

use ndarray::Array2;
use serde::{Deserialize, Serialize};

use super::hyperparams as hp;
use crate::error::Result;

/// The deployed form of a trained Q network.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Export {
    /// The action of highest Q among the allowed ones (ties: lowest index).
    #[default]
    Greedy,
    /// `pi(a|s) ∝ exp(Q(s, a) / tau)` over the allowed actions, at temperature `tau > 0`.
    Softmax(f64),
}

impl Export {
    /// Whether this is the default (left out of the serialised parameters, hence the key).
    pub(crate) fn is_greedy(&self) -> bool {
        matches!(self, Export::Greedy)
    }

    /// Range check: a softmax temperature must be positive and finite.
    pub(crate) fn check(&self) -> Result<()> {
        match *self {
            Export::Greedy => Ok(()),
            Export::Softmax(tau) => hp::pos(
                "export",
                tau.is_finite() && tau > 0.0,
                "softmax temperature must be positive and finite",
            ),
        }
    }

    /// The tabular policy of Q-values `q (n_obs, n_actions)` over the actions with `mask`
    /// true at each row (every action where none is).
    pub(crate) fn table(&self, q: &Array2<f64>, mask: &Array2<bool>) -> Array2<f64> {
        match *self {
            Export::Greedy => greedy_table(q, mask),
            Export::Softmax(tau) => softmax_table(q, mask, tau),
        }
    }
}

/// Greedy action per row over the actions with `mask` true (ties: lowest index); rows with
/// no allowed action fall back to all actions. `q (n, k)`, `mask (n, k)` -> `(n, k)` one-hot.
pub(crate) fn greedy_table(q: &Array2<f64>, mask: &Array2<bool>) -> Array2<f64> {
    let mut out = Array2::zeros(q.dim());
    for ((qr, mr), mut o) in q.rows().into_iter().zip(mask.rows()).zip(out.rows_mut()) {
        let any = mr.iter().any(|&m| m);
        let mut best: Option<usize> = None;
        for a in 0..qr.len() {
            if (!any || mr[a]) && best.is_none_or(|b| qr[a] > qr[b]) {
                best = Some(a);
            }
        }
        o[best.unwrap_or(0)] = 1.0;
    }
    out
}

/// `exp((q - max) / tau)` normalised over the actions with `mask` true per row (all actions
/// where none is); masked-out actions get exactly 0.
pub(crate) fn softmax_table(q: &Array2<f64>, mask: &Array2<bool>, tau: f64) -> Array2<f64> {
    let mut out = Array2::zeros(q.dim());
    for ((qr, mr), mut o) in q.rows().into_iter().zip(mask.rows()).zip(out.rows_mut()) {
        let any = mr.iter().any(|&m| m);
        let on = |a: usize| !any || mr[a];
        let max = (0..qr.len())
            .filter(|&a| on(a))
            .map(|a| qr[a])
            .fold(f64::NEG_INFINITY, f64::max);
        let mut sum = 0.0;
        for a in 0..qr.len() {
            if on(a) {
                o[a] = ((qr[a] - max) / tau).exp();
                sum += o[a];
            }
        }
        o.mapv_inplace(|v| v / sum);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use ndarray::array;

    #[test]
    fn softmax_is_over_the_allowed_actions_and_tends_to_greedy() {
        let q = array![[0.0, 1.0, 2.0], [0.5, 0.5, -1.0]];
        let mask = array![[true, true, false], [false, false, false]];
        let p = softmax_table(&q, &mask, 1.0);
        // Row 0: actions 0 and 1 only, e^0 : e^1.
        let e = 1f64.exp();
        assert!((p[[0, 0]] - 1.0 / (1.0 + e)).abs() < 1e-15);
        assert!((p[[0, 1]] - e / (1.0 + e)).abs() < 1e-15);
        assert_eq!(p[[0, 2]], 0.0);
        // Row 1: nothing allowed, so every action, as the greedy table falls back.
        assert!((p.row(1).sum() - 1.0).abs() < 1e-15);
        assert!(p[[1, 2]] > 0.0 && p[[1, 0]] == p[[1, 1]]);
        // Without ties, a cold softmax is the greedy table.
        let q = array![[0.0, 1.0, 2.0], [0.5, 0.4, -1.0]];
        let cold = Export::Softmax(1e-4).table(&q, &mask);
        assert_eq!(cold, Export::Greedy.table(&q, &mask));
    }

    #[test]
    fn greedy_is_the_default_and_a_bad_temperature_names_the_field() {
        let e: Export = serde_json::from_value(serde_json::json!("greedy")).unwrap();
        assert!(e.is_greedy() && e == Export::default());
        let s: Export = serde_json::from_value(serde_json::json!({"softmax": 0.1})).unwrap();
        assert_eq!(s, Export::Softmax(0.1));
        let err = Export::Softmax(0.0).check().unwrap_err().to_string();
        assert!(err.contains("export"), "{err}");
        assert!(serde_json::from_value::<Export>(serde_json::json!("argmax")).is_err());
    }
}
