//! The report of a slice of a pipeline's replicates, and the folder `flow combine`
//! writes: shared by `flow combine` (which checks slices by their report key) and
//! `flow report` (which draws a combined folder without a cache).

use std::path::Path;

use flow_stages::pipeline::{Pipeline, Slice};
use flow_stages::stage::ReportFiles;

use super::Failure;
use super::results_dir::{read_files, run_json};

/// The key of the report of `slice` of the pipeline (of replicates `1..=N`: the key of
/// the pipeline with `replicates: N`).
pub(super) fn report_key(p: &Pipeline, slice: Slice) -> Result<flow_engine::TaskKey, Failure> {
    let cut = p
        .clone()
        .only(slice)
        .map_err(|e| Failure::BadInput(format!("error: {e}")))?;
    cut.report_key().map_err(|e| Failure::Other(e.into()))
}

/// The files of `dir` when `flow combine` wrote them from slices of `p` and they are the
/// complete results of its first replicates as `p` now plans them; `None` otherwise.
/// `whole` is the key of `p`'s own report (all its replicates), which the caller has:
/// only a combination of fewer replicates needs another expansion.
pub(super) fn combined_files(
    p: &Pipeline,
    dir: &Path,
    whole: &flow_engine::TaskKey,
) -> Result<Option<(flow_engine::TaskKey, ReportFiles)>, Failure> {
    let Some(json) = run_json(dir) else {
        return Ok(None);
    };
    let by_combine = json.get("written_by").and_then(|v| v.as_str()) == Some("flow combine");
    let complete = json.get("complete").and_then(|v| v.as_bool()) == Some(true);
    let end = json
        .get("combined")
        .and_then(|v| v.as_array())
        .and_then(|l| l.last())
        .and_then(|v| v.as_str())
        .and_then(|name| p.slice_of(name))
        .map(|s| s.first + s.count);
    let (true, true, Some(n)) = (by_combine, complete, end) else {
        return Ok(None);
    };
    let key = if n == p.replicates {
        *whole
    } else {
        report_key(p, Slice { first: 0, count: n })?
    };
    if json.get("report").and_then(|v| v.as_str()) != Some(key.to_hex().as_str()) {
        return Ok(None);
    }
    Ok(Some((key, read_files(dir)?)))
}
