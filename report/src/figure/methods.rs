//! The methods table (`methods.csv` as a person reads it) and, with replicates, the paired
//! differences of `paired.csv`.

use crate::input::Tables;
use crate::section::{Section, csv_text, html_table};
use crate::stats::{cell, show};

fn pm(m: Option<f64>, s: Option<f64>) -> String {
    match (m, s) {
        (Some(m), Some(s)) => format!("{} ± {}", show(m, m), show(s, m)),
        (Some(m), None) => show(m, m),
        _ => "—".to_string(),
    }
}

/// Both tables; the paired one only when `paired.csv` has rows.
pub(crate) fn sections(t: &Tables) -> Vec<Section> {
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
    let mut out = vec![Section {
        title: "Methods".to_string(),
        caption: "Each selector over the figure procedure's draws: the mean true value of \
                  its choice ± se, how often it chooses the oracle's AH, its regret; and the \
                  AH it picks on its default splits with that pair's true value over retrain \
                  seeds (from <code>methods.csv</code> in the folder above)."
            .to_string(),
        image: None,
        table: Some(html_table(&header, &rows)),
        files: Vec::new(),
    }];
    if !t.paired.is_empty() {
        let header: Vec<String> = [
            "method",
            "baseline",
            "replicates",
            "mean difference",
            "95% CI",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        let rows: Vec<Vec<String>> = t
            .paired
            .iter()
            .map(|p| {
                let ci = match (p.ci_low, p.ci_high) {
                    (Some(a), Some(b)) => {
                        format!("[{}, {}]", show(a, p.mean_diff), show(b, p.mean_diff))
                    }
                    _ => String::new(),
                };
                vec![
                    p.method.clone(),
                    p.baseline.clone(),
                    p.n.to_string(),
                    pm(Some(p.mean_diff), p.se),
                    ci,
                ]
            })
            .collect();
        let csv: Vec<Vec<String>> = t
            .paired
            .iter()
            .map(|p| {
                vec![
                    p.method.clone(),
                    p.baseline.clone(),
                    p.n.to_string(),
                    cell(Some(p.mean_diff)),
                    cell(p.se),
                    cell(p.ci_low),
                    cell(p.ci_high),
                ]
            })
            .collect();
        out.push(Section {
            title: "Paired differences over replicates".to_string(),
            caption: "The mean difference in deployed true value between a method and a \
                      baseline over replicates, ± se, with its 95% confidence interval."
                .to_string(),
            image: None,
            table: Some(html_table(&header, &rows)),
            files: vec![(
                "paired.csv".to_string(),
                csv_text(
                    &[
                        "method",
                        "baseline",
                        "n",
                        "mean_diff",
                        "se",
                        "ci_low",
                        "ci_high",
                    ],
                    &csv,
                )
                .into_bytes(),
            )],
        });
    }
    out
}
