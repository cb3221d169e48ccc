//! The methods table (`methods.csv` as a person reads it). With replicates, the paired
//! differences of `paired.csv` are `paired.rs`'s figure and table.

use crate::input::Tables;
use crate::section::{Section, html_table};
use crate::stats::show;

fn pm(m: Option<f64>, s: Option<f64>) -> String {
    match (m, s) {
        (Some(m), Some(s)) => format!("{} ± {}", show(m, m), show(s, m)),
        (Some(m), None) => show(m, m),
        _ => "—".to_string(),
    }
}

/// The table.
pub(crate) fn section(t: &Tables) -> Section {
    let header: Vec<String> = [
        "selector",
        "splits",
        "draws",
        "resampled true value",
        "P(best)",
        "regret",
        "split failure",
        "deployed AH",
        "deployed true value (± sd)",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let rows: Vec<Vec<String>> = t
        .methods
        .iter()
        .map(|m| {
            vec![
                m.selector.clone(),
                m.splits.map(|x| x.to_string()).unwrap_or_default(),
                m.draws.map(|x| x.to_string()).unwrap_or_default(),
                pm(m.resampled_mean, m.resampled_se),
                pm(m.p_best, m.p_best_se),
                pm(m.regret_mean, m.regret_se),
                m.split_failure.map(|x| show(x, 1.0)).unwrap_or_default(),
                m.deployed_ah.clone().unwrap_or_default(),
                pm(m.deployed_mean, m.deployed_sd),
            ]
        })
        .collect();
    Section {
        title: "Methods".to_string(),
        caption: "Each selector over the figure procedure's draws: the mean true value of \
                  its choice ± se, how often it chooses the oracle's AH, its regret; and the \
                  AH it picks on its default splits with that pair's true value over retrain \
                  seeds (from <code>methods.csv</code> in the folder above)."
            .to_string(),
        image: None,
        table: Some(html_table(&header, &rows)),
        files: Vec::new(),
    }
}
