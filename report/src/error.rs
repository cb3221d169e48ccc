//! The crate's one error type.

/// What can go wrong while reading result files or drawing a figure.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A result file the report needs is not among the pipeline's files.
    #[error("pipeline `{pipeline}`: its results have no `{file}`")]
    MissingFile {
        /// The pipeline's name.
        pipeline: String,
        /// The file's name.
        file: String,
    },
    /// A result file does not parse.
    #[error("pipeline `{pipeline}`: reading `{file}`")]
    Csv {
        /// The pipeline's name.
        pipeline: String,
        /// The file's name.
        file: String,
        /// The parse error.
        #[source]
        source: csv::Error,
    },
    /// Drawing or encoding a figure failed.
    #[error("drawing `{figure}`: {message}")]
    Draw {
        /// The figure's file stem.
        figure: String,
        /// What the backend said.
        message: String,
    },
}
