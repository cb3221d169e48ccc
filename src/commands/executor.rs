//! Which executor `flow run` uses: flags over the pipeline's `executor:` section.

use std::path::Path;

use flow_engine::slurm::{ExecutorKind, Overlay, SlurmConfig, SlurmExecutor};
use flow_engine::{Executor, LocalExecutor};
use flow_stages::pipeline::Pipeline;

use super::Failure;
use crate::cli::RunArgs;

/// The executor of a run: the flags over the pipeline's `executor:` section over the
/// defaults.
pub fn executor(a: &RunArgs, pipeline: &Pipeline) -> Result<Box<dyn Executor>, Failure> {
    let settings = a.executor.clone().over(pipeline.executor.clone());
    if settings.kind.unwrap_or(ExecutorKind::Local) == ExecutorKind::Local {
        let mut builder = LocalExecutor::builder().keep_going(a.keep_going);
        if let Some(j) = a.jobs {
            builder = builder.jobs(j);
        }
        if std::env::var_os("FLOW_REVERSE_READY").is_some() {
            builder = builder.reverse_ready(true); // determinism tests: start ready tasks in reverse
        }
        return Ok(Box::new(builder.build()));
    }
    let mut cfg = SlurmConfig::from_settings(worker_command(&a.cache.cache)?, settings);
    cfg.keep_going = a.keep_going;
    if let Some(ms) = std::env::var("FLOW_SLURM_POLL_MS")
        .ok()
        .and_then(|v| v.parse::<u64>().ok())
    {
        cfg.poll_interval = std::time::Duration::from_millis(ms.max(100));
    }
    Ok(Box::new(SlurmExecutor::new(cfg)))
}

/// `flow worker --cache CACHE`, with absolute paths: the job runs elsewhere.
fn worker_command(cache: &Path) -> Result<Vec<String>, Failure> {
    let exe = std::env::current_exe()
        .map_err(|e| Failure::Other(anyhow::anyhow!("locating the flow binary: {e}")))?;
    let cache = std::path::absolute(cache)
        .map_err(|e| Failure::Other(anyhow::anyhow!("{}: {e}", cache.display())))?;
    Ok(vec![
        exe.display().to_string(),
        "worker".into(),
        "--cache".into(),
        cache.display().to_string(),
    ])
}
