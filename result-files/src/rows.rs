//! One type per CSV file of `results/<name>/`: its fields are the file's columns, in order.
//! Numbers are written by `format::num` (`{v}` when finite, an empty cell otherwise).

use serde::{Deserialize, Serialize};

use crate::ResultFile;
use crate::format::{CvMeans, NumList, num, opt_num};

/// A row of `scores.csv`: one training of one AH pair, scored on one subset.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScoreRow {
    /// The AH pair's id.
    pub ah: String,
    /// Its algorithm.
    pub algo: String,
    /// The training subset (`rrs-1/train`, `all`, ...).
    pub train: String,
    /// The evaluation subset (none for a training on all data).
    pub eval: Option<String>,
    /// The OPE estimate.
    #[serde(serialize_with = "opt_num")]
    pub estimate: Option<f64>,
    /// The estimate's BCa lower bound.
    #[serde(serialize_with = "opt_num")]
    pub bca_lower: Option<f64>,
    /// The true value of the policy trained on `train`.
    #[serde(serialize_with = "opt_num")]
    pub true_value: Option<f64>,
    /// The effective sample size of the importance weights on `eval`.
    #[serde(serialize_with = "opt_num")]
    pub ess: Option<f64>,
    /// The replicate, from 1.
    pub replicate: usize,
}

impl ResultFile for ScoreRow {
    const FILE: &'static str = "scores.csv";
}

/// A row of `methods.csv`: one selector, summarised over the figure procedure's draws
/// (`resampled_*`, `p_best`, `regret_*`, `split_failure`; empty without true values) and
/// over retrain seeds (`deployed_*`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MethodRow {
    /// The selector.
    pub selector: String,
    /// How many RRS splits it reads (none for a method that reads no RRS split).
    pub splits: Option<usize>,
    /// Replicates summarised.
    pub replicates: usize,
    /// Draws per replicate.
    pub draws: Option<usize>,
    /// Mean true value of the draws' picks (over replicates with several).
    #[serde(serialize_with = "opt_num")]
    pub resampled_mean: Option<f64>,
    /// Its standard error: over draws with one replicate, over replicates with several.
    #[serde(serialize_with = "opt_num")]
    pub resampled_se: Option<f64>,
    /// The 5% quantile of every draw's true value.
    #[serde(serialize_with = "opt_num")]
    pub resampled_p05: Option<f64>,
    /// The 95% quantile of every draw's true value.
    #[serde(serialize_with = "opt_num")]
    pub resampled_p95: Option<f64>,
    /// The fraction of draws picking a pair with the best true value.
    #[serde(serialize_with = "opt_num")]
    pub p_best: Option<f64>,
    /// Its standard error over replicates.
    #[serde(serialize_with = "opt_num")]
    pub p_best_se: Option<f64>,
    /// Mean regret against the oracle.
    #[serde(serialize_with = "opt_num")]
    pub regret_mean: Option<f64>,
    /// Its standard error over replicates.
    #[serde(serialize_with = "opt_num")]
    pub regret_se: Option<f64>,
    /// The fraction of draws no drawn split of which holds a best-return trajectory on
    /// both sides (Theorem 1).
    #[serde(serialize_with = "opt_num")]
    pub split_failure: Option<f64>,
    /// The probability of that failure, exact over the figure pool rather than counted
    /// over the draws: for `one-split`, the fraction of all built splits that fail (over
    /// replicates with several). Absent from files written before it existed.
    #[serde(default, serialize_with = "opt_num")]
    pub pool_failure: Option<f64>,
    /// The method's pick on its default splits, retrained on all data.
    pub deployed_ah: Option<String>,
    /// Its true value, the mean over retrain seeds.
    #[serde(serialize_with = "opt_num")]
    pub deployed_mean: Option<f64>,
    /// Its standard deviation over retrain seeds.
    #[serde(serialize_with = "opt_num")]
    pub deployed_sd: Option<f64>,
}

impl ResultFile for MethodRow {
    const FILE: &'static str = "methods.csv";
}

/// A row of `draws.csv`: one draw of the figure procedure.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DrawRow {
    /// The replicate, from 1.
    pub replicate: usize,
    /// The selector.
    pub selector: String,
    /// The draw, from 1.
    pub draw: usize,
    /// The pair it picked.
    pub ah: String,
    /// That pair's true value.
    #[serde(serialize_with = "num")]
    pub true_value: f64,
    /// 1 when the pick has the best true value, else 0.
    pub best: u8,
}

impl ResultFile for DrawRow {
    const FILE: &'static str = "draws.csv";
}

/// A row of `heatmap.csv`: how often RRS with `k` splits picked `ah`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HeatRow {
    /// The replicate, from 1.
    pub replicate: usize,
    /// The number of RRS splits.
    pub k: usize,
    /// The pair.
    pub ah: String,
    /// Its true value.
    #[serde(serialize_with = "num")]
    pub true_value: f64,
    /// How many draws picked it.
    pub count: usize,
    /// Draws in all.
    pub draws: usize,
}

impl ResultFile for HeatRow {
    const FILE: &'static str = "heatmap.csv";
}

/// A row of `paired.csv`: a method against a baseline, paired by replicate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PairedRow {
    /// The method (an `rrs-K`).
    pub method: String,
    /// The method it is compared with.
    pub baseline: String,
    /// Replicates paired.
    pub n: usize,
    /// Mean of `method - baseline`.
    #[serde(serialize_with = "num")]
    pub mean_diff: f64,
    /// Its standard error.
    #[serde(serialize_with = "opt_num")]
    pub se: Option<f64>,
    /// The Student-t 95% interval's lower end.
    #[serde(serialize_with = "opt_num")]
    pub ci_low: Option<f64>,
    /// Its upper end.
    #[serde(serialize_with = "opt_num")]
    pub ci_high: Option<f64>,
}

impl ResultFile for PairedRow {
    const FILE: &'static str = "paired.csv";
}

/// A row of `deployed.csv`: one selector's retrained choice in one replicate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DeployedRow {
    /// The replicate, from 1.
    pub replicate: usize,
    /// The selector.
    pub selector: String,
    /// The pair it chose.
    pub ah: String,
    /// The choice's selection score.
    #[serde(serialize_with = "num")]
    pub score: f64,
    /// The retrained policy's true value, the mean over retrain seeds.
    #[serde(serialize_with = "opt_num")]
    pub true_value_mean: Option<f64>,
    /// Its standard deviation over retrain seeds.
    #[serde(serialize_with = "opt_num")]
    pub true_value_sd: Option<f64>,
    /// The true value of each retraining, by retrain seed.
    pub true_values: NumList,
}

impl ResultFile for DeployedRow {
    const FILE: &'static str = "deployed.csv";
}

/// A row of `ah.csv`: one AH pair's scores by method (replicate 1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AhRow {
    /// The pair's id.
    pub ah: String,
    /// Its algorithm.
    pub algo: String,
    /// Mean score over RRS splits.
    #[serde(serialize_with = "opt_num")]
    pub rrs_mean: Option<f64>,
    /// Its standard deviation.
    #[serde(serialize_with = "opt_num")]
    pub rrs_sd: Option<f64>,
    /// Mean over splits of the mean of a split and its swap.
    #[serde(serialize_with = "opt_num")]
    pub nested_cv_mean: Option<f64>,
    /// Its standard deviation.
    #[serde(serialize_with = "opt_num")]
    pub nested_cv_sd: Option<f64>,
    /// Mean score per number of cross-validation folds.
    pub cv_means: CvMeans,
    /// BCa lower bound on the first split.
    #[serde(serialize_with = "opt_num")]
    pub bca_lower: Option<f64>,
    /// True value of the pair trained on all data.
    #[serde(serialize_with = "opt_num")]
    pub true_value_all: Option<f64>,
    /// Its standard deviation over retrain seeds.
    #[serde(serialize_with = "opt_num")]
    pub true_value_all_sd: Option<f64>,
}

impl ResultFile for AhRow {
    const FILE: &'static str = "ah.csv";
}

/// A row of `replicates.csv`: what one selector did on one replicate, in full precision.
/// Every number of `methods.csv`, `paired.csv` and `summary.md` that spans replicates is
/// computed from these rows (and `draws.csv`), so the replicates of one pipeline run in
/// separate sittings combine into the same files as one run of all of them
/// (`flow combine`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReplicateRow {
    /// The replicate, from 1.
    pub replicate: usize,
    /// The key of the replicate's score table (hex): which data, splits and trainings the
    /// row is about.
    pub scores: String,
    /// The selector.
    pub selector: String,
    /// The pair it chose on its default splits.
    pub chosen: String,
    /// Pairs tied at the best score (1 without a tie).
    pub tied: usize,
    /// The choice's selection score.
    #[serde(serialize_with = "opt_num")]
    pub score: Option<f64>,
    /// True values per retraining of the choice (its retrain seeds).
    pub seeds: usize,
    /// The fewest true values of any pair in the score table (its all-data trainings).
    pub table_seeds: usize,
    /// The retrained choice's true value, the mean over the seeds it reports.
    #[serde(serialize_with = "opt_num")]
    pub deployed_mean: Option<f64>,
    /// Its standard deviation over those seeds.
    #[serde(serialize_with = "opt_num")]
    pub deployed_sd: Option<f64>,
    /// The best true value of the score table.
    #[serde(serialize_with = "opt_num")]
    pub oracle: Option<f64>,
    /// Kendall's tau-b between the selector's scores and the true values.
    #[serde(serialize_with = "opt_num")]
    pub kendall: Option<f64>,
    /// Spearman's rho between the same.
    #[serde(serialize_with = "opt_num")]
    pub spearman: Option<f64>,
    /// Draws of the figure procedure (none when the selector has none).
    pub draws: Option<usize>,
    /// Mean true value of the draws' picks.
    #[serde(serialize_with = "opt_num")]
    pub mean: Option<f64>,
    /// Its standard error over draws.
    #[serde(serialize_with = "opt_num")]
    pub se: Option<f64>,
    /// The draws' 5% quantile.
    #[serde(serialize_with = "opt_num")]
    pub p05: Option<f64>,
    /// Their 95% quantile.
    #[serde(serialize_with = "opt_num")]
    pub p95: Option<f64>,
    /// The fraction of draws picking a pair with the best true value.
    #[serde(serialize_with = "opt_num")]
    pub p_best: Option<f64>,
    /// The best true value minus `mean`.
    #[serde(serialize_with = "opt_num")]
    pub regret: Option<f64>,
    /// The fraction of draws failing in the sense of Theorem 1.
    #[serde(serialize_with = "opt_num")]
    pub split_failure: Option<f64>,
    /// The probability of that failure, exact over the pool.
    #[serde(serialize_with = "opt_num")]
    pub pool_failure: Option<f64>,
}

impl ResultFile for ReplicateRow {
    const FILE: &'static str = "replicates.csv";
}
