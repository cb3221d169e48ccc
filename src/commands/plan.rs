use std::fmt::Write as _;

use flow_engine::why::History;
use flow_engine::{KeySet, Plan, PlanCounts, TaskKey, TaskStatus};

use super::{Failure, Outcome, emit, load_slice, open_existing_cache};
use crate::cli::PlanArgs;

/// `flow plan`: every task with its status; reads the YAML, the data file and the index.
/// A pipeline of several replicates is planned a wave at a time (`pipeline/waves.rs`), as
/// `flow run` runs it: one replicate's graph in memory, the lines in the same order.
pub fn plan(a: PlanArgs) -> Outcome {
    let pipeline = load_slice(&a.pipeline, a.replicates)?;
    let cache = open_existing_cache(&a.cache.cache)?;
    // The index is read on another core while the first wave expands: for a large grid
    // each is a third of the plan.
    let (recorded, history, first, waves) = std::thread::scope(|s| {
        let read = s.spawn(|| read_index(cache.as_ref(), a.why));
        let mut waves = pipeline.waves();
        let first = waves.next();
        let (recorded, history) = read
            .join()
            .unwrap_or_else(|panic| std::panic::resume_unwind(panic))?;
        Ok::<_, Failure>((recorded, history, first, waves))
    })?;
    let mut counts = PlanCounts::default();
    let mut json_tasks = Vec::new();
    for wave in first.into_iter().chain(waves) {
        let wave = wave.map_err(|e| Failure::Other(e.into()))?;
        let mut done: std::collections::HashSet<TaskKey> = wave
            .dag
            .tasks()
            .map(|t| t.key())
            .filter(|k| recorded.contains(k))
            .collect();
        // A data file's (or a script's) bytes are in hand: `flow run` records them before
        // anything runs, and its count of cached tasks includes them; so does this one.
        done.extend(wave.external.iter().map(|x| x.spec.key()));
        let plan = Plan::with_done(&wave.dag, &done);
        let why = |key: &TaskKey| {
            let (h, t) = (history.as_ref()?, wave.dag.get(key)?);
            Some(h.explain(t, &wave.dag))
        };
        let pending_why = |t: &flow_engine::PlanEntry| match t.status {
            TaskStatus::Pending => why(&t.key),
            TaskStatus::Cached => None,
        };
        if a.json {
            for t in &plan.tasks {
                let mut v = serde_json::json!({"key": t.key, "stage": t.stage, "label": t.label, "status": t.status, "ah": t.ah});
                if let Some(r) = pending_why(t) {
                    v["why"] = serde_json::Value::String(r.render(0));
                }
                json_tasks.push(v);
            }
        } else {
            let mut text = String::new();
            for t in &plan.tasks {
                let s = match t.status {
                    TaskStatus::Cached => "cached ",
                    TaskStatus::Pending => "pending",
                };
                // Written in place: a line each for tens of thousands of tasks.
                let _ = writeln!(text, "{s}  {}  {:<9} {}", t.key.short(), t.stage, t.label);
                if let Some(r) = pending_why(t) {
                    text.push_str(&r.render(4));
                }
            }
            emit(&text);
        }
        counts.absorb(&plan.counts);
        drop(plan);
        if pipeline.wave_count() == 1 {
            // Freed by the exit, not node by node.
            super::leak_at_exit(wave);
        }
    }
    if a.json {
        let out = serde_json::json!({"tasks": json_tasks, "counts": counts});
        emit(&(serde_json::to_string_pretty(&out).map_err(|e| Failure::Other(e.into()))? + "\n"));
    } else {
        emit(&format!(
            "{} tasks: {} cached, {} pending\n",
            counts.total, counts.cached, counts.pending
        ));
    }
    super::leak_at_exit(history);
    Ok(crate::exit_code::OK)
}

/// The keys with a recorded result and, for `--why`, what the index remembers of earlier
/// plans; nothing of either without a cache.
fn read_index(
    cache: Option<&flow_cache::Cache>,
    why: bool,
) -> Result<(KeySet<TaskKey>, Option<History>), Failure> {
    let recorded = match cache {
        Some(cache) => cache
            .index()
            .done_keys()
            .map_err(|e| Failure::Other(e.into()))?,
        None => KeySet::default(),
    };
    let history = match (cache, why) {
        (Some(cache), true) => {
            Some(History::from_index(cache.index()).map_err(|e| Failure::Other(e.into()))?)
        }
        (None, true) => Some(History::default()),
        (_, false) => None,
    };
    Ok((recorded, history))
}
