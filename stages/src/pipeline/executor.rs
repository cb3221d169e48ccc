//! `executor:`: where `flow run` computes the tasks. The section is the engine's
//! [`ExecutorSpec`] (`flow_engine::slurm::ExecutorSettings`, whose fields are also `flow
//! run`'s flags); this file adds what only the pipeline knows: the names of the stages and
//! algorithms that `resources` may name. It never enters a task key, so one file gives the
//! same results locally and on a cluster.

use flow_engine::slurm::DEFAULT_RESOURCES;
pub use flow_engine::slurm::{ExecutorKind, ExecutorSettings as ExecutorSpec};
use flow_engine::spec::{SourceMap, SpecError};

/// Checks an `executor:` section; errors are located at the field.
pub(crate) fn check(e: &ExecutorSpec, map: &SourceMap) -> Result<(), SpecError> {
    let at = |field: &str| format!("executor.{field}");
    e.check()
        .map_err(|(field, msg)| map.error(&at(&field), msg))?;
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
