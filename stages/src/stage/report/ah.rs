//! `ah.csv`: every AH pair's scores by method, in replicate 1.

use flow_engine::StageError;
use flow_results::{AhRow, CvMeans};

use super::params::ReportParams;
use super::replicate::Replicate;
use super::stats::finite_mean_sd;

/// One row per AH pair of `rep`'s table, in table order.
pub(super) fn ah_rows(p: &ReportParams, rep: &Replicate) -> Result<Vec<AhRow>, StageError> {
    rep.scores
        .table
        .rows
        .iter()
        .map(|row| {
            let algo = rep
                .scores
                .configs
                .get(&row.id.0)
                .map(|c| c.0.algo.name())
                .ok_or_else(|| StageError::msg(format!("no configuration for `{}`", row.id)))?;
            let (rm, rsd) = finite_mean_sd(&row.splits);
            let pairs: Vec<f64> = row
                .splits
                .iter()
                .zip(&row.swaps)
                .map(|(a, b)| (a + b) / 2.0)
                .collect();
            let (nm, nsd) = finite_mean_sd(&pairs);
            let cv = row
                .folds
                .iter()
                .map(|(m, f)| (*m, finite_mean_sd(f).0))
                .collect();
            // Without planned all-data trainings (no truth), a retrained choice's value.
            let truth = row.true_value.or_else(|| {
                rep.retrains
                    .iter()
                    .find(|r| r.ah == row.id)
                    .and_then(|r| r.true_value)
            });
            let (_, seeds_sd) = finite_mean_sd(&row.true_values);
            Ok(AhRow {
                ah: p.label(&row.id.0),
                algo: algo.to_string(),
                rrs_mean: rm,
                rrs_sd: rsd,
                nested_cv_mean: nm,
                nested_cv_sd: nsd,
                cv_means: CvMeans(cv),
                bca_lower: row.bca_splits.first().copied(),
                true_value_all: truth,
                true_value_all_sd: seeds_sd,
            })
        })
        .collect()
}
