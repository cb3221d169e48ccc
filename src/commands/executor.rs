//! Which executor `flow run` uses: flags over the pipeline's `executor:` section.

use std::path::Path;

use flow_engine::slurm::{SlurmConfig, SlurmExecutor};
use flow_engine::{Executor, LocalExecutor};
use flow_stages::pipeline::{ExecutorKind, Pipeline};

use super::Failure;
use crate::cli::RunArgs;

/// The executor of a run.
pub fn executor(a: &RunArgs, pipeline: &Pipeline) -> Result<Box<dyn Executor>, Failure> {
    let spec = &pipeline.executor;
    let e = &a.executor;
    let kind = e.executor.or(spec.kind).unwrap_or(ExecutorKind::Local);
    if kind == ExecutorKind::Local {
        let mut builder = LocalExecutor::builder().keep_going(a.keep_going);
        if let Some(j) = a.jobs {
            builder = builder.jobs(j);
        }
        if std::env::var_os("FLOW_REVERSE_READY").is_some() {
            builder = builder.reverse_ready(true); // determinism tests: start ready tasks in reverse
        }
        return Ok(Box::new(builder.build()));
    }
    let mut cfg = SlurmConfig::new(worker_command(&a.cache.cache)?);
    cfg.partition = e.partition.clone().or_else(|| spec.partition.clone());
    cfg.account = e.account.clone().or_else(|| spec.account.clone());
    if let Some(n) = e.max_jobs.or(spec.max_jobs) {
        cfg.max_jobs = n;
    }
    if let Some(n) = e.array_size.or(spec.array_size) {
        cfg.array_size = n;
    }
    if let Some(n) = e.retries.or(spec.retries) {
        cfg.retries = n;
    }
    cfg.sbatch_args = spec.sbatch_args.clone();
    cfg.sbatch_args.extend(e.sbatch_args.iter().cloned());
    cfg.resources = spec.resources.clone();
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
