use std::collections::BTreeMap;
use std::fmt::Write as _;

use flow_engine::{Dep, Inputs, KeyReader, StageError, TaskContext, TaskKey, TaskKind};
use serde::{Deserialize, Serialize};
use serde_json::json;

use super::artifact::{ReportFiles, RetrainResult, ScoresArtifact};
use crate::ope::Estimator;
use crate::select::{
    DrawSummary, MethodDraws, ScoreTable, Selector, SplitPool, draws, kendall_tau_b, mean_sd,
    quantile, spearman_rho,
};
use crate::sim::Truth;

/// The files of `results/<name>/`: `scores.csv`, `selection.json`, `deployed.csv`,
/// `ah.csv`, `methods.csv`, `draws.csv`, `heatmap.csv`, `paired.csv` (with replicates) and
/// `summary.md`. Built from artifacts only, so they are byte-identical for any `--jobs` or
/// machine. Every figure of `flow report` reads these files; none recomputes a selection.
///
/// Random streams: the draws of method `s` in replicate `r` come from ChaCha20 seeded by
/// `blake3(pool seed of r's score table, name of s)`, the heat map's RRS-K draws by
/// `blake3(pool seed, "heatmap rrs-K")`. The pool seed hashes the RRS splits' keys (the
/// score table's key when there is no RRS), so a method's figures do not move when other
/// selectors, and the evaluations they need, are added or reordered.
pub(crate) struct ReportStage;

/// What the summary covers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct ReportParams {
    /// Selectors, in file order.
    pub selectors: Vec<Selector>,
    /// How true values were computed.
    pub truth: Truth,
    /// The estimator of every score.
    pub estimator: Estimator,
    /// Number of replicates.
    pub replicates: u32,
    /// What the figure procedure draws from.
    pub pool: SplitPool,
    /// Draws per method and replicate.
    pub draws: usize,
}

/// The K of the heat map (Figure 3 (a)), those the pool allows.
const HEATMAP_K: [usize; 4] = [1, 2, 5, 10];

fn num(x: Option<f64>) -> String {
    match x {
        Some(v) if v.is_finite() => format!("{v}"),
        _ => String::new(),
    }
}

fn f4(x: Option<f64>) -> String {
    match x {
        Some(v) if v.is_finite() => format!("{v:.4}"),
        _ => "-".into(),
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

fn finite_mean_sd(xs: &[f64]) -> (Option<f64>, Option<f64>) {
    let v: Vec<f64> = xs.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return (None, None);
    }
    let (m, sd) = mean_sd(&v);
    (Some(m), sd)
}

fn stream(key: &[u8; 32], name: &str) -> rand_chacha::ChaCha20Rng {
    let mut h = blake3::Hasher::new();
    h.update(key);
    h.update(name.as_bytes());
    <rand_chacha::ChaCha20Rng as rand::SeedableRng>::from_seed(*h.finalize().as_bytes())
}

/// One replicate's inputs and the figure procedure's draws on it.
struct Replicate {
    scores: ScoresArtifact,
    retrains: Vec<RetrainResult>,
    /// Per selector (pipeline order), when the table has true values.
    methods: Vec<Option<MethodDraws>>,
    oracle: Option<f64>,
}

/// Mean and standard error over replicates (`se` needs 2).
fn over(xs: &[f64]) -> (f64, Option<f64>) {
    let (m, sd) = mean_sd(xs);
    (m, sd.map(|s| s / (xs.len() as f64).sqrt()))
}

/// Student's t quantile for a 95% two-sided interval.
fn t975(df: usize) -> f64 {
    use statrs::distribution::{ContinuousCDF, StudentsT};
    StudentsT::new(0.0, 1.0, df as f64)
        .map(|t| t.inverse_cdf(0.975))
        .unwrap_or(f64::NAN)
}

impl TaskKind for ReportStage {
    const NAME: &'static str = "report";
    const VERSION: &'static str = "3";
    type Params = ReportParams;
    type Inputs = ReportInputs;
    type Output = ReportFiles;

    fn run(
        &self,
        p: ReportParams,
        inputs: ReportInputs,
        ctx: &TaskContext<'_>,
    ) -> Result<ReportFiles, StageError> {
        let mut reps = Vec::new();
        for r in &inputs.replicates {
            let scores = ctx.get(&r.scores)?;
            let retrains: Vec<RetrainResult> = r
                .retrains
                .iter()
                .map(|d| ctx.get(d))
                .collect::<Result<_, _>>()?;
            // Without RRS there is no pool: the table's own key seeds the draws.
            let seed = scores.pool_seed.unwrap_or(r.scores.key().0);
            let oracle = scores.table.oracle_value();
            let coverage = (!scores.coverage.is_empty()).then_some(scores.coverage.as_slice());
            let methods = p
                .selectors
                .iter()
                .map(|&s| {
                    oracle.and_then(|_| {
                        draws(
                            &scores.table,
                            s,
                            p.pool,
                            coverage,
                            p.draws,
                            &mut stream(&seed, &s.to_string()),
                        )
                        .ok()
                    })
                })
                .collect();
            reps.push((
                seed,
                Replicate {
                    scores,
                    retrains,
                    methods,
                    oracle,
                },
            ));
        }
        let mut files = BTreeMap::new();
        files.insert("scores.csv".into(), scores_csv(&reps)?);
        files.insert("selection.json".into(), selection_json(&reps[0].1)?);
        files.insert("deployed.csv".into(), deployed_csv(&reps)?);
        files.insert("ah.csv".into(), ah_csv(&reps[0].1)?);
        let summaries = summaries(&p, &reps);
        files.insert("methods.csv".into(), methods_csv(&p, &reps, &summaries)?);
        files.insert("draws.csv".into(), draws_csv(&p, &reps)?);
        files.insert("heatmap.csv".into(), heatmap_csv(&p, &reps)?);
        let paired = paired(&p, &summaries);
        if p.replicates >= 2 {
            files.insert("paired.csv".into(), paired_csv(&paired)?);
        }
        files.insert(
            "summary.md".into(),
            summary_md(&p, &reps[0].1, &summaries, &paired),
        );
        Ok(ReportFiles { files })
    }
}

/// One replicate's part of the report: its score table and each selector's retrained
/// choice, in the pipeline's selector order.
#[derive(Debug, Clone)]
pub(crate) struct ReplicateInputs {
    /// The score table.
    pub scores: Dep<ScoresArtifact>,
    /// One per selector.
    pub retrains: Vec<Dep<RetrainResult>>,
}

/// What the report reads: every replicate's part, in order.
#[derive(Debug, Clone, Default)]
pub(crate) struct ReportInputs {
    /// One per replicate.
    pub replicates: Vec<ReplicateInputs>,
}

impl Inputs<ReportParams> for ReportInputs {
    fn keys(&self, out: &mut Vec<TaskKey>) {
        for r in &self.replicates {
            out.push(r.scores.key());
            out.extend(r.retrains.iter().map(|d| d.key()));
        }
    }
    fn read(p: &ReportParams, r: &mut KeyReader<'_>) -> Result<Self, String> {
        let replicates = (0..p.replicates)
            .map(|_| {
                Ok(ReplicateInputs {
                    scores: r.dep()?,
                    retrains: r.deps(p.selectors.len())?,
                })
            })
            .collect::<Result<_, String>>()?;
        Ok(ReportInputs { replicates })
    }
}

type Reps = [([u8; 32], Replicate)];

fn scores_csv(reps: &Reps) -> Result<String, StageError> {
    let rows: Vec<Vec<String>> = reps
        .iter()
        .enumerate()
        .flat_map(|(r, (_, rep))| {
            rep.scores.rows.iter().map(move |row| {
                vec![
                    row.ah.clone(),
                    row.algo.clone(),
                    row.train.clone(),
                    row.eval.clone().unwrap_or_default(),
                    num(row.estimate),
                    num(row.bca),
                    num(row.true_value),
                    num(row.ess),
                    (r + 1).to_string(),
                ]
            })
        })
        .collect();
    csv_bytes(
        &[
            "ah",
            "algo",
            "train",
            "eval",
            "estimate",
            "bca_lower",
            "true_value",
            "ess",
            "replicate",
        ],
        &rows,
    )
}

fn selection_json(rep: &Replicate) -> Result<String, StageError> {
    let selection: serde_json::Map<String, serde_json::Value> = rep
        .retrains
        .iter()
        .map(|r| {
            (
                r.selector.to_string(),
                json!({"ah": r.ah, "algo": r.algo.name(), "params": r.algo.canonical_params(), "score": r.score,
                       "true_value": r.true_value, "true_values": r.true_values}),
            )
        })
        .collect();
    let mut text = serde_json::to_string_pretty(&selection)
        .map_err(|e| StageError::wrap("selection.json", e))?;
    text.push('\n');
    Ok(text)
}

fn seeds_mean_sd(r: &RetrainResult) -> (Option<f64>, Option<f64>) {
    let v: Vec<f64> = r
        .true_values
        .iter()
        .map(|x| x.unwrap_or(f64::NAN))
        .collect();
    if v.iter().any(|x| !x.is_finite()) || v.is_empty() {
        return (None, None);
    }
    let (m, sd) = mean_sd(&v);
    (Some(m), sd)
}

fn deployed_csv(reps: &Reps) -> Result<String, StageError> {
    let mut rows = Vec::new();
    for (r, (_, rep)) in reps.iter().enumerate() {
        for x in &rep.retrains {
            let (m, sd) = seeds_mean_sd(x);
            let values: Vec<String> = x.true_values.iter().map(|v| num(*v)).collect();
            rows.push(vec![
                (r + 1).to_string(),
                x.selector.to_string(),
                x.ah.0.clone(),
                num(Some(x.score)),
                num(m),
                num(sd),
                values.join(" "),
            ]);
        }
    }
    csv_bytes(
        &[
            "replicate",
            "selector",
            "ah",
            "score",
            "true_value_mean",
            "true_value_sd",
            "true_values",
        ],
        &rows,
    )
}

fn ah_csv(rep: &Replicate) -> Result<String, StageError> {
    let rows: Vec<Vec<String>> = rep
        .scores
        .table
        .rows
        .iter()
        .map(|row| -> Result<Vec<String>, StageError> {
            let algo = rep
                .scores
                .configs
                .get(&row.id.0)
                .map(|c| c.0.algo.name())
                .ok_or_else(|| StageError::msg(format!("no configuration for `{}`", row.id)))?;
            let (rm, rsd) = finite_mean_sd(&row.splits);
            let pairs: Vec<f64> = row
                .splits
                .iter()
                .zip(&row.swaps)
                .map(|(a, b)| (a + b) / 2.0)
                .collect();
            let (nm, nsd) = finite_mean_sd(&pairs);
            let cv: Vec<String> = row
                .folds
                .iter()
                .map(|(m, f)| format!("{m}:{}", num(finite_mean_sd(f).0)))
                .collect();
            // Without planned all-data trainings (no truth), a retrained choice's value.
            let truth = row.true_value.or_else(|| {
                rep.retrains
                    .iter()
                    .find(|r| r.ah == row.id)
                    .and_then(|r| r.true_value)
            });
            let (_, seeds_sd) = finite_mean_sd(&row.true_values);
            Ok(vec![
                row.id.0.clone(),
                algo.to_string(),
                num(rm),
                num(rsd),
                num(nm),
                num(nsd),
                cv.join(" "),
                num(row.bca_splits.first().copied()),
                num(truth),
                num(seeds_sd),
            ])
        })
        .collect::<Result<_, _>>()?;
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
            "true_value_all_sd",
        ],
        &rows,
    )
}

/// Per selector: each replicate's summary of its draws (`None` without true values).
fn summaries(p: &ReportParams, reps: &Reps) -> Vec<Vec<Option<DrawSummary>>> {
    (0..p.selectors.len())
        .map(|i| {
            reps.iter()
                .map(|(_, rep)| {
                    let m = rep.methods[i].as_ref()?;
                    Some(m.summary(rep.oracle?))
                })
                .collect()
        })
        .collect()
}

fn methods_csv(
    p: &ReportParams,
    reps: &Reps,
    summaries: &[Vec<Option<DrawSummary>>],
) -> Result<String, StageError> {
    let n_rep = reps.len();
    let mut rows = Vec::new();
    for (i, s) in p.selectors.iter().enumerate() {
        let sums: Option<Vec<DrawSummary>> = summaries[i].iter().copied().collect();
        let first = &reps[0].1;
        let deployed = first.retrains.get(i);
        let (dm, dsd) = deployed.map(seeds_mean_sd).unwrap_or((None, None));
        let mut row = vec![
            s.to_string(),
            s.rrs_splits_used()
                .map(|k| k.to_string())
                .unwrap_or_default(),
            n_rep.to_string(),
        ];
        match sums {
            Some(sums) => {
                let all: Vec<f64> = reps
                    .iter()
                    .flat_map(|(_, r)| {
                        r.methods[i]
                            .iter()
                            .flat_map(|m| m.draws.iter().map(|d| d.true_value))
                    })
                    .collect();
                let mut sorted = all.clone();
                sorted.sort_by(f64::total_cmp);
                let means: Vec<f64> = sums.iter().map(|x| x.mean).collect();
                let bests: Vec<f64> = sums.iter().map(|x| x.p_best).collect();
                let regrets: Vec<f64> = sums.iter().map(|x| x.regret).collect();
                let (mean, rep_se) = over(&means);
                let (p_best, p_best_se) = over(&bests);
                let (regret, regret_se) = over(&regrets);
                // One replicate: the Monte-Carlo error over draws; several: over replicates.
                let se = if n_rep >= 2 { rep_se } else { sums[0].se };
                let failure: Option<Vec<f64>> = sums.iter().map(|x| x.split_failure).collect();
                row.extend([
                    sums[0].n.to_string(),
                    num(Some(mean)),
                    num(se),
                    num(Some(quantile(&sorted, 0.05))),
                    num(Some(quantile(&sorted, 0.95))),
                    num(Some(p_best)),
                    num(p_best_se),
                    num(Some(regret)),
                    num(regret_se),
                    num(failure.map(|f| over(&f).0)),
                ]);
            }
            None => row.extend(std::iter::repeat_n(String::new(), 10)),
        }
        row.extend([
            deployed.map(|d| d.ah.0.clone()).unwrap_or_default(),
            num(dm.or(deployed.and_then(|d| d.true_value))),
            num(dsd),
        ]);
        rows.push(row);
    }
    csv_bytes(
        &[
            "selector",
            "splits",
            "replicates",
            "draws",
            "resampled_mean",
            "resampled_se",
            "resampled_p05",
            "resampled_p95",
            "p_best",
            "p_best_se",
            "regret_mean",
            "regret_se",
            "split_failure",
            "deployed_ah",
            "deployed_mean",
            "deployed_sd",
        ],
        &rows,
    )
}

fn draws_csv(p: &ReportParams, reps: &Reps) -> Result<String, StageError> {
    let mut rows = Vec::new();
    for (r, (_, rep)) in reps.iter().enumerate() {
        for (i, s) in p.selectors.iter().enumerate() {
            let Some(m) = &rep.methods[i] else { continue };
            for (j, d) in m.draws.iter().enumerate() {
                rows.push(vec![
                    (r + 1).to_string(),
                    s.to_string(),
                    (j + 1).to_string(),
                    d.ah.0.clone(),
                    num(Some(d.true_value)),
                    u8::from(d.best).to_string(),
                ]);
            }
        }
    }
    csv_bytes(
        &["replicate", "selector", "draw", "ah", "true_value", "best"],
        &rows,
    )
}

/// How many items the pool offers `rrs-K`.
fn pool_size(table: &ScoreTable, pool: SplitPool) -> usize {
    match pool {
        SplitPool::Splits => table.n_splits(),
        SplitPool::Halves if table.n_swapped_splits() == table.n_splits() => 2 * table.n_splits(),
        SplitPool::Halves => 0,
    }
}

fn heatmap_csv(p: &ReportParams, reps: &Reps) -> Result<String, StageError> {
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
                rows.push(vec![
                    (r + 1).to_string(),
                    k.to_string(),
                    row.id.0.clone(),
                    num(row.true_value),
                    counts
                        .get(row.id.0.as_str())
                        .copied()
                        .unwrap_or(0)
                        .to_string(),
                    m.draws.len().to_string(),
                ]);
            }
        }
    }
    csv_bytes(
        &["replicate", "k", "ah", "true_value", "count", "draws"],
        &rows,
    )
}

/// One paired comparison over replicates: `method - baseline` of the figure-procedure
/// mean, per replicate.
struct Paired {
    method: Selector,
    baseline: Selector,
    n: usize,
    mean: f64,
    se: f64,
    lo: f64,
    hi: f64,
}

/// Each listed `rrs-K` against every other method but the oracle, paired by replicate,
/// with a Student-t 95% interval. Empty below 2 replicates.
fn paired(p: &ReportParams, summaries: &[Vec<Option<DrawSummary>>]) -> Vec<Paired> {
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

fn paired_csv(paired: &[Paired]) -> Result<String, StageError> {
    let rows: Vec<Vec<String>> = paired
        .iter()
        .map(|x| {
            vec![
                x.method.to_string(),
                x.baseline.to_string(),
                x.n.to_string(),
                num(Some(x.mean)),
                num(Some(x.se)),
                num(Some(x.lo)),
                num(Some(x.hi)),
            ]
        })
        .collect();
    csv_bytes(
        &[
            "method",
            "baseline",
            "n",
            "mean_diff",
            "se",
            "ci_low",
            "ci_high",
        ],
        &rows,
    )
}

fn summary_md(
    p: &ReportParams,
    first: &Replicate,
    summaries: &[Vec<Option<DrawSummary>>],
    paired: &[Paired],
) -> String {
    let table = &first.scores.table;
    let truths: Vec<f64> = table
        .rows
        .iter()
        .map(|r| r.true_value.unwrap_or(f64::NAN))
        .collect();
    let mut md = String::new();
    let _ = writeln!(
        md,
        "| selector | chosen AH | score ({}) | true value | regret | resampled | 5-95% | p_best | split failure | kendall | spearman |",
        p.estimator
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|---|---|---|");
    for (i, &s) in p.selectors.iter().enumerate() {
        let Some(r) = first.retrains.get(i) else {
            continue;
        };
        let (m, sd) = seeds_mean_sd(r);
        let tv = match (m.or(r.true_value), sd) {
            (Some(m), Some(sd)) => format!("{m:.4} ± {sd:.4}"),
            (Some(m), None) => format!("{m:.4}"),
            _ => "-".into(),
        };
        let regret = match (first.oracle, m.or(r.true_value)) {
            (Some(o), Some(v)) => format!("{:.4}", o - v),
            _ => "-".into(),
        };
        let (kt, sr) = if first.oracle.is_some() && !s.needs_truth() {
            let sc = s.scores(table);
            (
                fmt3(kendall_tau_b(&sc, &truths)),
                fmt3(spearman_rho(&sc, &truths)),
            )
        } else {
            ("-".into(), "-".into())
        };
        let (res, range, pb, fail) = match summaries[i].first().copied().flatten() {
            Some(x) => {
                let res = match x.se {
                    Some(se) => format!("{:.4} ± {se:.4}", x.mean),
                    None => format!("{:.4}", x.mean),
                };
                (
                    res,
                    format!("{:.4} to {:.4}", x.p05, x.p95),
                    format!("{:.3}", x.p_best),
                    x.split_failure
                        .map(|f| format!("{f:.3}"))
                        .unwrap_or_else(|| "-".into()),
                )
            }
            None => ("-".into(), "-".into(), "-".into(), "-".into()),
        };
        let tie = if r.tied > 1 {
            format!(" (tie of {})", r.tied)
        } else {
            String::new()
        };
        let _ = writeln!(
            md,
            "| {s} | `{}`{tie} | {:.4} | {tv} | {regret} | {res} | {range} | {pb} | {fail} | {kt} | {sr} |",
            r.ah, r.score
        );
    }
    let _ = writeln!(
        md,
        "\nChosen AH and true value: the method's pick on its default splits, retrained on all data (mean ± sd over {} retrain seed(s)). Resampled: mean true value of the pick over {} draws of the splits the method sees from one pool of {} (± its standard error), with the 5-95% range of the draws; p_best: the fraction of draws picking a pair with the best true value; split failure: the fraction of draws where no drawn split holds a best-return trajectory on both sides (Theorem 1; blank when only one trajectory has the best return). `methods.csv` has the same per method.",
        first
            .retrains
            .first()
            .map(|r| r.true_values.len())
            .unwrap_or(1)
            .max(1),
        p.draws,
        match p.pool {
            SplitPool::Halves => "every split and its swap",
            SplitPool::Splits => "the splits",
        }
    );
    if p.replicates >= 2 {
        let _ = writeln!(
            md,
            "\n## Over {} replicates\n\n| selector | resampled mean | regret | p_best |\n|---|---|---|---|",
            p.replicates
        );
        for (i, s) in p.selectors.iter().enumerate() {
            let Some(sums) = summaries[i].iter().copied().collect::<Option<Vec<_>>>() else {
                continue;
            };
            let col = |f: &dyn Fn(&DrawSummary) -> f64| {
                let v: Vec<f64> = sums.iter().map(f).collect();
                let (m, se) = over(&v);
                format!("{m:.4} ± {}", f4(se))
            };
            let _ = writeln!(
                md,
                "| {s} | {} | {} | {} |",
                col(&|x| x.mean),
                col(&|x| x.regret),
                col(&|x| x.p_best)
            );
        }
        if !paired.is_empty() {
            let _ = writeln!(
                md,
                "\n| paired difference | mean | 95% interval |\n|---|---|---|"
            );
            for x in paired {
                let _ = writeln!(
                    md,
                    "| {} - {} | {:.4} | {} to {} |",
                    x.method,
                    x.baseline,
                    x.mean,
                    f4(Some(x.lo)),
                    f4(Some(x.hi))
                );
            }
        }
        let _ = writeln!(
            md,
            "\nEach cell: mean over replicates ± standard error over replicates. A paired difference compares the resampled means of two methods replicate by replicate (Student-t interval)."
        );
    }
    if p.truth == Truth::None {
        let _ = writeln!(
            md,
            "\nNo true values: the data are logged, not simulated (`truth: none`)."
        );
    }
    md
}

fn fmt3(x: f64) -> String {
    if x.is_finite() {
        format!("{x:.3}")
    } else {
        "-".into()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn t_quantiles_match_tables() {
        // Student t, 97.5%: df 2 -> 4.303, df 9 -> 2.262, df 1000 -> about 1.962.
        assert!((t975(2) - 4.3027).abs() < 1e-3);
        assert!((t975(9) - 2.2622).abs() < 1e-3);
        assert!((t975(1000) - 1.9623).abs() < 1e-3);
    }
}
