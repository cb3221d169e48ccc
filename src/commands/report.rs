//! `flow report`: the paper's figures and tables of pipelines already run, drawn by
//! `flow-report` from each pipeline's cached report artifact (or, without one, from the
//! folder `flow combine` wrote of its replicates' slices) into `results/<name>/report/`
//! (and `results/combined/` for several pipelines). `flow run` ends with the same.

use std::path::{Path, PathBuf};

use anyhow::Context;
use flow_engine::Cache;
use flow_stages::pipeline::{Pipeline, Source};
use flow_stages::stage::ReportFiles;

use super::{Failure, Outcome, load_pipeline, open_existing_cache, outln};
use crate::cli::ReportArgs;
use crate::exit_code;

/// The folder of the combined report of several pipelines, beside theirs.
pub const COMBINED: &str = "combined";

/// `flow report PIPELINE...`.
pub fn report(a: ReportArgs) -> Outcome {
    let pipelines = a
        .pipelines
        .iter()
        .map(|p| load_pipeline(p))
        .collect::<Result<Vec<_>, _>>()?;
    for (i, p) in pipelines.iter().enumerate() {
        if let Some(q) = pipelines[..i].iter().find(|q| q.name == p.name) {
            return Err(Failure::BadInput(format!(
                "error: {} and {} both name their pipeline `{}`, so both reports would go to \
                 {}: give one of them another `name`",
                q.file.display(),
                p.file.display(),
                p.name,
                a.out.join(&p.name).display()
            )));
        }
        if pipelines.len() > 1 && p.name == COMBINED {
            return Err(Failure::BadInput(format!(
                "error: {}: pipeline `{COMBINED}` would share {} with the combined report of \
                 the pipelines given: give it another `name`",
                p.file.display(),
                a.out.join(COMBINED).display()
            )));
        }
    }
    // Without a cache, only the folders `flow combine` wrote can be drawn.
    let cache = open_existing_cache(&a.cache.cache)?;
    // Every folder is checked before any is written.
    let combined = a.out.join(COMBINED);
    if pipelines.len() > 1 && !combined_is_flows(&combined) {
        return Err(Failure::BadInput(format!(
            "error: {} exists and was not written by flow (a combined report holds \
             index.html and alldomains.md); flow never replaces a folder it did not write: \
             move it away, or pass another --out",
            combined.display()
        )));
    }
    let mut inputs = Vec::new();
    let mut targets = Vec::new();
    for p in &pipelines {
        // A wave at a time: one replicate's graph in memory, however many there are.
        let report = p.report_key().map_err(|e| Failure::Other(e.into()))?;
        let dir = a.out.join(&p.name);
        let cached = match &cache {
            Some(cache) => report_files(cache, &report)?.map(|f| (report, f)),
            None => None,
        };
        let Some((key, files)) = cached.map_or_else(
            || super::slices::combined_files(p, &dir, &report),
            |c| Ok(Some(c)),
        )?
        else {
            return Err(Failure::BadInput(format!(
                "error: {}: pipeline `{}` has no results in {} (nor combined ones in {}): run \
                 `flow run {}` first",
                p.file.display(),
                p.name,
                a.cache.cache.display(),
                dir.display(),
                p.file.display()
            )));
        };
        super::results_dir::check_out(&a.out, &dir)?;
        let target = super::results_dir::report_target(&dir, &key, &p.file, &a.out)?;
        inputs.push(input(p, files));
        targets.push((dir, key, target));
    }
    for (i, (dir, key, target)) in inputs.iter().zip(&targets) {
        let draw = || write_pipeline_report(&a.out, i).map(drop);
        match target {
            super::results_dir::ReportTarget::Own => draw()?,
            super::results_dir::ReportTarget::Fresh => {
                super::results_dir::write_for_report(dir, key, &i.files, draw)?;
            }
        }
        outln!(
            "report in {}",
            dir.join("report").join("index.html").display()
        );
    }
    if inputs.len() > 1 {
        let links: Vec<(String, String)> = inputs
            .iter()
            .map(|i| (format!("../{}/report/index.html", i.name), i.name.clone()))
            .collect();
        let report =
            flow_report::combined_report(&inputs, &links).context("drawing the combined report")?;
        write_dir(&combined, &report)?;
        outln!(
            "combined report in {}",
            combined.join("index.html").display()
        );
    }
    Ok(exit_code::OK)
}

/// Whether `dir` may take a combined report: absent, empty, or one flow drew (which
/// always holds `index.html` and `alldomains.md`). Drawing replaces the folder whole.
fn combined_is_flows(dir: &Path) -> bool {
    if !dir.exists() {
        return true;
    }
    let empty = std::fs::read_dir(dir).is_ok_and(|mut d| d.next().is_none());
    empty
        || ["index.html", "alldomains.md"]
            .iter()
            .all(|f| std::fs::symlink_metadata(dir.join(f)).is_ok_and(|m| m.is_file()))
}

/// What `flow-report` reads of a pipeline: its name and dataset, and its report's files.
pub fn input(p: &Pipeline, files: ReportFiles) -> flow_report::PipelineInput {
    let trajectories = match &p.source {
        Source::Simulated { trajectories, .. } => Some(*trajectories),
        Source::Gym(g) => g.data.generated(),
        Source::Csv { .. } => None,
    };
    flow_report::PipelineInput {
        name: p.name.clone(),
        domain: match &p.source {
            Source::Simulated { domain, .. } => domain.to_string(),
            Source::Csv { format, .. } => format!("{} (csv)", format.domain()),
            Source::Gym(g) => match &g.data {
                flow_stages::pipeline::GymData::Generate { .. }
                | flow_stages::pipeline::GymData::Mixture { .. } => g.env.clone(),
                flow_stages::pipeline::GymData::Import { format, .. } => {
                    format!("{} ({format})", g.env)
                }
            },
        },
        trajectories,
        files: files.files,
        columns: flow_stages::select::table_columns(),
    }
}

/// Whether `dir` holds the report's files, byte for byte, and nothing else.
fn holds_exactly(dir: &Path, report: &flow_report::Report) -> bool {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return false;
    };
    let mut names = 0;
    for e in entries {
        let Ok(e) = e else { return false };
        let name = e.file_name().to_string_lossy().into_owned();
        match report.files.get(&name) {
            Some(bytes) if std::fs::read(e.path()).is_ok_and(|b| b == *bytes) => names += 1,
            _ => return false,
        }
    }
    names == report.files.len()
}

/// Draws one pipeline's report into `out/<name>/report/`; returns that folder.
pub fn write_pipeline_report(
    out: &Path,
    input: &flow_report::PipelineInput,
) -> anyhow::Result<PathBuf> {
    let report = flow_report::pipeline_report(input)
        .with_context(|| format!("drawing the report of `{}`", input.name))?;
    let dir = out.join(&input.name).join("report");
    write_dir(&dir, &report)?;
    Ok(dir)
}

/// Writes a report's files to a fresh hidden folder beside `dir`, syncs them, then puts it
/// in place of `dir`: a reader sees the old report or the whole new one, and no file of an
/// older report is left beside the new ones.
fn write_dir(dir: &Path, report: &flow_report::Report) -> anyhow::Result<()> {
    use std::io::Write;
    if holds_exactly(dir, report) {
        return Ok(()); // a rerun drew the same report
    }
    let parent = dir.parent().unwrap_or(Path::new("."));
    std::fs::create_dir_all(parent).with_context(|| format!("creating {}", parent.display()))?;
    let base = dir
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    super::results_dir::sweep_leftovers(parent, Some(&base));
    let tmp = parent.join(format!(".{base}.tmp-{}", std::process::id()));
    let old = parent.join(format!(".{base}.old-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
    for (name, bytes) in &report.files {
        let path = tmp.join(name);
        std::fs::File::create(&path)
            .and_then(|mut f| f.write_all(bytes).and_then(|()| f.sync_all()))
            .with_context(|| format!("writing {}", path.display()))?;
    }
    if dir.exists() {
        std::fs::rename(dir, &old).with_context(|| format!("moving {} aside", dir.display()))?;
    }
    std::fs::rename(&tmp, dir).with_context(|| format!("writing {}", dir.display()))?;
    let _ = std::fs::remove_dir_all(&old);
    let _ = std::fs::File::open(parent).and_then(|d| d.sync_all());
    Ok(())
}

/// The report task's files, read back from the cache; `None` when it was never computed.
pub fn report_files(
    cache: &Cache,
    report: &flow_engine::TaskKey,
) -> anyhow::Result<Option<ReportFiles>> {
    let Some(row) = cache.index().result(report).map_err(anyhow::Error::from)? else {
        return Ok(None);
    };
    let bytes = cache.get(&row.artifact).map_err(anyhow::Error::from)?;
    serde_json::from_slice(&bytes)
        .context("decoding the report")
        .map(Some)
}
