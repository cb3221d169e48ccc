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
use flow_stages::pipeline::{Wave, WaveOf};

/// `flow run`: check the pipeline, ingest its data file, run what is not cached, write
/// `results/<name>/`.
///
/// A pipeline of several replicates runs a wave at a time (`pipeline/waves.rs`): each
/// replicate's tasks, then the report, so that one replicate's graph is in memory at a time
/// however many the pipeline lists. The tasks and their keys are those of the whole graph.
pub fn run(a: RunArgs, quiet: bool, color: bool) -> Outcome {
    let mut phase = Phases::start();
    // The index's tables are read on another core while the pipeline loads and expands.
    let prefetch = flow_cache::Prefetch::start(&a.cache.cache);
    let pipeline = load_slice(&a.pipeline, a.replicates)?;
    phase.done("load");
    let expand = |e: flow_engine::Error| Failure::Other(e.into());
    let mut waves = pipeline.waves();
    // One replicate: the whole graph, the one wave. More: their report's wave first,
    // expanding a wave at a time, for its key (the results folder's) and its inputs.
    let (first, report_wave) = if pipeline.wave_count() == 1 {
        (Some(waves.next().expect("one wave").map_err(expand)?), None)
    } else {
        (None, Some(pipeline.report_wave().map_err(expand)?))
    };
    let report = first
        .as_ref()
        .or(report_wave.as_ref())
        .and_then(Wave::report)
        .expect("the whole graph, or the report's wave");
    phase.done("expand");
    let out_dir = a.out.join(&pipeline.name);
    check_out(&a.out, &out_dir)?;
    ResultsDir::check(&out_dir, &report)?;

    // Only now, with every input checked, is the cache touched.
    let cache =
        Arc::new(Cache::open(&a.cache.cache).map_err(|e| cache_failure(&a.cache.cache, e))?);
    if let Some(snapshot) = prefetch.take() {
        cache.index().adopt(snapshot);
    }
    // Held until this function returns: `flow gc` spares every result of the plan (and
    // what it is computed from): here the report and its inputs; each wave holds its own
    // tasks while it runs.
    let owner = flow_cache::Owner::current();
    let _live = match &report_wave {
        Some(w) => Some(
            cache
                .index()
                .begin_run(&owner, &wave_keys(w))
                .map_err(anyhow::Error::from)?,
        ),
        None => None,
    };
    phase.done("open cache and begin run");
    let results = ResultsDir::prepare(&out_dir, &report)?;
    let cancel = Arc::new(AtomicBool::new(false));
    let slurm = a.executor.kind.or(pipeline.executor.kind)
        == Some(flow_stages::pipeline::ExecutorKind::Slurm);
    install_ctrlc(cancel.clone(), slurm);
    let registry = Arc::new(flow_stages::stage::registry());
    let executor = super::executor::executor(&a, &pipeline)?;
    let step = WaveRun {
        cache: &cache,
        registry: &registry,
        cancel: &cancel,
        owner: &owner,
        jobs: a.jobs,
        keep_going: a.keep_going,
        quiet,
        color,
    };
    let count = pipeline.wave_count();
    let replicates = first.map(Ok).into_iter().chain(waves.take(count - 1));
    let summary = step.all(count, replicates, report_wave, executor.as_ref(), &results)?;
    phase.done("execute");

    for (label, error) in &summary.failures {
        eprintln!("error: task `{label}` failed: {error}");
    }
    let complete = summary.failures.is_empty() && !summary.interrupted && summary.not_run == 0;
    if complete {
        let files = match super::report::report_files(&cache, &report)
            .and_then(|files| files.context("report missing"))
            .and_then(|files| results.write_files(&files.files).map(|()| files))
            .and_then(|files| {
                // The figures, in results/<name>/report/, before run.json says complete.
                let input = super::report::input(&pipeline, files);
                super::report::write_pipeline_report(&a.out, &input).map(|_| input.files)
            }) {
            Ok(files) => files,
            Err(e) => {
                let _ = results.write_run_json(&summary, Status::Failed, Some(&format!("{e:#}")));
                return Err(e.into());
            }
        };
        results.write_run_json(&summary, Status::Complete, None)?;
        phase.done("write results and report");
        if let Some(md) = files.get("summary.md") {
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

/// The keys a wave's run holds against `flow gc`: its tasks and the earlier ones it reads.
fn wave_keys(w: &Wave) -> Vec<flow_engine::TaskKey> {
    w.dag
        .tasks()
        .map(|t| t.key())
        .chain(w.dag.earlier().copied())
        .collect()
}

/// `replicate 3` or `the report`, for the line that starts a wave.
fn wave_name(w: &Wave) -> String {
    match w.of {
        WaveOf::Replicate(r) => format!("replicate {}", r + 1),
        WaveOf::Report(_) | WaveOf::Whole(_) => "the report".into(),
    }
}

/// What every wave of one run shares.
struct WaveRun<'a> {
    cache: &'a Arc<Cache>,
    registry: &'a Arc<flow_engine::StageRegistry>,
    cancel: &'a Arc<AtomicBool>,
    owner: &'a flow_cache::Owner,
    jobs: Option<usize>,
    keep_going: bool,
    quiet: bool,
    color: bool,
}

impl WaveRun<'_> {
    /// Runs the `count` waves, the replicates' then the report's, until one fails (with
    /// `--keep-going`, until every replicate ran; the report then does not) or Ctrl-C.
    fn all(
        &self,
        count: usize,
        mut replicates: impl Iterator<Item = flow_engine::Result<Wave>>,
        mut report_wave: Option<Wave>,
        executor: &dyn flow_engine::Executor,
        results: &ResultsDir,
    ) -> Result<RunSummary, Failure> {
        let mut summary = RunSummary::default();
        for i in 0..count {
            if summary.interrupted || (!summary.failures.is_empty() && !self.keep_going) {
                break;
            }
            let wave = match replicates.next() {
                Some(w) => w.map_err(|e| Failure::Other(e.into()))?,
                None => report_wave.take().expect("the report's wave comes last"),
            };
            if !summary.failures.is_empty() && matches!(wave.of, WaveOf::Report(_)) {
                // `--keep-going` ran the other replicates; the report reads the failed one.
                summary.absorb(RunSummary {
                    tasks: wave.dag.len(),
                    not_run: wave.dag.len(),
                    skipped: wave.dag.len(),
                    ..RunSummary::default()
                });
                break;
            }
            if count > 1 && !self.quiet {
                super::errln!(
                    "{} ({} of {count}): {} tasks",
                    wave_name(&wave),
                    i + 1,
                    wave.dag.len()
                );
            }
            match self.run(&wave, executor) {
                Ok(s) => summary.absorb(s),
                Err((so_far, e)) => {
                    summary.absorb(so_far);
                    // The counts of what ran before the error, not zeros.
                    let _ =
                        results.write_run_json(&summary, Status::Failed, Some(&format!("{e:#}")));
                    return Err(Failure::Other(e));
                }
            }
            if count == 1 {
                // The whole graph lives until the process exits (no node-by-node free).
                super::leak_at_exit(wave);
            } else {
                // Freed before the next wave is expanded: the point of waves.
                drop(wave);
            }
        }
        Ok(summary)
    }

    /// Runs one wave with a progress display of its own; on an error, what it did so far.
    fn run(
        &self,
        wave: &Wave,
        executor: &dyn flow_engine::Executor,
    ) -> Result<RunSummary, (RunSummary, anyhow::Error)> {
        let none = RunSummary::default;
        let _live = self
            .cache
            .index()
            .begin_run(self.owner, &wave_keys(wave))
            .map_err(|e| (none(), e.into()))?;
        let progress = Arc::new(Progress::new(self.quiet, self.color, &wave.dag, self.jobs));
        let runner = Runner::new(self.cache.clone(), self.registry.clone(), progress.clone())
            .with_cancel(self.cancel.clone());
        for ext in &wave.external {
            runner
                .ingest(&ext.spec, &ext.bytes)
                .context("ingesting the data file")
                .map_err(|e| (none(), e))?;
        }
        let summary = executor
            .execute(&wave.dag, &runner)
            .map_err(|e| (RunSummary::so_far(&wave.dag, &runner), e.into()))?;
        progress.finish();
        Ok(summary)
    }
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
