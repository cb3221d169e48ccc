//! Trajectory-wise importance sampling: `(1/n) sum_i w_{i,T} G_i`, with
//! `G_i = sum_t gamma^t r_{i,t}` (undiscounted at the default `gamma = 1`) and `w_{i,T}` the
//! clipped cumulative weight at the trajectory's last step (the authors' `wis_ope` with
//! `no_weight_norm = True`).

use super::Terms;
use super::weights::{PolicyPass, discounted};

/// Per-trajectory `w_{i,T} G_i`, averaged by [`Terms::Mean`].
pub(crate) fn terms(pass: &PolicyPass, gamma: f64) -> Terms {
    Terms::Mean {
        values: pass
            .weights
            .iter()
            .zip(&pass.rewards)
            .map(|(w, r)| w[r.len() - 1] * discounted(r, gamma))
            .collect(),
    }
}

#[cfg(test)]
mod tests {
    use crate::ope::weights::tests::{pi_08, tiny};
    use crate::ope::{Estimator, OpeConfig, contributions};

    #[test]
    fn hand_computed() {
        // w_T = 0.64 (G = 1) and 0.4 (G = 2): (0.64 + 0.8) / 2.
        let c = contributions(Estimator::Is, &tiny(), &pi_08(), &OpeConfig::default()).unwrap();
        assert!((c.estimate() - 0.72).abs() < 1e-12);
        assert_eq!(c.estimate_on(&[0, 1]), c.estimate());
        // Resample {1, 1}: 0.8.
        assert!((c.estimate_on(&[1, 1]) - 0.8).abs() < 1e-12);
        // gamma = 0.5: G_0 = 0.5, so (0.32 + 0.8) / 2.
        let cfg = OpeConfig {
            gamma: 0.5,
            ..OpeConfig::default()
        };
        let c = contributions(Estimator::Is, &tiny(), &pi_08(), &cfg).unwrap();
        assert!((c.estimate() - 0.56).abs() < 1e-12);
    }
}
