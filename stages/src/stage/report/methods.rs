//! `methods.csv`: each selector summarised over the figure procedure's draws and over
//! retrain seeds.

use flow_results::MethodRow;

use super::params::ReportParams;
use super::record::Records;
use super::replicate::Summaries;
use super::stats::over;
use crate::select::{DrawSummary, quantile};

/// What the draws of one method say over every replicate.
struct Resampled {
    draws: usize,
    mean: f64,
    se: Option<f64>,
    p05: f64,
    p95: f64,
    p_best: f64,
    p_best_se: Option<f64>,
    regret: f64,
    regret_se: Option<f64>,
    split_failure: Option<f64>,
    pool_failure: Option<f64>,
}

/// The draws `sorted` (true values over every replicate, sorted) of one selector, and
/// each replicate's summary `sums` of them.
fn resampled(sorted: &[f64], sums: &[DrawSummary]) -> Resampled {
    let means: Vec<f64> = sums.iter().map(|x| x.mean).collect();
    let bests: Vec<f64> = sums.iter().map(|x| x.p_best).collect();
    let regrets: Vec<f64> = sums.iter().map(|x| x.regret).collect();
    let (mean, rep_se) = over(&means);
    let (p_best, p_best_se) = over(&bests);
    let (regret, regret_se) = over(&regrets);
    // One replicate: the Monte-Carlo error over draws; several: over replicates.
    let se = if sums.len() >= 2 { rep_se } else { sums[0].se };
    let failure: Option<Vec<f64>> = sums.iter().map(|x| x.split_failure).collect();
    let pool: Option<Vec<f64>> = sums.iter().map(|x| x.pool_failure).collect();
    Resampled {
        draws: sums[0].n,
        mean,
        se,
        p05: quantile(sorted, 0.05),
        p95: quantile(sorted, 0.95),
        p_best,
        p_best_se,
        regret,
        regret_se,
        split_failure: failure.map(|f| over(&f).0),
        pool_failure: pool.map(|f| over(&f).0),
    }
}

/// One row per selector, in pipeline order; the deployed pick is the first replicate's.
pub(super) fn methods_rows(
    p: &ReportParams,
    records: &Records,
    summaries: &Summaries,
) -> Vec<MethodRow> {
    let first = records.first(p);
    p.selectors
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let sums: Option<Vec<DrawSummary>> = summaries[i].iter().copied().collect();
            let x = sums.map(|sums| resampled(&records.sorted_draws(&s.to_string()), &sums));
            let deployed = first[i];
            MethodRow {
                selector: s.to_string(),
                splits: s.rrs_splits_used(),
                replicates: p.replicates as usize,
                draws: x.as_ref().map(|x| x.draws),
                resampled_mean: x.as_ref().map(|x| x.mean),
                resampled_se: x.as_ref().and_then(|x| x.se),
                resampled_p05: x.as_ref().map(|x| x.p05),
                resampled_p95: x.as_ref().map(|x| x.p95),
                p_best: x.as_ref().map(|x| x.p_best),
                p_best_se: x.as_ref().and_then(|x| x.p_best_se),
                regret_mean: x.as_ref().map(|x| x.regret),
                regret_se: x.as_ref().and_then(|x| x.regret_se),
                split_failure: x.as_ref().and_then(|x| x.split_failure),
                pool_failure: x.as_ref().and_then(|x| x.pool_failure),
                deployed_ah: deployed.map(|d| d.chosen.clone()),
                deployed_mean: deployed.and_then(|d| d.deployed_mean),
                deployed_sd: deployed.and_then(|d| d.deployed_sd),
            }
        })
        .collect()
}
