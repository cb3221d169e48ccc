//! The retrained choices: `selection.json` (replicate 1) and `deployed.csv` (every
//! replicate).

use flow_results::{Chosen, DeployedRow, NumList, Selection};

use super::params::ReportParams;
use super::replicate::{Replicate, Reps};
use super::stats::seeds_mean_sd;

/// Each selector's choice in `rep`, by selector name.
pub(super) fn selection(p: &ReportParams, rep: &Replicate) -> Selection {
    rep.retrains
        .iter()
        .map(|r| {
            (
                r.selector.to_string(),
                Chosen {
                    ah: p.label(&r.ah.0),
                    algo: r.algo.name().to_string(),
                    params: r.algo.canonical_params(),
                    score: r.score,
                    true_value: r.true_value,
                    true_values: r.true_values.clone(),
                },
            )
        })
        .collect()
}

/// One row per replicate x selector.
pub(super) fn deployed_rows(p: &ReportParams, reps: &Reps) -> Vec<DeployedRow> {
    let mut rows = Vec::new();
    for (r, (_, rep)) in reps.iter().enumerate() {
        for x in &rep.retrains {
            let (m, sd) = seeds_mean_sd(x);
            rows.push(DeployedRow {
                replicate: p.first_replicate as usize + r + 1,
                selector: x.selector.to_string(),
                ah: p.label(&x.ah.0),
                score: x.score,
                true_value_mean: m,
                true_value_sd: sd,
                true_values: NumList(x.true_values.clone()),
            });
        }
    }
    rows
}
