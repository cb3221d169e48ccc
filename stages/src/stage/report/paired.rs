//! The paired differences over replicates and `paired.csv`.

use flow_results::PairedRow;

use super::params::ReportParams;
use super::replicate::Summaries;
use super::stats::t975;
use crate::select::{Selector, mean_sd};

/// One paired comparison over replicates: `method - baseline` of the figure-procedure
/// mean, per replicate.
pub(super) struct Paired {
    pub method: Selector,
    pub baseline: Selector,
    pub n: usize,
    pub mean: f64,
    pub se: f64,
    pub lo: f64,
    pub hi: f64,
}

/// Each listed `rrs-K` against every other method but the oracle, paired by replicate,
/// with a Student-t 95% interval. Empty below 2 replicates.
pub(super) fn paired(p: &ReportParams, summaries: &Summaries) -> Vec<Paired> {
    let mut out = Vec::new();
    if p.replicates < 2 {
        return out;
    }
    for (i, &m) in p.selectors.iter().enumerate() {
        if !m.is_ssr() {
            continue;
        }
        for (j, &b) in p.selectors.iter().enumerate() {
            if i == j || b.needs_truth() {
                continue;
            }
            let d: Option<Vec<f64>> = summaries[i]
                .iter()
                .zip(&summaries[j])
                .map(|(x, y)| Some(x.as_ref()?.mean - y.as_ref()?.mean))
                .collect();
            let Some(d) = d else { continue };
            let (mean, sd) = mean_sd(&d);
            let se = sd.unwrap_or(f64::NAN) / (d.len() as f64).sqrt();
            let t = t975(d.len() - 1);
            out.push(Paired {
                method: m,
                baseline: b,
                n: d.len(),
                mean,
                se,
                lo: mean - t * se,
                hi: mean + t * se,
            });
        }
    }
    out
}

/// One row per comparison.
pub(super) fn paired_rows(paired: &[Paired]) -> Vec<PairedRow> {
    paired
        .iter()
        .map(|x| PairedRow {
            method: x.method.to_string(),
            baseline: x.baseline.to_string(),
            n: x.n,
            mean_diff: x.mean,
            se: Some(x.se),
            ci_low: Some(x.lo),
            ci_high: Some(x.hi),
        })
        .collect()
}
