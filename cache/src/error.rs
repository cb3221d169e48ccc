use std::path::PathBuf;

/// Errors of the cache.
///
/// Each message is complete on its own and no variant exposes a `source()`: the binary
/// prints error chains (`{:#}`), and a message that also named its source would print the
/// same OS or SQLite text twice.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A filesystem operation failed.
    #[error("{}: {error}", path.display())]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The cause.
        error: std::io::Error,
    },
    /// The SQLite index failed.
    #[error("cache index {}: {error}", path.display())]
    Sql {
        /// The database file.
        path: PathBuf,
        /// The cause.
        error: rusqlite::Error,
    },
    /// The index file is not a valid SQLite database any more (a disk fault, a copy cut
    /// short). Nothing in it can be trusted, but every artifact in `objects/` still can.
    #[error(
        "the cache index {p} is damaged ({what}). To recover, move it away: \
         `mv {p} {p}.damaged` (and any {p}-wal and {p}-shm beside it). \
         The artifacts in objects/ are kept; the next run recomputes into a fresh index.",
        p = .path.display()
    )]
    DamagedIndex {
        /// The database file.
        path: PathBuf,
        /// What SQLite said.
        what: String,
    },
    /// The cache path names something that is not a directory.
    #[error("{} is a file, expected a directory", path.display())]
    NotADirectory {
        /// The path given as the cache.
        path: PathBuf,
    },
    /// The cache cannot be written (its directory is not writable, the filesystem is
    /// mounted read-only, or `FLOW_CACHE_READ_ONLY` is set), and the operation needs to.
    #[error("the cache {} is read-only", path.display())]
    ReadOnly {
        /// The cache directory or index file.
        path: PathBuf,
    },
    /// An artifact's bytes no longer hash to its name.
    #[error("artifact {expected} is corrupt (its bytes hash to {actual})")]
    Corrupt {
        /// The name it is stored under.
        expected: ContentHash,
        /// What the bytes hash to now.
        actual: ContentHash,
    },
    /// An artifact is recorded but its file is gone.
    #[error("artifact {0} is missing from the store")]
    Missing(ContentHash),
    /// A string is not a 64-digit hex hash (or a unique prefix of one).
    #[error("`{0}` is not a valid key")]
    BadKey(String),
    /// Stored metadata could not be decoded.
    #[error("cache metadata for {key}: {msg}")]
    Metadata {
        /// The task key.
        key: String,
        /// What is wrong.
        msg: String,
    },
}

use crate::ContentHash;

/// Result with the cache's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

pub(crate) fn io(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> Error {
    let path = path.into();
    move |error| Error::Io { path, error }
}

/// Sorts SQLite's failures into the ones a user can act on (a damaged or read-only index)
/// and the rest.
pub(crate) fn sql(path: &std::path::Path, error: rusqlite::Error) -> Error {
    use rusqlite::ErrorCode;
    match error.sqlite_error_code() {
        Some(ErrorCode::DatabaseCorrupt | ErrorCode::NotADatabase) => Error::DamagedIndex {
            path: path.to_path_buf(),
            what: sqlite_message(&error),
        },
        Some(ErrorCode::ReadOnly) => Error::ReadOnly {
            path: path.to_path_buf(),
        },
        _ => Error::Sql {
            path: path.to_path_buf(),
            error,
        },
    }
}

/// SQLite's own words for a failure, once.
fn sqlite_message(e: &rusqlite::Error) -> String {
    match e {
        rusqlite::Error::SqliteFailure(_, Some(msg)) => msg.clone(),
        rusqlite::Error::SqliteFailure(code, None) => {
            rusqlite::ffi::code_to_str(code.extended_code).to_string()
        }
        other => other.to_string(),
    }
}
