use flow_engine::{Dep, StageError, Task, TaskContext, TaskKind, TaskTemplate};

use super::artifact::TrueValue;
use super::train::TrainStage;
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
    /// The trained policy.
    type Inputs = Dep<Policy>;
    type Output = TrueValue;

    /// Exact values are milliseconds (a cluster run computes them in its coordinating
    /// process); rollouts are a job of their own.
    fn local(p: &TruthParams) -> bool {
        !matches!(p.truth, Truth::Rollouts(_))
    }

    fn run(
        &self,
        p: TruthParams,
        policy: Dep<Policy>,
        ctx: &TaskContext<'_>,
    ) -> Result<TrueValue, StageError> {
        let policy = ctx.get(&policy)?;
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
        Ok(TrueValue(v))
    }
}

/// The true value of a training's policy.
pub(crate) fn truth_task(
    truth: Truth,
    domain: DomainKind,
    train: &Task<TrainStage>,
) -> flow_engine::Result<Task<TruthStage>> {
    Ok(truth_of(&truth_template(truth, domain)?, train))
}

/// The true-value tasks of a pipeline share their parameters: encoded once.
pub(crate) fn truth_template(
    truth: Truth,
    domain: DomainKind,
) -> flow_engine::Result<TaskTemplate<TruthStage>> {
    TruthStage::template(&TruthParams { truth, domain })
}

/// The true value of a training's policy, from the pipeline's template; labelled and
/// assigned to the training's AH pair.
pub(crate) fn truth_of(
    template: &TaskTemplate<TruthStage>,
    train: &Task<TrainStage>,
) -> Task<TruthStage> {
    let spec = train.spec();
    let label = spec.label.replacen("train ", "truth of ", 1);
    let t = template.task(&train.dep(), label);
    match &spec.ah {
        Some(ah) => t.with_ah(ah.clone()),
        None => t,
    }
}
