use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use flow_engine::slurm::{Outcome as Ended, run_worker};

use super::{Failure, Outcome, outln};
use crate::cli::WorkerArgs;

/// `flow worker KEY`: compute one task on a cluster node from the description the
/// coordinator wrote (`<cache>/slurm/tasks/<key>.json`), store its artifact and write its
/// completion marker. The index is never opened: on a network filesystem SQLite's WAL has
/// no shared memory, and only the coordinator records results.
pub fn worker(a: WorkerArgs) -> Outcome {
    let key: flow_engine::TaskKey = a
        .key
        .parse()
        .map_err(|_| Failure::BadInput(format!("error: `{}` is not a 64-digit task key", a.key)))?;
    let root = &a.cache.cache;
    let description = flow_engine::slurm::SlurmDir::new(root).description(&key);
    if !description.is_file() {
        return Err(Failure::BadInput(format!(
            "error: no task description {} (the Slurm coordinator writes it before \
             submitting the task's job)",
            description.display()
        )));
    }
    // scancel sends SIGTERM: stop the stage (and any training command) and say so.
    let cancel = Arc::new(AtomicBool::new(false));
    let flag = cancel.clone();
    let _ = ctrlc::set_handler(move || {
        if flag.swap(true, Ordering::SeqCst) {
            flow_stages::algo::kill_running_commands();
            std::process::exit(crate::exit_code::INTERRUPTED);
        }
        flow_stages::algo::kill_running_commands();
    });
    let (marker, computed) =
        run_worker(root, &key, Arc::new(flow_stages::stage::registry()), cancel)
            .map_err(|e| Failure::Other(e.into()))?;
    let job = marker.job.as_deref().unwrap_or("-");
    match &marker.outcome {
        Ended::Done { .. } if !computed => {
            outln!("found {} already done by job {job}", key.to_hex())
        }
        Ended::Done { .. } => outln!("executed {} job {job}", key.to_hex()),
        Ended::Needs { tasks } => {
            let labels: Vec<&str> = tasks.iter().map(|t| t.label.as_str()).collect();
            outln!(
                "deferred {} job {job}: needs {}",
                key.to_hex(),
                labels.join(", ")
            )
        }
        Ended::Failed { error } => {
            super::errln!("error: task {} failed: {error}", key.short());
            return Ok(crate::exit_code::TASKS_FAILED);
        }
    }
    Ok(crate::exit_code::OK)
}
