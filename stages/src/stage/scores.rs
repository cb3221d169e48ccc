use std::collections::BTreeMap;

use flow_engine::{Stage, StageError, TaskContext};
use serde::Deserialize;

use super::artifact::{ScoreRow, ScoresArtifact};
use super::evaluate::EvalArtifact;
use crate::select::{AhScores, ScoreTable};

/// Gathers every evaluation, bound and true value into the score table selectors read.
/// Its parameters carry the layout: which input is which AH's score on which subset.
pub(crate) struct ScoresStage;

#[derive(Deserialize)]
struct Entry {
    ah: String,
    algo: String,
    train: String,
    role: String,
    #[serde(default)]
    eval: Option<String>,
    #[serde(default)]
    split: usize,
    #[serde(default)]
    swap: bool,
    #[serde(default)]
    folds: usize,
    #[serde(default)]
    fold: usize,
    #[serde(default)]
    score_input: Option<usize>,
    #[serde(default)]
    bca_input: Option<usize>,
    #[serde(default)]
    truth_input: Option<usize>,
}

#[derive(Deserialize)]
struct Params {
    layout: Vec<Entry>,
    estimator: String,
    configs: BTreeMap<String, serde_json::Value>,
}

fn set(v: &mut Vec<f64>, i: usize, x: f64) {
    if v.len() <= i {
        v.resize(i + 1, f64::NAN);
    }
    v[i] = x;
}

impl Stage for ScoresStage {
    fn kind(&self) -> &'static str {
        super::kinds::SCORES.0
    }
    fn version(&self) -> &'static str {
        super::kinds::SCORES.1
    }
    fn run(&self, ctx: &TaskContext<'_>) -> Result<Vec<u8>, StageError> {
        let p: Params = ctx.params()?;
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
            match (e.role.as_str(), estimate) {
                ("rrs", Some(x)) if !e.swap => set(&mut row.splits, e.split, x),
                ("rrs", Some(x)) => set(&mut row.swaps, e.split, x),
                ("cv", Some(x)) => set(row.folds.entry(e.folds).or_default(), e.fold, x),
                ("all", _) => row.true_value = true_value,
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
            estimator: p.estimator,
            table,
            rows,
            configs: p.configs,
        })
    }
}
