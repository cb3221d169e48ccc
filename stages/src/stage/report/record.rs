//! `replicates.csv`, each replicate's record per selector, and those records read back as
//! the files hold them, with `draws.csv`: what the files spanning replicates are computed
//! from (`spanning.rs`).

use std::collections::BTreeMap;

use flow_results::{DrawRow, ReplicateRow, ResultFile, from_csv};

use super::params::ReportParams;
use super::replicate::Reps;
use super::stats::seeds_mean_sd;
use crate::select::{DrawSummary, kendall_tau_b, spearman_rho};

/// One row per replicate and selector (pipeline order); `scores` holds each replicate's
/// score-table key.
pub(super) fn replicate_rows(
    p: &ReportParams,
    reps: &Reps,
    scores: &[String],
) -> Vec<ReplicateRow> {
    let mut rows = Vec::new();
    for (r, (_, rep)) in reps.iter().enumerate() {
        let table = &rep.scores.table;
        let truths: Vec<f64> = table
            .rows
            .iter()
            .map(|r| r.true_value.unwrap_or(f64::NAN))
            .collect();
        let table_seeds = table
            .rows
            .iter()
            .map(|r| r.true_values.len())
            .min()
            .unwrap_or(0);
        for (i, &s) in p.selectors.iter().enumerate() {
            let Some(x) = rep.retrains.get(i) else {
                continue;
            };
            let (m, sd) = seeds_mean_sd(x);
            let (kendall, spearman) = if rep.oracle.is_some() && !s.needs_truth() {
                let sc = s.scores(table);
                (
                    Some(kendall_tau_b(&sc, &truths)),
                    Some(spearman_rho(&sc, &truths)),
                )
            } else {
                (None, None)
            };
            let d = rep.methods[i]
                .as_ref()
                .zip(rep.oracle)
                .map(|(m, best)| m.summary(best));
            rows.push(ReplicateRow {
                replicate: p.first_replicate as usize + r + 1,
                scores: scores[r].clone(),
                selector: s.to_string(),
                chosen: p.label(&x.ah.0),
                tied: x.tied,
                score: Some(x.score),
                seeds: x.true_values.len(),
                table_seeds,
                deployed_mean: m.or(x.true_value),
                deployed_sd: sd,
                oracle: rep.oracle,
                kendall,
                spearman,
                draws: d.map(|d| d.n),
                mean: d.map(|d| d.mean),
                se: d.and_then(|d| d.se),
                p05: d.map(|d| d.p05),
                p95: d.map(|d| d.p95),
                p_best: d.map(|d| d.p_best),
                regret: d.map(|d| d.regret),
                split_failure: d.and_then(|d| d.split_failure),
                pool_failure: d.and_then(|d| d.pool_failure),
            });
        }
    }
    rows
}

/// What every file spanning replicates is computed from, as `replicates.csv` and
/// `draws.csv` hold it.
pub(super) struct Records {
    /// Every replicate's rows, in replicate order.
    pub rows: Vec<ReplicateRow>,
    /// Every draw, in replicate order.
    pub draws: Vec<DrawRow>,
}

impl Records {
    /// The records of the files `replicates.csv` and `draws.csv` in `files`.
    pub fn read(files: &BTreeMap<String, String>) -> Result<Records, String> {
        Ok(Records {
            rows: read_file(files)?,
            draws: read_file(files)?,
        })
    }

    /// The first replicate's row of each selector, in pipeline order.
    pub fn first(&self, p: &ReportParams) -> Vec<Option<&ReplicateRow>> {
        let first = p.first_replicate as usize + 1;
        p.selectors
            .iter()
            .map(|s| {
                let name = s.to_string();
                self.rows
                    .iter()
                    .find(|r| r.replicate == first && r.selector == name)
            })
            .collect()
    }

    /// Per selector (pipeline order): each replicate's summary of its draws (`None`
    /// without true values, or when the selector drew nothing).
    pub fn summaries(&self, p: &ReportParams) -> Vec<Vec<Option<DrawSummary>>> {
        let first = p.first_replicate as usize + 1;
        let n = p.replicates as usize;
        let mut out = vec![vec![None; n]; p.selectors.len()];
        let index: BTreeMap<String, usize> = p
            .selectors
            .iter()
            .enumerate()
            .map(|(i, s)| (s.to_string(), i))
            .collect();
        for r in &self.rows {
            let (Some(&i), Some(j)) = (index.get(&r.selector), r.replicate.checked_sub(first))
            else {
                continue;
            };
            if j < n {
                out[i][j] = summary(r);
            }
        }
        out
    }

    /// Selector `name`'s draws' true values over every replicate, sorted.
    pub fn sorted_draws(&self, name: &str) -> Vec<f64> {
        let mut v: Vec<f64> = self
            .draws
            .iter()
            .filter(|d| d.selector == name)
            .map(|d| d.true_value)
            .collect();
        v.sort_by(f64::total_cmp);
        v
    }
}

/// The draws' summary a row holds (an empty cell read back as `NaN`, which is how the
/// tables show it).
fn summary(r: &ReplicateRow) -> Option<DrawSummary> {
    let nan = |x: Option<f64>| x.unwrap_or(f64::NAN);
    Some(DrawSummary {
        n: r.draws?,
        mean: nan(r.mean),
        se: r.se,
        p05: nan(r.p05),
        p95: nan(r.p95),
        p_best: nan(r.p_best),
        regret: nan(r.regret),
        split_failure: r.split_failure,
        pool_failure: r.pool_failure,
    })
}

fn read_file<T: ResultFile>(files: &BTreeMap<String, String>) -> Result<Vec<T>, String> {
    let text = files
        .get(T::FILE)
        .ok_or_else(|| format!("{} is missing", T::FILE))?;
    from_csv(text).map_err(|e| format!("{}: {e}", T::FILE))
}
