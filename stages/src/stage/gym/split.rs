use flow_engine::{Dep, StageError, TaskContext, TaskKind};

use crate::data::Episodes;
use crate::stage::artifact::SplitArtifact;
use crate::stage::split::{SplitParams, split_ids};

/// A random split or an M-fold partition of a continuous-control dataset's episodes,
/// numbered from 0: the tabular split's procedure and parameters, on episodes.
pub(crate) struct GymSplitStage;

impl TaskKind for GymSplitStage {
    const NAME: &'static str = "gym-split";
    const VERSION: &'static str = "1";
    type Params = SplitParams;
    /// The dataset.
    type Inputs = Dep<Episodes>;
    type Output = SplitArtifact;

    /// Milliseconds: run in the coordinator of a cluster run.
    fn local(_: &Self::Params) -> bool {
        true
    }

    fn run(
        &self,
        p: SplitParams,
        data: Dep<Episodes>,
        ctx: &TaskContext<'_>,
    ) -> Result<SplitArtifact, StageError> {
        let data = ctx.get_shared(&data)?;
        let ids = (0..data.len() as u32).collect();
        split_ids(ids, &p, &mut ctx.rng())
    }
}
