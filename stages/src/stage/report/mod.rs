//! The `report` task: the files of `results/<name>/` (`scores.csv`, `selection.json`,
//! `deployed.csv`, `ah.csv`, `methods.csv`, `draws.csv`, `heatmap.csv`, `paired.csv` with
//! replicates, and `summary.md`), built from artifacts only, so they are byte-identical for
//! any `--jobs` or machine. Every figure of `flow report` reads these files; none
//! recomputes a selection. Their rows are the types of `flow-results`.
//!
//! - `stage.rs`: the task kind, its inputs, and the figure procedure's draws per replicate;
//! - `params.rs`, `replicate.rs`: what every file is built from;
//! - `stats.rs`: Student-t, means and standard errors over replicates and seeds;
//! - one file per result file: `scores.rs`, `selection.rs` (`selection.json`,
//!   `deployed.csv`), `ah.rs`, `methods.rs`, `draws.rs`, `heatmap.rs`, `paired.rs`
//!   (the paired differences and `paired.csv`), `summary.rs` (`summary.md`);
//! - `record.rs`: `replicates.csv` and its records read back; `spanning.rs`: the files
//!   spanning replicates computed from it and `draws.csv` as written; `combine.rs`: slices of a pipeline's replicates run in
//!   separate sittings, combined into the files of one run (`flow combine`).

mod ah;
mod combine;
mod draws;
mod heatmap;
mod methods;
mod paired;
mod params;
mod record;
mod replicate;
mod scores;
mod selection;
mod spanning;
mod stage;
mod stats;
mod summary;

pub(crate) use combine::combine;
pub(crate) use params::ReportParams;
pub(crate) use stage::{ReplicateInputs, ReportInputs, ReportStage};
