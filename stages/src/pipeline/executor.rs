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
    /// Requests per stage name, `train.<algorithm>` for the trainings of one algorithm,
    /// or `default` for every stage.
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
        if let Some(algo) = stage.strip_prefix("train.") {
            if !crate::algo::ALGORITHMS.contains(&algo) {
                return Err(map.key_error(
                    &path,
                    format!(
                        "unknown algorithm `{algo}` in `{stage}`, expected one of {}",
                        crate::algo::ALGORITHMS.join(", ")
                    ),
                ));
            }
        } else if stage != DEFAULT_RESOURCES && !stages.contains(&stage.as_str()) {
            return Err(map.key_error(
                &path,
                format!(
                    "unknown stage `{stage}`, expected `{DEFAULT_RESOURCES}`, \
                     `train.<algorithm>` or one of {}",
                    stages.join(", ")
                ),
            ));
        }
        r.check()
            .map_err(|(field, msg)| map.error(&format!("{path}.{field}"), msg))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    const BASE: &str = "name: t
dataset: {env: sepsis-pomdp, trajectories: 20}
splits: {rrs: {repeats: 1}}
algorithms:
  - algo: pmdp
selectors: [one-split]
";

    fn load(executor: &str) -> Result<super::ExecutorSpec, flow_engine::spec::SpecError> {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("p.yaml");
        std::fs::write(&p, format!("{BASE}executor:\n{executor}")).unwrap();
        crate::pipeline::load(&p).map(|pl| pl.executor)
    }

    #[test]
    fn the_section_loads_and_never_changes_a_key() {
        let e = load(
            "  kind: slurm\n  partition: short\n  array_size: 50\n  sbatch_args: [--qos=low]\n  resources:\n    default: {cpus: 1}\n    train: {memory: 4G, time: '2:00:00'}\n    train.bcq: {gres: 'gpu:1'}\n",
        )
        .unwrap();
        assert_eq!(e.kind, Some(super::ExecutorKind::Slurm));
        assert_eq!(e.array_size, Some(50));
        assert_eq!(e.resources["train"].memory.as_deref(), Some("4G"));
        assert_eq!(e.resources["train.bcq"].gres.as_deref(), Some("gpu:1"));
        let dir = tempfile::tempdir().unwrap();
        let (a, b) = (dir.path().join("a.yaml"), dir.path().join("b.yaml"));
        std::fs::write(&a, BASE).unwrap();
        std::fs::write(&b, format!("{BASE}executor: {{kind: slurm, retries: 3}}\n")).unwrap();
        let keys = |p: &std::path::Path| {
            let x = crate::pipeline::load(p).unwrap().expand().unwrap();
            x.dag.tasks().map(|t| t.key()).collect::<Vec<_>>()
        };
        assert_eq!(keys(&a), keys(&b));
    }

    #[test]
    fn mistakes_are_located() {
        let cases = [
            (
                "  kind: pbs\n",
                8,
                "unknown executor `pbs`, expected one of local, slurm",
            ),
            (
                "  array_size: 0\n",
                8,
                "`executor.array_size`: 0 is outside 1..=10000",
            ),
            ("  retries: 11\n", 8, "11 is above 10"),
            ("  partition: 'a b'\n", 8, "not a Slurm partition name"),
            (
                "  resources:\n    trian: {cpus: 1}\n",
                9,
                "unknown stage `trian`",
            ),
            (
                "  resources:\n    train: {memory: 4GB}\n",
                9,
                "`executor.resources.train.memory`",
            ),
            (
                "  resources:\n    train: {time: 1h}\n",
                9,
                "not a Slurm time limit",
            ),
            ("  resources:\n    train: {gpus: 1}\n", 9, "gpus"),
            (
                "  resources:\n    train.bqc: {gres: 'gpu:1'}\n",
                9,
                "unknown algorithm `bqc` in `train.bqc`",
            ),
            (
                "  resources:\n    train: {gres: 'gpu 1'}\n",
                9,
                "`executor.resources.train.gres`",
            ),
        ];
        for (text, line, needle) in cases {
            let e = load(text).unwrap_err();
            assert_eq!(e.line, line, "{text}: {e}");
            assert!(e.to_string().contains(needle), "{text}: {e}");
        }
    }
}
