use flow_engine::{Dep, StageError, TaskContext, TaskKind};
use serde::{Deserialize, Serialize};

use super::bvft_fqe::BvftFqeArtifact;
use crate::data::Dataset;
use crate::ope::{self, OpeConfig};
use crate::select::BvftStrategy;

/// One BVFT tournament (`ope/bvft.rs`) over the FQE Q-functions of every AH pair's
/// policy on the first RRS split, on the transitions of its validation half, which the
/// Q-functions were fitted on:
///
/// - `pi-x-fqe` (the paper's strategy 1, with its one FQE per policy): the Q-function of
///   flow's FQE estimator (the first setting) of every pair, all compared with each other;
///   a pair's score is minus its BVFT loss.
/// - `pi-plus-fqe` (strategy 2): per pair, its Q-functions of every FQE setting compared
///   with each other; a pair's score is the FQE estimate of the one with the least loss
///   (the first of equal ones).
pub(crate) struct BvftStage;

/// The strategy, the resolutions and the pairs, in the order of the inputs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct BvftParams {
    /// Which of the two.
    pub strategy: BvftStrategy,
    /// Discretisation resolutions searched (the least loss over them counts).
    pub resolutions: Vec<f64>,
    /// AH ids, one per FQE input.
    pub ahs: Vec<String>,
}

/// One pair's result.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct BvftRow {
    /// AH id.
    pub ah: String,
    /// The selection score (higher is better).
    pub score: f64,
    /// The BVFT loss of the Q-function that gave it.
    pub loss: f64,
    /// Which FQE setting that Q-function came from.
    pub fqe: usize,
}

/// The tournament's result per pair, in the order of [`BvftParams::ahs`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct BvftArtifact {
    /// The strategy.
    pub strategy: BvftStrategy,
    /// One row per pair.
    pub rows: Vec<BvftRow>,
}

impl flow_engine::Json for BvftArtifact {}

impl TaskKind for BvftStage {
    const NAME: &'static str = "bvft";
    const VERSION: &'static str = "1";
    type Params = BvftParams;
    /// The dataset the Q-functions are compared on, then each pair's FQE fits.
    type Inputs = (Dep<Dataset>, Vec<Dep<BvftFqeArtifact>>);
    type Output = BvftArtifact;

    /// `pi-plus-fqe` compares a few Q-functions per pair; `pi-x-fqe` every pair with every
    /// other (seconds for hundreds of pairs), a job of its own.
    fn local(p: &BvftParams) -> bool {
        p.strategy == BvftStrategy::PiPlusFqe
    }

    fn run(
        &self,
        p: BvftParams,
        (data, pairs): Self::Inputs,
        ctx: &TaskContext<'_>,
    ) -> Result<BvftArtifact, StageError> {
        if pairs.len() != p.ahs.len() || pairs.is_empty() {
            return Err(StageError::msg(format!(
                "bvft: {} AH ids for {} FQE inputs",
                p.ahs.len(),
                pairs.len()
            )));
        }
        let data = ctx.get_shared(&data)?;
        let gamma = OpeConfig::default().gamma;
        // One pair's fits at a time: what the tournament compares is each Q-function on
        // the validation transitions, a small fraction of its table (the fits of 459
        // Sepsis-MDP pairs held at once were 175 MB a tournament).
        let candidates = |f: &BvftFqeArtifact| {
            f.fits
                .iter()
                .map(|fit| ope::bvft_candidate(&data, &fit.model, gamma))
                .collect::<crate::Result<Vec<_>>>()
        };
        let mut rows = Vec::with_capacity(p.ahs.len());
        match p.strategy {
            BvftStrategy::PiPlusFqe => {
                for (ah, d) in p.ahs.iter().zip(&pairs) {
                    let f = ctx.get(d)?;
                    let c = candidates(&f).map_err(super::fail)?;
                    let losses = ope::bvft_losses(&c, &p.resolutions).map_err(super::fail)?;
                    let best = ope::bvft_argmin(&losses)
                        .ok_or_else(|| StageError::msg(format!("bvft: `{ah}` has no loss")))?;
                    rows.push(BvftRow {
                        ah: ah.clone(),
                        score: f.fits[best].estimate,
                        loss: losses[best],
                        fqe: best,
                    });
                }
            }
            BvftStrategy::PiXFqe => {
                let mut c = Vec::with_capacity(pairs.len());
                for d in &pairs {
                    let f = ctx.get(d)?;
                    let first = f.fits.first().ok_or_else(|| {
                        super::fail(crate::Error::Data("bvft: a pair has no FQE fit".into()))
                    })?;
                    c.push(ope::bvft_candidate(&data, &first.model, gamma).map_err(super::fail)?);
                }
                let losses = ope::bvft_losses(&c, &p.resolutions).map_err(super::fail)?;
                for (ah, loss) in p.ahs.iter().zip(losses) {
                    rows.push(BvftRow {
                        ah: ah.clone(),
                        score: -loss,
                        loss,
                        fqe: 0,
                    });
                }
            }
        }
        Ok(BvftArtifact {
            strategy: p.strategy,
            rows,
        })
    }
}
