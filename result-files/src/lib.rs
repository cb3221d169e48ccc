//! The result files of a pipeline's `report` task, one serde type per row.
//!
//! # Brief overview
//!
//! Each CSV file of `results/<name>/` has one row type here ([`ScoreRow`] for `scores.csv`,
//! [`MethodRow`] for `methods.csv`, ...), implementing [`ResultFile`], which names the file.
//! The header is the type's field names ([`columns`]), so a renamed or added column is one
//! edit, and a field the writer renames is a compile error in the reader. [`to_csv`] writes
//! the rows the way `flow run` always has: numbers as Rust's `{}` formats them (shortest
//! round trip, `1` not `1.0`), non-finite and missing numbers as empty cells, and the header
//! even when there are no rows. [`from_csv`] reads them back. `selection.json` is a
//! [`Selection`]. [`TableColumn`] is a column of the paper's Table *alldomains*, which the
//! selectors declare and the report draws.
//!
//! The report stage (`flow-stages`) writes these files, `flow-report` reads them, and the
//! report's tests build their fixtures from the same types. This crate depends on nothing of
//! flow's.
//!
//! ```
//! use flow_results::{PairedRow, from_csv, to_csv};
//! let rows = vec![PairedRow {
//!     method: "rrs-5".into(),
//!     baseline: "cv-5".into(),
//!     n: 3,
//!     mean_diff: 0.25,
//!     se: Some(f64::NAN),
//!     ci_low: Some(-1.0),
//!     ci_high: None,
//! }];
//! let text = to_csv(&rows).unwrap();
//! assert_eq!(text, "method,baseline,n,mean_diff,se,ci_low,ci_high\nrrs-5,cv-5,3,0.25,,-1,\n");
//! let back: Vec<PairedRow> = from_csv(&text).unwrap();
//! assert_eq!((back[0].se, back[0].ci_low), (None, Some(-1.0)));
//! ```
#![warn(missing_docs)]

mod columns;
mod error;
mod file;
mod format;
mod rows;
mod selection;
mod table;

pub use columns::columns;
pub use error::Error;
pub use file::{ResultFile, from_csv, to_csv};
pub use format::{CvMeans, NumList};
pub use rows::{
    AhRow, DeployedRow, DrawRow, HeatRow, MethodRow, PairedRow, ReplicateRow, ScoreRow,
};
pub use selection::{Chosen, Selection, selection_json};
pub use table::TableColumn;
