use std::collections::HashSet;

use flow_engine::TaskKey;

use super::{Failure, Outcome, load_pipeline, open_existing_cache};
use crate::cli::GcArgs;

/// `flow gc PIPELINE...`: keep the results of every task the pipelines plan, plus the
/// run-time tasks their retrain results point to; drop every other result and every
/// artifact no kept result names.
pub fn gc(a: GcArgs) -> Outcome {
    let Some(cache) = open_existing_cache(&a.cache.cache)? else {
        println!("no cache at {}", a.cache.cache.display());
        return Ok(crate::exit_code::OK);
    };
    let mut keep: HashSet<TaskKey> = HashSet::new();
    for p in &a.pipelines {
        let pipeline = load_pipeline(p)?;
        let expanded = pipeline.expand().map_err(|e| Failure::Other(e.into()))?;
        keep.extend(expanded.dag.tasks().map(|t| t.key()));
    }
    let index = cache.index();
    let results = index.all_results().map_err(anyhow::Error::from)?;
    // Trainings on all data asked for at run time, and the truth tasks that read them.
    let mut dynamic: HashSet<TaskKey> = HashSet::new();
    for r in results
        .iter()
        .filter(|r| r.stage == "retrain" && keep.contains(&r.key))
    {
        if let Ok(bytes) = cache.store().get(&r.artifact)
            && let Ok(rr) = serde_json::from_slice::<flow_stages::stage::RetrainResult>(&bytes)
            && let Ok(k) = rr.policy_task.parse::<TaskKey>()
        {
            dynamic.insert(k);
        }
    }
    for t in index.all_tasks().map_err(anyhow::Error::from)? {
        if let Ok(spec) = flow_engine::TaskSpec::from_row(&t)
            && spec.fingerprint.inputs.iter().any(|i| dynamic.contains(i))
            && spec.stage() == "truth"
        {
            dynamic.insert(spec.key());
        }
    }
    keep.extend(dynamic);
    let mut dropped = 0;
    let mut kept_artifacts = HashSet::new();
    for r in &results {
        if keep.contains(&r.key) {
            kept_artifacts.insert(r.artifact);
        } else {
            index.forget(&r.key).map_err(anyhow::Error::from)?;
            dropped += 1;
        }
    }
    let mut freed = 0u64;
    let mut removed = 0;
    for (hash, size) in cache.store().list().map_err(anyhow::Error::from)? {
        if !kept_artifacts.contains(&hash) {
            cache.store().remove(&hash).map_err(anyhow::Error::from)?;
            freed += size;
            removed += 1;
        }
    }
    println!(
        "dropped {dropped} results and {removed} artifacts ({:.1} MiB)",
        freed as f64 / 1048576.0
    );
    Ok(crate::exit_code::OK)
}
