//! Per-decision importance sampling: `(1/n) sum_i sum_t gamma^t w_{i,t} r_{i,t}`.

use super::Terms;
use super::weights::PolicyPass;

/// Per-trajectory `sum_t gamma^t w_{i,t} r_{i,t}`, averaged by [`Terms::Mean`].
pub(crate) fn terms(pass: &PolicyPass, gamma: f64) -> Terms {
    Terms::Mean {
        values: pass
            .weights
            .iter()
            .zip(&pass.rewards)
            .map(|(w, r)| {
                let mut disc = 1.0;
                let mut total = 0.0;
                for (wt, rt) in w.iter().zip(r) {
                    total += disc * wt * rt;
                    disc *= gamma;
                }
                total
            })
            .collect(),
    }
}

#[cfg(test)]
mod tests {
    use crate::ope::weights::tests::{pi_08, step, tiny};
    use crate::ope::{Estimator, OpeConfig, contributions};

    #[test]
    fn hand_computed() {
        // A reward at t = 0 of trajectory 0 makes PDIS differ from IS:
        // traj 0: 1.6 * 1 + 0.64 * 1 = 2.24; traj 1: 0.4 * 2 = 0.8; mean 1.52.
        let mut d = tiny();
        d.trajectories[0].steps[0] = step(0, 0, 1.0, [0.5, 0.5]);
        let c = contributions(Estimator::Pdis, &d, &pi_08(), &OpeConfig::default()).unwrap();
        assert!((c.estimate() - 1.52).abs() < 1e-12);
        assert_eq!(c.estimate_on(&[0, 1]), c.estimate());
        // gamma = 0.9: traj 0: 1.6 + 0.9 * 0.64 = 2.176; mean (2.176 + 0.8) / 2.
        let cfg = OpeConfig {
            gamma: 0.9,
            ..OpeConfig::default()
        };
        let c = contributions(Estimator::Pdis, &d, &pi_08(), &cfg).unwrap();
        assert!((c.estimate() - 1.488).abs() < 1e-12);
        // IS on the same data: (0.64 * 2 + 0.4 * 2) / 2 = 1.04.
        let c = contributions(Estimator::Is, &d, &pi_08(), &OpeConfig::default()).unwrap();
        assert!((c.estimate() - 1.04).abs() < 1e-12);
    }
}
