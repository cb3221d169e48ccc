use std::path::PathBuf;

/// Errors of the cache.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A filesystem operation failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// The SQLite index failed.
    #[error("cache index {}: {source}", path.display())]
    Sql {
        /// The database file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: rusqlite::Error,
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
    move |source| Error::Io { path, source }
}
