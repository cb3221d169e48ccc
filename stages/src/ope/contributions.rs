//! Per-trajectory quantities from which an estimate, and the estimate on any resample of
//! trajectories, follow without running the policy again.

use serde::{Deserialize, Serialize};

use super::config::OpeConfig;
use super::estimator::Estimator;
use super::terms::Terms;
use super::weights::policy_pass;
use crate::Result;
use crate::data::{Dataset, Policy};

/// What one pass of an estimator over a dataset leaves behind; cached as an artifact and
/// reused by the BCa bootstrap and its jackknife.
///
/// Every vector is indexed by trajectory, in the dataset's order; `n` below is that count.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Contributions {
    /// The estimator that produced them.
    pub estimator: Estimator,
    /// The per-trajectory quantities.
    pub terms: Terms,
}

impl Contributions {
    /// Number of trajectories.
    pub fn len(&self) -> usize {
        match &self.terms {
            Terms::Mean { values } => values.len(),
            Terms::Ratio { num, .. } => num.len(),
            Terms::PerStep { w, .. } | Terms::Dr { w, .. } => w.len(),
        }
    }

    /// True when there are no trajectories.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The estimate on the full sample.
    pub fn estimate(&self) -> f64 {
        let idx: Vec<usize> = (0..self.len()).collect();
        self.estimate_on(&idx)
    }

    /// The estimate on a resample: `idx` lists trajectory indices (`< len()`), repeats
    /// allowed, order irrelevant. NaN for an empty resample.
    ///
    /// # Panics
    /// If an index is out of range (resamples are drawn by this crate, never from user data).
    #[expect(
        clippy::needless_range_loop,
        reason = "the time index runs across several trajectories' vectors"
    )]
    pub fn estimate_on(&self, idx: &[usize]) -> f64 {
        if idx.is_empty() {
            return f64::NAN;
        }
        match &self.terms {
            Terms::Mean { values } => {
                idx.iter().map(|&i| values[i]).sum::<f64>() / idx.len() as f64
            }
            Terms::Ratio { num, den } => {
                let n: f64 = idx.iter().map(|&i| num[i]).sum();
                let d: f64 = idx.iter().map(|&i| den[i]).sum();
                n / d
            }
            Terms::PerStep { gamma, w, r } => {
                let horizon = idx.iter().map(|&i| r[i].len()).max().unwrap_or(0);
                let mut disc = 1.0;
                let mut total = 0.0;
                for t in 0..horizon {
                    let (mut num, mut den) = (0.0, 0.0);
                    for &i in idx {
                        den += w[i][t];
                        if let Some(rt) = r[i].get(t) {
                            num += w[i][t] * rt;
                        }
                    }
                    total += disc * num / den;
                    disc *= gamma;
                }
                total
            }
            Terms::Dr { gamma, w, r, q, v } => {
                let horizon = idx.iter().map(|&i| r[i].len()).max().unwrap_or(0);
                let mut disc = 1.0;
                let mut total = 0.0;
                let mut prev_den = idx.len() as f64;
                for t in 0..horizon {
                    let den: f64 = idx.iter().map(|&i| w[i][t]).sum();
                    let mut acc = 0.0;
                    for &i in idx {
                        if t < r[i].len() {
                            let prev_w = if t == 0 { 1.0 } else { w[i][t - 1] };
                            acc +=
                                w[i][t] / den * (r[i][t] - q[i][t]) + prev_w / prev_den * v[i][t];
                        }
                    }
                    total += disc * acc;
                    disc *= gamma;
                    prev_den = den;
                }
                total
            }
        }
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
    let terms = est.terms(data, policy, pass, cfg)?;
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
    fn mean_and_ratio_resamples() {
        let c = Contributions {
            estimator: Estimator::Is,
            terms: Terms::Mean {
                values: vec![1.0, 2.0, 6.0],
            },
        };
        assert_eq!(c.estimate(), 3.0);
        assert_eq!(c.estimate_on(&[2, 2, 0]), 13.0 / 3.0);
        assert!(c.estimate_on(&[]).is_nan());
        let c = Contributions {
            estimator: Estimator::Wis,
            terms: Terms::Ratio {
                num: vec![1.0, 3.0],
                den: vec![0.5, 1.5],
            },
        };
        assert_eq!(c.estimate(), 2.0);
        assert_eq!(c.estimate_on(&[1, 1]), 2.0);
        assert_eq!(c.len(), 2);
    }

    #[test]
    fn serde_round_trip() {
        let c = Contributions {
            estimator: Estimator::Cwpdis,
            terms: Terms::PerStep {
                gamma: 1.0,
                w: vec![vec![1.0, 0.5]],
                r: vec![vec![0.0, 1.0]],
            },
        };
        let s = serde_json::to_string(&c).unwrap();
        let back: Contributions = serde_json::from_str(&s).unwrap();
        assert_eq!(back, c);
    }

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
}
