//! `flow worker KEY`: one task on a cluster node, from its description alone.

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use flow_cache::{Cache, ResultRow, TaskKey};

use super::files::{Marker, NeededTask, Outcome, SlurmDir};
use crate::error::{Error, Result};
use crate::events::NullReporter;
use crate::registry::StageRegistry;
use crate::runner::Runner;

/// Computes the task described in `<cache>/slurm/tasks/<key>.json` and writes its
/// completion marker, which it returns. The shared index is never opened: the task runs
/// through the engine's [`Runner`] (so the artifact takes the store's write path) over a
/// scratch index in the node's temporary folder that knows only the described inputs.
/// A task the stage asks for at run time that is not among them is handed back in the
/// marker ([`Outcome::Needs`]) for the coordinator to schedule.
///
/// Two jobs of one task can exist: a coordinator killed while `sbatch` ran never
/// journaled the job it submitted, and the next coordinator submits the task again. So
/// a worker holds the task's lock file (`<cache>/slurm/done/<key>.lock`) while it works,
/// and a worker that finds the task already done by another job (a `Done` marker whose
/// artifact is in the store and hashes right) does not compute it again: it returns that
/// marker, and `false` for "computed here".
///
/// An `Err` means no marker could be written (no description, an unwritable cache).
pub fn run_worker(
    cache_root: &Path,
    key: &TaskKey,
    registry: Arc<StageRegistry>,
    cancel: Arc<AtomicBool>,
) -> Result<(Marker, bool)> {
    let dir = SlurmDir::new(cache_root);
    let lock_path = dir.marker(key).with_extension("lock");
    if let Some(parent) = lock_path.parent() {
        std::fs::create_dir_all(parent).map_err(|e| super::files::io_error(parent, e))?;
    }
    let lock = std::fs::File::options()
        .create(true)
        .truncate(false)
        .write(true)
        .open(&lock_path)
        .map_err(|e| super::files::io_error(&lock_path, e))?;
    lock.lock()
        .map_err(|e| super::files::io_error(&lock_path, e))?;
    if let Some(m) = dir.read_marker(key)?
        && let Outcome::Done { artifact, .. } = &m.outcome
        && flow_cache::Store::open_read_only(cache_root)
            .get(artifact)
            .is_ok()
    {
        return Ok((m, false));
    }
    let desc = dir.read_description(key)?;
    let spec = desc.spec()?;
    let scratch = tempfile::Builder::new()
        .prefix(&format!("flow-worker-{}-", key.short()))
        .tempdir()
        .map_err(|e| Error::Slurm(format!("creating a scratch index: {e}")))?;
    let cache = Arc::new(Cache::open_with_index(
        cache_root,
        &scratch.path().join("index.sqlite"),
    )?);
    let me = flow_cache::Owner::current();
    cache.index().register(&[spec.to_row()])?;
    for (k, artifact) in &desc.artifacts {
        cache.index().record(&ResultRow {
            key: *k,
            stage: "input".into(),
            label: k.short(),
            artifact: *artifact,
            size: 0,
            started: 0.0,
            finished: 0.0,
            host: me.host.clone(),
            pid: me.pid,
        })?;
    }
    let runner = Runner::new(cache.clone(), registry, Arc::new(NullReporter))
        .with_cancel(cancel)
        .deferring_dynamic();
    let outcome = match runner.ensure(&spec) {
        Ok(_) => {
            let row = cache
                .index()
                .result(key)?
                .ok_or_else(|| Error::Slurm("the computed result was not recorded".into()))?;
            Outcome::Done {
                artifact: row.artifact,
                size: row.size,
                started: row.started,
                finished: row.finished,
            }
        }
        Err(e) => {
            let needs = runner.deferred();
            if needs.is_empty() {
                Outcome::Failed {
                    error: match &e {
                        Error::Stage { source, .. } => source.chain(),
                        Error::Interrupted => "interrupted (the job was cancelled)".into(),
                        other => other.to_string(),
                    },
                }
            } else {
                Outcome::Needs {
                    tasks: needs
                        .into_iter()
                        .map(|s| NeededTask {
                            label: s.label.clone(),
                            ah: s.ah.clone(),
                            fingerprint: s.fingerprint,
                        })
                        .collect(),
                }
            }
        }
    };
    let marker = Marker {
        key: *key,
        job: slurm_job_id(),
        host: me.host,
        pid: me.pid,
        outcome,
    };
    dir.write_marker(&marker)?;
    drop(lock);
    Ok((marker, true))
}

/// `1234_5` for an array element, `1234` for a plain job, from Slurm's environment.
fn slurm_job_id() -> Option<String> {
    let var = |n| std::env::var(n).ok().filter(|v: &String| !v.is_empty());
    match (var("SLURM_ARRAY_JOB_ID"), var("SLURM_ARRAY_TASK_ID")) {
        (Some(j), Some(i)) => Some(format!("{j}_{i}")),
        _ => var("SLURM_JOB_ID"),
    }
}
