//! Bias-corrected and accelerated (BCa) bootstrap lower bound, as the authors used it
//! (FACTS.md section 4; paper appendix "BCa Bootstrap").
//!
//! Given the full-sample estimate `theta`, `B` bootstrap estimates (resamples of the
//! evaluation trajectories with replacement) and the `n` leave-one-trajectory-out jackknife
//! estimates:
//! - `z0 = Phi^-1(#{b : theta_b < theta} / B)` (strictly below);
//! - `a = sum (jbar - theta_(i))^3 / (6 [sum (jbar - theta_(i))^2]^1.5)`;
//! - `alpha1 = Phi(z0 + (z0 + z_alpha) / (1 - a (z0 + z_alpha)))`, `z_alpha = Phi^-1(alpha)`;
//! - the bound is the `alpha1` quantile of the bootstrap estimates.
//!
//! These are the formulas of the authors' `bca_bootstrap` (StanfordAI4HI/Split-select-retrain,
//! `pois/sepsis_offline_pg.py`): `z0` from the fraction strictly below the estimate, `a`
//! from the leave-one-out estimates, and the bound `np.quantile(sorted_boot, alpha1)`,
//! NumPy's default linear interpolation between the sorted values around
//! `(B - 1) alpha1`. That is [`Quantile::Linear`], the default. SciPy's
//! `scipy.stats.bootstrap(method='BCa')` interpolates the same way (its `z0` counts ties
//! with `theta` as one half; without ties the two agree).
//!
//! Differences from the authors' code:
//! - a NaN `alpha1` (a constant jackknife, or every bootstrap value on one side of the
//!   estimate) makes `np.quantile` raise; here it reads the smallest bootstrap value, the
//!   most cautious bound, as `scikits.bootstrap` does;
//! - the resamples come from the task's ChaCha stream, not NumPy's global generator.
//!
//! [`Quantile::Nearest`], the sorted value at index `round_half_even((B - 1) alpha1)`
//! (`scikits.bootstrap`), is kept for comparison; it was this module's default before.

use rand::Rng;
use rand_chacha::ChaCha20Rng;
use serde::{Deserialize, Serialize};

use super::Contributions;
use super::normal::{norm_cdf, norm_ppf};
use crate::{Error, Result};

/// How the `alpha1` quantile of the bootstrap values is read.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Quantile {
    /// Sorted value at index `round_half_even((B - 1) alpha1)` (`scikits.bootstrap`).
    Nearest,
    /// Linear interpolation between the sorted values around `(B - 1) alpha1` (NumPy's
    /// default `quantile`, as the authors' `bca_bootstrap` and SciPy's BCa read it).
    #[default]
    Linear,
}

/// Settings of the bound.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BcaConfig {
    /// Bootstrap resamples `B`; the paper's 100.
    pub resamples: usize,
    /// One-sided level: the bound is a `1 - alpha` lower confidence bound; 0.05.
    pub alpha: f64,
    /// Quantile convention.
    pub quantile: Quantile,
}

impl Default for BcaConfig {
    fn default() -> Self {
        BcaConfig {
            resamples: 100,
            alpha: 0.05,
            quantile: Quantile::Linear,
        }
    }
}

/// The bound and the quantities behind it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BcaBound {
    /// The BCa lower bound.
    pub lower: f64,
    /// The full-sample estimate.
    pub estimate: f64,
    /// Bias correction `z0`.
    pub z0: f64,
    /// Acceleration `a`.
    pub acceleration: f64,
    /// Adjusted level `alpha1`.
    pub alpha1: f64,
}

/// The pieces of the BCa formula for given bootstrap and jackknife values.
/// Shapes: `boot` has `B >= 1` values, `jackknife` any number (an empty or constant
/// jackknife gives a NaN acceleration, as in `scikits.bootstrap`).
pub fn bca_parts(theta_hat: f64, boot: &[f64], jackknife: &[f64], alpha: f64) -> (f64, f64, f64) {
    let below = boot.iter().filter(|&&b| b < theta_hat).count();
    let z0 = norm_ppf(below as f64 / boot.len() as f64);
    let n = jackknife.len() as f64;
    let jbar = jackknife.iter().sum::<f64>() / n;
    let (mut s2, mut s3) = (0.0, 0.0);
    for j in jackknife {
        let d = jbar - j;
        s2 += d * d;
        s3 += d * d * d;
    }
    let a = s3 / (6.0 * s2.powf(1.5));
    let zs = z0 + norm_ppf(alpha);
    let alpha1 = norm_cdf(z0 + zs / (1.0 - a * zs));
    (z0, a, alpha1)
}

/// The BCa lower bound with the authors' quantile ([`Quantile::Linear`]). A pure function
/// of its inputs. Shapes: `boot` has `B >= 1` values (NaN for an empty `boot`).
pub fn bca_lower_bound(theta_hat: f64, boot: &[f64], jackknife: &[f64], alpha: f64) -> f64 {
    bca_lower_bound_with(theta_hat, boot, jackknife, alpha, Quantile::Linear)
}

/// [`bca_lower_bound`] with a chosen quantile convention.
pub fn bca_lower_bound_with(
    theta_hat: f64,
    boot: &[f64],
    jackknife: &[f64],
    alpha: f64,
    quantile: Quantile,
) -> f64 {
    if boot.is_empty() {
        return f64::NAN;
    }
    let (_, _, alpha1) = bca_parts(theta_hat, boot, jackknife, alpha);
    quantile_of(boot, alpha1, quantile)
}

fn quantile_of(boot: &[f64], alpha1: f64, q: Quantile) -> f64 {
    let mut s = boot.to_vec();
    s.sort_by(f64::total_cmp);
    let last = s.len() - 1;
    let h = if alpha1.is_nan() {
        0.0
    } else {
        (last as f64 * alpha1).clamp(0.0, last as f64)
    };
    match q {
        Quantile::Nearest => s[h.round_ties_even() as usize],
        Quantile::Linear => {
            let lo = h.floor() as usize;
            let hi = (lo + 1).min(last);
            s[lo] + (h - lo as f64) * (s[hi] - s[lo])
        }
    }
}

/// Bootstraps an estimator's contributions: `B` resamples of the `n` trajectory indices
/// drawn from `rng` (`n` draws each, `random_range(0..n)`, resample by resample), the `n`
/// leave-one-out estimates, then the BCa bound. Reuses the contributions, so a model-based
/// estimator (FQE, WDR) keeps the model fitted once on the full evaluation data.
/// Errors when `n < 2`, `B == 0` or `alpha` is outside `(0, 1)`.
pub fn bca_bound(c: &Contributions, cfg: &BcaConfig, rng: &mut ChaCha20Rng) -> Result<BcaBound> {
    if cfg.resamples == 0 {
        return Err(Error::Param {
            field: "resamples".into(),
            msg: "the bootstrap needs at least one resample".into(),
        });
    }
    if !(cfg.alpha > 0.0 && cfg.alpha < 1.0) {
        return Err(Error::Param {
            field: "alpha".into(),
            msg: format!("must lie in (0, 1), got {}", cfg.alpha),
        });
    }
    let n = c.len();
    if n < 2 {
        return Err(Error::Data(format!(
            "the bca bound needs at least 2 evaluation trajectories, got {n}"
        )));
    }
    let estimate = c.estimate();
    let mut idx = vec![0usize; n];
    let boot: Vec<f64> = (0..cfg.resamples)
        .map(|_| {
            for i in &mut idx {
                *i = rng.random_range(0..n);
            }
            c.estimate_on(&idx)
        })
        .collect();
    let jack: Vec<f64> = (0..n)
        .map(|leave| {
            let keep: Vec<usize> = (0..n).filter(|&i| i != leave).collect();
            c.estimate_on(&keep)
        })
        .collect();
    let (z0, acceleration, alpha1) = bca_parts(estimate, &boot, &jack, cfg.alpha);
    Ok(BcaBound {
        lower: quantile_of(&boot, alpha1, cfg.quantile),
        estimate,
        z0,
        acceleration,
        alpha1,
    })
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;

    use super::*;
    use crate::ope::Terms;

    /// Case 1 compares with SciPy 1.17.1's own BCa code on the same bootstrap values:
    /// ```python
    /// import numpy as np
    /// from scipy.stats._resampling import _bca_interval
    /// x = np.array([0.3, -1.2, 2.5, 0.0, 4.1, -0.7, 1.9, 0.8])
    /// rng = np.random.default_rng(0)
    /// boot = np.array([x[rng.integers(0, 8, 8)].mean() for _ in range(25)])
    /// for alpha in [0.05, 0.25]:
    ///     a1, _, ahat = _bca_interval((x,), lambda s, axis: np.mean(s, axis=axis), -1,
    ///                                 alpha, boot, None, np)
    ///     s = np.sort(boot)
    ///     print(a1, ahat, s[int(np.round(24 * a1))], np.percentile(boot, 100 * a1))
    /// ```
    /// (no bootstrap value equals the mean, so SciPy's half-tie `z0` equals ours).
    #[test]
    fn matches_scipy_on_fixed_bootstrap_values() {
        let x = [0.3, -1.2, 2.5, 0.0, 4.1, -0.7, 1.9, 0.8];
        let boot = [
            1.4,
            1.1375,
            1.5374999999999999,
            1.025,
            1.1749999999999998,
            0.48749999999999993,
            1.5,
            -0.012499999999999983,
            1.4375,
            0.9749999999999999,
            2.3,
            1.2374999999999998,
            0.7125,
            1.0,
            0.6124999999999999,
            1.6249999999999998,
            0.7125,
            1.0625,
            -0.012499999999999983,
            1.6749999999999998,
            1.075,
            0.28750000000000003,
            -0.13749999999999996,
            1.025,
            1.4249999999999998,
        ];
        let theta = x.iter().sum::<f64>() / 8.0;
        let jack: Vec<f64> = (0..8)
            .map(|i| (x.iter().sum::<f64>() - x[i]) / 7.0)
            .collect();
        let (_, a, alpha1) = bca_parts(theta, &boot, &jack, 0.05);
        assert!((a - 0.03158847292054548).abs() < 1e-14, "{a}");
        assert!((alpha1 - 0.007180692529557238).abs() < 1e-13, "{alpha1}");
        assert_eq!(
            bca_lower_bound_with(theta, &boot, &jack, 0.05, Quantile::Nearest),
            -0.13749999999999996
        );
        let lin = bca_lower_bound(theta, &boot, &jack, 0.05);
        assert!((lin - -0.11595792241132824).abs() < 1e-12, "{lin}");
        let (_, _, alpha1) = bca_parts(theta, &boot, &jack, 0.25);
        assert!((alpha1 - 0.05819449623231388).abs() < 1e-13, "{alpha1}");
        assert_eq!(
            bca_lower_bound_with(theta, &boot, &jack, 0.25, Quantile::Nearest),
            -0.012499999999999983
        );
    }

    /// Case 2, the formula in NumPy/SciPy on hand-made values:
    /// ```python
    /// boot = np.array([(i * 37 % 100) * 0.1 + 0.01 * i for i in range(100)]); theta = 5.0
    /// jack = np.array([1.0, 1.2, 0.9, 3.0, 1.1, 0.95])
    /// z0 = ndtri((boot < theta).mean()); jm = jack.mean()
    /// a = ((jm - jack)**3).sum() / (6 * ((jm - jack)**2).sum()**1.5)
    /// zs = z0 + ndtri(alpha); a1 = ndtr(z0 + zs / (1 - a * zs))
    /// np.sort(boot)[int(np.round(99 * a1))], np.percentile(boot, 100 * a1)
    /// ```
    #[test]
    fn matches_numpy_formula() {
        let boot: Vec<f64> = (0..100)
            .map(|i| ((i * 37 % 100) as f64) * 0.1 + 0.01 * i as f64)
            .collect();
        let jack = [1.0, 1.2, 0.9, 3.0, 1.1, 0.95];
        let (z0, a, alpha1) = bca_parts(5.0, &boot, &jack, 0.05);
        assert!((z0 - -0.12566134685507402).abs() < 1e-13);
        assert!((a - -0.1169899836435544).abs() < 1e-14);
        assert!((alpha1 - 0.009169187114366404).abs() < 1e-13);
        let near = |a| bca_lower_bound_with(5.0, &boot, &jack, a, Quantile::Nearest);
        assert!((near(0.05) - 0.49000000000000005).abs() < 1e-15);
        let lin = bca_lower_bound(5.0, &boot, &jack, 0.05);
        assert!((lin - 0.44479726691791427).abs() < 1e-12);
        assert!((near(0.1) - 0.81).abs() < 1e-15);
        let lin = bca_lower_bound(5.0, &boot, &jack, 0.1);
        assert!((lin - 0.819562213052399).abs() < 1e-12);
    }

    #[test]
    fn degenerate_inputs_follow_scikits() {
        // Constant jackknife: a = NaN, alpha1 = NaN -> index 0 (the minimum).
        assert_eq!(
            bca_lower_bound(1.0, &[3.0, 0.5, 2.0], &[1.0, 1.0], 0.05),
            0.5
        );
        // Every bootstrap value below theta: z0 = inf, a < 0, inf / inf = NaN -> index 0.
        assert_eq!(
            bca_lower_bound(10.0, &[3.0, 0.5, 2.0], &[1.0, 2.0, 4.0], 0.05),
            0.5
        );
        assert!(bca_lower_bound(0.0, &[], &[1.0], 0.05).is_nan());
    }

    #[test]
    fn bootstrap_of_contributions() {
        let values: Vec<f64> = (0..40).map(|i| ((i * 7) % 11) as f64).collect();
        let mean = values.iter().sum::<f64>() / 40.0;
        let c = Contributions {
            estimator: crate::ope::Estimator::Is,
            terms: Terms::Mean { values },
        };
        let cfg = BcaConfig::default();
        let run = |seed| bca_bound(&c, &cfg, &mut ChaCha20Rng::seed_from_u64(seed)).unwrap();
        let b = run(1);
        assert_eq!(b, run(1));
        assert_eq!(b.estimate, mean);
        // The bound of a mean of 40 values with sd ~3.2 lies about 1.645 * 0.5 below it.
        assert!(b.lower < mean && b.lower > mean - 2.0, "{b:?}");
        assert!((0.0..0.2).contains(&b.alpha1), "{b:?}");
        let short = Contributions {
            estimator: crate::ope::Estimator::Is,
            terms: Terms::Mean { values: vec![1.0] },
        };
        assert!(bca_bound(&short, &cfg, &mut ChaCha20Rng::seed_from_u64(0)).is_err());
        let bad = BcaConfig { alpha: 1.0, ..cfg };
        assert!(bca_bound(&c, &bad, &mut ChaCha20Rng::seed_from_u64(0)).is_err());
    }
}
