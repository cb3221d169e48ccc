use std::path::PathBuf;

/// Everything the RL stages can fail with. Messages are lowercase fragments; the binary
/// adds the task label in front.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A hyperparameter or stage parameter is out of range or inconsistent.
    #[error("invalid parameter `{field}`: {msg}")]
    Param {
        /// The hyperparameter's YAML name.
        field: String,
        /// What is wrong.
        msg: String,
    },
    /// A name that is not one of a concept's values.
    #[error(transparent)]
    Name(#[from] crate::names::UnknownName),
    /// An algorithm cannot run on this data or failed numerically.
    #[error("{algo}: {msg}")]
    Algo {
        /// The algorithm's YAML name.
        algo: &'static str,
        /// What went wrong.
        msg: String,
    },
    /// Arrays of the wrong shape met at a public numeric boundary.
    #[error("shape mismatch in {what}: expected {expected}, got {got}")]
    ShapeMismatch {
        /// Which array.
        what: &'static str,
        /// Expected shape, written out.
        expected: String,
        /// Actual shape, written out.
        got: String,
    },
    /// A data file is malformed. `row` is 1-based and counts the header as row 1.
    #[error("{}:{row}: column `{column}`: {msg}", path.display())]
    Csv {
        /// The file.
        path: PathBuf,
        /// 1-based line of the offending row.
        row: usize,
        /// The column, or a description of the row-level problem.
        column: String,
        /// What is wrong.
        msg: String,
    },
    /// The dataset does not suit the requested operation (wrong domain, empty, ...).
    #[error("data: {0}")]
    Data(String),
    /// A user-supplied training command failed or wrote an invalid policy.
    #[error("command for {ah} failed: {msg}\n--- stderr ---\n{stderr}")]
    Command {
        /// The AH pair's label.
        ah: String,
        /// What went wrong.
        msg: String,
        /// The command's standard error.
        stderr: String,
    },
    /// A policy could not answer.
    #[error(transparent)]
    Policy(#[from] crate::data::PolicyError),
    /// Reading or writing a file.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
}

/// Result with the stages' [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;
