use std::collections::HashSet;

use flow_engine::TaskKey;

use super::{Failure, Outcome, load_pipeline, open_existing_cache};
use crate::cli::GcArgs;

/// Objects younger than this are never removed: a concurrent run may have stored one and
/// not yet recorded it.
const GRACE: std::time::Duration = std::time::Duration::from_secs(600);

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
    // A run may be writing right now: keep every artifact recorded since the snapshot above
    // and every object younger than the grace period (stored, but perhaps not yet recorded).
    let now = std::time::SystemTime::now();
    kept_artifacts.extend(
        index
            .all_results()
            .map_err(anyhow::Error::from)?
            .into_iter()
            .map(|r| r.artifact),
    );
    let mut freed = 0u64;
    let mut removed = 0;
    for (hash, size) in cache.store().list().map_err(anyhow::Error::from)? {
        if kept_artifacts.contains(&hash) {
            continue;
        }
        let young = std::fs::metadata(cache.store().path_of(&hash))
            .and_then(|m| m.modified())
            .map(|t| now.duration_since(t).map(|d| d < GRACE).unwrap_or(true))
            .unwrap_or(true);
        if !young {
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
