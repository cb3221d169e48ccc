//! `draws.csv`: every draw of the figure procedure.

use flow_results::DrawRow;

use super::params::ReportParams;
use super::replicate::Reps;

/// One row per replicate x selector x draw (none for a selector without draws).
pub(super) fn draws_rows(p: &ReportParams, reps: &Reps) -> Vec<DrawRow> {
    let mut rows = Vec::new();
    for (r, (_, rep)) in reps.iter().enumerate() {
        for (i, s) in p.selectors.iter().enumerate() {
            let Some(m) = &rep.methods[i] else { continue };
            for (j, d) in m.draws.iter().enumerate() {
                rows.push(DrawRow {
                    replicate: p.first_replicate as usize + r + 1,
                    selector: s.to_string(),
                    draw: j + 1,
                    ah: p.label(&d.ah.0),
                    true_value: d.true_value,
                    best: u8::from(d.best),
                });
            }
        }
    }
    rows
}
