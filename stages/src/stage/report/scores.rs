//! `scores.csv`: every training's score, replicate by replicate.

use flow_results::ScoreRow;

use super::params::ReportParams;
use super::replicate::Reps;

/// One row per AH pair x subset of every replicate, in plan order.
pub(super) fn scores_rows(p: &ReportParams, reps: &Reps) -> Vec<ScoreRow> {
    reps.iter()
        .enumerate()
        .flat_map(|(r, (_, rep))| {
            rep.scores.rows.iter().map(move |row| ScoreRow {
                ah: p.label(&row.ah),
                algo: row.algo.clone(),
                train: row.train.clone(),
                eval: row.eval.clone(),
                estimate: row.estimate,
                bca_lower: row.bca,
                true_value: row.true_value,
                ess: row.ess,
                replicate: p.first_replicate as usize + r + 1,
            })
        })
        .collect()
}
