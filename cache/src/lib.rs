//! Content-addressed artifact storage plus an SQLite index of task results.
//!
//! # Brief overview
//! - [`TaskKey`] and [`ContentHash`] are blake3 digests: a task's identity and an
//!   artifact's identity.
//! - [`Store`] keeps artifacts under `objects/ab/<hash>`; a write goes to `tmp/`, is synced,
//!   renamed into place and the directory synced, so a crash never leaves a half-written
//!   object under its final name. Reads rehash and refuse corrupt bytes; a run's scan of
//!   what is cached skips rehashing a file whose [`stamp`] is unchanged since it last
//!   hashed right.
//! - [`Index`] is the SQLite database: task fingerprints (so any process can run a task
//!   given only its key), results (artifact hash, size, timings, host) and claims (which
//!   live process is computing a task right now), and the root sets of runs in progress,
//!   which `flow gc` never collects.
//! - [`Cache`] bundles both under one directory. Artifacts up to [`INLINE_MAX`] bytes are
//!   kept in the index, committed with their result row ([`Cache::record`]); readers go
//!   through [`Cache::get`], which finds either kind.
//!
//! ```
//! let dir = tempfile::tempdir().unwrap();
//! let cache = flow_cache::Cache::open(dir.path()).unwrap();
//! let hash = cache.store().put(b"hello").unwrap();
//! assert_eq!(cache.store().get(&hash).unwrap(), b"hello");
//! ```

#![warn(missing_docs)]

mod cache;
mod error;
mod hash;
mod index;
mod owner;
pub mod stamp;
mod store;

pub use cache::{Cache, READ_ONLY_ENV};
pub use error::{Error, Result};
pub use hash::{ContentHash, DigestHasher, KeyMap, KeySet, TaskKey};
pub use index::{
    Claim, Forgotten, INLINE_MAX, Index, JobRow, LiveRun, Prefetch, Recorded, ResultRow,
    STALE_AFTER_SECS, Snapshot, Staged, TaskRow,
};
pub use owner::{Owner, now};
pub use stamp::FileStamp;
pub use store::{Checked, Store, StoredObject};
