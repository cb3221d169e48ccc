//! Per-trajectory quantities from which an estimate, and the estimate on any resample of
//! trajectories, follow without running the policy again.

use serde::{Deserialize, Serialize};

use super::Estimator;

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

#[cfg(test)]
mod tests {
    use super::*;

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
}
