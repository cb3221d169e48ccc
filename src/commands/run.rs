use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::Context;
use flow_engine::{Cache, RunSummary, Runner};

use super::results_dir::{ResultsDir, Status, check_out};
use super::{Failure, Outcome, load_slice, outln};
use crate::cli::RunArgs;
use crate::exit_code;
use crate::progress::Progress;

/// `flow run`: check the pipeline, ingest its data file, run what is not cached, write
/// `results/<name>/`.
pub fn run(a: RunArgs, quiet: bool, color: bool) -> Outcome {
    let mut phase = Phases::start();
    let pipeline = load_slice(&a.pipeline, a.replicates)?;
    phase.done("load");
    let expanded = pipeline.expand().map_err(|e| Failure::Other(e.into()))?;
    phase.done("expand");
    let out_dir = a.out.join(&pipeline.name);
    check_out(&a.out, &out_dir)?;
    ResultsDir::check(&out_dir, &expanded.report)?;

    // Only now, with every input checked, is the cache touched.
    let cache =
        Arc::new(Cache::open(&a.cache.cache).map_err(|e| cache_failure(&a.cache.cache, e))?);
    // Held until this function returns: `flow gc` spares every result of the plan.
    let plan_keys: Vec<flow_engine::TaskKey> = expanded.dag.tasks().map(|t| t.key()).collect();
    let _live = cache
        .index()
        .begin_run(&flow_cache::Owner::current(), &plan_keys)
        .map_err(anyhow::Error::from)?;
    phase.done("open cache and begin run");
    let results = ResultsDir::prepare(&out_dir, &expanded.report)?;
    let cancel = Arc::new(AtomicBool::new(false));
    let slurm = a.executor.kind.or(pipeline.executor.kind)
        == Some(flow_stages::pipeline::ExecutorKind::Slurm);
    install_ctrlc(cancel.clone(), slurm);
    let progress = Arc::new(Progress::new(quiet, color, &expanded.dag, a.jobs));
    let registry = Arc::new(flow_stages::stage::registry());
    let runner = Runner::new(cache.clone(), registry, progress.clone()).with_cancel(cancel.clone());
    for ext in &expanded.external {
        runner
            .ingest(&ext.spec, &ext.bytes)
            .context("ingesting the data file")?;
    }
    let executor = super::executor::executor(&a, &pipeline)?;
    phase.done("prepare results and ingest");
    let summary = match executor.execute(&expanded.dag, &runner) {
        Ok(s) => s,
        Err(e) => {
            let e = anyhow::Error::from(e);
            // The counts of what ran before the error, not zeros.
            let _ = results.write_run_json(
                &RunSummary::so_far(&expanded.dag, &runner),
                Status::Failed,
                Some(&format!("{e:#}")),
            );
            return Err(Failure::Other(e));
        }
    };
    progress.finish();
    phase.done("execute");

    for (label, error) in &summary.failures {
        eprintln!("error: task `{label}` failed: {error}");
    }
    let complete = summary.failures.is_empty() && !summary.interrupted && summary.not_run == 0;
    if complete {
        let files = match super::report::report_files(&cache, &expanded.report)
            .and_then(|files| files.context("report missing"))
            .and_then(|files| results.write_files(&files).map(|()| files))
            .and_then(|files| {
                // The figures, in results/<name>/report/, before run.json says complete.
                let input = super::report::input(&pipeline, files.clone());
                super::report::write_pipeline_report(&a.out, &input).map(|_| files)
            }) {
            Ok(files) => files,
            Err(e) => {
                let _ = results.write_run_json(&summary, Status::Failed, Some(&format!("{e:#}")));
                return Err(e.into());
            }
        };
        results.write_run_json(&summary, Status::Complete, None)?;
        phase.done("write results and report");
        if let Some(md) = files.files.get("summary.md") {
            outln!("{md}");
        }
        outln!("results in {}", out_dir.display());
        outln!(
            "report in {}",
            out_dir.join("report").join("index.html").display()
        );
    } else {
        let status = if summary.interrupted {
            Status::Interrupted
        } else {
            Status::Failed
        };
        results.write_run_json(&summary, status, None)?;
    }
    super::leak_at_exit(expanded);
    outln!("{}", summary.line());
    if !complete && summary.failures.is_empty() && !summary.interrupted {
        eprintln!(
            "error: {} tasks were never started; this is a bug in flow's scheduler",
            summary.not_run
        );
        return Ok(exit_code::TASKS_FAILED);
    }
    Ok(if summary.interrupted {
        eprintln!("interrupted: finished tasks are cached; run again to resume");
        exit_code::INTERRUPTED
    } else if !summary.failures.is_empty() {
        exit_code::TASKS_FAILED
    } else {
        exit_code::OK
    })
}

/// The opening error of the cache in the user's terms: a path that is a file or a cache
/// that cannot be written is bad input (exit 2).
pub(super) fn cache_failure(dir: &Path, e: flow_cache::Error) -> Failure {
    match e {
        flow_cache::Error::NotADirectory { path } if path == dir => Failure::BadInput(format!(
            "error: --cache {} is a file, expected a directory",
            dir.display()
        )),
        flow_cache::Error::NotADirectory { path } => Failure::BadInput(format!(
            "error: --cache {}: {} is a file, expected a directory",
            dir.display(),
            path.display()
        )),
        flow_cache::Error::ReadOnly { .. } => Failure::BadInput(format!(
            "error: the cache {} is read-only (not writable here, or {} is set); \
             `flow run` must write to it: pass --cache DIR for a writable one",
            dir.display(),
            flow_cache::READ_ONLY_ENV
        )),
        e => Failure::Other(
            anyhow::Error::from(e).context(format!("opening cache {}", dir.display())),
        ),
    }
}

/// First Ctrl-C: stop starting tasks, let running ones finish and record. Second: leave now
/// (what is recorded stays valid; running tasks are lost, as with `kill -9`).
/// Under Slurm the first Ctrl-C cancels this run's jobs (`scancel`) instead.
fn install_ctrlc(cancel: Arc<AtomicBool>, slurm: bool) {
    let _ = ctrlc::set_handler(move || {
        if cancel.swap(true, Ordering::SeqCst) {
            flow_stages::algo::kill_running_commands();
            std::process::exit(exit_code::INTERRUPTED);
        }
        if slurm {
            eprintln!(
                "\ninterrupting: cancelling this run's Slurm jobs (Ctrl-C again to leave them running)"
            );
        } else {
            eprintln!(
                "\ninterrupting: waiting for running tasks to finish (Ctrl-C again to stop now)"
            );
        }
    });
}

/// Wall time of each phase of a run, logged at debug level (`-v`): where a no-op rerun
/// of a large grid spends its second or two.
struct Phases(std::time::Instant);

impl Phases {
    fn start() -> Phases {
        Phases(std::time::Instant::now())
    }

    fn done(&mut self, what: &str) {
        let now = std::time::Instant::now();
        tracing::debug!("{what}: {:.3} s", (now - self.0).as_secs_f64());
        self.0 = now;
    }
}
