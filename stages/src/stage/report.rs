use std::collections::BTreeMap;
use std::fmt::Write as _;

use flow_engine::{StageError, TaskContext, TaskKind};
use serde::{Deserialize, Serialize};
use serde_json::json;

use super::artifact::{ReportFiles, RetrainResult, ScoresArtifact};
use crate::ope::Estimator;
use crate::select::{
    Selector, SplitPool, kendall_tau_b, resampled_true_value, spearman_rho, top_k_regret,
};
use crate::sim::Truth;

/// The files of `results/<name>/`: `scores.csv`, `selection.json`, `ah.csv`, `summary.md`.
/// Built from artifacts only, so they are byte-identical for any `--jobs` or machine.
pub(crate) struct ReportStage;

/// What the summary covers. Inputs: the score table, then one retrain per selector.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct ReportParams {
    /// Selectors, in file order.
    pub selectors: Vec<Selector>,
    /// How true values were computed.
    pub truth: Truth,
    /// The estimator of every score.
    pub estimator: Estimator,
}

fn num(x: Option<f64>) -> String {
    match x {
        Some(v) if v.is_finite() => format!("{v}"),
        _ => String::new(),
    }
}

fn csv_bytes(header: &[&str], rows: &[Vec<String>]) -> Result<String, StageError> {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(header)
        .map_err(|e| StageError::wrap("writing csv", e))?;
    for r in rows {
        w.write_record(r)
            .map_err(|e| StageError::wrap("writing csv", e))?;
    }
    let bytes = w
        .into_inner()
        .map_err(|e| StageError::msg(format!("writing csv: {e}")))?;
    String::from_utf8(bytes).map_err(|e| StageError::wrap("writing csv", e))
}

fn mean_sd(xs: &[f64]) -> (Option<f64>, Option<f64>) {
    let v: Vec<f64> = xs.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return (None, None);
    }
    let m = v.iter().sum::<f64>() / v.len() as f64;
    let sd = if v.len() > 1 {
        Some((v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt())
    } else {
        None
    };
    (Some(m), sd)
}

impl TaskKind for ReportStage {
    const NAME: &'static str = "report";
    const VERSION: &'static str = "2";
    type Params = ReportParams;

    fn run(&self, p: ReportParams, ctx: &TaskContext<'_>) -> Result<Vec<u8>, StageError> {
        let scores: ScoresArtifact = ctx.input_json(0)?;
        let retrains: Vec<RetrainResult> = (1..ctx.n_inputs())
            .map(|i| ctx.input_json::<RetrainResult>(i))
            .collect::<Result<_, _>>()?;
        let mut files = BTreeMap::new();

        // scores.csv
        let rows: Vec<Vec<String>> = scores
            .rows
            .iter()
            .map(|r| {
                vec![
                    r.ah.clone(),
                    r.algo.clone(),
                    r.train.clone(),
                    r.eval.clone().unwrap_or_default(),
                    num(r.estimate),
                    num(r.bca),
                    num(r.true_value),
                ]
            })
            .collect();
        files.insert(
            "scores.csv".to_string(),
            csv_bytes(
                &[
                    "ah",
                    "algo",
                    "train",
                    "eval",
                    "estimate",
                    "bca_lower",
                    "true_value",
                ],
                &rows,
            )?,
        );

        // selection.json
        let selection: serde_json::Map<String, serde_json::Value> = retrains
            .iter()
            .map(|r| {
                (
                    r.selector.clone(),
                    json!({"ah": r.ah, "algo": r.algo, "params": r.params, "score": r.score, "true_value": r.true_value}),
                )
            })
            .collect();
        let mut sel_text = serde_json::to_string_pretty(&selection)
            .map_err(|e| StageError::wrap("selection.json", e))?;
        sel_text.push('\n');
        files.insert("selection.json".to_string(), sel_text);

        // ah.csv: per AH, mean/sd of each method's scores, and the true value on all data.
        let retrained: BTreeMap<&str, Option<f64>> = retrains
            .iter()
            .map(|r| (r.ah.as_str(), r.true_value))
            .collect();
        let ah_rows: Vec<Vec<String>> = scores
            .table
            .rows
            .iter()
            .map(|row| {
                let algo = scores
                    .configs
                    .get(&row.id.0)
                    .and_then(|c| c["algo"].as_str())
                    .unwrap_or_default();
                let (rm, rsd) = mean_sd(&row.splits);
                let pairs: Vec<f64> = row
                    .splits
                    .iter()
                    .zip(&row.swaps)
                    .map(|(a, b)| (a + b) / 2.0)
                    .collect();
                let (nm, nsd) = mean_sd(&pairs);
                let cv: Vec<String> = row
                    .folds
                    .iter()
                    .map(|(m, f)| format!("{m}:{}", num(mean_sd(f).0)))
                    .collect();
                let truth = row
                    .true_value
                    .or_else(|| retrained.get(row.id.0.as_str()).copied().flatten());
                vec![
                    row.id.0.clone(),
                    algo.to_string(),
                    num(rm),
                    num(rsd),
                    num(nm),
                    num(nsd),
                    cv.join(" "),
                    num(row.bca),
                    num(truth),
                ]
            })
            .collect();
        files.insert(
            "ah.csv".to_string(),
            csv_bytes(
                &[
                    "ah",
                    "algo",
                    "rrs_mean",
                    "rrs_sd",
                    "nested_cv_mean",
                    "nested_cv_sd",
                    "cv_means",
                    "bca_lower",
                    "true_value_all",
                ],
                &ah_rows,
            )?,
        );

        // summary.md
        let oracle = scores.table.oracle_value();
        let truths: Vec<f64> = scores
            .table
            .rows
            .iter()
            .map(|r| r.true_value.unwrap_or(f64::NAN))
            .collect();
        let mut md = String::new();
        let _ = writeln!(
            md,
            "| selector | chosen AH | score ({}) | true value | regret | top-3 regret | resampled true value | kendall | spearman |",
            p.estimator
        );
        let _ = writeln!(md, "|---|---|---|---|---|---|---|---|---|");
        // The paper's figure procedure: redraw which splits a method sees, 500 times.
        let pool = if scores.table.n_swapped_splits() == scores.table.n_splits()
            && scores.table.n_splits() > 0
        {
            SplitPool::Halves
        } else {
            SplitPool::Splits
        };
        // One stream per selector, seeded by the score table and the selector's name, so a
        // selector's figure does not move when other selectors are added or reordered.
        let scores_key = ctx.input_key(0).map(|k| k.0).unwrap_or_default();
        let stream = |name: &str| {
            let mut h = blake3::Hasher::new();
            h.update(&scores_key);
            h.update(name.as_bytes());
            <rand_chacha::ChaCha20Rng as rand::SeedableRng>::from_seed(*h.finalize().as_bytes())
        };
        for &s in &p.selectors {
            let name = s.to_string();
            let Some(r) = retrains.iter().find(|r| r.selector == name) else {
                continue;
            };
            let regret = match (oracle, r.true_value) {
                (Some(o), Some(v)) => format!("{:.4}", o - v),
                _ => "-".into(),
            };
            let dash = || "-".to_string();
            let (kt, sr, top3, resampled) = match oracle {
                Some(_) if s != Selector::Oracle => {
                    let sc = s.scores(&scores.table);
                    (
                        fmt_opt(kendall_tau_b(&sc, &truths)),
                        fmt_opt(spearman_rho(&sc, &truths)),
                        top_k_regret(&scores.table, s, 3)
                            .map(|x| format!("{x:.4}"))
                            .unwrap_or_else(|_| dash()),
                        resampled_true_value(&scores.table, s, pool, 500, &mut stream(&name))
                            .map(|x| format!("{x:.4}"))
                            .unwrap_or_else(|_| dash()),
                    )
                }
                _ => (dash(), dash(), dash(), dash()),
            };
            let tv = r.true_value.map(|v| format!("{v:.4}")).unwrap_or_else(dash);
            let _ = writeln!(
                md,
                "| {name} | `{}` | {:.4} | {tv} | {regret} | {top3} | {resampled} | {kt} | {sr} |",
                r.ah, r.score
            );
        }
        let _ = writeln!(
            md,
            "\nTrue value: the chosen AH retrained on all data. Resampled: mean true value of the choice over 500 random draws of the splits the method sees (the paper's figure procedure; the AH is retrained on all data)."
        );
        if p.truth == Truth::None {
            let _ = writeln!(
                md,
                "\nNo true values: the data are logged, not simulated (`truth: none`)."
            );
        }
        files.insert("summary.md".to_string(), md);
        super::to_json(&ReportFiles { files })
    }
}

fn fmt_opt(x: f64) -> String {
    if x.is_finite() {
        format!("{x:.3}")
    } else {
        "-".into()
    }
}
