use flow_engine::{Dep, StageError, TaskContext, TaskKind};
use serde::{Deserialize, Serialize};

use super::artifact::{ScoresArtifact, SelectArtifact};
use crate::select::Selector;

/// One selector's choice from the score table. Ties are drawn from the task's own stream
/// (seeded by its key), never settled by the spelling of the ids.
pub(crate) struct SelectStage;

/// Which selector.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct SelectParams {
    /// The selection procedure.
    pub selector: Selector,
}

impl TaskKind for SelectStage {
    const NAME: &'static str = "select";
    const VERSION: &'static str = "3";
    type Params = SelectParams;
    /// The score table.
    type Inputs = Dep<ScoresArtifact>;
    type Output = SelectArtifact;

    /// Milliseconds: a cluster run computes it in its coordinating process.
    fn local(_: &SelectParams) -> bool {
        true
    }

    fn run(
        &self,
        p: SelectParams,
        scores: Dep<ScoresArtifact>,
        ctx: &TaskContext<'_>,
    ) -> Result<SelectArtifact, StageError> {
        let scores = ctx.get(&scores)?;
        let choice = p
            .selector
            .select(&scores.table, &mut ctx.rng())
            .map_err(super::fail)?;
        let config = scores
            .configs
            .get(&choice.ah.0)
            .ok_or_else(|| StageError::msg(format!("no configuration for `{}`", choice.ah)))?;
        Ok(SelectArtifact {
            selector: p.selector,
            ah: choice.ah,
            choice: config.0.clone(),
            score: choice.score,
            tied: choice.tied,
        })
    }
}
