use std::collections::BTreeMap;

use flow_engine::{StageError, TaskContext, TaskKind};
use serde::{Deserialize, Serialize};

use super::artifact::{ScoreRow, ScoresArtifact};
use super::coverage::Coverage;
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
    /// Trained on all data (the oracle's training), retrain seed `seed`.
    All {
        /// 0-based retrain seed.
        seed: usize,
    },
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
    /// `coverage[k]`: the input holding RRS split `k`'s coverage (Theorem 1's success).
    #[serde(default)]
    pub coverage: Vec<usize>,
}

/// Theorem 1's success of each RRS split, or nothing when the dataset holds a single
/// best-return trajectory: then no split can hold one on both sides and the failure rate
/// says nothing (TutorBot's returns are rarely tied).
fn split_success(counts: &[Coverage]) -> Vec<bool> {
    if counts.iter().all(|c| c.train_best + c.valid_best >= 2) {
        counts.iter().map(|c| c.successful()).collect()
    } else {
        Vec::new()
    }
}

fn set(v: &mut Vec<f64>, i: usize, x: f64) {
    if v.len() <= i {
        v.resize(i + 1, f64::NAN);
    }
    v[i] = x;
}

impl TaskKind for ScoresStage {
    const NAME: &'static str = "scores";
    const VERSION: &'static str = "3";
    type Params = ScoresParams;

    fn run(&self, p: ScoresParams, ctx: &TaskContext<'_>) -> Result<Vec<u8>, StageError> {
        let mut by_ah: BTreeMap<String, AhScores> = BTreeMap::new();
        let mut order: Vec<String> = Vec::new();
        let mut rows = Vec::with_capacity(p.layout.len());
        let mut retrained: BTreeMap<String, Vec<f64>> = BTreeMap::new();
        for e in &p.layout {
            let (estimate, ess) = match e.score_input {
                Some(i) => {
                    let a = ctx.input_json::<EvalArtifact>(i)?;
                    (Some(a.estimate), Some(a.ess))
                }
                None => (None, None),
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
                (Role::All { seed }, _) => set(
                    retrained.entry(e.ah.clone()).or_default(),
                    seed,
                    true_value.unwrap_or(f64::NAN),
                ),
                _ => {}
            }
            match (e.role, bca) {
                (Role::Rrs { split, swap: false }, Some(b)) => set(&mut row.bca_splits, split, b),
                (Role::Rrs { split, swap: true }, Some(b)) => set(&mut row.bca_swaps, split, b),
                _ => {}
            }
            rows.push(ScoreRow {
                ah: e.ah.clone(),
                algo: e.algo.clone(),
                train: e.train.clone(),
                eval: e.eval.clone(),
                estimate,
                ess,
                bca,
                true_value,
            });
        }
        for (ah, values) in retrained {
            if let Some(row) = by_ah.get_mut(&ah) {
                row.set_true_values(values);
            }
        }
        let table = ScoreTable {
            rows: order.iter().filter_map(|id| by_ah.remove(id)).collect(),
        };
        let counts = p
            .coverage
            .iter()
            .map(|&i| ctx.input_json::<Coverage>(i))
            .collect::<Result<Vec<Coverage>, StageError>>()?;
        let coverage = split_success(&counts);
        // The coverage tasks are keyed by dataset and split alone: their keys name the pool.
        let pool_seed = if p.coverage.is_empty() {
            String::new()
        } else {
            let mut h = blake3::Hasher::new();
            for &i in &p.coverage {
                let k = ctx
                    .input_key(i)
                    .ok_or_else(|| StageError::msg(format!("scores: no input {i}")))?;
                h.update(&k.0);
            }
            h.finalize().to_hex().to_string()
        };
        super::to_json(&ScoresArtifact {
            estimator: p.estimator.to_string(),
            table,
            rows,
            coverage,
            pool_seed,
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

#[cfg(test)]
mod tests {
    use super::*;

    fn c(train_best: usize, valid_best: usize) -> Coverage {
        Coverage {
            train_best,
            valid_best,
        }
    }

    #[test]
    fn split_success_is_theorem_1s_and_absent_for_a_single_best_trajectory() {
        // Three tau_h: all on one side fails, split between the sides succeeds.
        assert_eq!(
            split_success(&[c(3, 0), c(2, 1), c(0, 3)]),
            [false, true, false]
        );
        // One best-return trajectory: every split would fail, so nothing is reported.
        assert!(split_success(&[c(1, 0), c(0, 1)]).is_empty());
        assert!(split_success(&[]).is_empty());
    }
}
