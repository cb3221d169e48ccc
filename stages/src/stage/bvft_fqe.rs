use flow_engine::{Dep, StageError, TaskContext, TaskKind};
use serde::{Deserialize, Serialize};

use crate::data::{Dataset, Policy};
use crate::ope::{FqeFit, FqeVariant};

/// The FQE Q-functions of one policy on one subset, one per FQE setting: the candidates
/// of the BVFT selectors (`bvft.rs`). Planned for every AH pair's training on the first
/// RRS split, fitted on its validation half, when a `bvft-*` selector is listed.
pub(crate) struct BvftFqeStage;

/// The FQE grid.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct BvftFqeParams {
    /// FQE settings, flow's FQE estimator first.
    pub variants: Vec<FqeVariant>,
}

/// One fit per variant, in order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct BvftFqeArtifact {
    /// `fits[v]`: FQE with `variants[v]`.
    pub fits: Vec<FqeFit>,
}

impl flow_engine::Json for BvftFqeArtifact {}

impl TaskKind for BvftFqeStage {
    const NAME: &'static str = "bvft-fqe";
    const VERSION: &'static str = "1";
    type Params = BvftFqeParams;
    /// The policy, and the subset FQE is fitted on.
    type Inputs = (Dep<Policy>, Dep<Dataset>);
    type Output = BvftFqeArtifact;

    /// Milliseconds (tabular or linear FQE): a cluster run computes it in its
    /// coordinating process.
    fn local(_: &BvftFqeParams) -> bool {
        true
    }

    fn run(
        &self,
        p: BvftFqeParams,
        (policy, data): Self::Inputs,
        ctx: &TaskContext<'_>,
    ) -> Result<BvftFqeArtifact, StageError> {
        if p.variants.is_empty() {
            return Err(StageError::msg("bvft-fqe: no FQE setting"));
        }
        let policy = ctx.get(&policy)?;
        let data = ctx.get_shared(&data)?;
        let fits =
            crate::ope::bvft_fit_variants(&data, &policy, &p.variants).map_err(super::fail)?;
        Ok(BvftFqeArtifact { fits })
    }
}
