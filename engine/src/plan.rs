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

/// The dry run: every task of a graph and whether it is cached. Reads only the index.
#[derive(Debug, Clone, Serialize)]
pub struct Plan {
    /// Tasks in topological order.
    pub tasks: Vec<PlanEntry>,
    /// Counts: `total`, `cached`, `pending`, and per stage `{stage: {cached, pending}}`.
    pub counts: BTreeMap<String, serde_json::Value>,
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
        let mut per_stage: BTreeMap<String, (usize, usize)> = BTreeMap::new();
        for t in &tasks {
            let e = per_stage.entry(t.stage.clone()).or_default();
            match t.status {
                TaskStatus::Cached => e.0 += 1,
                TaskStatus::Pending => e.1 += 1,
            }
        }
        let cached = tasks
            .iter()
            .filter(|t| t.status == TaskStatus::Cached)
            .count();
        let mut counts = BTreeMap::new();
        counts.insert("total".into(), tasks.len().into());
        counts.insert("cached".into(), cached.into());
        counts.insert("pending".into(), (tasks.len() - cached).into());
        let stages: serde_json::Map<String, serde_json::Value> = per_stage
            .into_iter()
            .map(|(s, (c, p))| (s, serde_json::json!({"cached": c, "pending": p})))
            .collect();
        counts.insert("stages".into(), serde_json::Value::Object(stages));
        Plan { tasks, counts }
    }
}
