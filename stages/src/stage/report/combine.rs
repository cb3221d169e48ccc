//! The replicates of one pipeline run in separate sittings, combined into the files one
//! run of all of them writes.

use std::collections::BTreeMap;

use flow_results::{
    DeployedRow, DrawRow, HeatRow, ReplicateRow, ResultFile, ScoreRow, from_csv, to_csv,
};

use super::params::ReportParams;
use super::spanning::add_spanning_files;

/// The files of `results/<name>/` for replicates `1..=p.replicates`, from the files of
/// runs of consecutive slices of them (`slices`, in replicate order, the first holding
/// replicate 1): the per-replicate files concatenated, `selection.json` and `ah.csv` of
/// replicate 1, and the files that span replicates computed from the concatenation, as
/// the report task computes them.
pub(crate) fn combine(
    p: &ReportParams,
    slices: &[&BTreeMap<String, String>],
) -> Result<BTreeMap<String, String>, String> {
    let first = slices.first().ok_or("no replicates to combine")?;
    let mut files = BTreeMap::new();
    for name in ["selection.json", "ah.csv"] {
        let text = first
            .get(name)
            .ok_or_else(|| format!("{name} is missing"))?;
        files.insert(name.to_string(), text.clone());
    }
    concat::<ScoreRow>(slices, &mut files)?;
    concat::<DeployedRow>(slices, &mut files)?;
    concat::<DrawRow>(slices, &mut files)?;
    concat::<HeatRow>(slices, &mut files)?;
    concat::<ReplicateRow>(slices, &mut files)?;
    add_spanning_files(p, &mut files)?;
    Ok(files)
}

/// `T`'s file of every slice, one after the other.
fn concat<T: ResultFile>(
    slices: &[&BTreeMap<String, String>],
    files: &mut BTreeMap<String, String>,
) -> Result<(), String> {
    let mut rows: Vec<T> = Vec::new();
    for s in slices {
        let text = s
            .get(T::FILE)
            .ok_or_else(|| format!("{} is missing", T::FILE))?;
        rows.extend(from_csv::<T>(text).map_err(|e| format!("{}: {e}", T::FILE))?);
    }
    files.insert(T::FILE.into(), to_csv(&rows).map_err(|e| e.to_string())?);
    Ok(())
}
