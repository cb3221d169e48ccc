//! The JSON shapes stages hand to each other.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::select::ScoreTable;

/// An RRS split (`train`, `valid`) or an M-fold partition (`folds`), as sorted trajectory ids.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SplitArtifact {
    /// Random halves.
    Rrs {
        /// Training ids.
        train: Vec<u32>,
        /// Validation ids.
        valid: Vec<u32>,
    },
    /// Folds of a partition.
    Cv {
        /// `folds[j]`: ids of fold j.
        folds: Vec<Vec<u32>>,
    },
}

/// One AH pair on one (train, evaluation) subset pair.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScoreRow {
    /// AH id.
    pub ah: String,
    /// Algorithm name.
    pub algo: String,
    /// Training subset label.
    pub train: String,
    /// Evaluation subset label (none for trainings on all data).
    pub eval: Option<String>,
    /// OPE estimate.
    pub estimate: Option<f64>,
    /// Effective sample size of the importance weights on the evaluation subset.
    pub ess: Option<f64>,
    /// BCa lower bound of the estimate.
    pub bca: Option<f64>,
    /// True value of the policy trained on `train`.
    pub true_value: Option<f64>,
}

/// The `scores` stage's output: the selector table plus every per-subset row.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScoresArtifact {
    /// Estimator name.
    pub estimator: String,
    /// What selectors read.
    pub table: ScoreTable,
    /// One row per AH x subset, in plan order.
    pub rows: Vec<ScoreRow>,
    /// AH id -> `{algo, params}` (complete configuration).
    pub configs: BTreeMap<String, serde_json::Value>,
    /// `coverage[k]`: whether RRS split `k` is successful in the sense of Theorem 1 (both
    /// halves hold a best-return trajectory).
    pub coverage: Vec<bool>,
    /// blake3 of the RRS splits' keys (hex; empty without RRS): what seeds the figure
    /// procedure's draws, so they depend on the pool and never on which selectors (and so
    /// which extra evaluations) the pipeline lists.
    #[serde(default)]
    pub pool_seed: String,
}

/// One selector's choice.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SelectArtifact {
    /// Selector name.
    pub selector: String,
    /// Chosen AH id.
    pub ah: String,
    /// Its algorithm.
    pub algo: String,
    /// Its complete parameters.
    pub params: serde_json::Value,
    /// The user files its training reads (`command` pairs).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub files: Vec<super::train::FileRef>,
    /// Its selection score.
    pub score: f64,
    /// How many pairs tied for it (the choice was drawn among them).
    pub tied: usize,
}

/// A selector's choice retrained on all data.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RetrainResult {
    /// Selector name.
    pub selector: String,
    /// Chosen AH id.
    pub ah: String,
    /// Algorithm.
    pub algo: String,
    /// Parameters.
    pub params: serde_json::Value,
    /// Selection score.
    pub score: f64,
    /// How many pairs tied for the choice.
    pub tied: usize,
    /// True value of the retrained policy: the mean over retrain seeds (`None` without
    /// truth).
    pub true_value: Option<f64>,
    /// True value of each retraining, by retrain seed.
    pub true_values: Vec<Option<f64>>,
    /// Key of the train task on all data with retrain seed 0: the deployed policy.
    pub policy_task: String,
}

/// The report: file name -> content.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReportFiles {
    /// Files of `results/<name>/`.
    pub files: BTreeMap<String, String>,
}
