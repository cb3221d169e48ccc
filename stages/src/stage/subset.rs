use flow_engine::{Stage, StageError, TaskContext};
use serde::Deserialize;

use super::artifact::SplitArtifact;
use crate::data::Dataset;

/// One side of a split, materialised as a dataset so train and evaluate read one input.
pub(crate) struct SubsetStage;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Params {
    side: String,
    #[serde(default)]
    fold: usize,
}

impl Stage for SubsetStage {
    fn kind(&self) -> &'static str {
        super::kinds::SUBSET.0
    }
    fn version(&self) -> &'static str {
        super::kinds::SUBSET.1
    }
    fn run(&self, ctx: &TaskContext<'_>) -> Result<Vec<u8>, StageError> {
        let data: Dataset = ctx.input_json(0)?;
        let p: Params = ctx.params()?;
        if p.side == "all" {
            return super::to_json(&data);
        }
        let split: SplitArtifact = ctx.input_json(1)?;
        let ids: Vec<u32> = match (&split, p.side.as_str()) {
            (SplitArtifact::Rrs { train, .. }, "train") => train.clone(),
            (SplitArtifact::Rrs { valid, .. }, "valid") => valid.clone(),
            (SplitArtifact::Cv { folds }, "fold") => folds.get(p.fold).cloned().unwrap_or_default(),
            (SplitArtifact::Cv { folds }, "complement") => {
                let mut v: Vec<u32> = folds
                    .iter()
                    .enumerate()
                    .filter(|(j, _)| *j != p.fold)
                    .flat_map(|(_, f)| f.iter().copied())
                    .collect();
                v.sort_unstable();
                v
            }
            _ => {
                return Err(StageError::msg(format!(
                    "side `{}` does not fit this split",
                    p.side
                )));
            }
        };
        if ids.is_empty() {
            return Err(StageError::msg("empty subset"));
        }
        super::to_json(&data.subset(&ids))
    }
}
