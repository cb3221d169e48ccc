use std::sync::Arc;

use flow_engine::{Cache, NullReporter, Outcome as TaskOutcome, Runner};

use super::{Failure, Outcome};
use crate::cli::WorkerArgs;

/// `flow worker KEY`: compute one registered task against a (shared) cache. This is all a
/// cluster node runs; the coordinator registered the task's fingerprint in the index.
pub fn worker(a: WorkerArgs) -> Outcome {
    let key: flow_engine::TaskKey = a
        .key
        .parse()
        .map_err(|_| Failure::BadInput(format!("error: `{}` is not a 64-digit task key", a.key)))?;
    let cache = Arc::new(Cache::open(&a.cache.cache).map_err(anyhow::Error::from)?);
    let runner = Runner::new(
        cache,
        Arc::new(flow_stages::stage::registry()),
        Arc::new(NullReporter),
    );
    match runner.run_key(&key) {
        Ok(TaskOutcome::Executed) => println!("executed {}", key.short()),
        Ok(TaskOutcome::Cached) => println!("cached {}", key.short()),
        Err(e) => return Err(Failure::Other(e.into())),
    }
    Ok(crate::exit_code::OK)
}
