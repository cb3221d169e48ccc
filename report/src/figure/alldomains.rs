//! The paper's Table "alldomains": per pipeline, the true value of the policy each method
//! deploys, as Markdown, CSV and LaTeX.
//!
//! A cell is the mean true value of the method's choice over the figure procedure's draws
//! (and replicates) with its standard error (`methods.csv`'s `resampled_mean`,
//! `resampled_se`). A method without draws (the oracle) shows the true value of what it
//! deploys on its default splits (`deployed_mean`), marked `†`. A second table gives the
//! deployed values with their sd over retrain seeds.

use flow_results::TableColumn;

use crate::input::{MethodRow, Tables};
use crate::section::{Section, csv_text, esc, html_table};
use crate::stats::{cell, show};

/// The columns the selectors declare (the paper's, in its order: each selector declares
/// its own beside its definition), then one for any other selector a pipeline has, in
/// first-seen order.
fn columns(tables: &[&Tables]) -> Vec<TableColumn> {
    let mut cols: Vec<TableColumn> = Vec::new();
    for c in tables.iter().flat_map(|t| &t.columns) {
        if !cols.iter().any(|d| d.name == c.name) {
            cols.push(c.clone());
        }
    }
    for t in tables {
        for s in t.selectors() {
            if !cols.iter().any(|c| c.holds(s)) {
                cols.push(TableColumn::of_selector(s));
            }
        }
    }
    cols
}

fn latex_escape(s: &str) -> String {
    s.chars()
        .map(|c| match c {
            '_' | '&' | '%' | '$' | '#' | '{' | '}' => format!("\\{c}"),
            c => c.to_string(),
        })
        .collect()
}

/// What one cell of the main table shows.
struct Value {
    mean: f64,
    se: Option<f64>,
    /// `resampled` or `deployed`.
    source: &'static str,
}

fn value(m: &MethodRow) -> Option<Value> {
    // One draw is no resampling: the method's own fixed splits (cv-5, the oracle).
    let resampled = m.draws.is_none_or(|d| d > 1);
    if let Some(mean) = m.resampled_mean {
        Some(Value {
            mean,
            se: m.resampled_se,
            source: if resampled { "resampled" } else { "deployed" },
        })
    } else {
        m.deployed_mean.map(|mean| Value {
            mean,
            se: None,
            source: "deployed",
        })
    }
}

fn pm(mean: f64, spread: Option<f64>) -> String {
    match spread {
        Some(s) => format!("{} ± {}", show(mean, mean), show(s, mean)),
        None => show(mean, mean),
    }
}

/// The LaTeX table of the cells `tex_rows` (one row per pipeline) under columns `cols`.
fn latex_table(cols: &[TableColumn], tex_rows: &[Vec<String>]) -> String {
    let mut tex = String::from(
        "% flow report: true value of the deployed policy (mean ± standard error over the\n\
         % figure procedure's draws; \\dagger: no draws, the policy deployed on the default splits).\n",
    );
    tex += &format!(
        "\\begin{{tabular}}{{lr{}}}\n\\toprule\n",
        "c".repeat(cols.len())
    );
    let mut heads = vec!["Pipeline".to_string(), "$N$".to_string()];
    heads.extend(cols.iter().map(|c| c.latex.clone()));
    tex += &format!("{} \\\\\n\\midrule\n", heads.join(" & "));
    for r in tex_rows {
        tex += &format!("{} \\\\\n", r.join(" & "));
    }
    tex += "\\bottomrule\n\\end{tabular}\n";

    tex
}

/// The table over `tables` (one row each).
pub(crate) fn section(tables: &[&Tables]) -> Section {
    let cols = columns(tables);
    let pick = |t: &Tables, col: &TableColumn| -> Option<MethodRow> {
        t.methods.iter().find(|m| col.holds(&m.selector)).cloned()
    };

    let mut csv_rows = Vec::new();
    let mut md_main = Vec::new();
    let mut md_deployed = Vec::new();
    let mut tex_rows = Vec::new();
    for t in tables {
        let n = t.trajectories.map(|n| n.to_string()).unwrap_or_default();
        let cells: Vec<Option<MethodRow>> = cols.iter().map(|c| pick(t, c)).collect();
        let values: Vec<Option<Value>> = cells.iter().map(|m| m.as_ref().and_then(value)).collect();
        // The best method other than the oracle is set in bold.
        let best = cols
            .iter()
            .zip(&values)
            .filter(|(c, _)| c.contends)
            .filter_map(|(_, v)| v.as_ref().map(|v| v.mean))
            .fold(f64::NEG_INFINITY, f64::max);
        let mut md = vec![t.name.clone(), n.clone()];
        let mut dep = vec![t.name.clone(), n.clone()];
        let mut tex = vec![latex_escape(&t.name), n.clone()];
        for ((col, m), v) in cols.iter().zip(&cells).zip(&values) {
            let (Some(m), Some(v)) = (m, v) else {
                md.push("—".to_string());
                dep.push("—".to_string());
                tex.push("---".to_string());
                continue;
            };
            csv_rows.push(vec![
                t.name.clone(),
                t.domain.clone(),
                n.clone(),
                col.name.clone(),
                m.selector.clone(),
                cell(Some(v.mean)),
                cell(v.se),
                v.source.to_string(),
                m.deployed_ah.clone().unwrap_or_default(),
                cell(m.deployed_mean),
                cell(m.deployed_sd),
                m.splits.map(|x| x.to_string()).unwrap_or_default(),
                m.replicates.to_string(),
                m.draws.map(|x| x.to_string()).unwrap_or_default(),
            ]);
            let bold = col.contends && v.mean == best;
            let mark = if v.source == "deployed" { "†" } else { "" };
            let text = format!("{}{mark}", pm(v.mean, v.se));
            md.push(if bold { format!("**{text}**") } else { text });
            dep.push(
                m.deployed_mean
                    .map(|d| pm(d, m.deployed_sd))
                    .unwrap_or_else(|| "—".to_string()),
            );
            let body = match v.se {
                Some(s) => format!("{} \\pm {}", show(v.mean, v.mean), show(s, v.mean)),
                None => show(v.mean, v.mean),
            };
            let body = if bold {
                format!("\\mathbf{{{body}}}")
            } else {
                body
            };
            let dagger = if mark.is_empty() { "" } else { "^\\dagger" };
            tex.push(format!("${body}{dagger}$"));
        }
        md_main.push(md);
        md_deployed.push(dep);
        tex_rows.push(tex);
    }

    let mut header = vec!["pipeline".to_string(), "N".to_string()];
    header.extend(cols.iter().map(|c| c.name.clone()));
    let md_table = |rows: &[Vec<String>]| -> String {
        let mut s = format!("| {} |\n", header.join(" | "));
        s += &format!("|{}\n", "---|".repeat(header.len()));
        for r in rows {
            s += &format!("| {} |\n", r.join(" | "));
        }
        s
    };
    let md = format!(
        "# True value of the deployed policy\n\n\
         Mean true value of each method's choice over the figure procedure's draws (and \
         replicates) ± its standard error; the best method other than the oracle in bold. \
         † not resampled (the method's splits are fixed, as cv-5's folds and the oracle's \
         all data): the true value of the policy it deploys on its default splits. The \
         oracle is cross-fitted: it picks on the first half of the retrain seeds and reports \
         the mean over the other half (with one retrain seed it cannot be, and is the \
         maximum of noisy values).\n\n{}\n## Deployed on the default splits\n\nMean ± sd over retrain seeds of \
         the true value of the AH each method picks on its default splits, retrained on all \
         data.\n\n{}",
        md_table(&md_main),
        md_table(&md_deployed)
    );

    let tex = latex_table(&cols, &tex_rows);

    let csv = csv_text(
        &[
            "pipeline",
            "domain",
            "trajectories",
            "column",
            "selector",
            "value",
            "se",
            "source",
            "deployed_ah",
            "deployed_mean",
            "deployed_sd",
            "splits",
            "replicates",
            "draws",
        ],
        &csv_rows,
    );
    let strip = |rows: &[Vec<String>]| -> Vec<Vec<String>> {
        rows.iter()
            .map(|r| r.iter().map(|c| c.replace("**", "")).collect())
            .collect()
    };
    let table = format!(
        "{}\n<p class=\"note\">Deployed on the default splits (mean ± sd over retrain seeds):</p>\n{}",
        html_table(&header, &strip(&md_main)),
        html_table(&header, &md_deployed)
    );
    Section {
        title: "Table: true value of the deployed policy".to_string(),
        caption: format!(
            "The paper's Table <em>alldomains</em>. Each cell: the mean true value of the \
             policy a method deploys over the figure procedure's draws {}, ± its standard \
             error; † not resampled (fixed splits, as cv-5 and the oracle): the policy it deploys on its default splits. \
             The oracle is cross-fitted: picked on the first half of the retrain seeds, \
             reported on the other half. \
             The second table: the AH each method picks on its default splits, mean ± sd \
             over retrain seeds.",
            esc("(and replicates)")
        ),
        image: None,
        table: Some(table),
        files: vec![
            ("alldomains.md".to_string(), md.into_bytes()),
            ("alldomains.csv".to_string(), csv.into_bytes()),
            ("alldomains.tex".to_string(), tex.into_bytes()),
        ],
    }
}
