use flow_engine::{Dep, StageError, TaskContext, TaskKind};

use crate::data::Episodes;
use crate::stage::artifact::SplitArtifact;
use crate::stage::coverage::{Coverage, CoverageParams, coverage_of};

/// How many best-return episodes each half of an RRS split holds (Theorem 1's success),
/// as the tabular `coverage` counts trajectories. With real-valued returns the best is
/// mostly one episode, and the report then shows no split failure. Its keys also seed the
/// figure procedure's draws, as the tabular coverage's do.
pub(crate) struct GymCoverageStage;

impl TaskKind for GymCoverageStage {
    const NAME: &'static str = "gym-coverage";
    const VERSION: &'static str = "1";
    type Params = CoverageParams;
    /// The dataset and one of its RRS splits.
    type Inputs = (Dep<Episodes>, Dep<SplitArtifact>);
    type Output = Coverage;

    /// Milliseconds: run in the coordinator of a cluster run.
    fn local(_: &Self::Params) -> bool {
        true
    }

    fn run(
        &self,
        _p: CoverageParams,
        (data, split): Self::Inputs,
        ctx: &TaskContext<'_>,
    ) -> Result<Coverage, StageError> {
        let data = ctx.get_shared(&data)?;
        let SplitArtifact::Rrs { train, valid } = ctx.get(&split)? else {
            return Err(StageError::msg("coverage reads an RRS split"));
        };
        let returns: Vec<(u32, f64)> = data
            .returns()
            .into_iter()
            .enumerate()
            .map(|(i, r)| (i as u32, r))
            .collect();
        Ok(coverage_of(&returns, &train, &valid))
    }
}
