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

/// One row of a plan, borrowing its strings from the graph's task.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PlanEntry<'a> {
    /// Task key.
    pub key: TaskKey,
    /// Stage kind.
    pub stage: &'a str,
    /// Readable label.
    pub label: &'a str,
    /// Cached or pending.
    pub status: TaskStatus,
    /// The AH pair the task belongs to, if one.
    pub ah: Option<&'a str>,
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
pub struct Plan<'a> {
    /// Tasks in topological order.
    pub tasks: Vec<PlanEntry<'a>>,
    /// How many are cached and pending.
    pub counts: PlanCounts,
}

impl Plan<'_> {
    /// Builds the plan of `dag` against `cache`'s index.
    pub fn new<'a>(dag: &'a Dag, cache: &Cache) -> Result<Plan<'a>> {
        let keys: Vec<TaskKey> = dag.tasks().map(|t| t.key()).collect();
        Ok(Plan::with_done(dag, &cache.index().done_among(&keys)?))
    }

    /// The plan of `dag` when exactly the tasks in `done` are cached (none, for a cache
    /// that does not exist yet).
    pub fn with_done<'a>(dag: &'a Dag, done: &std::collections::HashSet<TaskKey>) -> Plan<'a> {
        let tasks: Vec<PlanEntry<'a>> = dag
            .tasks()
            .map(|t| PlanEntry {
                key: t.key(),
                stage: t.stage(),
                label: &t.label,
                status: if done.contains(&t.key()) {
                    TaskStatus::Cached
                } else {
                    TaskStatus::Pending
                },
                ah: t.ah.as_deref(),
            })
            .collect();
        // Counted under the borrowed names; each kind's name is copied once at the end.
        let mut stages: BTreeMap<&str, StageStatus> = BTreeMap::new();
        for t in &tasks {
            let e = stages.entry(t.stage).or_default();
            match t.status {
                TaskStatus::Cached => e.cached += 1,
                TaskStatus::Pending => e.pending += 1,
            }
        }
        let counts = PlanCounts {
            total: tasks.len(),
            cached: stages.values().map(|s| s.cached).sum(),
            pending: stages.values().map(|s| s.pending).sum(),
            stages: stages
                .into_iter()
                .map(|(k, v)| (k.to_string(), v))
                .collect(),
        };
        Plan { tasks, counts }
    }
}
