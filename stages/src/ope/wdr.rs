//! Weighted (self-normalised) per-decision doubly robust estimator (Thomas & Brunskill 2016):
//!
//! `WDR = sum_t gamma^t sum_i [ wbar_{i,t} (r_{i,t} - Q(s_t, a_t)) + wbar_{i,t-1} V(s_t) ]`,
//! `wbar_{i,t} = w_{i,t} / sum_j w_{j,t}`, `wbar_{i,-1} = 1/n`,
//!
//! with the clipped, carried weights of `weights.rs` and the FQE model of `fqe.rs` fitted
//! once on the evaluation data. Steps past a trajectory's end contribute nothing but its
//! carried weight stays in the normalisers. The bootstrap reuses the fitted model.

use super::weights::PolicyPass;
use super::{OpeConfig, Terms, fqe};
use crate::Result;
use crate::data::{Dataset, Policy};

/// Per-step weights, rewards and model values.
pub(crate) fn terms(
    data: &Dataset,
    policy: &Policy,
    pass: PolicyPass,
    cfg: &OpeConfig,
) -> Result<Terms> {
    let model = fqe::fit(data, policy, &pass, cfg)?;
    let (q, v) = fqe::step_values(data, &pass, &model);
    Ok(Terms::Dr {
        gamma: cfg.gamma,
        w: pass.weights,
        r: pass.rewards,
        q,
        v,
    })
}

#[cfg(test)]
mod tests {
    use crate::data::Policy;
    use crate::ope::fqe::tests::three;
    use crate::ope::weights::tests::pi_08;
    use crate::ope::{Estimator, OpeConfig, contributions};

    #[test]
    fn hand_computed() {
        // Weights: traj 0 [1.6, 0.64], traj 1 [0.4, 0.4 carried], traj 2 [1.0, 0.4].
        // Q(s0,a0) 0.4, Q(s0,a1) 2, Q(s1,a1) 1, Q(s2,a1) 3; V(s0) 0.72, V(s1) 0.2, V(s2) 0.6.
        // t = 0 (sum w 3): 3 * V(s0)/3 + (1.6 (0 - 0.4) + 0.4 (2 - 2) + 1.0 (0 - 0.4)) / 3
        //                = 0.72 - 1.04 / 3;
        // t = 1 (sum w 1.44, residuals 0): (1.6 V(s1) + 1.0 V(s2)) / 3 = 0.92 / 3.
        // Total 0.72 - 0.12 / 3 = 0.68 (FQE alone: 0.72).
        let c = contributions(Estimator::Wdr, &three(), &pi_08(), &OpeConfig::default()).unwrap();
        assert!((c.estimate() - 0.68).abs() < 1e-12, "{}", c.estimate());
        assert_eq!(c.estimate_on(&[0, 1, 2]), c.estimate());
        assert_eq!(c.len(), 3);
        // Resample {1, 1}: one step, weight 0.4 each: V(s0) + (2 - 2) = 0.72.
        assert!((c.estimate_on(&[1, 1]) - 0.72).abs() < 1e-12);
    }

    #[test]
    fn exact_model_makes_wdr_equal_fqe() {
        // tiny() has one outcome per (s, a), so every residual r + V(s') - Q(s, a) is 0 and
        // WDR equals FQE whatever the weights: uniform pi gives Q(s1,a1) = 1, V(s1) = 0.5,
        // Q(s0,a0) = 0.5, Q(s0,a1) = 2, V(s0) = 1.25 (the logged mean return is 1.5).
        let d = crate::ope::weights::tests::tiny();
        for pi in [Policy::uniform_table(6, 2), pi_08()] {
            let cfg = OpeConfig::default();
            let wdr = contributions(Estimator::Wdr, &d, &pi, &cfg)
                .unwrap()
                .estimate();
            let fqe = contributions(Estimator::Fqe, &d, &pi, &cfg)
                .unwrap()
                .estimate();
            assert!((wdr - fqe).abs() < 1e-12, "{wdr} {fqe}");
        }
        let c = contributions(
            Estimator::Wdr,
            &d,
            &Policy::uniform_table(6, 2),
            &OpeConfig::default(),
        )
        .unwrap();
        assert!((c.estimate() - 1.25).abs() < 1e-12, "{}", c.estimate());
    }
}
