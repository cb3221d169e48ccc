//! Test helpers shared by the modules' tests.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use flow_engine::{Cache, Executor, LocalExecutor, NullReporter, Runner};

/// `../shared/reference/ssr-data/` next to the checkout, or `None` (with a line saying the
/// test skipped) on a user's fresh clone that has no `shared/`. With `FLOW_REQUIRE_DATA`
/// set (CI), a missing folder fails the test instead.
pub(crate) fn ssr_data(test: &str) -> Option<PathBuf> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/reference/ssr-data");
    if dir.is_dir() {
        return Some(dir);
    }
    // CI has the folder: there a missing one is a broken set-up, never a skip.
    assert!(
        std::env::var_os("FLOW_REQUIRE_DATA").is_none(),
        "{test}: {} is absent and FLOW_REQUIRE_DATA is set",
        dir.display()
    );
    println!("skipped {test}: {} is absent", dir.display());
    None
}

/// A Sepsis-POMDP dataset of the given steps, trajectory ids 0, 1, ...
pub(crate) fn sepsis_dataset(trajectories: Vec<Vec<crate::data::Step>>) -> crate::data::Dataset {
    crate::data::Dataset {
        domain: crate::data::DomainKind::SepsisPomdp,
        trajectories: trajectories
            .into_iter()
            .enumerate()
            .map(|(id, steps)| crate::data::Trajectory {
                id: id as u32,
                steps,
            })
            .collect(),
    }
}

/// The largest absolute difference between two networks' parameters (same shapes).
pub(crate) fn max_parameter_gap(a: &crate::nn::Mlp, b: &crate::nn::Mlp) -> f64 {
    let mut worst: f64 = 0.0;
    for (x, y) in a.layers.iter().zip(&b.layers) {
        for (p, q) in x.w.iter().zip(&y.w).chain(x.b.iter().zip(&y.b)) {
            worst = worst.max((p - q).abs());
        }
    }
    worst
}

/// Runs an expanded pipeline in process on a fresh cache in `dir` with `jobs` threads, its
/// external files ingested first; a failed task fails the test. The runner reads the
/// artifacts back.
pub(crate) fn run_expanded(e: &crate::pipeline::Expanded, dir: &Path, jobs: usize) -> Runner {
    let cache = Arc::new(Cache::open(dir).unwrap());
    let runner = Runner::new(
        cache,
        Arc::new(crate::stage::registry()),
        Arc::new(NullReporter),
    );
    for x in &e.external {
        runner.ingest(&x.spec, &x.bytes).unwrap();
    }
    let summary = LocalExecutor::builder()
        .jobs(jobs)
        .build()
        .execute(&e.dag, &runner)
        .unwrap();
    assert!(summary.failures.is_empty(), "{:?}", summary.failures);
    runner
}

/// The files of the expanded pipeline's `report` task, after [`run_expanded`].
pub(crate) fn report_files(
    runner: &Runner,
    e: &crate::pipeline::Expanded,
) -> crate::stage::ReportFiles {
    let bytes = runner
        .cached_artifact(&e.report, "report")
        .unwrap()
        .unwrap();
    serde_json::from_slice(&bytes).unwrap()
}
