use flow_engine::{Stage, StageError, TaskContext};
use serde::Deserialize;

use crate::data::{DomainKind, Policy};
use crate::pipeline::Truth;

/// The true value of a trained policy: exact dynamic programming on the simulator's model,
/// or the mean return of seeded rollouts.
pub(crate) struct TruthStage;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Params {
    truth: Truth,
    domain: DomainKind,
}

impl Stage for TruthStage {
    fn kind(&self) -> &'static str {
        super::kinds::TRUTH.0
    }
    fn version(&self) -> &'static str {
        super::kinds::TRUTH.1
    }
    fn run(&self, ctx: &TaskContext<'_>) -> Result<Vec<u8>, StageError> {
        let p: Params = ctx.params()?;
        let policy: Policy = ctx.input_json(0)?;
        let v: Option<f64> = match p.truth {
            Truth::None => None,
            Truth::Exact => {
                Some(super::bridge::exact_value(p.domain, &policy).map_err(super::fail)?)
            }
            Truth::Rollouts(n) => Some(
                super::bridge::rollout_value(p.domain, &policy, n, ctx.seed())
                    .map_err(super::fail)?,
            ),
        };
        super::to_json(&v)
    }
}
