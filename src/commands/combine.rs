//! `flow combine PIPELINE`: the results of a pipeline's replicates run in separate
//! sittings (`flow run P --replicates A-B`, each in `<out>/<name>.replicates-A-B/`)
//! joined into `<out>/<name>/`, byte for byte the files one run of those replicates
//! writes, with their report. A cache does not outlive the machine it was made on; the
//! slices' committed result folders do.

use std::path::{Path, PathBuf};

use flow_stages::pipeline::{Pipeline, Slice};
use flow_stages::stage::ReportFiles;

use super::results_dir::{ResultsDir, Status, check_out, read_files, run_json};
use super::slices::report_key;
use super::{Failure, Outcome, load_pipeline, outln};
use crate::cli::CombineArgs;
use crate::exit_code;

/// `flow combine PIPELINE [--out DIR]`.
pub fn combine(a: CombineArgs) -> Outcome {
    let pipeline = load_pipeline(&a.pipeline)?;
    let slices = find_slices(&pipeline, &a.out)?;
    let mut read = Vec::new();
    for (slice, dir) in &slices {
        check_slice(&pipeline, *slice, dir, &a.pipeline)?;
        read.push((*slice, read_files(dir)?));
    }
    let parts: Vec<(Slice, &ReportFiles)> = read.iter().map(|(s, f)| (*s, f)).collect();
    let files = pipeline.combine(&parts).map_err(|e| {
        Failure::BadInput(format!(
            "error: {}: cannot combine the slices in {}: {e}",
            a.pipeline.display(),
            a.out.display()
        ))
    })?;
    let n = slices.last().map(|(s, _)| s.first + s.count).unwrap_or(0);
    let whole = Slice { first: 0, count: n };
    let key = report_key(&pipeline, whole)?;
    let dir = a.out.join(&pipeline.name);
    check_out(&a.out, &dir)?;
    let names = slices
        .iter()
        .map(|(_, d)| {
            d.file_name()
                .unwrap_or_default()
                .to_string_lossy()
                .into_owned()
        })
        .collect();
    let results = ResultsDir::prepare_combined(&dir, &key, names)?;
    results.write_files(&files.files)?;
    let input = super::report::input(&pipeline, files);
    super::report::write_pipeline_report(&a.out, &input)?;
    results.write_run_json(&Default::default(), Status::Complete, None)?;
    if let Some(md) = input.files.get("summary.md") {
        outln!("{md}");
    }
    let list: Vec<String> = slices.iter().map(|(s, _)| s.to_string()).collect();
    outln!(
        "combined replicates {} ({}) of {} into {}",
        whole,
        list.join(", "),
        pipeline.replicates,
        dir.display()
    );
    if n < pipeline.replicates {
        outln!(
            "replicates {}-{} are not run yet: `flow run {} --replicates {}-{}`, then combine again",
            n + 1,
            pipeline.replicates,
            a.pipeline.display(),
            n + 1,
            pipeline.replicates
        );
    }
    Ok(exit_code::OK)
}

/// The folders `<out>/<name>.replicates-A-B/` of the pipeline's slices, by first replicate.
fn find_slices(p: &Pipeline, out: &Path) -> Result<Vec<(Slice, PathBuf)>, Failure> {
    let entries = std::fs::read_dir(out).map_err(|e| {
        Failure::BadInput(format!(
            "error: --out {}: {e}; it should hold the folders `flow run {} --replicates A-B` wrote",
            out.display(),
            p.file.display()
        ))
    })?;
    let mut slices: Vec<(Slice, PathBuf)> = entries
        .flatten()
        .filter(|e| e.file_type().is_ok_and(|t| t.is_dir()))
        .filter_map(|e| Some((p.slice_of(&e.file_name().to_string_lossy())?, e.path())))
        .collect();
    slices.sort();
    if slices.is_empty() {
        return Err(Failure::BadInput(format!(
            "error: {} holds no slice of pipeline `{}` (folders `{}.replicates-A-B`): run \
             `flow run {} --replicates 1-K` first",
            out.display(),
            p.name,
            p.name,
            p.file.display()
        )));
    }
    Ok(slices)
}

/// Refuses a slice's folder that is not the complete results of this pipeline's slice:
/// its `run.json` must say complete and name the report this pipeline's slice plans.
fn check_slice(p: &Pipeline, slice: Slice, dir: &Path, file: &Path) -> Result<(), Failure> {
    let rerun = format!(
        "`flow run {} --replicates {slice}` writes it again",
        file.display()
    );
    let json = run_json(dir).ok_or_else(|| {
        Failure::BadInput(format!(
            "error: {} holds no run.json of flow's: {rerun}",
            dir.display()
        ))
    })?;
    if json.get("complete").and_then(|v| v.as_bool()) != Some(true) {
        return Err(Failure::BadInput(format!(
            "error: {}: its run did not complete: {rerun}",
            dir.display()
        )));
    }
    let key = report_key(p, slice)?;
    if json.get("report").and_then(|v| v.as_str()) != Some(key.to_hex().as_str()) {
        return Err(Failure::BadInput(format!(
            "error: {}: its results are of another plan than {}'s replicates {slice} (the \
             pipeline, its data or flow changed since): {rerun}",
            dir.display(),
            file.display()
        )));
    }
    Ok(())
}
