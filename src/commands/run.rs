use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::Context;
use flow_engine::{Cache, Executor, LocalExecutor, RunSummary, Runner};
use flow_stages::stage::ReportFiles;

use super::{Failure, Outcome, load_pipeline};
use crate::cli::RunArgs;
use crate::exit_code;
use crate::reporter::Progress;

/// `flow run`: check the pipeline, ingest its data file, run what is not cached, write
/// `results/<name>/`.
pub fn run(a: RunArgs, quiet: bool) -> Outcome {
    if a.jobs == Some(0) {
        return Err(Failure::BadInput("error: --jobs must be at least 1".into()));
    }
    let pipeline = load_pipeline(&a.pipeline)?;
    let expanded = pipeline.expand().map_err(|e| Failure::Other(e.into()))?;

    // Only now, with every input checked, is the cache touched.
    let cache = Arc::new(
        Cache::open(&a.cache.cache)
            .with_context(|| format!("opening cache {}", a.cache.cache.display()))?,
    );
    let cancel = Arc::new(AtomicBool::new(false));
    install_ctrlc(cancel.clone());
    let progress = Arc::new(Progress::new(quiet));
    let registry = Arc::new(flow_stages::stage::registry());
    let runner = Runner::new(cache.clone(), registry, progress.clone()).with_cancel(cancel.clone());
    for ext in &expanded.external {
        runner
            .ingest(&ext.spec, &ext.bytes)
            .context("ingesting the data file")?;
    }
    let mut builder = LocalExecutor::builder().keep_going(a.keep_going);
    if let Some(j) = a.jobs {
        builder = builder.jobs(j);
    }
    if std::env::var_os("FLOW_REVERSE_READY").is_some() {
        builder = builder.reverse_ready(true); // determinism tests: start ready tasks in reverse
    }
    let summary = builder
        .build()
        .execute(&expanded.dag, &runner)
        .map_err(|e| Failure::Other(e.into()))?;
    progress.finish();

    let out_dir = a.out.join(&pipeline.name);
    std::fs::create_dir_all(&out_dir).with_context(|| format!("creating {}", out_dir.display()))?;
    write_run_json(&out_dir, &summary)?;

    for (label, error) in &summary.failures {
        eprintln!("error: task `{label}` failed: {error}");
    }
    let complete = summary.failures.is_empty() && !summary.interrupted && summary.not_run == 0;
    if complete {
        let report = cache
            .index()
            .result(&expanded.report)
            .map_err(anyhow::Error::from)?
            .context("report missing")?;
        let bytes = cache
            .store()
            .get(&report.artifact)
            .map_err(anyhow::Error::from)?;
        let files: ReportFiles = serde_json::from_slice(&bytes).context("decoding the report")?;
        for (name, content) in &files.files {
            let p = out_dir.join(name);
            std::fs::write(&p, content).with_context(|| format!("writing {}", p.display()))?;
        }
        if let Some(md) = files.files.get("summary.md") {
            println!("{md}");
        }
        println!("results in {}", out_dir.display());
    }
    println!("{}", summary.line());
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

fn write_run_json(dir: &Path, s: &RunSummary) -> anyhow::Result<()> {
    let pick = |f: fn(&flow_engine::StageCounts) -> usize| -> BTreeMap<&str, usize> {
        s.stages
            .iter()
            .map(|(k, c)| (k.as_str(), f(c)))
            .filter(|(_, n)| *n > 0)
            .collect()
    };
    let v = serde_json::json!({
        "tasks": s.tasks,
        "cached": pick(|c| c.cached),
        "executed": pick(|c| c.executed),
        "failed": pick(|c| c.failed),
        "interrupted": s.interrupted,
    });
    let p = dir.join("run.json");
    std::fs::write(&p, serde_json::to_string_pretty(&v)? + "\n")
        .with_context(|| format!("writing {}", p.display()))
}

/// First Ctrl-C: stop starting tasks, let running ones finish and record. Second: leave now
/// (what is recorded stays valid; running tasks are lost, as with `kill -9`).
fn install_ctrlc(cancel: Arc<AtomicBool>) {
    let _ = ctrlc::set_handler(move || {
        if cancel.swap(true, Ordering::SeqCst) {
            flow_stages::algo::kill_running_commands();
            std::process::exit(exit_code::INTERRUPTED);
        }
        eprintln!("\ninterrupting: waiting for running tasks to finish (Ctrl-C again to stop now)");
    });
}
