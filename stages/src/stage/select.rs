use flow_engine::{Stage, StageError, TaskContext};
use serde::Deserialize;

use super::artifact::{ScoresArtifact, SelectArtifact};
use crate::select::Selector;

/// One selector's choice from the score table.
pub(crate) struct SelectStage;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Params {
    selector: String,
}

impl Stage for SelectStage {
    fn kind(&self) -> &'static str {
        super::kinds::SELECT.0
    }
    fn version(&self) -> &'static str {
        super::kinds::SELECT.1
    }
    fn run(&self, ctx: &TaskContext<'_>) -> Result<Vec<u8>, StageError> {
        let p: Params = ctx.params()?;
        let scores: ScoresArtifact = ctx.input_json(0)?;
        let selector: Selector = p.selector.parse().map_err(super::fail)?;
        let choice = selector.select(&scores.table).map_err(super::fail)?;
        let config = scores
            .configs
            .get(&choice.ah.0)
            .ok_or_else(|| StageError::msg(format!("no configuration for `{}`", choice.ah)))?;
        super::to_json(&SelectArtifact {
            selector: p.selector,
            ah: choice.ah.0.clone(),
            algo: config["algo"].as_str().unwrap_or_default().to_string(),
            params: config["params"].clone(),
            score: choice.score,
        })
    }
}
