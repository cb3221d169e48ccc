use std::collections::{HashMap, HashSet};
use std::time::{Duration, SystemTime};

use flow_cache::{ContentHash, ResultRow, StoredObject};
use flow_engine::{Cache, TaskKey};

use super::{Failure, Outcome, load_pipeline, open_existing_cache, outln};
use crate::cli::GcArgs;
use crate::clock::{duration, timestamp};

/// Objects younger than this are never removed: a concurrent run may have stored one and
/// not yet recorded it (storing bytes that already exist touches them, so this holds for
/// deduplicated objects too).
const GRACE: Duration = Duration::from_secs(600);

/// `flow gc PIPELINE...`: keep the results of every task the pipelines plan, plus the
/// run-time tasks their retrain results point to, plus everything a live `flow run` holds
/// and everything recorded since gc started; drop every other result and every artifact
/// no kept result names. With `--dry-run`, say what that would drop and change nothing.
pub fn gc(a: GcArgs) -> Outcome {
    // Anything recorded from now on is kept, whoever recorded it.
    let since = flow_cache::now();
    let Some(cache) = open_existing_cache(&a.cache.cache)? else {
        outln!("no cache at {}", a.cache.cache.display());
        return Ok(crate::exit_code::OK);
    };
    if cache.is_read_only() && !a.dry_run {
        return Err(Failure::BadInput(format!(
            "error: the cache {} is read-only; gc needs to write to it",
            a.cache.cache.display()
        )));
    }
    let (keep, inputs) = kept_tasks(&cache, &a)?;
    let code = if a.dry_run {
        dry_run(&cache, &keep, &inputs, since)
    } else {
        collect(&cache, &keep, &inputs, since)
    }?;
    for dir in stale_results(&a.out, &keep) {
        let verb = if a.dry_run {
            "would no longer be"
        } else {
            "is no longer"
        };
        outln!(
            "{}/ may now be stale: the plan its run.json names {verb} cached (gc never \
             deletes a results folder; remove it yourself if you no longer need it)",
            dir.display()
        );
    }
    Ok(code)
}

/// The folders under `out` that `flow run` wrote (a `run.json` naming a report key) for
/// a plan that is not among the kept tasks, in name order.
fn stale_results(out: &std::path::Path, keep: &HashSet<TaskKey>) -> Vec<std::path::PathBuf> {
    let Ok(entries) = std::fs::read_dir(out) else {
        return Vec::new();
    };
    let mut stale: Vec<std::path::PathBuf> = entries
        .flatten()
        .map(|e| e.path())
        .filter(|dir| {
            let report = std::fs::read(dir.join("run.json"))
                .ok()
                .and_then(|b| serde_json::from_slice::<serde_json::Value>(&b).ok())
                .and_then(|v| v["report"].as_str()?.parse::<TaskKey>().ok());
            report.is_some_and(|k| !keep.contains(&k))
        })
        .collect();
    stale.sort();
    stale
}

/// Every registered task's input keys.
type Inputs = HashMap<TaskKey, Vec<TaskKey>>;

/// The tasks to keep (the pipelines' and the run-time tasks their retrain results name)
/// and every registered task's inputs.
fn kept_tasks(cache: &Cache, a: &GcArgs) -> Result<(HashSet<TaskKey>, Inputs), Failure> {
    let mut keep: HashSet<TaskKey> = HashSet::new();
    for p in &a.pipelines {
        let pipeline = load_pipeline(p)?;
        // A wave at a time: one replicate's graph in memory, however many there are.
        for wave in pipeline.waves() {
            let wave = wave.map_err(|e| Failure::Other(e.into()))?;
            keep.extend(wave.dag.tasks().map(|t| t.key()));
        }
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
        {
            dynamic.insert(rr.policy_task);
        }
    }
    // Every registered task's inputs: a live run also holds what is computed from it.
    let mut inputs: Inputs = HashMap::new();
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
    Ok((keep, inputs))
}

/// The collection itself.
fn collect(cache: &Cache, keep: &HashSet<TaskKey>, inputs: &Inputs, since: f64) -> Outcome {
    let index = cache.index();
    let blobs_before = index.blobs().map_err(anyhow::Error::from)?;
    // One transaction decides: live runs' root sets are read in it, so a run either
    // registered before (and is spared) or registers after (and sees what is gone).
    let forgotten = index
        .forget_unreachable(keep, inputs, since)
        .map_err(anyhow::Error::from)?;
    // Inline artifacts went in that transaction, with the last result naming them.
    let blobs_after: HashSet<ContentHash> = index
        .blobs()
        .map_err(anyhow::Error::from)?
        .into_iter()
        .map(|(h, _)| h)
        .collect();
    let (mut removed, mut freed) = (0usize, 0u64);
    for (_, size) in blobs_before
        .iter()
        .filter(|(h, _)| !blobs_after.contains(h))
    {
        removed += 1;
        freed += size;
    }
    // Artifacts named by any result now, including ones recorded since the snapshot above.
    let kept_artifacts: HashSet<_> = index
        .all_results()
        .map_err(anyhow::Error::from)?
        .into_iter()
        .map(|r| r.artifact)
        .collect();
    let now = SystemTime::now();
    let unnamed = unnamed_objects(cache, &kept_artifacts)?;
    let mut young = Young::default();
    // Regular files in real shard directories only: a symbolic link in `objects/` is
    // never followed (the store says so), so nothing outside the cache is deleted.
    for object in unnamed {
        match collectable_from(object.modified, now) {
            Some(at) if at <= now => {
                // Deleted only if untouched since it was listed: a run storing the same
                // bytes again touches the file.
                if cache
                    .store()
                    .remove_listed(&object)
                    .map_err(anyhow::Error::from)?
                {
                    freed += object.size;
                    removed += 1;
                }
            }
            at => young.add(&object, at),
        }
    }
    outln!(
        "dropped {} results and {removed} artifacts ({})",
        forgotten.dropped,
        mib(freed)
    );
    if forgotten.held > 0 {
        outln!(
            "kept {} results that {} live run(s) hold or that were recorded while gc ran",
            forgotten.held,
            forgotten.live_runs
        );
    }
    young.say(now, "kept");
    Ok(crate::exit_code::OK)
}

/// `--dry-run`: what [`collect`] would drop now, and nothing changed.
fn dry_run(cache: &Cache, keep: &HashSet<TaskKey>, inputs: &Inputs, since: f64) -> Outcome {
    let index = cache.index();
    let (forgotten, keys) = index
        .unreachable(keep, inputs, since)
        .map_err(anyhow::Error::from)?;
    let dropped: HashSet<TaskKey> = keys.into_iter().collect();
    let (gone, staying): (Vec<ResultRow>, Vec<ResultRow>) = index
        .all_results()
        .map_err(anyhow::Error::from)?
        .into_iter()
        .partition(|r| dropped.contains(&r.key));
    let kept_artifacts: HashSet<ContentHash> = staying.iter().map(|r| r.artifact).collect();
    for r in &gone {
        outln!(
            "would drop result {} {} {}",
            r.key.short(),
            r.stage,
            r.label
        );
    }
    let (mut removed, mut freed) = (0usize, 0u64);
    for (hash, size) in index.blobs().map_err(anyhow::Error::from)? {
        if !kept_artifacts.contains(&hash) {
            outln!("would drop artifact {hash} ({size} bytes, in the index)");
            removed += 1;
            freed += size;
        }
    }
    let now = SystemTime::now();
    let mut young = Young::default();
    for object in unnamed_objects(cache, &kept_artifacts)? {
        match collectable_from(object.modified, now) {
            Some(at) if at <= now => {
                outln!(
                    "would drop artifact {} ({} bytes)",
                    object.hash,
                    object.size
                );
                removed += 1;
                freed += object.size;
            }
            at => young.add(&object, at),
        }
    }
    outln!(
        "would drop {} results and {removed} artifacts ({}); nothing was changed (--dry-run)",
        forgotten.dropped,
        mib(freed)
    );
    if forgotten.held > 0 {
        outln!(
            "would keep {} results that {} live run(s) hold or that were recorded while gc ran",
            forgotten.held,
            forgotten.live_runs
        );
    }
    young.say(now, "would keep");
    Ok(crate::exit_code::OK)
}

/// The object files of the store that no result in `named` names.
fn unnamed_objects(
    cache: &Cache,
    named: &HashSet<ContentHash>,
) -> Result<Vec<StoredObject>, Failure> {
    let all = cache
        .store()
        .objects_on_disk()
        .map_err(anyhow::Error::from)?;
    Ok(all
        .into_iter()
        .filter(|o| !named.contains(&o.hash))
        .collect())
}

/// When an object no result names may be deleted: [`GRACE`] after it was last
/// modified. A modification time more than the grace in the future (a clock set wrong,
/// a copy that kept a bad time) counts as old, or it would pin its bytes for as long as
/// it lies. `None`: no time known, so never (a file written now might have no time).
fn collectable_from(modified: Option<SystemTime>, now: SystemTime) -> Option<SystemTime> {
    let t = modified?;
    if t > now + GRACE {
        Some(now)
    } else {
        Some(t + GRACE)
    }
}

/// Objects no result names that the grace keeps back, and when they become collectable.
#[derive(Debug, Default)]
struct Young {
    count: usize,
    bytes: u64,
    first: Option<SystemTime>,
    last: Option<SystemTime>,
}

impl Young {
    fn add(&mut self, object: &StoredObject, at: Option<SystemTime>) {
        self.count += 1;
        self.bytes += object.size;
        if let Some(at) = at {
            self.first = Some(self.first.map_or(at, |f| f.min(at)));
            self.last = Some(self.last.map_or(at, |l| l.max(at)));
        }
    }

    /// One line on what the grace keeps back (`verb`: `kept` or `would keep`), if any.
    fn say(&self, now: SystemTime, verb: &str) {
        if self.count == 0 {
            return;
        }
        let minutes = GRACE.as_secs() / 60;
        let when = match (self.first, self.last) {
            (Some(first), Some(last)) => {
                let unix = |t: SystemTime| {
                    t.duration_since(SystemTime::UNIX_EPOCH)
                        .map_or(0.0, |d| d.as_secs_f64())
                };
                let wait = last.duration_since(now).unwrap_or_default().as_secs_f64();
                let (first, last) = (timestamp(unix(first)), timestamp(unix(last)));
                let span = if first != last {
                    format!("from {first} (the first), ")
                } else {
                    String::new()
                };
                format!(
                    "a later `flow gc` can drop them {span}all by {last} (in {})",
                    duration(wait)
                )
            }
            _ => "their modification times are unknown, so gc keeps them".into(),
        };
        outln!(
            "{verb} {} artifacts no result names ({}): written less than {minutes} min ago, \
             a run may be about to record them; {when}",
            self.count,
            mib(self.bytes)
        );
    }
}

fn mib(bytes: u64) -> String {
    format!("{:.1} MiB", bytes as f64 / 1048576.0)
}

#[cfg(test)]
mod tests {
    use super::*;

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
