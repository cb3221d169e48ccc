//! The JSON shapes stages hand to each other.

use std::collections::BTreeMap;

use flow_engine::{Json, TaskKey};
use serde::{Deserialize, Serialize};

use super::train::{FileRef, TrainParams};
use crate::algo::AlgoConfig;
use crate::ope::Estimator;
use crate::select::{AhId, ScoreTable, Selector};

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
    /// The estimator of every score.
    pub estimator: Estimator,
    /// What selectors read.
    pub table: ScoreTable,
    /// One row per AH x subset, in plan order.
    pub rows: Vec<ScoreRow>,
    /// AH id -> the pair as trained.
    pub configs: BTreeMap<String, PairConfig>,
    /// `coverage[k]`: whether RRS split `k` is successful in the sense of Theorem 1 (both
    /// halves hold a best-return trajectory).
    pub coverage: Vec<bool>,
    /// What seeds the figure procedure's draws (none without RRS): blake3 of the RRS
    /// splits' keys, so they depend on the pool and never on which selectors (and so
    /// which extra evaluations) the pipeline lists.
    #[serde(default, with = "pool_seed")]
    pub pool_seed: Option<[u8; 32]>,
}

/// The pool seed as it has always been stored: 64 hex digits, or empty without RRS.
mod pool_seed {
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(seed: &Option<[u8; 32]>, s: S) -> Result<S::Ok, S::Error> {
        match seed {
            Some(b) => s.collect_str(&blake3::Hash::from_bytes(*b).to_hex()),
            None => s.serialize_str(""),
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<[u8; 32]>, D::Error> {
        let hex = String::deserialize(d)?;
        if hex.is_empty() {
            return Ok(None);
        }
        blake3::Hash::from_hex(&hex)
            .map(|h| Some(*h.as_bytes()))
            .map_err(|e| serde::de::Error::custom(format!("pool seed `{hex}`: {e}")))
    }
}

/// An AH pair as the score table names it: its complete configuration and user files.
/// Stored as `{"algo": NAME, "files": [...], "params": {...}}` (canonical parameters);
/// decoding checks the parameters as a pipeline file's are, so a malformed value is an
/// error, never a default.
#[derive(Debug, Clone, PartialEq)]
pub struct PairConfig(pub TrainParams);

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct PairWire {
    algo: String,
    files: Vec<FileRef>,
    params: serde_json::Value,
}

impl Serialize for PairConfig {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let algo = &self.0.algo;
        PairWire {
            algo: algo.name().to_string(),
            files: self.0.files.clone(),
            params: algo.canonical_params(),
        }
        .serialize(s)
    }
}

impl<'de> Deserialize<'de> for PairConfig {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let w = PairWire::deserialize(d)?;
        let algo = algo_of(&w.algo, &w.params).map_err(serde::de::Error::custom)?;
        Ok(PairConfig(TrainParams {
            algo,
            files: w.files,
            seed: 0,
        }))
    }
}

/// The configuration named `algo` with these complete parameters, checked.
fn algo_of(algo: &str, params: &serde_json::Value) -> crate::Result<AlgoConfig> {
    let obj = params.as_object().ok_or_else(|| crate::Error::Param {
        field: algo.to_string(),
        msg: format!("the parameters of `{algo}` are not an object: {params}"),
    })?;
    AlgoConfig::from_params(algo, obj)
}

/// One selector's choice: the pair itself, as it will be retrained.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(into = "SelectWire", try_from = "SelectWire")]
pub struct SelectArtifact {
    /// The selector.
    pub selector: Selector,
    /// Chosen AH id.
    pub ah: AhId,
    /// The chosen pair, as trained (retrain seed 0).
    pub choice: TrainParams,
    /// Its selection score.
    pub score: f64,
    /// How many pairs tied for it (the choice was drawn among them).
    pub tied: usize,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct SelectWire {
    selector: Selector,
    ah: AhId,
    algo: String,
    params: serde_json::Value,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    files: Vec<FileRef>,
    score: f64,
    tied: usize,
}

impl From<SelectArtifact> for SelectWire {
    fn from(a: SelectArtifact) -> SelectWire {
        SelectWire {
            selector: a.selector,
            ah: a.ah,
            algo: a.choice.algo.name().to_string(),
            params: a.choice.algo.canonical_params(),
            files: a.choice.files,
            score: a.score,
            tied: a.tied,
        }
    }
}

impl TryFrom<SelectWire> for SelectArtifact {
    type Error = crate::Error;
    fn try_from(w: SelectWire) -> crate::Result<SelectArtifact> {
        Ok(SelectArtifact {
            selector: w.selector,
            ah: w.ah,
            choice: TrainParams {
                algo: algo_of(&w.algo, &w.params)?,
                files: w.files,
                seed: 0,
            },
            score: w.score,
            tied: w.tied,
        })
    }
}

/// A selector's choice retrained on all data.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(into = "RetrainWire", try_from = "RetrainWire")]
pub struct RetrainResult {
    /// The selector.
    pub selector: Selector,
    /// Chosen AH id.
    pub ah: AhId,
    /// The chosen configuration.
    pub algo: AlgoConfig,
    /// Selection score.
    pub score: f64,
    /// How many pairs tied for the choice.
    pub tied: usize,
    /// True value of the retrained policy: the mean over the selector's reported retrain
    /// seeds (`Selector::reported_seeds`: every seed, but for the cross-fitted oracle the
    /// half it did not pick on; `None` without truth).
    pub true_value: Option<f64>,
    /// True value of each retraining, by retrain seed (every seed).
    pub true_values: Vec<Option<f64>>,
    /// The train task on all data with retrain seed 0: the deployed policy.
    pub policy_task: TaskKey,
}

impl RetrainResult {
    /// `selector`'s retrained `choice`: the deployed policy is the training `policy_task`
    /// (retrain seed 0), its true value the mean over the reported seeds' (see
    /// [`mean_value`] and `Selector::reported_seeds`).
    pub(crate) fn of(
        selector: Selector,
        choice: SelectArtifact,
        policy_task: TaskKey,
        true_values: Vec<Option<f64>>,
    ) -> RetrainResult {
        RetrainResult {
            selector,
            ah: choice.ah,
            algo: choice.choice.algo,
            score: choice.score,
            tied: choice.tied,
            true_value: mean_value(&true_values[selector.reported_seeds(true_values.len())]),
            true_values,
            policy_task,
        }
    }
}

/// The mean true value over the retrain seeds: `None` without any, or when one has no
/// number (NaN, sent as null), which leaves the mean undefined.
fn mean_value(true_values: &[Option<f64>]) -> Option<f64> {
    true_values
        .iter()
        .copied()
        .collect::<Option<Vec<f64>>>()
        .filter(|v| !v.is_empty())
        .map(|v| v.iter().sum::<f64>() / v.len() as f64)
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct RetrainWire {
    selector: Selector,
    ah: AhId,
    algo: String,
    params: serde_json::Value,
    score: f64,
    tied: usize,
    true_value: Option<f64>,
    true_values: Vec<Option<f64>>,
    policy_task: TaskKey,
}

impl From<RetrainResult> for RetrainWire {
    fn from(r: RetrainResult) -> RetrainWire {
        RetrainWire {
            selector: r.selector,
            ah: r.ah,
            algo: r.algo.name().to_string(),
            params: r.algo.canonical_params(),
            score: r.score,
            tied: r.tied,
            true_value: r.true_value,
            true_values: r.true_values,
            policy_task: r.policy_task,
        }
    }
}

impl TryFrom<RetrainWire> for RetrainResult {
    type Error = crate::Error;
    fn try_from(w: RetrainWire) -> crate::Result<RetrainResult> {
        Ok(RetrainResult {
            selector: w.selector,
            ah: w.ah,
            algo: algo_of(&w.algo, &w.params)?,
            score: w.score,
            tied: w.tied,
            true_value: w.true_value,
            true_values: w.true_values,
            policy_task: w.policy_task,
        })
    }
}

/// A BCa lower bound (stored as the bare number).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct Bound(pub f64);

/// A policy's true value (stored as the bare number, or `null` without one or for NaN).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct TrueValue(pub Option<f64>);

/// The report: file name -> content.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReportFiles {
    /// Files of `results/<name>/`.
    pub files: BTreeMap<String, String>,
}

// Every stage output is stored as its JSON (a kind's own output type is marked beside it).
impl Json for SplitArtifact {}
impl Json for ScoresArtifact {}
impl Json for SelectArtifact {}
impl Json for RetrainResult {}
impl Json for ReportFiles {}
impl Json for Bound {}
impl Json for TrueValue {}
impl Json for crate::data::Dataset {}
impl Json for crate::data::Policy {}
impl Json for crate::data::NetworkPolicy {}
