use std::collections::BTreeMap;

use flow_engine::{Dep, Inputs, KeyReader, StageError, TaskContext, TaskKey, TaskKind};
use serde::{Deserialize, Serialize};

use super::artifact::{Bound, PairConfig, ScoreRow, ScoresArtifact, TrueValue};
use super::bvft::BvftArtifact;
use super::coverage::Coverage;
use super::evaluate::EvalArtifact;
use super::train::TrainParams;
use crate::ope::Estimator;
use crate::select::{AhScores, BvftStrategy, ScoreTable};

/// Gathers every evaluation, bound and true value into the score table selectors read.
/// Its parameters carry the layout: which AH pair each training is, and on which subsets.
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

/// One training of one AH pair. The input positions are those [`ScoresParams::new`]
/// gives its handles: they have been hashed into the table's key since version 3, so they
/// stay, but nothing else writes them and [`ScoresInputs::read`] checks them.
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
    /// The inputs holding the BVFT tournaments (none unless a `bvft-*` selector is listed).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub bvft: Vec<usize>,
}

impl ScoresParams {
    /// The parameters and inputs of a score table over these trainings (in plan order)
    /// and RRS splits' coverage: each entry's positions are where its handles land.
    pub(crate) fn new(
        trainings: Vec<(Entry, EntryInputs)>,
        coverage: Vec<Dep<Coverage>>,
        estimator: Estimator,
        configs: BTreeMap<String, TrainParams>,
    ) -> (ScoresParams, ScoresInputs) {
        let mut at = 0;
        let mut place = |present: bool| {
            present.then(|| {
                at += 1;
                at - 1
            })
        };
        let mut layout = Vec::with_capacity(trainings.len());
        let mut entries = Vec::with_capacity(trainings.len());
        for (mut e, i) in trainings {
            e.score_input = place(i.score.is_some());
            e.bca_input = place(i.bca.is_some());
            e.truth_input = place(i.truth.is_some());
            layout.push(e);
            entries.push(i);
        }
        let positions = coverage.iter().map(|_| place(true).unwrap_or(0)).collect();
        let params = ScoresParams {
            layout,
            estimator,
            configs,
            coverage: positions,
            bvft: Vec::new(),
        };
        let inputs = ScoresInputs {
            entries,
            coverage,
            bvft: Vec::new(),
        };
        (params, inputs)
    }

    /// Adds the BVFT tournaments' inputs, after every other input.
    pub(crate) fn add_bvft(&mut self, inputs: &mut ScoresInputs, bvft: Vec<Dep<BvftArtifact>>) {
        let first = self.coverage.len()
            + inputs
                .entries
                .iter()
                .map(|e| {
                    usize::from(e.score.is_some())
                        + usize::from(e.bca.is_some())
                        + usize::from(e.truth.is_some())
                })
                .sum::<usize>()
            + inputs.bvft.len();
        for (i, d) in bvft.into_iter().enumerate() {
            self.bvft.push(first + i);
            inputs.bvft.push(d);
        }
    }
}

/// The numbers of one training, those it has: its evaluation (trainings on a split),
/// the evaluation's BCa bound (RRS halves, when `bca` is listed) and its true value.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct EntryInputs {
    /// The OPE evaluation on the other side of the split.
    pub score: Option<Dep<EvalArtifact>>,
    /// Its BCa lower bound.
    pub bca: Option<Dep<Bound>>,
    /// The policy's true value.
    pub truth: Option<Dep<TrueValue>>,
}

/// What a score table reads: every training's numbers, then each RRS split's coverage.
#[derive(Debug, Clone, Default)]
pub(crate) struct ScoresInputs {
    /// One per entry of [`ScoresParams::layout`].
    pub entries: Vec<EntryInputs>,
    /// One per RRS split.
    pub coverage: Vec<Dep<Coverage>>,
    /// One per BVFT strategy of the listed selectors.
    pub bvft: Vec<Dep<BvftArtifact>>,
}

impl Inputs<ScoresParams> for ScoresInputs {
    fn keys(&self, out: &mut Vec<TaskKey>) {
        for e in &self.entries {
            out.extend(e.score.map(|d| d.key()));
            out.extend(e.bca.map(|d| d.key()));
            out.extend(e.truth.map(|d| d.key()));
        }
        out.extend(self.coverage.iter().map(|c| c.key()));
        out.extend(self.bvft.iter().map(|c| c.key()));
    }

    fn read(p: &ScoresParams, r: &mut KeyReader<'_>) -> Result<Self, String> {
        fn at<T>(r: &mut KeyReader<'_>, pos: Option<usize>) -> Result<Option<Dep<T>>, String> {
            match pos {
                Some(i) if i != r.position() => Err(format!(
                    "layout names input {i} where input {} comes",
                    r.position()
                )),
                pos => r.dep_if(pos.is_some()),
            }
        }
        let mut entries = Vec::with_capacity(p.layout.len());
        for e in &p.layout {
            entries.push(EntryInputs {
                score: at(r, e.score_input)?,
                bca: at(r, e.bca_input)?,
                truth: at(r, e.truth_input)?,
            });
        }
        let coverage = p
            .coverage
            .iter()
            .map(|&i| at(r, Some(i)).map(|d| d.expect("present")))
            .collect::<Result<_, _>>()?;
        let bvft = p
            .bvft
            .iter()
            .map(|&i| at(r, Some(i)).map(|d| d.expect("present")))
            .collect::<Result<_, _>>()?;
        Ok(ScoresInputs {
            entries,
            coverage,
            bvft,
        })
    }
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
    type Inputs = ScoresInputs;
    type Output = ScoresArtifact;

    /// Milliseconds: a cluster run computes it in its coordinating process.
    fn local(_: &ScoresParams) -> bool {
        true
    }

    fn run(
        &self,
        p: ScoresParams,
        inputs: ScoresInputs,
        ctx: &TaskContext<'_>,
    ) -> Result<ScoresArtifact, StageError> {
        let mut by_ah: BTreeMap<String, AhScores> = BTreeMap::new();
        let mut order: Vec<String> = Vec::new();
        let mut rows = Vec::with_capacity(p.layout.len());
        let mut retrained: BTreeMap<String, Vec<f64>> = BTreeMap::new();
        for (e, i) in p.layout.iter().zip(&inputs.entries) {
            let (estimate, ess) = match &i.score {
                Some(d) => {
                    let a = ctx.get(d)?;
                    (Some(a.estimate), Some(a.ess))
                }
                None => (None, None),
            };
            let bca = match &i.bca {
                Some(d) => Some(ctx.get(d)?.0),
                None => None,
            };
            let true_value = match &i.truth {
                Some(d) => ctx.get(d)?.0,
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
        for d in &inputs.bvft {
            let t = ctx.get(d)?;
            for b in t.rows {
                let row = by_ah.get_mut(&b.ah).ok_or_else(|| {
                    StageError::msg(format!("bvft scores an unknown AH pair `{}`", b.ah))
                })?;
                match t.strategy {
                    BvftStrategy::PiXFqe => row.bvft_pi_x_fqe = Some(b.score),
                    BvftStrategy::PiPlusFqe => row.bvft_pi_plus_fqe = Some(b.score),
                }
            }
        }
        let table = ScoreTable {
            rows: order.iter().filter_map(|id| by_ah.remove(id)).collect(),
        };
        let counts = inputs
            .coverage
            .iter()
            .map(|c| ctx.get(c))
            .collect::<Result<Vec<Coverage>, StageError>>()?;
        let coverage = split_success(&counts);
        // The coverage tasks are keyed by dataset and split alone: their keys name the pool.
        let pool_seed = (!inputs.coverage.is_empty()).then(|| {
            let mut h = blake3::Hasher::new();
            for c in &inputs.coverage {
                h.update(&c.key().0);
            }
            *h.finalize().as_bytes()
        });
        Ok(ScoresArtifact {
            estimator: p.estimator,
            table,
            rows,
            coverage,
            pool_seed,
            configs: p
                .configs
                .into_iter()
                .map(|(id, t)| (id, PairConfig(t)))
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
