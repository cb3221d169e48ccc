//! The crate's error.

/// Writing a result file failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A CSV file could not be written.
    #[error("writing {file}")]
    Csv {
        /// The file.
        file: &'static str,
        /// Why.
        #[source]
        source: csv::Error,
    },
    /// `selection.json` could not be written.
    #[error("writing selection.json")]
    Json(#[source] serde_json::Error),
}
