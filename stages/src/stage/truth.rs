use flow_engine::{Dep, StageError, Task, TaskContext, TaskKind, TaskTemplate};

use super::artifact::TrueValue;
use super::train::TrainStage;
use serde::{Deserialize, Serialize};

use crate::data::{DomainKind, Policy};
use crate::sim::Truth;

/// The true value of a trained policy: exact dynamic programming on the simulator's model,
/// or the mean return of seeded rollouts. Every policy is rolled out on one fixed set of
/// seeds ([`ROLLOUT_SEED`]: episode `i` is ChaCha stream `i` of it), common random
/// numbers: two policies' values differ by what the policies do, not by their draws, and
/// two trainings that learned the same policy get the very same value.
pub(crate) struct TruthStage;

/// The seed of every rollout true value (version 1 seeded each task by its own key).
pub(crate) const ROLLOUT_SEED: u64 = 0;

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
    const VERSION: &'static str = "2";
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
                super::bridge::rollout_value(p.domain, &policy, n, ROLLOUT_SEED)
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

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use flow_engine::{Cache, Dag, Executor, LocalExecutor, NullReporter, Runner};

    use super::*;
    use crate::algo::AlgoConfig;
    use crate::stage::TrainParams;
    use crate::stage::dataset::{DatasetInputs, DatasetParams, DatasetStage};
    use crate::stage::train::train_task;

    /// Common random numbers (issue 24): the rollouts of every policy use one seed set, so
    /// the same TutorBot policy, recorded as the output of two different trainings (two
    /// keys), gets bit-identical rollout values; and a different policy is rolled out on
    /// the same students (its difference from the first is far below the two values'
    /// independent noise).
    #[test]
    fn every_policy_is_rolled_out_on_the_same_seeds() {
        let data = DatasetStage::task(
            &DatasetParams::Simulate {
                env: DomainKind::Tutorbot,
                trajectories: 4,
                policy: crate::stage::dataset::BehaviorPolicy::Uniform,
                epsilon: 0.0,
                seed: 0,
                optimal_episodes: None,
                replicate: 0,
            },
            &DatasetInputs::default(),
            "data",
        )
        .unwrap();
        let mut dag = Dag::new();
        let data = dag.add_task(data).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let runner = Runner::new(
            Arc::new(Cache::open(dir.path()).unwrap()),
            Arc::new(crate::stage::registry()),
            Arc::new(NullReporter),
        );
        let policies = [
            crate::sim::tutorbot::uniform_policy(),
            crate::sim::tutorbot::uniform_policy(),
            crate::sim::tutorbot::near_optimal_policy(),
        ];
        let mut truths = Vec::new();
        for (epochs, policy) in [1u32, 2, 3].into_iter().zip(&policies) {
            let params = serde_json::json!({ "epochs": epochs });
            let algo = AlgoConfig::from_params("bc", params.as_object().unwrap()).unwrap();
            let p = TrainParams {
                algo,
                files: Vec::new(),
                seed: 0,
            };
            let tasks = train_task(&p, data, "data").unwrap();
            if let Some(fit) = tasks.pretrain {
                dag.add_task(fit).unwrap();
            }
            let train = tasks.train;
            // The training's output, recorded as if it had run.
            runner
                .ingest(train.spec(), &serde_json::to_vec(policy).unwrap())
                .unwrap();
            let t = truth_task(Truth::Rollouts(2000), DomainKind::Tutorbot, &train).unwrap();
            dag.add_task(train).unwrap();
            truths.push(dag.add_task(t).unwrap());
        }
        let summary = LocalExecutor::builder()
            .jobs(1)
            .build()
            .execute(&dag, &runner)
            .unwrap();
        assert!(summary.failures.is_empty(), "{:?}", summary.failures);
        let values: Vec<f64> = truths
            .iter()
            .map(|d| {
                let b = runner.cached_artifact(&d.key(), "truth").unwrap().unwrap();
                serde_json::from_slice::<TrueValue>(&b).unwrap().0.unwrap()
            })
            .collect();
        assert_ne!(truths[0].key(), truths[1].key());
        assert_eq!(values[0].to_bits(), values[1].to_bits(), "{values:?}");
        let seeded =
            |p: &Policy| crate::sim::tutorbot::rollout_value(p, 2000, ROLLOUT_SEED).unwrap();
        assert_eq!(values[0], seeded(&policies[0]));
        assert_eq!(values[2], seeded(&policies[2]));
    }
}
