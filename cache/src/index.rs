//! The SQLite index (`index.sqlite`), one file per table or concern:
//!
//! - `open.rs`: opening (read-write, read-only) and group-committed syncs;
//! - `schema.rs`: the tables, and the columns added to caches made before them;
//! - `tasks.rs`: registered fingerprints;
//! - `claims.rs`: which live process computes a task, and heartbeats;
//! - `results.rs`: finished tasks' rows and their artifacts' stamps;
//! - `batch.rs`: recording results (one, or many with the next claims);
//! - `blobs.rs`: small artifacts kept in the index;
//! - `snapshot.rs`: the tables a run's scan reads, read while the pipeline expands;
//! - `runs.rs`: live runs and their root sets;
//! - `gc.rs`: forgetting what no pipeline or live run reaches;
//! - `executions.rs`: the log of every computation;
//! - `jobs.rs`: the cluster job journal.

use std::collections::HashSet;
use std::path::PathBuf;
use std::sync::Mutex;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use rusqlite::Connection;

use crate::TaskKey;
use crate::error::{Error, Result, sql};

mod batch;
mod blobs;
mod claims;
mod executions;
#[cfg(test)]
mod fixtures;
mod gc;
mod jobs;
mod open;
mod results;
mod runs;
mod schema;
mod snapshot;
mod tasks;
pub use batch::Staged;
pub use blobs::INLINE_MAX;
pub use claims::{Claim, STALE_AFTER_SECS};
pub use gc::Forgotten;
pub use jobs::JobRow;
pub use results::{Recorded, ResultRow};
pub use runs::LiveRun;
pub use snapshot::{Prefetch, Snapshot};
pub use tasks::TaskRow;

/// The SQLite index (`index.sqlite`), shared safely by several processes: WAL journal,
/// a busy timeout, and claims taken in `IMMEDIATE` transactions.
#[derive(Debug)]
pub struct Index {
    path: PathBuf,
    conn: Mutex<Connection>,
    read_only: bool,
    /// Runs begun through this index and not yet ended: every task it registers joins
    /// their root sets, so tasks a stage asks for at run time are held like planned ones.
    live: Mutex<Vec<runs::LiveRoots>>,
    /// Claims of other hosts this process already said it is waiting for.
    announced: Mutex<HashSet<(String, String, u32)>>,
    /// Whether a read-only index already said that it repairs nothing.
    said_read_only: AtomicBool,
    /// When the WAL was last made durable, and whether commits happened since.
    synced: Mutex<(Instant, bool)>,
    /// What a [`Prefetch`] read, while nothing it holds has changed.
    snapshot: Mutex<Option<std::sync::Arc<Snapshot>>>,
}

/// Fewer asked-for rows than this are looked up one by one without counting the table:
/// the lookups of single tasks, on the hot path, never pay for a `COUNT(*)`, which walks
/// the table too.
const WALK_MIN: usize = 64;

/// Whether `asked` rows of `table` are read faster in one walk of it than by a lookup
/// each (two B-tree descents): when they are at least half of it. A plan's rerun asks for
/// most results, inline artifacts and tasks of its cache.
pub(crate) fn walk_pays(c: &Connection, table: &str, asked: usize) -> rusqlite::Result<bool> {
    if asked < WALK_MIN {
        return Ok(false);
    }
    let held: i64 = c.query_row(&format!("SELECT COUNT(*) FROM {table}"), [], |r| r.get(0))?;
    Ok(held as usize <= 2 * asked)
}

/// The largest rowid of `table`: at least its number of rows, found in one descent of its
/// B-tree where `COUNT(*)` walks it. Sizes the maps, which would otherwise grow a dozen
/// times, rehashing all they hold each time. Capped: rowids only grow, so a cache that
/// `flow gc` shrank many times holds far fewer rows than its largest rowid says.
pub(crate) fn rows_at_most(c: &rusqlite::Connection, table: &str) -> rusqlite::Result<usize> {
    const CAP: i64 = 1 << 20;
    let max: Option<i64> =
        c.query_row(&format!("SELECT MAX(rowid) FROM {table}"), [], |r| r.get(0))?;
    Ok(max.unwrap_or(0).clamp(0, CAP) as usize)
}

/// The values of the one column `sql` selects that parse as keys, parsed in place from
/// SQLite's buffers, in a set sized for `rows`. A row that does not parse is left out: a
/// row that is not a key is nobody's result, task or check.
pub(crate) fn key_set<K: std::str::FromStr + std::hash::Hash + Eq>(
    c: &rusqlite::Connection,
    sql: &str,
    rows: usize,
) -> rusqlite::Result<crate::KeySet<K>> {
    let mut st = c.prepare(sql)?;
    let mut query = st.query([])?;
    let mut set = crate::KeySet::default();
    set.reserve(rows);
    while let Some(r) = query.next()? {
        if let Some(k) = r.get_ref(0)?.as_str().ok().and_then(|k| k.parse().ok()) {
            set.insert(k);
        }
    }
    Ok(set)
}

impl Index {
    /// Whether this index was opened read-only.
    pub fn is_read_only(&self) -> bool {
        self.read_only
    }

    pub(crate) fn with<T>(
        &self,
        f: impl FnOnce(&mut Connection) -> rusqlite::Result<T>,
    ) -> Result<T> {
        let mut conn = self.conn.lock().unwrap_or_else(|p| p.into_inner());
        f(&mut conn).map_err(|e| sql(&self.path, e))
    }
}

fn parse_key(s: &str) -> Result<TaskKey> {
    s.parse().map_err(|_| Error::Metadata {
        key: s.to_string(),
        msg: "bad task key".into(),
    })
}
