use std::collections::BTreeMap;

use flow_cache::{Cache, TaskKey};
use serde::Serialize;

use crate::dag::Dag;
use crate::error::Result;

/// Whether a task must run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum TaskStatus {
    /// A result is recorded in the index.
    Cached,
    /// It will run.
    Pending,
}

/// One row of a plan.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlanEntry {
    /// Task key.
    pub key: TaskKey,
    /// Stage kind.
    pub stage: String,
    /// Readable label.
    pub label: String,
    /// Cached or pending.
    pub status: TaskStatus,
    /// The AH pair the task belongs to, if one.
    pub ah: Option<String>,
}

/// How many of a plan's tasks are cached and pending, in all and per stage kind. Its JSON
/// is `flow plan --json`'s `counts`: `{total, cached, pending, stages: {stage: {cached,
/// pending}}}`.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct PlanCounts {
    /// Every task.
    pub total: usize,
    /// Cached.
    pub cached: usize,
    /// Pending.
    pub pending: usize,
    /// Per stage kind.
    pub stages: BTreeMap<String, StageStatus>,
}

/// A stage kind's cached and pending tasks.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct StageStatus {
    /// Cached.
    pub cached: usize,
    /// Pending.
    pub pending: usize,
}

impl PlanCounts {
    /// Adds the counts of another wave of the same plan (`Dag::after`: no task in both).
    pub fn absorb(&mut self, wave: &PlanCounts) {
        self.total += wave.total;
        self.cached += wave.cached;
        self.pending += wave.pending;
        for (stage, c) in &wave.stages {
            let mine = self.stages.entry(stage.clone()).or_default();
            mine.cached += c.cached;
            mine.pending += c.pending;
        }
    }
}

/// The dry run: every task of a graph and whether it is cached. Reads only the index.
#[derive(Debug, Clone, Serialize)]
pub struct Plan {
    /// Tasks in topological order.
    pub tasks: Vec<PlanEntry>,
    /// How many are cached and pending.
    pub counts: PlanCounts,
}

impl Plan {
    /// Builds the plan of `dag` against `cache`'s index.
    pub fn new(dag: &Dag, cache: &Cache) -> Result<Plan> {
        let keys: Vec<TaskKey> = dag.tasks().map(|t| t.key()).collect();
        Ok(Plan::with_done(dag, &cache.index().done_among(&keys)?))
    }

    /// The plan of `dag` when exactly the tasks in `done` are cached (none, for a cache
    /// that does not exist yet).
    pub fn with_done(dag: &Dag, done: &std::collections::HashSet<TaskKey>) -> Plan {
        let tasks: Vec<PlanEntry> = dag
            .tasks()
            .map(|t| PlanEntry {
                key: t.key(),
                stage: t.stage().to_string(),
                label: t.label.clone(),
                status: if done.contains(&t.key()) {
                    TaskStatus::Cached
                } else {
                    TaskStatus::Pending
                },
                ah: t.ah.clone(),
            })
            .collect();
        let mut counts = PlanCounts {
            total: tasks.len(),
            ..PlanCounts::default()
        };
        for t in &tasks {
            let e = counts.stages.entry(t.stage.clone()).or_default();
            match t.status {
                TaskStatus::Cached => {
                    e.cached += 1;
                    counts.cached += 1;
                }
                TaskStatus::Pending => {
                    e.pending += 1;
                    counts.pending += 1;
                }
            }
        }
        Plan { tasks, counts }
    }
}
