use std::collections::BTreeMap;

use flow_engine::{StageError, TaskContext, TaskKind};
use serde::{Deserialize, Serialize};

use super::artifact::{ScoreRow, ScoresArtifact};
use super::evaluate::EvalArtifact;
use super::train::TrainParams;
use crate::ope::Estimator;
use crate::select::{AhScores, ScoreTable};

/// Gathers every evaluation, bound and true value into the score table selectors read.
/// Its parameters carry the layout: which input is which AH's score on which subset.
pub(crate) struct ScoresStage;

/// What one training means to the score table.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase", deny_unknown_fields)]
pub(crate) enum Role {
    /// Trained on a half of RRS split `split`; `swap`: on its validation half.
    Rrs {
        /// 0-based split.
        split: usize,
        /// Trained on the validation half, scored on the train half.
        swap: bool,
    },
    /// Trained on the complement of fold `fold` of the `folds`-fold partition.
    Cv {
        /// M.
        folds: usize,
        /// 0-based fold.
        fold: usize,
    },
    /// Trained on all data (the oracle's training).
    All,
}

/// One training of one AH pair and the inputs that hold its numbers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct Entry {
    /// AH id.
    pub ah: String,
    /// Algorithm name.
    pub algo: String,
    /// Training subset label.
    pub train: String,
    /// What the training is for.
    pub role: Role,
    /// Evaluation subset label.
    pub eval: Option<String>,
    /// Input holding the evaluation.
    pub score_input: Option<usize>,
    /// Input holding the BCa bound.
    pub bca_input: Option<usize>,
    /// Input holding the true value.
    pub truth_input: Option<usize>,
}

/// The layout and the AH configurations.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct ScoresParams {
    /// One entry per training, in plan order.
    pub layout: Vec<Entry>,
    /// The estimator of every evaluation.
    pub estimator: Estimator,
    /// AH id -> complete configuration and user files.
    pub configs: BTreeMap<String, TrainParams>,
}

fn set(v: &mut Vec<f64>, i: usize, x: f64) {
    if v.len() <= i {
        v.resize(i + 1, f64::NAN);
    }
    v[i] = x;
}

impl TaskKind for ScoresStage {
    const NAME: &'static str = "scores";
    const VERSION: &'static str = "1";
    type Params = ScoresParams;

    fn run(&self, p: ScoresParams, ctx: &TaskContext<'_>) -> Result<Vec<u8>, StageError> {
        let mut by_ah: BTreeMap<String, AhScores> = BTreeMap::new();
        let mut order: Vec<String> = Vec::new();
        let mut rows = Vec::with_capacity(p.layout.len());
        for e in &p.layout {
            let estimate = match e.score_input {
                Some(i) => Some(ctx.input_json::<EvalArtifact>(i)?.estimate),
                None => None,
            };
            let bca = match e.bca_input {
                Some(i) => Some(ctx.input_json::<f64>(i)?),
                None => None,
            };
            let true_value = match e.truth_input {
                Some(i) => ctx.input_json::<Option<f64>>(i)?,
                None => None,
            };
            let row = by_ah.entry(e.ah.clone()).or_insert_with(|| {
                order.push(e.ah.clone());
                AhScores::new(e.ah.clone())
            });
            match (e.role, estimate) {
                (Role::Rrs { split, swap: false }, Some(x)) => set(&mut row.splits, split, x),
                (Role::Rrs { split, swap: true }, Some(x)) => set(&mut row.swaps, split, x),
                (Role::Cv { folds, fold }, Some(x)) => {
                    set(row.folds.entry(folds).or_default(), fold, x)
                }
                (Role::All, _) => row.true_value = true_value,
                _ => {}
            }
            if bca.is_some() {
                row.bca = bca;
            }
            rows.push(ScoreRow {
                ah: e.ah.clone(),
                algo: e.algo.clone(),
                train: e.train.clone(),
                eval: e.eval.clone(),
                estimate,
                bca,
                true_value,
            });
        }
        let table = ScoreTable {
            rows: order.iter().filter_map(|id| by_ah.remove(id)).collect(),
        };
        super::to_json(&ScoresArtifact {
            estimator: p.estimator.to_string(),
            table,
            rows,
            configs: p
                .configs
                .iter()
                .map(|(id, t)| {
                    let (c, files) = (&t.algo, &t.files);
                    let v = serde_json::json!({"algo": c.name(), "params": c.canonical_params(), "files": files});
                    (id.clone(), v)
                })
                .collect(),
        })
    }
}
