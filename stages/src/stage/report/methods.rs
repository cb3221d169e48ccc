//! `methods.csv`: each selector summarised over the figure procedure's draws and over
//! retrain seeds.

use flow_results::MethodRow;

use super::params::ReportParams;
use super::replicate::{Reps, Summaries};
use super::stats::{over, seeds_mean_sd};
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

/// Selector `i`'s draws over every replicate, from each replicate's summary `sums`.
fn resampled(reps: &Reps, i: usize, sums: &[DrawSummary]) -> Resampled {
    let mut sorted: Vec<f64> = reps
        .iter()
        .flat_map(|(_, r)| {
            r.methods[i]
                .iter()
                .flat_map(|m| m.draws.iter().map(|d| d.true_value))
        })
        .collect();
    sorted.sort_by(f64::total_cmp);
    let means: Vec<f64> = sums.iter().map(|x| x.mean).collect();
    let bests: Vec<f64> = sums.iter().map(|x| x.p_best).collect();
    let regrets: Vec<f64> = sums.iter().map(|x| x.regret).collect();
    let (mean, rep_se) = over(&means);
    let (p_best, p_best_se) = over(&bests);
    let (regret, regret_se) = over(&regrets);
    // One replicate: the Monte-Carlo error over draws; several: over replicates.
    let se = if reps.len() >= 2 { rep_se } else { sums[0].se };
    let failure: Option<Vec<f64>> = sums.iter().map(|x| x.split_failure).collect();
    let pool: Option<Vec<f64>> = sums.iter().map(|x| x.pool_failure).collect();
    Resampled {
        draws: sums[0].n,
        mean,
        se,
        p05: quantile(&sorted, 0.05),
        p95: quantile(&sorted, 0.95),
        p_best,
        p_best_se,
        regret,
        regret_se,
        split_failure: failure.map(|f| over(&f).0),
        pool_failure: pool.map(|f| over(&f).0),
    }
}

/// One row per selector, in pipeline order.
pub(super) fn methods_rows(p: &ReportParams, reps: &Reps, summaries: &Summaries) -> Vec<MethodRow> {
    p.selectors
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let sums: Option<Vec<DrawSummary>> = summaries[i].iter().copied().collect();
            let x = sums.map(|sums| resampled(reps, i, &sums));
            let deployed = reps[0].1.retrains.get(i);
            let (dm, dsd) = deployed.map(seeds_mean_sd).unwrap_or((None, None));
            MethodRow {
                selector: s.to_string(),
                splits: s.rrs_splits_used(),
                replicates: reps.len(),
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
                deployed_ah: deployed.map(|d| p.label(&d.ah.0)),
                deployed_mean: dm.or(deployed.and_then(|d| d.true_value)),
                deployed_sd: dsd,
            }
        })
        .collect()
}
