use flow_engine::{Dep, StageError, TaskContext, TaskKind};

use crate::data::Episodes;
use crate::stage::artifact::SplitArtifact;
use crate::stage::subset::{SubsetParams, side_ids};

/// One side of a split of a continuous-control dataset: the episodes file a training or
/// an evaluation reads, as the worker (or a user's trainer) gets it.
pub(crate) struct GymSubsetStage;

impl TaskKind for GymSubsetStage {
    const NAME: &'static str = "gym-subset";
    const VERSION: &'static str = "1";
    /// Which side (never `all`: the dataset itself is the all-data subset).
    type Params = SubsetParams;
    /// The dataset and the split.
    type Inputs = (Dep<Episodes>, Dep<SplitArtifact>);
    type Output = Episodes;

    /// Milliseconds: run in the coordinator of a cluster run.
    fn local(_: &Self::Params) -> bool {
        true
    }

    fn run(
        &self,
        p: SubsetParams,
        (data, split): Self::Inputs,
        ctx: &TaskContext<'_>,
    ) -> Result<Episodes, StageError> {
        let data = ctx.get_shared(&data)?;
        let ids = side_ids(&ctx.get(&split)?, p)?;
        data.subset(&ids).map_err(super::super::fail)
    }
}
