use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::Context;
use flow_engine::{Cache, RunSummary, Runner};
use flow_stages::stage::ReportFiles;

use super::{Failure, Outcome, load_pipeline, outln};
use crate::cli::RunArgs;
use crate::exit_code;
use crate::reporter::Progress;

/// `flow run`: check the pipeline, ingest its data file, run what is not cached, write
/// `results/<name>/`.
pub fn run(a: RunArgs, quiet: bool, color: bool) -> Outcome {
    let mut phase = Phases::start();
    let pipeline = load_pipeline(&a.pipeline)?;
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
    let slurm = a.executor.executor.or(pipeline.executor.kind)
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
            let _ = results.write_run_json(
                &RunSummary::default(),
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

/// What `run.json` says of the run.
#[derive(Clone, Copy)]
enum Status {
    Running,
    Complete,
    Failed,
    Interrupted,
}

impl Status {
    fn as_str(self) -> &'static str {
        match self {
            Status::Running => "running",
            Status::Complete => "complete",
            Status::Failed => "failed",
            Status::Interrupted => "interrupted",
        }
    }
}

/// `results/<name>/`, kept so that every file in it belongs to the plan its `run.json`
/// names (`report`, the report task's key). Files of another plan are moved to
/// `results/<name>.previous/` before the run starts, so a run that fails, is interrupted
/// or is killed never leaves them beside its own `run.json`. Each file is written to a
/// hidden temporary name, synced and renamed into place, `run.json` last.
struct ResultsDir {
    dir: std::path::PathBuf,
    report: flow_engine::TaskKey,
    /// Where an older plan's files are, if anywhere.
    previous: Option<std::path::PathBuf>,
    /// Written by `flow report`, which ran no task: `run.json` says so and has no counts.
    by_report: bool,
}

impl ResultsDir {
    /// Refuses, before anything is written, a results folder flow may not take: one that
    /// holds files but no `run.json` of flow's, or an older plan's folder whose
    /// `.previous` (which moving it aside would delete) is not flow's either. flow never
    /// moves or deletes a folder it did not write.
    fn check(dir: &Path, report: &flow_engine::TaskKey) -> Result<(), Failure> {
        if dir.is_dir() {
            let theirs = flow_report_key(dir);
            if theirs.is_none() && !holds_only_leftovers(dir) {
                return Err(not_flows(dir));
            }
            let previous = previous_of(dir);
            if theirs.as_deref() != Some(report.to_hex().as_str()) && has_results(dir) {
                if previous.exists() && !previous.is_dir() {
                    return Err(Failure::BadInput(format!(
                        "error: {} is {} (flow moves the results of an \
                         older plan there): remove it, or pass another --out",
                        previous.display(),
                        a_file_or_not(&previous)
                    )));
                }
                if previous.is_dir()
                    && flow_report_key(&previous).is_none()
                    && !holds_only_leftovers(&previous)
                {
                    return Err(not_flows(&previous));
                }
            }
        }
        Ok(())
    }

    fn prepare(dir: &Path, report: &flow_engine::TaskKey) -> Result<ResultsDir, Failure> {
        ResultsDir::check(dir, report)?;
        let previous = previous_of(dir);
        if dir.is_dir() {
            let theirs = flow_report_key(dir);
            // Writes cut short (a file, or a whole report folder) by a writer now gone.
            super::report::sweep_leftovers(dir, None);
            if has_results(dir) && theirs.as_deref() != Some(report.to_hex().as_str()) {
                if previous.exists() {
                    std::fs::remove_dir_all(&previous)
                        .with_context(|| format!("removing {}", previous.display()))?;
                }
                std::fs::rename(dir, &previous).with_context(|| {
                    format!("moving {} aside to {}", dir.display(), previous.display())
                })?;
                tracing::info!("results of another plan moved to {}", previous.display());
            }
        }
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        let results = ResultsDir {
            dir: dir.to_path_buf(),
            report: *report,
            previous: previous.is_dir().then_some(previous),
            by_report: false,
        };
        results.write_run_json(&RunSummary::default(), Status::Running, None)?;
        Ok(results)
    }

    fn write_files(&self, files: &ReportFiles) -> anyhow::Result<()> {
        for (name, content) in &files.files {
            self.write(name, content.as_bytes())?;
        }
        Ok(())
    }

    /// `run.json`: the counts, the status, and the plan the folder's files belong to.
    fn write_run_json(
        &self,
        s: &RunSummary,
        status: Status,
        error: Option<&str>,
    ) -> anyhow::Result<()> {
        let pick = |f: fn(&flow_engine::StageCounts) -> usize| -> BTreeMap<&str, usize> {
            s.stages
                .iter()
                .map(|(k, c)| (k.as_str(), f(c)))
                .filter(|(_, n)| *n > 0)
                .collect()
        };
        let mut v = serde_json::json!({
            "status": status.as_str(),
            "complete": matches!(status, Status::Complete),
            "report": self.report.to_hex(),
            "tasks": s.tasks,
            "cached": pick(|c| c.cached),
            "executed": pick(|c| c.executed),
            "failed": pick(|c| c.failed),
            "interrupted": s.interrupted,
        });
        if let Some(p) = &self.previous {
            v["previous"] = p.display().to_string().into();
        }
        if self.by_report
            && let Some(m) = v.as_object_mut()
        {
            for k in ["tasks", "cached", "executed", "failed", "interrupted"] {
                m.remove(k);
            }
            m.insert("written_by".into(), "flow report".into());
        }
        if let Some(e) = error {
            v["error"] = e.into();
        }
        self.write(
            "run.json",
            (serde_json::to_string_pretty(&v)? + "\n").as_bytes(),
        )
    }

    /// Write to a temporary name, sync, rename, sync the folder: a reader (or a crash)
    /// sees the old file or the whole new one, never a torn one.
    fn write(&self, name: &str, bytes: &[u8]) -> anyhow::Result<()> {
        use std::io::Write;
        let dest = self.dir.join(name);
        // A rerun writes the same files: leave them (and spare two syncs each).
        if std::fs::read(&dest).is_ok_and(|old| old == bytes) {
            return Ok(());
        }
        let tmp = self.dir.join(format!(".{name}.tmp-{}", std::process::id()));
        let written = std::fs::File::create(&tmp)
            .and_then(|mut f| f.write_all(bytes).and_then(|()| f.sync_all()))
            .and_then(|()| std::fs::rename(&tmp, &dest))
            .and_then(|()| std::fs::File::open(&self.dir).and_then(|d| d.sync_all()));
        if written.is_err() {
            let _ = std::fs::remove_file(&tmp);
        }
        written.with_context(|| format!("writing {}", dest.display()))
    }
}

/// What `flow report` may do with a pipeline's results folder.
pub(super) enum ReportTarget {
    /// Its `run.json` names this plan: only `report/` is (re)drawn.
    Own,
    /// Absent or empty: the whole folder is written, `run.json` too.
    Fresh,
}

/// Where `flow report` of the plan `report` (of `file`) may draw into `dir`, or why not:
/// every file of a results folder belongs to the plan its `run.json` names, so a folder
/// of another plan, or one flow did not write, is refused (exit 2), never mixed.
pub(super) fn report_target(
    dir: &Path,
    report: &flow_engine::TaskKey,
    file: &Path,
    out: &Path,
) -> Result<ReportTarget, Failure> {
    if !dir.exists() {
        return Ok(ReportTarget::Fresh);
    }
    match flow_report_key(dir) {
        Some(theirs) if theirs == report.to_hex() => Ok(ReportTarget::Own),
        Some(theirs) => Err(Failure::BadInput(format!(
            "error: {} holds the results of another plan (its run.json names report {}, \
             {} plans report {}); flow report never mixes two plans in one folder: \
             `flow run {} --out {}` replaces them, or pass another --out",
            dir.display(),
            &theirs[..12],
            file.display(),
            &report.to_hex()[..12],
            file.display(),
            out.display()
        ))),
        None if holds_only_leftovers(dir) => Ok(ReportTarget::Fresh),
        None => Err(not_flows(dir)),
    }
}

/// Writes a [`ReportTarget::Fresh`] folder for `flow report`: `run.json` first (saying
/// the folder is being written), the report task's files, the figures (`draw`), then
/// `run.json` complete. Like a run's, the folder always names the plan its files belong to.
pub(super) fn write_for_report(
    dir: &Path,
    report: &flow_engine::TaskKey,
    files: &ReportFiles,
    draw: impl FnOnce() -> anyhow::Result<()>,
) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let results = ResultsDir {
        dir: dir.to_path_buf(),
        report: *report,
        previous: None,
        by_report: true,
    };
    results.write_run_json(&RunSummary::default(), Status::Running, None)?;
    results.write_files(files)?;
    draw()?;
    results.write_run_json(&RunSummary::default(), Status::Complete, None)
}

/// Refuses (exit 2) an output folder flow cannot write into: `out` (`--out`), or the
/// nearest of its ancestors that exists, is not a directory (`--out /dev/null`,
/// `--out FILE`, `--out FILE/sub`), or `dir` (`<out>/<name>`) exists and is not one.
pub(super) fn check_out(out: &Path, dir: &Path) -> Result<(), Failure> {
    for p in out.ancestors().filter(|p| !p.as_os_str().is_empty()) {
        match std::fs::metadata(p) {
            Ok(m) if m.is_dir() => break,
            Ok(_) if p == out => {
                return Err(Failure::BadInput(format!(
                    "error: --out {} is not a directory",
                    out.display()
                )));
            }
            Ok(_) => {
                return Err(Failure::BadInput(format!(
                    "error: --out {}: {} is not a directory",
                    out.display(),
                    p.display()
                )));
            }
            Err(_) => {} // absent (created later), or below a file found further up
        }
    }
    if dir.exists() && !dir.is_dir() {
        return Err(Failure::BadInput(format!(
            "error: {} is {} (flow writes the pipeline's results \
             there): remove it, or pass another --out",
            dir.display(),
            a_file_or_not(dir)
        )));
    }
    Ok(())
}

/// What `p`, which is not a directory, is instead.
fn a_file_or_not(p: &Path) -> &'static str {
    if p.is_file() {
        "a file, expected a directory"
    } else {
        "not a directory"
    }
}

/// `results/<name>.previous`, beside `results/<name>`.
fn previous_of(dir: &Path) -> std::path::PathBuf {
    let name = dir
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    dir.with_file_name(format!("{name}.previous"))
}

/// The report key that the `run.json` in `dir` names, if flow wrote it: a regular file
/// holding a JSON object with a `status` and a 64-digit hexadecimal `report`.
pub(super) fn flow_report_key(dir: &Path) -> Option<String> {
    let path = dir.join("run.json");
    if !std::fs::symlink_metadata(&path).is_ok_and(|m| m.is_file()) {
        return None;
    }
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&path).ok()?).ok()?;
    v["status"].as_str()?;
    let report = v["report"].as_str()?;
    (report.len() == 64 && report.bytes().all(|b| b.is_ascii_hexdigit()))
        .then(|| report.to_string())
}

/// Whether `dir` holds anything besides `run.json` and flow's temporary files.
fn has_results(dir: &Path) -> bool {
    std::fs::read_dir(dir).is_ok_and(|entries| {
        entries.flatten().any(|e| {
            let n = e.file_name().to_string_lossy().into_owned();
            n != "run.json" && super::report::leftover_pid(&n).is_none()
        })
    })
}

/// Whether `dir` is empty but for what a flow killed while writing its first `run.json`
/// leaves (`.run.json.tmp-PID`).
fn holds_only_leftovers(dir: &Path) -> bool {
    std::fs::read_dir(dir).is_ok_and(|entries| {
        entries.flatten().all(|e| {
            let n = e.file_name().to_string_lossy().into_owned();
            n.strip_prefix(".run.json.tmp-")
                .is_some_and(|pid| !pid.is_empty() && pid.bytes().all(|b| b.is_ascii_digit()))
                && e.file_type().is_ok_and(|t| t.is_file())
        })
    })
}

/// The refusal to take a folder flow did not write.
fn not_flows(dir: &Path) -> Failure {
    Failure::BadInput(format!(
        "error: {} exists and was not written by flow (it holds no run.json of flow's); \
         flow never moves or deletes a folder it did not write: move it away, or pick \
         another --out or pipeline `name`",
        dir.display()
    ))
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
