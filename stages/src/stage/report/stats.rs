//! The statistics of the report: Student-t, means and standard errors over replicates,
//! over retrain seeds and over what is finite.

use crate::select::mean_sd;
use crate::stage::artifact::RetrainResult;

/// Mean and standard deviation of the finite values (`None, None` when there are none).
pub(super) fn finite_mean_sd(xs: &[f64]) -> (Option<f64>, Option<f64>) {
    let v: Vec<f64> = xs.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return (None, None);
    }
    let (m, sd) = mean_sd(&v);
    (Some(m), sd)
}

/// Mean and standard error over replicates (`se` needs 2).
pub(super) fn over(xs: &[f64]) -> (f64, Option<f64>) {
    let (m, sd) = mean_sd(xs);
    (m, sd.map(|s| s / (xs.len() as f64).sqrt()))
}

/// Student's t quantile for a 95% two-sided interval.
pub(super) fn t975(df: usize) -> f64 {
    use statrs::distribution::{ContinuousCDF, StudentsT};
    StudentsT::new(0.0, 1.0, df as f64)
        .map(|t| t.inverse_cdf(0.975))
        .unwrap_or(f64::NAN)
}

/// Mean and standard deviation of a retrained choice's true values over the selector's
/// reported retrain seeds (every seed; for the cross-fitted oracle, those it did not pick
/// on), `None, None` unless each of them has a finite one.
pub(super) fn seeds_mean_sd(r: &RetrainResult) -> (Option<f64>, Option<f64>) {
    let v: Vec<f64> = r.true_values[r.selector.reported_seeds(r.true_values.len())]
        .iter()
        .map(|x| x.unwrap_or(f64::NAN))
        .collect();
    if v.iter().any(|x| !x.is_finite()) || v.is_empty() {
        return (None, None);
    }
    let (m, sd) = mean_sd(&v);
    (Some(m), sd)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn t_quantiles_match_tables() {
        // Student t, 97.5%: df 2 -> 4.303, df 9 -> 2.262, df 1000 -> about 1.962.
        assert!((t975(2) - 4.3027).abs() < 1e-3);
        assert!((t975(9) - 2.2622).abs() < 1e-3);
        assert!((t975(1000) - 1.9623).abs() < 1e-3);
    }
}
