use flow_engine::{Dep, Inputs, KeyReader, StageError, TaskContext, TaskKey, TaskKind};
use serde::{Deserialize, Serialize};

use super::artifact::SplitArtifact;
use crate::data::Dataset;

/// One side of a split, materialised as a dataset so train and evaluate read one input.
pub(crate) struct SubsetStage;

/// Which side. Inputs: the dataset, then (except for `all`) the split.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "side", rename_all = "lowercase", deny_unknown_fields)]
pub(crate) enum SubsetParams {
    /// Every trajectory.
    All,
    /// The train half of an RRS split.
    Train,
    /// The validation half of an RRS split.
    Valid,
    /// Fold `fold` of an M-fold partition.
    Fold {
        /// 0-based fold.
        fold: usize,
    },
    /// Every fold but `fold`.
    Complement {
        /// 0-based fold.
        fold: usize,
    },
}

impl TaskKind for SubsetStage {
    const NAME: &'static str = "subset";
    const VERSION: &'static str = "1";
    type Params = SubsetParams;
    type Inputs = SubsetInputs;
    type Output = Dataset;

    /// Milliseconds: a cluster run computes it in its coordinating process.
    fn local(_: &SubsetParams) -> bool {
        true
    }

    fn run(
        &self,
        p: SubsetParams,
        inputs: SubsetInputs,
        ctx: &TaskContext<'_>,
    ) -> Result<Dataset, StageError> {
        let data: Dataset = ctx.get(&inputs.data)?;
        let Some(split) = inputs.split else {
            return Ok(data);
        };
        let split = ctx.get(&split)?;
        let ids = side_ids(&split, p)?;
        Ok(data.subset(&ids))
    }
}

/// The trajectory ids of side `p` of `split`; an empty side is an error. Shared with the
/// continuous-control subsets (`gym-subset`).
pub(crate) fn side_ids(split: &SplitArtifact, p: SubsetParams) -> Result<Vec<u32>, StageError> {
    let ids: Vec<u32> = match (split, p) {
        (SplitArtifact::Rrs { train, .. }, SubsetParams::Train) => train.clone(),
        (SplitArtifact::Rrs { valid, .. }, SubsetParams::Valid) => valid.clone(),
        (SplitArtifact::Cv { folds }, SubsetParams::Fold { fold }) => {
            folds.get(fold).cloned().ok_or_else(|| {
                StageError::msg(format!("fold {fold} of a {}-fold partition", folds.len()))
            })?
        }
        (SplitArtifact::Cv { folds }, SubsetParams::Complement { fold }) => {
            let mut v: Vec<u32> = folds
                .iter()
                .enumerate()
                .filter(|(j, _)| *j != fold)
                .flat_map(|(_, f)| f.iter().copied())
                .collect();
            v.sort_unstable();
            v
        }
        (_, side) => {
            return Err(StageError::msg(format!(
                "side {side:?} does not fit this split"
            )));
        }
    };
    if ids.is_empty() {
        return Err(StageError::msg("empty subset"));
    }
    Ok(ids)
}

/// What a subset reads: the dataset, and the split it is a side of (none for `all`).
#[derive(Debug, Clone, Copy)]
pub(crate) struct SubsetInputs {
    /// The whole dataset.
    pub data: Dep<Dataset>,
    /// The split, unless the side is `all`.
    pub split: Option<Dep<SplitArtifact>>,
}

impl Inputs<SubsetParams> for SubsetInputs {
    fn keys(&self, out: &mut Vec<TaskKey>) {
        out.push(self.data.key());
        out.extend(self.split.map(|d| d.key()));
    }
    fn read(p: &SubsetParams, r: &mut KeyReader<'_>) -> Result<Self, String> {
        Ok(SubsetInputs {
            data: r.dep()?,
            split: r.dep_if(*p != SubsetParams::All)?,
        })
    }
}
