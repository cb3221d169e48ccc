//! The paper's figures and tables from a pipeline's result files.
//!
//! # Brief overview
//!
//! [`pipeline_report`] takes one [`PipelineInput`] (a pipeline's name, its dataset, and the
//! files of its `report` task: `scores.csv`, `methods.csv`, `draws.csv`, `heatmap.csv`,
//! `paired.csv`) and returns a [`Report`]: the files of `results/<name>/report/`. Each
//! figure is a PNG and an SVG drawn by plotters with an embedded font (DejaVu Sans), next to
//! a CSV of every number it shows; tables are Markdown, CSV and LaTeX; `index.html` shows
//! them all. [`combined_report`] does the same over several pipelines. The crate knows
//! nothing of the cache or of how the numbers were computed: it only reads and draws.
//!
//! The files are those `flow run` writes, rows of `flow-results` types:
//!
//! ```
//! use std::collections::BTreeMap;
//! use flow_results::{MethodRow, ResultFile, ScoreRow, to_csv};
//! let oracle = MethodRow {
//!     selector: "oracle".into(), splits: None, replicates: 1, draws: None,
//!     resampled_mean: None, resampled_se: None, resampled_p05: None, resampled_p95: None,
//!     p_best: None, p_best_se: None, regret_mean: None, regret_se: None,
//!     split_failure: None, pool_failure: None, deployed_ah: Some("a".into()), deployed_mean: Some(1.5),
//!     deployed_sd: None,
//! };
//! let files = BTreeMap::from([
//!     (ScoreRow::FILE.to_string(), to_csv::<ScoreRow>(&[]).unwrap()),
//!     (MethodRow::FILE.to_string(), to_csv(&[oracle]).unwrap()),
//! ]);
//! let p = flow_report::PipelineInput {
//!     name: "demo".into(), domain: "chain".into(), trajectories: Some(200), files,
//!     columns: Vec::new(), // `flow report` passes `flow_stages::select::table_columns()`
//! };
//! let report = flow_report::pipeline_report(&p).unwrap();
//! assert!(report.files.contains_key("index.html"));
//! assert!(String::from_utf8_lossy(&report.files["alldomains.md"]).contains("1.500†"));
//! ```
#![warn(missing_docs)]

mod error;
mod figure;
mod html;
mod input;
mod plot;
mod report;
mod section;
mod stats;

pub use error::Error;
pub use input::PipelineInput;
pub use report::{Report, combined_report, pipeline_report};
