use flow_engine::why::History;
use flow_engine::{Plan, TaskStatus};

use super::{Failure, Outcome, emit, load_slice, open_existing_cache};
use crate::cli::PlanArgs;

/// `flow plan`: every task with its status; reads the YAML, the data file and the index.
pub fn plan(a: PlanArgs) -> Outcome {
    let pipeline = load_slice(&a.pipeline, a.replicates)?;
    let expanded = pipeline.expand().map_err(|e| Failure::Other(e.into()))?;
    let cache = open_existing_cache(&a.cache.cache)?;
    let keys: Vec<flow_engine::TaskKey> = expanded.dag.tasks().map(|t| t.key()).collect();
    let mut done = match &cache {
        Some(cache) => cache
            .index()
            .done_among(&keys)
            .map_err(|e| Failure::Other(e.into()))?,
        None => Default::default(),
    };
    // A data file's (or a script's) bytes are in hand: `flow run` records them before
    // anything runs, and its count of cached tasks includes them; so does this one.
    done.extend(expanded.external.iter().map(|x| x.spec.key()));
    let plan = Plan::with_done(&expanded.dag, &done);
    let history = match (&cache, a.why) {
        (Some(cache), true) => {
            Some(History::from_index(cache.index()).map_err(|e| Failure::Other(e.into()))?)
        }
        (None, true) => Some(History::default()),
        (_, false) => None,
    };
    let why = |key: &flow_engine::TaskKey| {
        let (h, t) = (history.as_ref()?, expanded.dag.get(key)?);
        Some(h.explain(t, &expanded.dag))
    };
    if a.json {
        let tasks: Vec<serde_json::Value> = plan
            .tasks
            .iter()
            .map(|t| {
                let mut v = serde_json::json!({"key": t.key, "stage": t.stage, "label": t.label, "status": t.status, "ah": t.ah});
                if t.status == TaskStatus::Pending
                    && let Some(r) = why(&t.key)
                {
                    v["why"] = serde_json::Value::String(r.render(0));
                }
                v
            })
            .collect();
        let out = serde_json::json!({"tasks": tasks, "counts": plan.counts});
        emit(&(serde_json::to_string_pretty(&out).map_err(|e| Failure::Other(e.into()))? + "\n"));
    } else {
        let mut text = String::new();
        for t in &plan.tasks {
            let s = match t.status {
                TaskStatus::Cached => "cached ",
                TaskStatus::Pending => "pending",
            };
            text.push_str(&format!(
                "{s}  {}  {:<9} {}\n",
                t.key.short(),
                t.stage,
                t.label
            ));
            if t.status == TaskStatus::Pending
                && let Some(r) = why(&t.key)
            {
                text.push_str(&r.render(4));
            }
        }
        text.push_str(&format!(
            "{} tasks: {} cached, {} pending\n",
            plan.counts["total"], plan.counts["cached"], plan.counts["pending"]
        ));
        emit(&text);
    }
    super::leak_at_exit((expanded, plan, history));
    Ok(crate::exit_code::OK)
}
