use std::collections::{HashMap, HashSet};

use flow_engine::TaskKey;

use super::{Failure, Outcome, load_pipeline, open_existing_cache};
use crate::cli::GcArgs;

/// Objects younger than this are never removed: a concurrent run may have stored one and
/// not yet recorded it (storing bytes that already exist touches them, so this holds for
/// deduplicated objects too).
const GRACE: std::time::Duration = std::time::Duration::from_secs(600);

/// `flow gc PIPELINE...`: keep the results of every task the pipelines plan, plus the
/// run-time tasks their retrain results point to, plus everything a live `flow run` holds
/// and everything recorded since gc started; drop every other result and every artifact
/// no kept result names.
pub fn gc(a: GcArgs) -> Outcome {
    // Anything recorded from now on is kept, whoever recorded it.
    let since = flow_cache::now();
    let Some(cache) = open_existing_cache(&a.cache.cache)? else {
        println!("no cache at {}", a.cache.cache.display());
        return Ok(crate::exit_code::OK);
    };
    if cache.is_read_only() {
        return Err(Failure::BadInput(format!(
            "error: the cache {} is read-only; gc needs to write to it",
            a.cache.cache.display()
        )));
    }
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
        if let Ok(bytes) = cache.get(&r.artifact)
            && let Ok(rr) = serde_json::from_slice::<flow_stages::stage::RetrainResult>(&bytes)
            && let Ok(k) = rr.policy_task.parse::<TaskKey>()
        {
            dynamic.insert(k);
        }
    }
    // Every registered task's inputs: a live run also holds what is computed from it.
    let mut inputs: HashMap<TaskKey, Vec<TaskKey>> = HashMap::new();
    for t in index.all_tasks().map_err(anyhow::Error::from)? {
        if let Ok(spec) = flow_engine::TaskSpec::from_row(&t) {
            if spec.fingerprint.inputs.iter().any(|i| dynamic.contains(i))
                && spec.stage() == "truth"
            {
                dynamic.insert(spec.key());
            }
            inputs.insert(spec.key(), spec.fingerprint.inputs.clone());
        }
    }
    keep.extend(dynamic);
    // One transaction decides: live runs' root sets are read in it, so a run either
    // registered before (and is spared) or registers after (and sees what is gone).
    let forgotten = index
        .forget_unreachable(&keep, &inputs, since)
        .map_err(anyhow::Error::from)?;
    // Artifacts named by any result now, including ones recorded since the snapshot above.
    let kept_artifacts: HashSet<_> = index
        .all_results()
        .map_err(anyhow::Error::from)?
        .into_iter()
        .map(|r| r.artifact)
        .collect();
    let now = std::time::SystemTime::now();
    let mut freed = 0u64;
    let mut removed = 0;
    // Regular files in real shard directories only: a symbolic link in `objects/` is
    // never followed (the store says so), so nothing outside the cache is deleted.
    let store = cache.store();
    for object in store.objects_on_disk().map_err(anyhow::Error::from)? {
        if kept_artifacts.contains(&object.hash) {
            continue;
        }
        // Stored but perhaps not yet recorded: unknown age counts as young.
        let young = collectable_from(object.modified, now).is_none_or(|at| at > now);
        // Deleted only if untouched since it was listed: a run storing the same bytes
        // again touches the file.
        if !young && store.remove_listed(&object).map_err(anyhow::Error::from)? {
            freed += object.size;
            removed += 1;
        }
    }
    println!(
        "dropped {} results and {removed} artifacts ({:.1} MiB)",
        forgotten.dropped,
        freed as f64 / 1048576.0
    );
    if forgotten.held > 0 {
        println!(
            "kept {} results that {} live run(s) hold or that were recorded while gc ran",
            forgotten.held, forgotten.live_runs
        );
    }
    Ok(crate::exit_code::OK)
}

/// When an object no result names may be deleted: [`GRACE`] after it was last
/// modified. A modification time more than the grace in the future (a clock set wrong,
/// a copy that kept a bad time) counts as old, or it would pin its bytes for as long as
/// it lies. `None`: no time known, so never (a file written now might have no time).
fn collectable_from(
    modified: Option<std::time::SystemTime>,
    now: std::time::SystemTime,
) -> Option<std::time::SystemTime> {
    let t = modified?;
    if t > now + GRACE {
        Some(now)
    } else {
        Some(t + GRACE)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::{Duration, SystemTime};

    #[test]
    fn a_far_future_modification_time_counts_as_old() {
        let now = SystemTime::UNIX_EPOCH + Duration::from_secs(2_000_000_000);
        let at = |t| collectable_from(Some(t), now);
        assert_eq!(at(now), Some(now + GRACE));
        assert_eq!(at(now - GRACE * 2), Some(now - GRACE));
        // Ahead by less than the grace (another host's clock): young a while longer.
        assert_eq!(at(now + GRACE / 2), Some(now + GRACE / 2 + GRACE));
        // Further ahead: collectable now.
        assert_eq!(at(now + GRACE * 100), Some(now));
        assert_eq!(collectable_from(None, now), None);
    }
}
