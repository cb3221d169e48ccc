//! The shapes of an estimator's per-trajectory quantities, as every estimator file returns
//! them and `contributions.rs` turns them into estimates.

use serde::{Deserialize, Serialize};

/// The shape of an estimator's per-trajectory quantities.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Terms {
    /// Estimate = mean of `values` (`n`). IS: `w_{i,T} G_i`; PDIS: `sum_t gamma^t w_{i,t} r_{i,t}`;
    /// FQE: `V(s_{i,0})`.
    Mean {
        /// One value per trajectory.
        values: Vec<f64>,
    },
    /// Estimate = `sum num / sum den` (both `n`). WIS: `num_i = w_{i,T} G_i`, `den_i = w_{i,T}`.
    Ratio {
        /// Numerators.
        num: Vec<f64>,
        /// Denominators (positive: clipped weights).
        den: Vec<f64>,
    },
    /// CWPDIS: `sum_t gamma^t (sum_i w_{i,t} r_{i,t}) / (sum_i w_{i,t})`.
    /// `w` is `n x horizon` (last weight carried past each end), `r[i]` has the
    /// trajectory's length.
    PerStep {
        /// Discount.
        gamma: f64,
        /// Clipped cumulative weights, `n x horizon`.
        w: Vec<Vec<f64>>,
        /// Rewards, `n x len_i`.
        r: Vec<Vec<f64>>,
    },
    /// Weighted (self-normalised) per-decision doubly robust:
    /// `sum_t gamma^t sum_i [ wbar_{i,t} (r_{i,t} - q_{i,t}) + wbar_{i,t-1} v_{i,t} ]` with
    /// `wbar_{i,t} = w_{i,t} / sum_j w_{j,t}` and `wbar_{i,-1} = 1/n`. `q_{i,t} = Q(s_t, a_t)`,
    /// `v_{i,t} = sum_a pi(a|s_t) Q(s_t, a)` from a model fitted once on the full evaluation
    /// data: resamples reuse it rather than refitting.
    Dr {
        /// Discount.
        gamma: f64,
        /// Clipped cumulative weights, `n x horizon`.
        w: Vec<Vec<f64>>,
        /// Rewards, `n x len_i`.
        r: Vec<Vec<f64>>,
        /// `Q(s_t, a_t)`, `n x len_i`.
        q: Vec<Vec<f64>>,
        /// `V(s_t)`, `n x len_i`.
        v: Vec<Vec<f64>>,
    },
}
