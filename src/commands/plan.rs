use flow_engine::{Plan, TaskStatus};

use super::{Failure, Outcome, emit, load_pipeline, open_existing_cache};
use crate::cli::PlanArgs;

/// `flow plan`: every task with its status; reads the YAML, the data file and the index.
pub fn plan(a: PlanArgs) -> Outcome {
    let pipeline = load_pipeline(&a.pipeline)?;
    let expanded = pipeline.expand().map_err(|e| Failure::Other(e.into()))?;
    let plan = match open_existing_cache(&a.cache.cache)? {
        Some(cache) => Plan::new(&expanded.dag, &cache).map_err(|e| Failure::Other(e.into()))?,
        None => Plan::with_done(&expanded.dag, &Default::default()),
    };
    if a.json {
        let tasks: Vec<serde_json::Value> = plan
            .tasks
            .iter()
            .map(|t| serde_json::json!({"key": t.key, "stage": t.stage, "label": t.label, "status": t.status, "ah": t.ah}))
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
        }
        text.push_str(&format!(
            "{} tasks: {} cached, {} pending\n",
            plan.counts["total"], plan.counts["cached"], plan.counts["pending"]
        ));
        emit(&text);
    }
    Ok(crate::exit_code::OK)
}
