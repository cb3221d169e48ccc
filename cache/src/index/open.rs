//! Opening the index, read-write or read-only, and making its commits durable.

use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use rusqlite::{Connection, OpenFlags};

use super::{Index, schema};
use crate::error::{Result, sql};

/// SQLite's page cache per connection, negative as SQLite wants kibibytes: 16 MiB. A cold
/// run of the paper grid grows the index past 250 MB (the small artifacts are in it), so
/// the cache is always full: at 64 MiB it was a sixth of the run's peak memory. Point
/// lookups need the B-trees' upper pages, a fraction of that; the walks of whole tables
/// (a rerun's scan) read more than any cache holds, from the kernel's page cache.
const PAGE_CACHE_KIB: i64 = -16_384;

/// Longest time a recorded result may stay in the WAL without an fsync.
pub const SYNC_EVERY: Duration = Duration::from_secs(1);

impl Index {
    /// Opens (creating) the index at `path`.
    pub fn open(path: &Path) -> Result<Index> {
        // Switching a fresh database to WAL can fail with SQLITE_BUSY without consulting the
        // busy handler when another process opens it at the same moment: retry a while.
        let mut attempt = 0;
        loop {
            match Self::try_open(path) {
                Err(rusqlite::Error::SqliteFailure(e, _))
                    if matches!(
                        e.code,
                        rusqlite::ErrorCode::DatabaseBusy | rusqlite::ErrorCode::DatabaseLocked
                    ) && attempt < 200 =>
                {
                    attempt += 1;
                    std::thread::sleep(Duration::from_millis(50));
                }
                Err(e) => return Err(sql(path, e)),
                Ok(conn) => return Ok(Index::with_conn(path, conn, false)),
            }
        }
    }

    /// Opens an existing index without writing anything beside it: no journal, no shared
    /// memory file, no schema change. For a cache on a read-only mount or in a directory
    /// this process may not write. Writes fail with [`Error::ReadOnly`](crate::Error::ReadOnly); [`Index::forget`]
    /// only logs.
    pub fn open_read_only(path: &Path) -> Result<Index> {
        let conn = Self::try_open_read_only(path).map_err(|e| sql(path, e))?;
        Ok(Index::with_conn(path, conn, true))
    }

    fn with_conn(path: &Path, conn: Connection, read_only: bool) -> Index {
        Index {
            path: path.to_path_buf(),
            conn: Mutex::new(conn),
            read_only,
            live: Mutex::new(Vec::new()),
            announced: Mutex::new(HashSet::new()),
            said_read_only: AtomicBool::new(false),
            synced: Mutex::new((Instant::now(), false)),
            snapshot: Mutex::new(None),
        }
    }

    /// Makes every commit so far durable: a passive checkpoint, which fsyncs the WAL
    /// (and the database after copying what no reader still needs). Results recorded
    /// before a `sync` survive power loss.
    pub fn sync(&self) -> Result<()> {
        if self.read_only {
            return Ok(());
        }
        let mut synced = self.synced.lock().unwrap_or_else(|p| p.into_inner());
        self.with(|c| c.query_row("PRAGMA wal_checkpoint(PASSIVE)", [], |_| Ok(())))?;
        *synced = (Instant::now(), false);
        Ok(())
    }

    /// Notes a commit; syncs if the oldest unsynced commit is [`SYNC_EVERY`] old.
    pub(crate) fn committed(&self) -> Result<()> {
        let due = {
            let mut synced = self.synced.lock().unwrap_or_else(|p| p.into_inner());
            if !synced.1 {
                *synced = (Instant::now(), true);
            }
            synced.0.elapsed() >= SYNC_EVERY
        };
        if due { self.sync() } else { Ok(()) }
    }

    fn try_open(path: &Path) -> rusqlite::Result<Connection> {
        let conn = Connection::open(path)?;
        conn.busy_timeout(Duration::from_secs(60))?;
        conn.pragma_update(None, "journal_mode", "WAL")?;
        // Group commit: a commit reaches the WAL file (and the OS) at once, so a killed
        // process loses nothing, but the WAL is fsynced only by `Index::sync` (at most
        // [`SYNC_EVERY`] after a record, and at the end of a run) and by checkpoints.
        // Power loss can thus drop the last second's result rows, never corrupt the
        // database, and a row that survives always names an artifact synced before it.
        conn.pragma_update(None, "synchronous", "NORMAL")?;
        // A run reads a row per planned task (54,612 for the paper's grid) from an index
        // of a hundred megabytes or more: with SQLite's default 2 MB page cache, most
        // reads were system calls for pages read moments before.
        conn.pragma_update(None, "cache_size", PAGE_CACHE_KIB)?;
        // Room for every statement a task runs (claim, record, release, lookups, ...).
        conn.set_prepared_statement_cache_capacity(64);
        schema::create_or_upgrade(&conn)?;
        Ok(conn)
    }

    pub(super) fn try_open_read_only(path: &Path) -> rusqlite::Result<Connection> {
        let sidecar = |ext: &str| {
            let mut p = path.as_os_str().to_owned();
            p.push(ext);
            PathBuf::from(p)
        };
        let wal_len = std::fs::metadata(sidecar("-wal")).map_or(0, |m| m.len());
        let flags = OpenFlags::SQLITE_OPEN_READ_ONLY
            | OpenFlags::SQLITE_OPEN_NO_MUTEX
            | OpenFlags::SQLITE_OPEN_URI;
        let conn = if wal_len > 0 && sidecar("-shm").is_file() {
            // Committed writes still in the WAL are read through the existing -shm file.
            Connection::open_with_flags(path, flags)?
        } else {
            if wal_len > 0 {
                tracing::warn!(
                    "{}-wal holds writes that cannot be read without write access to the cache; \
                     showing the index as it was before them",
                    path.display()
                );
            }
            // `immutable`: no locks and no -shm, which a reader could not create here.
            Connection::open_with_flags(immutable_uri(path), flags)?
        };
        conn.busy_timeout(Duration::from_secs(60))?;
        // Damage shows here rather than in the middle of a command.
        conn.query_row("SELECT COUNT(*) FROM sqlite_master", [], |r| {
            r.get::<_, i64>(0)
        })?;
        Ok(conn)
    }
}

/// `file:<path>?immutable=1`, percent-encoding every byte a URI path may not hold.
fn immutable_uri(path: &Path) -> String {
    let abs = std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf());
    let mut uri = String::from("file:");
    for &b in abs.as_os_str().as_encoded_bytes() {
        if b.is_ascii_alphanumeric() || b"/-._~".contains(&b) {
            uri.push(b as char);
        } else {
            uri.push_str(&format!("%{b:02X}"));
        }
    }
    uri.push_str("?immutable=1");
    uri
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::TaskKey;
    use crate::error::Error;
    use crate::index::TaskRow;
    use crate::index::fixtures::{row, task};

    #[test]
    fn many_openers_of_a_fresh_index_all_succeed() {
        for _ in 0..20 {
            let dir = tempfile::tempdir().unwrap();
            let path = dir.path().join("index.sqlite");
            std::thread::scope(|s| {
                for _ in 0..6 {
                    s.spawn(|| Index::open(&path).unwrap());
                }
            });
        }
    }

    #[test]
    fn a_damaged_index_says_which_file_and_how_to_recover() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("index.sqlite");
        {
            let ix = Index::open(&path).unwrap();
            let rows: Vec<TaskRow> = (0..2000u32)
                .map(|i| task(TaskKey::of(&i.to_le_bytes())))
                .collect();
            ix.register(&rows).unwrap();
        }
        let mut bytes = std::fs::read(&path).unwrap();
        assert!(bytes.len() > 3 * 4096);
        let n = bytes.len();
        bytes[4096..n - 4096].fill(0x5a);
        std::fs::write(&path, &bytes).unwrap();
        let e = Index::open(&path)
            .and_then(|ix| ix.all_tasks())
            .unwrap_err();
        let msg = e.to_string();
        assert!(matches!(e, Error::DamagedIndex { .. }), "{msg}");
        let p = path.display().to_string();
        assert!(
            msg.contains(&format!("mv {p} {p}.damaged")) && msg.contains("objects/"),
            "{msg}"
        );
        assert_eq!(msg.matches("malformed").count(), 1, "{msg}");
        std::fs::write(&path, b"this is not a database, not even close to one....").unwrap();
        let e = Index::open(&path).unwrap_err();
        assert!(matches!(e, Error::DamagedIndex { .. }), "{e}");
    }

    #[test]
    fn a_read_only_index_never_writes_beside_itself() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("index.sqlite");
        let k = TaskKey::of(b"x");
        {
            let ix = Index::open(&path).unwrap();
            ix.register(&[task(k)]).unwrap();
            ix.record(&row(k)).unwrap();
        }
        let files = || std::fs::read_dir(dir.path()).unwrap().count();
        assert_eq!(files(), 1);
        let ro = Index::open_read_only(&path).unwrap();
        assert!(ro.is_read_only());
        assert_eq!(ro.task(&k).unwrap().unwrap().key, k);
        assert_eq!(ro.result(&k).unwrap().unwrap().key, k);
        assert!(matches!(
            ro.register(&[task(k)]),
            Err(Error::ReadOnly { .. })
        ));
        ro.forget(&k).unwrap();
        assert!(ro.result(&k).unwrap().is_some());
        drop(ro);
        assert_eq!(files(), 1);
        // A WAL with writes not yet checkpointed is read through its -shm.
        let writer = Index::open(&path).unwrap();
        let k2 = TaskKey::of(b"y");
        writer.record(&row(k2)).unwrap();
        let ro = Index::open_read_only(&path).unwrap();
        assert!(ro.result(&k2).unwrap().is_some());
    }
}
