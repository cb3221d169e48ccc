//! Weighted importance sampling: `sum_i w_{i,T} G_i / sum_i w_{i,T}`, the authors'
//! `wis_ope` (their weight matrix is normalised column-wise and the last column, which
//! holds every trajectory's carried final weight, is used).

use super::Terms;
use super::weights::{PolicyPass, discounted};

/// Per-trajectory numerators `w_{i,T} G_i` and denominators `w_{i,T}`.
pub(crate) fn terms(pass: &PolicyPass, gamma: f64) -> Terms {
    let den: Vec<f64> = pass
        .weights
        .iter()
        .zip(&pass.rewards)
        .map(|(w, r)| w[r.len() - 1])
        .collect();
    let num = den
        .iter()
        .zip(&pass.rewards)
        .map(|(w, r)| w * discounted(r, gamma))
        .collect();
    Terms::Ratio { num, den }
}

#[cfg(test)]
mod tests {
    use crate::data::Policy;
    use crate::ope::weights::tests::{pi_08, tiny};
    use crate::ope::{Estimator, OpeConfig, contributions};

    #[test]
    fn hand_computed() {
        // (0.64 * 1 + 0.4 * 2) / (0.64 + 0.4) = 1.44 / 1.04.
        let c = contributions(Estimator::Wis, &tiny(), &pi_08(), &OpeConfig::default()).unwrap();
        assert!((c.estimate() - 1.44 / 1.04).abs() < 1e-12);
        assert_eq!(c.estimate_on(&[0, 1]), c.estimate());
        assert!((c.estimate_on(&[0, 0, 1]) - 2.08 / 1.68).abs() < 1e-12);
    }

    #[test]
    fn behaviour_policy_gives_the_mean_return() {
        let c = contributions(
            Estimator::Wis,
            &tiny(),
            &Policy::uniform_table(6, 2),
            &OpeConfig::default(),
        )
        .unwrap();
        assert!((c.estimate() - 1.5).abs() < 1e-12);
    }

    #[test]
    fn behaviour_policy_on_sepsis_data_gives_the_mean_return() {
        let Some(mut data) = crate::ope::weights::tests::sepsis_200("wis_behaviour_sepsis") else {
            return;
        };
        // Evaluate the logged behaviour exactly: give every step its own table row holding
        // that step's behaviour probabilities, so every weight is 1.
        let mut probs = Vec::new();
        let mut row = 0;
        for t in &mut data.trajectories {
            for s in &mut t.steps {
                probs.extend_from_slice(&s.behavior);
                s.obs = row;
                row += 1;
            }
        }
        assert_eq!(data.trajectories.len(), 200);
        assert_eq!(row, 2571);
        let policy = Policy::Table {
            n_obs: row as usize,
            n_actions: 8,
            probs,
        };
        let c = contributions(Estimator::Wis, &data, &policy, &OpeConfig::default()).unwrap();
        // FACTS.md section 1: mean return -0.105 (0.230 discharged - 0.335 dead).
        assert!((c.estimate() + 0.105).abs() < 1e-12, "{}", c.estimate());
    }
}
