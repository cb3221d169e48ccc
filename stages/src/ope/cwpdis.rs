//! Consistent weighted per-decision importance sampling:
//! `sum_t gamma^t (sum_i w_{i,t} r_{i,t}) / (sum_i w_{i,t})`. A finished trajectory keeps its
//! carried last weight in every later denominator (the authors' carry), with reward 0.

use super::Terms;
use super::weights::PolicyPass;

/// The per-step weights and rewards; the sums are formed per resample.
pub(crate) fn terms(pass: PolicyPass, gamma: f64) -> Terms {
    Terms::PerStep {
        gamma,
        w: pass.weights,
        r: pass.rewards,
    }
}

#[cfg(test)]
mod tests {
    use crate::data::Policy;
    use crate::ope::weights::tests::{pi_08, tiny};
    use crate::ope::{Estimator, OpeConfig, contributions};

    #[test]
    fn hand_computed() {
        // t = 0: (1.6 * 0 + 0.4 * 2) / (1.6 + 0.4) = 0.4;
        // t = 1: (0.64 * 1) / (0.64 + 0.4 carried) = 0.64 / 1.04.
        let c = contributions(Estimator::Cwpdis, &tiny(), &pi_08(), &OpeConfig::default()).unwrap();
        let want = 0.4 + 0.64 / 1.04;
        assert!((c.estimate() - want).abs() < 1e-12);
        assert_eq!(c.estimate_on(&[0, 1]), c.estimate());
        // Resample {1, 1}: horizon 1, 0.4 * 2 / 0.8 = 2.
        assert!((c.estimate_on(&[1, 1]) - 2.0).abs() < 1e-12);
        // gamma = 0.5 halves the t = 1 term.
        let cfg = OpeConfig {
            gamma: 0.5,
            ..OpeConfig::default()
        };
        let c = contributions(Estimator::Cwpdis, &tiny(), &pi_08(), &cfg).unwrap();
        assert!((c.estimate() - (0.4 + 0.5 * 0.64 / 1.04)).abs() < 1e-12);
    }

    #[test]
    fn behaviour_policy_weights_are_one() {
        // All weights 1: t = 0: 2 / 2 = 1; t = 1: 1 / 2 (trajectory 1's weight is carried).
        let c = contributions(
            Estimator::Cwpdis,
            &tiny(),
            &Policy::uniform_table(6, 2),
            &OpeConfig::default(),
        )
        .unwrap();
        assert!((c.estimate() - 1.5).abs() < 1e-12);
    }
}
