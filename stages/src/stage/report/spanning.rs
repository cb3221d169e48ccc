//! The files that span replicates (`methods.csv`, `paired.csv`, `summary.md`), computed
//! from `replicates.csv` and `draws.csv` only, read back as the files hold them. So a
//! pipeline's replicates run in separate sittings (`flow run --replicates A-B`) combine into
//! byte for byte the files of one run of all of them (`combine.rs`): both go through the
//! same text.

use std::collections::BTreeMap;

use flow_results::{ResultFile, to_csv};

use super::methods::methods_rows;
use super::paired::{paired, paired_rows};
use super::params::ReportParams;
use super::record::Records;
use super::summary::summary_md;

/// Adds `methods.csv`, `paired.csv` (with 2 or more replicates) and `summary.md` to
/// `files`, from its `replicates.csv` and `draws.csv` alone.
pub(super) fn add_spanning_files(
    p: &ReportParams,
    files: &mut BTreeMap<String, String>,
) -> Result<(), String> {
    let records = Records::read(files)?;
    let summaries = records.summaries(p);
    let csv = |e: flow_results::Error| e.to_string();
    let methods = methods_rows(p, &records, &summaries);
    files.insert(
        flow_results::MethodRow::FILE.into(),
        to_csv(&methods).map_err(csv)?,
    );
    let paired = paired(p, &summaries);
    if p.replicates >= 2 {
        files.insert(
            flow_results::PairedRow::FILE.into(),
            to_csv(&paired_rows(&paired)).map_err(csv)?,
        );
    }
    let md = summary_md(p, &records.first(p), &summaries, &paired);
    files.insert("summary.md".into(), md);
    Ok(())
}
