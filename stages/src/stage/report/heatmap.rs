//! `heatmap.csv`: how often RRS with K splits picks each pair (Figure 3 (a)).
//!
//! The draws of RRS-K in a replicate come from the stream `heatmap rrs-K` of its pool seed.

use std::collections::BTreeMap;

use flow_results::HeatRow;

use super::params::ReportParams;
use super::replicate::{Reps, stream};
use crate::select::{ScoreTable, Selector, SplitPool, draws};

/// The K of the heat map, those the pool allows.
const HEATMAP_K: [usize; 4] = [1, 2, 5, 10];

/// How many items the pool offers `rrs-K`.
fn pool_size(table: &ScoreTable, pool: SplitPool) -> usize {
    match pool {
        SplitPool::Splits => table.n_splits(),
        SplitPool::Halves if table.n_swapped_splits() == table.n_splits() => 2 * table.n_splits(),
        SplitPool::Halves => 0,
    }
}

/// One row per replicate with true values x K x AH pair, in table order.
pub(super) fn heatmap_rows(p: &ReportParams, reps: &Reps) -> Vec<HeatRow> {
    let mut rows = Vec::new();
    for (r, (key, rep)) in reps.iter().enumerate() {
        let table = &rep.scores.table;
        if rep.oracle.is_none() {
            continue;
        }
        let size = pool_size(table, p.pool);
        for k in HEATMAP_K.into_iter().filter(|&k| k <= size) {
            let name = format!("heatmap rrs-{k}");
            let Ok(m) = draws(
                table,
                Selector::ssr(k),
                p.pool,
                None,
                p.draws,
                &mut stream(key, &name),
            ) else {
                continue;
            };
            let mut counts: BTreeMap<&str, usize> = BTreeMap::new();
            for d in &m.draws {
                *counts.entry(d.ah.0.as_str()).or_default() += 1;
            }
            for row in &table.rows {
                rows.push(HeatRow {
                    replicate: p.first_replicate as usize + r + 1,
                    k,
                    ah: p.label(&row.id.0),
                    // A missing true value is an empty cell, as every number's.
                    true_value: row.true_value.unwrap_or(f64::NAN),
                    count: counts.get(row.id.0.as_str()).copied().unwrap_or(0),
                    draws: m.draws.len(),
                });
            }
        }
    }
    rows
}
