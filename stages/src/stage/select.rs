use flow_engine::{StageError, TaskContext, TaskKind};
use serde::{Deserialize, Serialize};

use super::artifact::{ScoresArtifact, SelectArtifact};
use crate::select::Selector;

/// One selector's choice from the score table. Ties are drawn from the task's own stream
/// (seeded by its key), never settled by the spelling of the ids.
pub(crate) struct SelectStage;

/// Which selector. Input: the score table.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct SelectParams {
    /// The selection procedure.
    pub selector: Selector,
}

impl TaskKind for SelectStage {
    const NAME: &'static str = "select";
    const VERSION: &'static str = "2";
    type Params = SelectParams;

    fn run(&self, p: SelectParams, ctx: &TaskContext<'_>) -> Result<Vec<u8>, StageError> {
        let scores: ScoresArtifact = ctx.input_json(0)?;
        let choice = p
            .selector
            .select(&scores.table, &mut ctx.rng())
            .map_err(super::fail)?;
        let config = scores
            .configs
            .get(&choice.ah.0)
            .ok_or_else(|| StageError::msg(format!("no configuration for `{}`", choice.ah)))?;
        super::to_json(&SelectArtifact {
            selector: p.selector.to_string(),
            ah: choice.ah.0.clone(),
            algo: config["algo"].as_str().unwrap_or_default().to_string(),
            params: config["params"].clone(),
            files: serde_json::from_value(config["files"].clone())
                .map_err(|e| StageError::wrap("the chosen pair's files", e))?,
            score: choice.score,
            tied: choice.tied,
        })
    }
}
