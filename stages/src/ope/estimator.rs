//! The estimator names users type, the shared configuration, and the one entry point
//! [`contributions`].

use serde::{Deserialize, Serialize};

use super::weights::{Clip, DEFAULT_CLIP, policy_pass};
use super::{Contributions, cwpdis, fqe, is, pdis, wdr, wis};
use crate::data::{Dataset, Policy};
use crate::{Error, Result};

named! {
    /// An off-policy estimator, by the name users type.
    pub enum Estimator ("estimator") {
        /// Trajectory-wise importance sampling.
        Is = "is",
        /// Weighted (self-normalised) importance sampling; the paper's default.
        Wis = "wis",
        /// Per-decision importance sampling.
        Pdis = "pdis",
        /// Consistent weighted per-decision importance sampling.
        Cwpdis = "cwpdis",
        /// Weighted per-decision doubly robust with an FQE model.
        Wdr = "wdr",
        /// Fitted Q evaluation.
        Fqe = "fqe",
    }
}

impl Estimator {
    /// The estimator's implementation version, part of the key of every evaluation with
    /// it: bump it when its estimates change, and only its own evaluations rerun.
    pub fn version(self) -> &'static str {
        match self {
            Estimator::Is
            | Estimator::Wis
            | Estimator::Pdis
            | Estimator::Cwpdis
            | Estimator::Wdr
            | Estimator::Fqe => "1",
        }
    }
}

/// Settings shared by the estimators.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OpeConfig {
    /// Discount of the estimated return. 1.0: the paper reports undiscounted returns.
    pub gamma: f64,
    /// Bounds of the cumulative importance weights, `(lo, hi)`; the authors' `[1e-16, 1e3]`.
    pub clip: Clip,
    /// Maximum sweeps of fitted Q evaluation (FQE and WDR).
    pub fqe_iterations: usize,
    /// FQE stops early once no Q value moves by more than this.
    pub fqe_tolerance: f64,
    /// Ridge penalty of linear FQE on continuous features (TutorBot).
    pub fqe_ridge: f64,
}

impl Default for OpeConfig {
    fn default() -> Self {
        OpeConfig {
            gamma: 1.0,
            clip: DEFAULT_CLIP,
            fqe_iterations: 200,
            fqe_tolerance: 1e-10,
            fqe_ridge: 1e-3,
        }
    }
}

impl OpeConfig {
    fn validate(&self) -> Result<()> {
        if !(self.gamma > 0.0 && self.gamma <= 1.0) {
            return Err(Error::Param {
                field: "gamma".into(),
                msg: format!("must lie in (0, 1], got {}", self.gamma),
            });
        }
        if self.fqe_iterations == 0 {
            return Err(Error::Param {
                field: "fqe_iterations".into(),
                msg: "must be at least 1".into(),
            });
        }
        if !(self.fqe_ridge >= 0.0 && self.fqe_tolerance >= 0.0) {
            return Err(Error::Param {
                field: "fqe_ridge".into(),
                msg: "ridge and tolerance must be non-negative".into(),
            });
        }
        Ok(())
    }
}

/// Runs `policy` once over `data` and returns the per-trajectory quantities of `est`, from
/// which [`Contributions::estimate`] and the estimate on any resample follow.
///
/// Shapes: `data` has `n >= 1` non-empty trajectories whose steps carry `n_actions`
/// behaviour probabilities; `policy` answers with `n_actions` probabilities. The result
/// has `len() == n`, in `data`'s order.
pub fn contributions(
    est: Estimator,
    data: &Dataset,
    policy: &Policy,
    cfg: &OpeConfig,
) -> Result<Contributions> {
    cfg.validate()?;
    let pass = policy_pass(data, policy, cfg.clip)?;
    let terms = match est {
        Estimator::Is => is::terms(&pass, cfg.gamma),
        Estimator::Wis => wis::terms(&pass, cfg.gamma),
        Estimator::Pdis => pdis::terms(&pass, cfg.gamma),
        Estimator::Cwpdis => cwpdis::terms(pass, cfg.gamma),
        Estimator::Wdr => wdr::terms(data, policy, pass, cfg)?,
        Estimator::Fqe => fqe::terms(data, policy, &pass, cfg)?,
    };
    Ok(Contributions {
        estimator: est,
        terms,
    })
}

/// The estimate of `est` on `data`: [`contributions`] followed by
/// [`Contributions::estimate`].
pub fn estimate(est: Estimator, data: &Dataset, policy: &Policy, cfg: &OpeConfig) -> Result<f64> {
    Ok(contributions(est, data, policy, cfg)?.estimate())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ope::fqe::tests::three;
    use crate::ope::weights::tests::pi_08;

    #[test]
    fn resample_without_repeats_equals_the_estimate_on_the_subset() {
        // The model-free estimators need nothing but the per-trajectory quantities, so a
        // resample equals running the estimator on that sub-dataset. (FQE and WDR differ:
        // resamples reuse the model fitted on the full data.)
        let data = three();
        for cfg in [
            OpeConfig::default(),
            OpeConfig {
                gamma: 0.7,
                clip: (0.5, 1.5),
                ..OpeConfig::default()
            },
        ] {
            for est in [
                Estimator::Is,
                Estimator::Wis,
                Estimator::Pdis,
                Estimator::Cwpdis,
            ] {
                let c = contributions(est, &data, &pi_08(), &cfg).unwrap();
                for ids in [vec![0u32, 2], vec![1, 2], vec![2]] {
                    let idx: Vec<usize> = ids.iter().map(|&i| i as usize).collect();
                    let sub = estimate(est, &data.subset(&ids), &pi_08(), &cfg).unwrap();
                    assert!((c.estimate_on(&idx) - sub).abs() < 1e-12, "{est} {ids:?}");
                }
            }
        }
    }

    #[test]
    fn bad_configuration_and_data_are_errors() {
        let data = three();
        let bad = OpeConfig {
            gamma: 0.0,
            ..OpeConfig::default()
        };
        assert!(estimate(Estimator::Wis, &data, &pi_08(), &bad).is_err());
        let empty = Dataset {
            domain: data.domain,
            trajectories: vec![],
        };
        assert!(estimate(Estimator::Wis, &empty, &pi_08(), &OpeConfig::default()).is_err());
        let mut far = data.clone();
        far.trajectories[0].steps[0].obs = 7; // chain has 6 observations
        let wide = Policy::uniform_table(8, 2);
        assert!(estimate(Estimator::Fqe, &far, &wide, &OpeConfig::default()).is_err());
    }

    #[test]
    fn names_round_trip() {
        for &e in Estimator::ALL {
            assert_eq!(e.to_string().parse::<Estimator>().unwrap(), e);
        }
        assert!("WIS".parse::<Estimator>().is_err());
        assert_eq!(
            serde_json::to_string(&Estimator::Cwpdis).unwrap(),
            "\"cwpdis\""
        );
    }
}
