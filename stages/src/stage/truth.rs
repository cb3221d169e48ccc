use flow_engine::{StageError, TaskContext, TaskKind, TaskSpec, TaskTemplate};
use serde::{Deserialize, Serialize};

use crate::data::{DomainKind, Policy};
use crate::sim::Truth;

/// The true value of a trained policy: exact dynamic programming on the simulator's model,
/// or the mean return of seeded rollouts.
pub(crate) struct TruthStage;

/// How, and in which simulator.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct TruthParams {
    /// Exact, rollouts or none.
    pub truth: Truth,
    /// The simulator.
    pub domain: DomainKind,
}

impl TaskKind for TruthStage {
    const NAME: &'static str = "truth";
    const VERSION: &'static str = "1";
    type Params = TruthParams;

    fn run(&self, p: TruthParams, ctx: &TaskContext<'_>) -> Result<Vec<u8>, StageError> {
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

/// The true-value task of a trained policy.
pub fn truth_task(
    truth: Truth,
    domain: DomainKind,
    train: &TaskSpec,
) -> flow_engine::Result<TaskSpec> {
    Ok(truth_of(&truth_template(truth, domain)?, train))
}

/// The parameters of every true-value task of a pipeline, for [`truth_of`].
pub fn truth_template(truth: Truth, domain: DomainKind) -> flow_engine::Result<TaskTemplate> {
    TruthStage::template(&TruthParams { truth, domain })
}

/// The true-value task of a trained policy, from [`truth_template`].
pub fn truth_of(template: &TaskTemplate, train: &TaskSpec) -> TaskSpec {
    let label = train.label.replacen("train ", "truth of ", 1);
    let mut t = template.task(vec![train.key()], label);
    t.ah = train.ah.clone();
    t
}
