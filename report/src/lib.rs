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
//! ```
//! use std::collections::BTreeMap;
//! let files = BTreeMap::from([
//!     ("scores.csv".to_string(), "ah,algo,train,eval,estimate,bca_lower,true_value\n".to_string()),
//!     ("methods.csv".to_string(), "selector,splits,replicates,draws,resampled_mean,resampled_se,\
//!         resampled_p05,resampled_p95,p_best,p_best_se,regret_mean,regret_se,split_failure,\
//!         deployed_ah,deployed_mean,deployed_sd\noracle,,1,,,,,,,,,,,a,1.5,\n".to_string()),
//! ]);
//! let p = flow_report::PipelineInput {
//!     name: "demo".into(), domain: "chain".into(), trajectories: Some(200), files,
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
