use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use flow_engine::{NullReporter, Outcome as TaskOutcome, Runner};

use super::{Failure, Outcome, outln};
use crate::cli::WorkerArgs;

/// `flow worker KEY`: compute one registered task against a (shared) cache. This is all a
/// cluster node runs; the coordinator registered the task's fingerprint in the index.
pub fn worker(a: WorkerArgs) -> Outcome {
    let key: flow_engine::TaskKey = a
        .key
        .parse()
        .map_err(|_| Failure::BadInput(format!("error: `{}` is not a 64-digit task key", a.key)))?;
    let cache = super::open_existing_cache(&a.cache.cache)?.ok_or_else(|| {
        Failure::BadInput(format!("error: no cache at {}", a.cache.cache.display()))
    })?;
    let cache = Arc::new(cache);
    let runner = Runner::new(
        cache.clone(),
        Arc::new(flow_stages::stage::registry()),
        Arc::new(NullReporter),
    );
    let done = AtomicBool::new(false);
    // Keep the claim fresh: hosts other than this one judge it by its heartbeat.
    let result = std::thread::scope(|s| {
        s.spawn(|| runner.keep_claims_fresh(&done));
        let r = runner.run_key(&key);
        done.store(true, Ordering::SeqCst);
        r
    });
    match result {
        Ok(TaskOutcome::Executed) => outln!("executed {}", key.short()),
        Ok(TaskOutcome::Cached) => outln!("cached {}", key.short()),
        Err(e) => return Err(Failure::Other(e.into())),
    }
    Ok(crate::exit_code::OK)
}
