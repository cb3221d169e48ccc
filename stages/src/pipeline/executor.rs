//! `executor:`: where `flow run` computes the tasks. It never enters a task key, so one
//! file gives the same results locally and on a cluster.

use std::collections::BTreeMap;

use flow_engine::slurm::{DEFAULT_RESOURCES, Resources};
use flow_engine::spec::{SourceMap, SpecError};
use serde::Deserialize;

named! {
    /// Where tasks run, by the name users type (`executor: {kind: slurm}`, `--executor`).
    pub enum ExecutorKind ("executor") {
        /// Threads of the `flow run` process.
        Local = "local",
        /// `sbatch` job arrays on a Slurm cluster sharing the cache directory.
        Slurm = "slurm",
    }
}

/// Most tasks queued at once that `max_jobs` accepts.
pub const MAX_JOBS: usize = 100_000;
/// Most tasks per job array that `array_size` accepts.
pub const MAX_ARRAY_SIZE: usize = 10_000;
/// Most retries of a failed job.
pub const MAX_RETRIES: u32 = 10;

/// `executor: {kind, partition, account, max_jobs, array_size, retries, sbatch_args,
/// resources}`. Every field is optional; `flow run` flags override them.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExecutorSpec {
    /// `local` (the default) or `slurm`.
    #[serde(default)]
    pub kind: Option<ExecutorKind>,
    /// Slurm partition.
    #[serde(default)]
    pub partition: Option<String>,
    /// Slurm account.
    #[serde(default)]
    pub account: Option<String>,
    /// Most tasks queued or running at once.
    #[serde(default)]
    pub max_jobs: Option<usize>,
    /// Most tasks per job array.
    #[serde(default)]
    pub array_size: Option<usize>,
    /// How often a failed job is submitted again.
    #[serde(default)]
    pub retries: Option<u32>,
    /// Further `sbatch` arguments.
    #[serde(default)]
    pub sbatch_args: Vec<String>,
    /// Requests per stage name, or `default` for every stage.
    #[serde(default)]
    pub resources: BTreeMap<String, Resources>,
}

/// Checks an `executor:` section; errors are located at the field.
pub(crate) fn check(e: &ExecutorSpec, map: &SourceMap) -> Result<(), SpecError> {
    let at = |field: &str| format!("executor.{field}");
    for (field, v) in [("partition", &e.partition), ("account", &e.account)] {
        if let Some(v) = v
            && (v.is_empty() || v.chars().any(char::is_whitespace))
        {
            return Err(map.error(&at(field), format!("`{v}` is not a Slurm {field} name")));
        }
    }
    for (field, v, max) in [
        ("max_jobs", e.max_jobs, MAX_JOBS),
        ("array_size", e.array_size, MAX_ARRAY_SIZE),
    ] {
        if let Some(n) = v
            && !(1..=max).contains(&n)
        {
            return Err(map.error(&at(field), format!("{n} is outside 1..={max}")));
        }
    }
    if let Some(r) = e.retries
        && r > MAX_RETRIES
    {
        return Err(map.error(&at("retries"), format!("{r} is above {MAX_RETRIES}")));
    }
    let stages: Vec<&str> = crate::stage::registry().names().collect();
    for (stage, r) in &e.resources {
        let path = at(&format!("resources.{stage}"));
        if stage != DEFAULT_RESOURCES && !stages.contains(&stage.as_str()) {
            return Err(map.key_error(
                &path,
                format!(
                    "unknown stage `{stage}`, expected `{DEFAULT_RESOURCES}` or one of {}",
                    stages.join(", ")
                ),
            ));
        }
        r.check()
            .map_err(|(field, msg)| map.error(&format!("{path}.{field}"), msg))?;
    }
    Ok(())
}
