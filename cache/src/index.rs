use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use rusqlite::{Connection, OpenFlags, OptionalExtension, TransactionBehavior, params};

use crate::error::{Error, Result, sql};
use crate::owner::now;
use crate::{ContentHash, FileStamp, Owner, TaskKey};

mod batch;
mod blobs;
mod jobs;
pub use batch::Staged;
pub use blobs::INLINE_MAX;
pub use jobs::JobRow;

/// Seconds without a heartbeat after which a claim held on another host is taken over.
/// Claims on this host are judged by whether their process still runs.
pub const STALE_AFTER_SECS: f64 = 120.0;

/// A task as the planner registered it: enough to run it anywhere, given the cache.
#[derive(Debug, Clone, PartialEq)]
pub struct TaskRow {
    /// The task's key.
    pub key: TaskKey,
    /// Stage kind.
    pub stage: String,
    /// Readable label.
    pub label: String,
    /// The AH pair the task belongs to, if one.
    pub ah: Option<String>,
    /// The canonical fingerprint as JSON (stage, version, params, inputs).
    pub fingerprint: String,
}

/// A finished task's record.
#[derive(Debug, Clone, PartialEq)]
pub struct ResultRow {
    /// The task's key.
    pub key: TaskKey,
    /// Stage kind.
    pub stage: String,
    /// Readable label.
    pub label: String,
    /// Hash of the artifact bytes.
    pub artifact: ContentHash,
    /// Artifact size in bytes.
    pub size: u64,
    /// Start, Unix seconds.
    pub started: f64,
    /// End, Unix seconds.
    pub finished: f64,
    /// Host that computed it.
    pub host: String,
    /// Process that computed it.
    pub pid: u32,
}

/// A result's artifact as [`Index::artifacts_of`] finds it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Recorded {
    /// Hash of the artifact bytes.
    pub artifact: ContentHash,
    /// The stamp of its file when it last hashed right, if remembered.
    pub stamp: Option<FileStamp>,
    /// Whether the bytes are in the index (`blobs`), not in a file of the store.
    pub inline: bool,
}

/// The outcome of trying to claim a task.
#[derive(Debug, Clone, PartialEq)]
pub enum Claim {
    /// The caller now owns the task and must compute it, then [`Index::record`] or
    /// [`Index::release`].
    Acquired,
    /// Someone already finished it.
    Done,
    /// A live process is computing it.
    HeldBy(Owner),
}

/// The SQLite index (`index.sqlite`), shared safely by several processes: WAL journal,
/// a busy timeout, and claims taken in `IMMEDIATE` transactions.
#[derive(Debug)]
pub struct Index {
    path: PathBuf,
    conn: Mutex<Connection>,
    read_only: bool,
    /// Runs begun through this index and not yet ended: every task it registers joins
    /// their root sets, so tasks a stage asks for at run time are held like planned ones.
    live: Mutex<Vec<LiveRoots>>,
    /// Claims of other hosts this process already said it is waiting for.
    announced: Mutex<HashSet<(String, String, u32)>>,
    /// Whether a read-only index already said that it repairs nothing.
    said_read_only: AtomicBool,
    /// When the WAL was last made durable, and whether commits happened since.
    synced: Mutex<(Instant, bool)>,
}

/// SQLite's page cache per connection, negative as SQLite wants kibibytes: 64 MiB.
const PAGE_CACHE_KIB: i64 = -65_536;

/// Longest time a recorded result may stay in the WAL without an fsync.
pub const SYNC_EVERY: Duration = Duration::from_secs(1);

/// What this process knows of the root set of one of its live runs, so registering a
/// task it already holds writes nothing.
#[derive(Debug)]
struct LiveRoots {
    id: i64,
    roots: crate::KeySet<TaskKey>,
}

/// A `flow run` in progress, registered in the index so that `flow gc` spares every
/// result it holds. Dropping it (at the end of the run) releases the root set; a run that
/// is killed leaves its row behind, and gc judges it dead the way claims are judged.
#[derive(Debug)]
pub struct LiveRun<'a> {
    index: &'a Index,
    id: i64,
}

impl LiveRun<'_> {
    /// The run's row id.
    pub fn id(&self) -> i64 {
        self.id
    }
}

impl Drop for LiveRun<'_> {
    fn drop(&mut self) {
        if let Err(e) = self.index.end_run(self.id) {
            tracing::warn!("releasing the run's hold on the cache: {e}");
        }
    }
}

/// What [`Index::forget_unreachable`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Forgotten {
    /// Results forgotten.
    pub dropped: usize,
    /// Results kept only because a live run holds them or they were recorded after the
    /// collection started.
    pub held: usize,
    /// Live runs whose root sets were honoured.
    pub live_runs: usize,
}

const SCHEMA: &str = "
CREATE TABLE IF NOT EXISTS tasks (
    key TEXT PRIMARY KEY, stage TEXT NOT NULL, label TEXT NOT NULL, ah TEXT, fingerprint TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS results (
    key TEXT PRIMARY KEY, stage TEXT NOT NULL, label TEXT NOT NULL, artifact TEXT NOT NULL,
    size INTEGER NOT NULL, started REAL NOT NULL, finished REAL NOT NULL, host TEXT NOT NULL, pid INTEGER NOT NULL,
    recorded REAL, stamp BLOB, inline INTEGER);
CREATE TABLE IF NOT EXISTS blobs (hash TEXT PRIMARY KEY, bytes BLOB NOT NULL);
CREATE TABLE IF NOT EXISTS claims (
    key TEXT PRIMARY KEY, host TEXT NOT NULL, pid INTEGER NOT NULL, start INTEGER NOT NULL, heartbeat REAL NOT NULL);
CREATE TABLE IF NOT EXISTS executions (
    key TEXT NOT NULL, stage TEXT NOT NULL, host TEXT NOT NULL, pid INTEGER NOT NULL,
    started REAL NOT NULL, finished REAL NOT NULL);
CREATE TABLE IF NOT EXISTS runs (
    id INTEGER PRIMARY KEY AUTOINCREMENT, host TEXT NOT NULL, pid INTEGER NOT NULL, start INTEGER NOT NULL,
    started REAL NOT NULL, heartbeat REAL NOT NULL, roots BLOB);
CREATE TABLE IF NOT EXISTS run_roots (
    run INTEGER NOT NULL, key TEXT NOT NULL, PRIMARY KEY (run, key)) WITHOUT ROWID;
CREATE TABLE IF NOT EXISTS jobs (
    key TEXT PRIMARY KEY, job TEXT NOT NULL, attempt INTEGER NOT NULL, submitted REAL NOT NULL);
";

/// The result row, its execution log entry and the end of its claim, inside `tx`.
/// `inline` says the artifact's bytes are in the `blobs` table rather than a file.
fn insert_result(
    tx: &rusqlite::Transaction<'_>,
    row: &ResultRow,
    inline: bool,
) -> rusqlite::Result<()> {
    let key = row.key.to_hex();
    tx.prepare_cached(
        "INSERT OR REPLACE INTO results (key, stage, label, artifact, size, started, finished, host, pid, recorded, inline)
         VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11)",
    )?
    .execute(params![
        key,
        row.stage,
        row.label,
        row.artifact.to_hex(),
        row.size as i64,
        row.started,
        row.finished,
        row.host,
        row.pid,
        now(),
        inline.then_some(1i64)
    ])?;
    tx.prepare_cached(
        "INSERT INTO executions (key, stage, host, pid, started, finished) VALUES (?1, ?2, ?3, ?4, ?5, ?6)",
    )?
    .execute(params![key, row.stage, row.host, row.pid, row.started, row.finished])?;
    // Only our own claim: a process that took over a claim it judged stale keeps it.
    tx.prepare_cached("DELETE FROM claims WHERE key = ?1 AND host = ?2 AND pid = ?3")?
        .execute(params![key, row.host, row.pid])?;
    Ok(())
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

/// Adds a column (`name TYPE`) to a table of a cache made before it existed.
fn add_column(conn: &Connection, table: &str, column: &str) -> rusqlite::Result<()> {
    let name = column.split_whitespace().next().unwrap_or(column);
    let has: bool = conn.query_row(
        &format!("SELECT COUNT(*) FROM pragma_table_info('{table}') WHERE name = ?1"),
        [name],
        |r| r.get::<_, i64>(0).map(|n| n > 0),
    )?;
    if has {
        return Ok(());
    }
    // Another process may add it between the check and here.
    match conn.execute(&format!("ALTER TABLE {table} ADD COLUMN {column}"), []) {
        Err(e) if !e.to_string().contains("duplicate column") => Err(e),
        _ => Ok(()),
    }
}

/// A [`FileStamp`] as stored: five little-endian 64-bit words.
fn stamp_bytes(s: &FileStamp) -> Vec<u8> {
    [s.dev, s.ino, s.size, s.mtime_ns as u64, s.ctime_ns as u64]
        .iter()
        .flat_map(|w| w.to_le_bytes())
        .collect()
}

/// The stamp stored as [`stamp_bytes`] wrote it.
fn stamp_from(b: &[u8]) -> Option<FileStamp> {
    if b.len() != 40 {
        return None;
    }
    let w = |i: usize| u64::from_le_bytes(b[i * 8..i * 8 + 8].try_into().unwrap_or_default());
    Some(FileStamp {
        dev: w(0),
        ino: w(1),
        size: w(2),
        mtime_ns: w(3) as i64,
        ctime_ns: w(4) as i64,
    })
}

/// Whether the holder of a claim or a run is alive: on this host the process table is the
/// truth (a long task without heartbeats is alive); on other hosts only the heartbeat can
/// tell.
fn alive(holder: &Owner, heartbeat: f64) -> bool {
    if holder.host == crate::owner::hostname() {
        !holder.is_dead_locally()
    } else {
        now() - heartbeat <= STALE_AFTER_SECS
    }
}

/// `HH:MM:SS UTC` of a Unix time, for log lines.
fn clock(t: f64) -> String {
    let s = t.max(0.0) as u64 % 86_400;
    format!("{:02}:{:02}:{:02} UTC", s / 3600, s / 60 % 60, s % 60)
}

/// What a process says once when it starts waiting for another host's claim.
fn remote_wait_message(key: &TaskKey, holder: &Owner, heartbeat: f64, at: f64) -> String {
    let until = heartbeat + STALE_AFTER_SECS;
    format!(
        "task {} is being computed on host {} (pid {}): waiting for its result; if that host \
         stops sending heartbeats, its claim is taken over at {} (in {:.0} s)",
        key.short(),
        holder.host,
        holder.pid,
        clock(until),
        (until - at).max(0.0)
    )
}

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
    /// this process may not write. Writes fail with [`Error::ReadOnly`]; [`Index::forget`]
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
        conn.execute_batch(SCHEMA)?;
        // Caches made before results had a record time (NULL: long ago), runs kept their
        // plan in their row, or results the stamp of their artifact's file gain the
        // columns.
        add_column(&conn, "results", "recorded REAL")?;
        add_column(&conn, "runs", "roots BLOB")?;
        add_column(&conn, "results", "stamp BLOB")?;
        add_column(&conn, "results", "inline INTEGER")?;
        Ok(conn)
    }

    fn try_open_read_only(path: &Path) -> rusqlite::Result<Connection> {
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

    /// Records task fingerprints (idempotent). While a [`LiveRun`] of this index is in
    /// progress the tasks also join its root set.
    pub fn register(&self, rows: &[TaskRow]) -> Result<()> {
        let keys: Vec<TaskKey> = rows.iter().map(|r| r.key).collect();
        self.register_with(&keys, |i| rows[i].clone())
    }

    /// [`Index::register`] for `keys`, building the row of `keys[i]` with `row(i)` only
    /// if the index does not hold it yet: a rerun of a large plan finds every task
    /// registered, and building and inserting 54,612 fingerprints to have them ignored
    /// was a third of its time.
    pub fn register_with(&self, keys: &[TaskKey], row: impl Fn(usize) -> TaskRow) -> Result<()> {
        // A write, even when every task is known: a read-only cache cannot hold a run.
        if self.read_only {
            return Err(Error::ReadOnly {
                path: self.path.clone(),
            });
        }
        let mut live = self.live.lock().unwrap_or_else(|p| p.into_inner());
        self.with(|c| {
            let tx = c.transaction_with_behavior(TransactionBehavior::Immediate)?;
            {
                // Many keys (a plan): which are known, in one walk of the table.
                let walked: Option<crate::KeySet<TaskKey>> = if walk_pays(&tx, "tasks", keys.len())? {
                    let mut st = tx.prepare("SELECT key FROM tasks")?;
                    let mut rows = st.query([])?;
                    let mut known = crate::KeySet::default();
                    while let Some(r) = rows.next()? {
                        if let Some(k) = r.get_ref(0)?.as_str().ok().and_then(|k| k.parse().ok()) {
                            known.insert(k);
                        }
                    }
                    Some(known)
                } else {
                    None
                };
                let mut known = tx.prepare_cached("SELECT 1 FROM tasks WHERE key = ?1")?;
                let mut st = tx.prepare_cached(
                    "INSERT OR IGNORE INTO tasks (key, stage, label, ah, fingerprint) VALUES (?1, ?2, ?3, ?4, ?5)",
                )?;
                for (i, k) in keys.iter().enumerate() {
                    let hex = k.to_hex();
                    let is_known = match &walked {
                        Some(w) => w.contains(k),
                        None => known.exists([&hex])?,
                    };
                    if !is_known {
                        let r = row(i);
                        st.execute(params![hex, r.stage, r.label, r.ah, r.fingerprint])?;
                    }
                }
                let mut root =
                    tx.prepare_cached("INSERT OR IGNORE INTO run_roots (run, key) VALUES (?1, ?2)")?;
                for run in live.iter_mut() {
                    for k in keys {
                        if run.roots.insert(*k) {
                            root.execute(params![run.id, k.to_hex()])?;
                        }
                    }
                }
            }
            tx.commit()
        })
    }

    /// Registers a run in progress with `keys` (its plan) as its root set, before it reads
    /// anything: from then on `flow gc` forgets none of those results, nor any task this
    /// index registers until the returned guard is dropped. The plan is stored as one
    /// value of concatenated keys in the run's row, not a row per key: a rerun of the
    /// paper's grid inserted and then deleted 54,612 rows for it.
    pub fn begin_run(&self, owner: &Owner, keys: &[TaskKey]) -> Result<LiveRun<'_>> {
        let roots: crate::KeySet<TaskKey> = keys.iter().copied().collect();
        let blob: Vec<u8> = keys.iter().flat_map(|k| k.0).collect();
        let id = self.with(|c| {
            let tx = c.transaction_with_behavior(TransactionBehavior::Immediate)?;
            sweep_dead_runs(&tx)?;
            let t = now();
            tx.execute(
                "INSERT INTO runs (host, pid, start, started, heartbeat, roots) VALUES (?1, ?2, ?3, ?4, ?4, ?5)",
                params![owner.host, owner.pid, owner.start as i64, t, blob],
            )?;
            let id = tx.last_insert_rowid();
            tx.commit()?;
            Ok(id)
        })?;
        self.live
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .push(LiveRoots { id, roots });
        Ok(LiveRun { index: self, id })
    }

    fn end_run(&self, id: i64) -> Result<()> {
        self.live
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .retain(|r| r.id != id);
        self.with(|c| {
            let tx = c.transaction_with_behavior(TransactionBehavior::Immediate)?;
            tx.execute("DELETE FROM run_roots WHERE run = ?1", [id])?;
            tx.execute("DELETE FROM runs WHERE id = ?1", [id])?;
            tx.commit()
        })
    }

    /// The runs registered as in progress whose process is alive, with their start times.
    pub fn live_runs(&self) -> Result<Vec<(Owner, f64)>> {
        let rows: Vec<(String, i64, i64, f64, f64)> = self.with(|c| {
            let mut st =
                c.prepare("SELECT host, pid, start, started, heartbeat FROM runs ORDER BY id")?;
            st.query_map([], |r| {
                Ok((r.get(0)?, r.get(1)?, r.get(2)?, r.get(3)?, r.get(4)?))
            })?
            .collect()
        })?;
        Ok(rows
            .into_iter()
            .map(|(host, pid, start, started, heartbeat)| {
                (
                    Owner {
                        host,
                        pid: pid as u32,
                        start: start as u64,
                    },
                    started,
                    heartbeat,
                )
            })
            .filter(|(o, _, hb)| alive(o, *hb))
            .map(|(o, started, _)| (o, started))
            .collect())
    }

    /// Forgets every result that is not in `keep`, not held by a live run and not recorded
    /// at or after `since` (when the collection started), in one transaction: a run that
    /// registers after it sees the results already gone and computes them; one registered
    /// before it keeps everything it holds.
    ///
    /// A live run holds its root set (its plan and every task it registered) and every
    /// task computed only from tasks it holds, by `inputs` (a task's input keys, from its
    /// registered fingerprint): those are what its stages may still ask for at run time,
    /// such as a retraining on all data.
    pub fn forget_unreachable(
        &self,
        keep: &HashSet<TaskKey>,
        inputs: &std::collections::HashMap<TaskKey, Vec<TaskKey>>,
        since: f64,
    ) -> Result<Forgotten> {
        self.with(|c| {
            let tx = c.transaction_with_behavior(TransactionBehavior::Immediate)?;
            sweep_dead_runs(&tx)?;
            let live_runs: i64 = tx.query_row("SELECT COUNT(*) FROM runs", [], |r| r.get(0))?;
            let mut held: HashSet<TaskKey> = {
                let mut st = tx.prepare("SELECT DISTINCT key FROM run_roots")?;
                st.query_map([], |r| r.get::<_, String>(0))?
                    .filter_map(|k| k.map(|k| k.parse().ok()).transpose())
                    .collect::<rusqlite::Result<_>>()?
            };
            {
                let mut st = tx.prepare("SELECT roots FROM runs WHERE roots IS NOT NULL")?;
                let blobs = st.query_map([], |r| r.get::<_, Vec<u8>>(0))?;
                for blob in blobs {
                    held.extend(blob?.chunks_exact(32).map(|c| {
                        let mut k = [0u8; 32];
                        k.copy_from_slice(c);
                        TaskKey(k)
                    }));
                }
            }
            if !held.is_empty() {
                loop {
                    let grown: Vec<TaskKey> = inputs
                        .iter()
                        .filter(|(k, ins)| {
                            !ins.is_empty()
                                && !held.contains(*k)
                                && ins.iter().all(|i| held.contains(i))
                        })
                        .map(|(k, _)| *k)
                        .collect();
                    if grown.is_empty() {
                        break;
                    }
                    held.extend(grown);
                }
            }
            let roots: HashSet<String> = held.iter().map(TaskKey::to_hex).collect();
            let keep: HashSet<String> = keep.iter().map(TaskKey::to_hex).collect();
            let rows: Vec<(String, Option<f64>)> = {
                let mut st = tx.prepare("SELECT key, recorded FROM results")?;
                st.query_map([], |r| Ok((r.get(0)?, r.get(1)?)))?
                    .collect::<rusqlite::Result<_>>()?
            };
            let (mut dropped, mut held) = (0, 0);
            {
                let mut del = tx.prepare("DELETE FROM results WHERE key = ?1")?;
                for (key, recorded) in rows {
                    if keep.contains(&key) {
                        continue;
                    }
                    if roots.contains(&key) || recorded.unwrap_or(0.0) >= since {
                        held += 1;
                        continue;
                    }
                    del.execute([&key])?;
                    dropped += 1;
                }
            }
            // Inline artifacts go with the last result naming them, in the same
            // transaction: a row and its blob are always committed together.
            tx.execute(
                "DELETE FROM blobs WHERE hash NOT IN (SELECT artifact FROM results)",
                [],
            )?;
            tx.commit()?;
            Ok(Forgotten {
                dropped,
                held,
                live_runs: live_runs as usize,
            })
        })
    }

    /// A registered task.
    pub fn task(&self, key: &TaskKey) -> Result<Option<TaskRow>> {
        let row = self.with(|c| {
            c.query_row(
                "SELECT key, stage, label, ah, fingerprint FROM tasks WHERE key = ?1",
                [key.to_hex()],
                |r| {
                    Ok((
                        r.get::<_, String>(0)?,
                        r.get(1)?,
                        r.get(2)?,
                        r.get(3)?,
                        r.get(4)?,
                    ))
                },
            )
            .optional()
        })?;
        row.map(|(k, stage, label, ah, fingerprint)| {
            Ok(TaskRow {
                key: parse_key(&k)?,
                stage,
                label,
                ah,
                fingerprint,
            })
        })
        .transpose()
    }

    /// Every registered task.
    pub fn all_tasks(&self) -> Result<Vec<TaskRow>> {
        let raw: Vec<(String, String, String, Option<String>, String)> = self.with(|c| {
            let mut st =
                c.prepare("SELECT key, stage, label, ah, fingerprint FROM tasks ORDER BY key")?;
            st.query_map([], |r| {
                Ok((r.get(0)?, r.get(1)?, r.get(2)?, r.get(3)?, r.get(4)?))
            })?
            .collect()
        })?;
        raw.into_iter()
            .map(|(k, stage, label, ah, fingerprint)| {
                Ok(TaskRow {
                    key: parse_key(&k)?,
                    stage,
                    label,
                    ah,
                    fingerprint,
                })
            })
            .collect()
    }

    /// Resolves a key prefix (at least 6 hex digits) to the unique registered task key.
    pub fn resolve_prefix(&self, prefix: &str) -> Result<TaskKey> {
        let p = prefix.to_ascii_lowercase();
        if p.len() < 6 || !p.chars().all(|c| c.is_ascii_hexdigit()) {
            return Err(Error::BadKey(prefix.to_string()));
        }
        let keys: Vec<String> = self.with(|c| {
            let mut st = c.prepare("SELECT key FROM tasks WHERE key >= ?1 AND key < ?2 LIMIT 2")?;
            let hi = format!("{p}g");
            st.query_map(params![p, hi], |r| r.get(0))?.collect()
        })?;
        match keys.as_slice() {
            [one] => parse_key(one),
            _ => Err(Error::BadKey(prefix.to_string())),
        }
    }

    /// The recorded result of a task.
    pub fn result(&self, key: &TaskKey) -> Result<Option<ResultRow>> {
        let rows = self.results_where("WHERE key = ?1", &[&key.to_hex()])?;
        Ok(rows.into_iter().next())
    }

    /// The recorded artifact of each of `keys` that has a result, with the stamp its file
    /// had when it last hashed right, if remembered: what a run's scan of its plan needs,
    /// in one transaction with one prepared statement.
    pub fn artifacts_of(&self, keys: &[TaskKey]) -> Result<Vec<Option<Recorded>>> {
        // Parsed in place from SQLite's buffers: two allocations per key were a third of
        // the lookup.
        type Raw = (Option<ContentHash>, Option<FileStamp>, bool);
        let parse = |r: &rusqlite::Row<'_>, at: usize| -> rusqlite::Result<Raw> {
            let artifact = r.get_ref(at)?.as_str().ok().and_then(|a| a.parse().ok());
            let stamp = r.get_ref(at + 1)?.as_blob_or_null()?.and_then(stamp_from);
            let inline = r.get::<_, Option<i64>>(at + 2)?.is_some_and(|i| i != 0);
            Ok((artifact, stamp, inline))
        };
        let raw: Vec<Option<Raw>> = self.with(|c| {
            let tx = c.transaction()?;
            let found = if walk_pays(&tx, "results", keys.len())? {
                // Most results are asked for (a rerun of a plan): one walk of the table.
                let at: crate::KeyMap<TaskKey, usize> =
                    keys.iter().enumerate().map(|(i, k)| (*k, i)).collect();
                let mut found = vec![None; keys.len()];
                let mut st = tx.prepare("SELECT key, artifact, stamp, inline FROM results")?;
                let mut rows = st.query([])?;
                while let Some(r) = rows.next()? {
                    let key = r.get_ref(0)?.as_str().ok().and_then(|k| k.parse().ok());
                    if let Some(&i) = key.and_then(|k: TaskKey| at.get(&k)) {
                        found[i] = Some(parse(r, 1)?);
                    }
                }
                found
            } else {
                let mut st = tx
                    .prepare_cached("SELECT artifact, stamp, inline FROM results WHERE key = ?1")?;
                keys.iter()
                    .map(|k| {
                        let hex = blake3::Hash::from_bytes(k.0).to_hex();
                        st.query_row([hex.as_str()], |r| parse(r, 0)).optional()
                    })
                    .collect::<rusqlite::Result<Vec<_>>>()?
            };
            tx.commit()?;
            Ok(found)
        })?;
        raw.into_iter()
            .zip(keys)
            .map(|(row, k)| {
                let Some((artifact, stamp, inline)) = row else {
                    return Ok(None);
                };
                let artifact = artifact.ok_or_else(|| Error::Metadata {
                    key: k.to_hex(),
                    msg: "bad artifact hash".into(),
                })?;
                Ok(Some(Recorded {
                    artifact,
                    stamp,
                    inline,
                }))
            })
            .collect()
    }

    /// Remembers that each task's artifact hashed right while its file had this stamp
    /// (see [`crate::stamp`]), on the task's result if it still names that artifact.
    /// Nothing is written to a read-only index.
    pub fn remember_verified(&self, stamps: &[(TaskKey, ContentHash, FileStamp)]) -> Result<()> {
        if self.read_only || stamps.is_empty() {
            return Ok(());
        }
        self.with(|c| {
            let tx = c.transaction_with_behavior(TransactionBehavior::Immediate)?;
            {
                let mut st = tx.prepare_cached(
                    "UPDATE results SET stamp = ?3 WHERE key = ?1 AND artifact = ?2",
                )?;
                for (k, a, s) in stamps {
                    st.execute(params![k.to_hex(), a.to_hex(), stamp_bytes(s)])?;
                }
            }
            tx.commit()
        })
    }

    /// Every recorded result.
    pub fn all_results(&self) -> Result<Vec<ResultRow>> {
        self.results_where("ORDER BY key", &[])
    }

    fn results_where(&self, clause: &str, args: &[&dyn rusqlite::ToSql]) -> Result<Vec<ResultRow>> {
        let raw: Vec<RawResult> = self.with(|c| {
            let mut st = c.prepare_cached(&format!(
                "SELECT key, stage, label, artifact, size, started, finished, host, pid FROM results {clause}"
            ))?;
            st.query_map(args, |r| {
                Ok((r.get(0)?, r.get(1)?, r.get(2)?, r.get(3)?, r.get(4)?, r.get(5)?, r.get(6)?, r.get(7)?, r.get(8)?))
            })?
            .collect()
        })?;
        raw.into_iter()
            .map(|(k, stage, label, a, size, started, finished, host, pid)| {
                Ok(ResultRow {
                    key: parse_key(&k)?,
                    stage,
                    label,
                    artifact: a.parse().map_err(|_| Error::Metadata {
                        key: k.clone(),
                        msg: "bad artifact hash".into(),
                    })?,
                    size: size as u64,
                    started,
                    finished,
                    host,
                    pid: pid as u32,
                })
            })
            .collect()
    }

    /// Which of `keys` have a recorded result.
    pub fn done_among(&self, keys: &[TaskKey]) -> Result<std::collections::HashSet<TaskKey>> {
        let all: Vec<String> = self.with(|c| {
            let mut st = c.prepare("SELECT key FROM results")?;
            st.query_map([], |r| r.get(0))?.collect()
        })?;
        let all: std::collections::HashSet<String> = all.into_iter().collect();
        Ok(keys
            .iter()
            .filter(|k| all.contains(&k.to_hex()))
            .copied()
            .collect())
    }

    /// Tries to claim `key` for `owner`. A claim whose holder is dead (same host) or silent
    /// for [`STALE_AFTER_SECS`] (other hosts) is taken over.
    pub fn claim(&self, key: &TaskKey, owner: &Owner) -> Result<Claim> {
        self.with(|c| {
            let tx = c.transaction_with_behavior(TransactionBehavior::Immediate)?;
            let claim = self.claim_in(&tx, key, owner)?;
            tx.commit()?;
            Ok(claim)
        })
    }

    /// [`Index::claim`] inside a transaction of the caller's.
    fn claim_in(
        &self,
        tx: &rusqlite::Transaction<'_>,
        key: &TaskKey,
        owner: &Owner,
    ) -> rusqlite::Result<Claim> {
        let k = key.to_hex();
        let done: Option<i64> = tx
            .prepare_cached("SELECT 1 FROM results WHERE key = ?1")?
            .query_row([&k], |r| r.get(0))
            .optional()?;
        if done.is_some() {
            return Ok(Claim::Done);
        }
        let held: Option<(String, i64, i64, f64)> = tx
            .prepare_cached("SELECT host, pid, start, heartbeat FROM claims WHERE key = ?1")?
            .query_row([&k], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?, r.get(3)?)))
            .optional()?;
        if let Some((host, pid, start, heartbeat)) = held {
            let holder = Owner {
                host,
                pid: pid as u32,
                start: start as u64,
            };
            if holder != *owner && alive(&holder, heartbeat) {
                if holder.host != owner.host {
                    self.announce_remote_wait(key, &holder, heartbeat);
                }
                return Ok(Claim::HeldBy(holder));
            }
            if holder != *owner {
                tracing::info!(task = %key.short(), holder = ?holder, "taking over a dead claim");
            }
        }
        tx.prepare_cached(
            "INSERT OR REPLACE INTO claims (key, host, pid, start, heartbeat) VALUES (?1, ?2, ?3, ?4, ?5)",
        )?
        .execute(params![k, owner.host, owner.pid, owner.start as i64, now()])?;
        Ok(Claim::Acquired)
    }

    /// Says once per (task, holder) that this process waits for another host's claim, and
    /// until when at the latest: silence for two minutes looks like a hang.
    fn announce_remote_wait(&self, key: &TaskKey, holder: &Owner, heartbeat: f64) -> bool {
        let first = self
            .announced
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .insert((key.to_hex(), holder.host.clone(), holder.pid));
        if first {
            tracing::info!("{}", remote_wait_message(key, holder, heartbeat, now()));
        }
        first
    }

    /// Gives a claim back without a result (the task failed or the run was interrupted).
    pub fn release(&self, key: &TaskKey, owner: &Owner) -> Result<()> {
        self.with(|c| {
            c.prepare_cached("DELETE FROM claims WHERE key = ?1 AND host = ?2 AND pid = ?3")?
                .execute(params![key.to_hex(), owner.host, owner.pid])
                .map(drop)
        })
    }

    /// Refreshes the heartbeat of every claim and live run `owner` holds.
    pub fn heartbeat(&self, owner: &Owner) -> Result<()> {
        self.with(|c| {
            let t = now();
            c.prepare_cached("UPDATE claims SET heartbeat = ?1 WHERE host = ?2 AND pid = ?3")?
                .execute(params![t, owner.host, owner.pid])?;
            c.prepare_cached(
                "UPDATE runs SET heartbeat = ?1 WHERE host = ?2 AND pid = ?3 AND start = ?4",
            )?
            .execute(params![t, owner.host, owner.pid, owner.start as i64])
            .map(drop)
        })
    }

    /// Records a finished task and drops its claim, in one transaction. Its statements are
    /// prepared once per connection, like every statement run once per task. Call only after the
    /// artifact is durably in the store. The row is visible to every process at once and
    /// survives a killed process; it survives power loss after the next [`Index::sync`],
    /// which runs here when the oldest unsynced record is [`SYNC_EVERY`] old.
    pub fn record(&self, row: &ResultRow) -> Result<()> {
        self.record_staged(&[Staged {
            row: row.clone(),
            inline: None,
        }])
    }

    /// Forgets a result (its artifact was found corrupt or missing), so it is recomputed.
    /// A read-only index only says, once, that it repairs nothing.
    pub fn forget(&self, key: &TaskKey) -> Result<()> {
        if self.read_only {
            if !self.said_read_only.swap(true, Ordering::Relaxed) {
                tracing::warn!(
                    "{} is read-only: damaged entries are reported, not forgotten",
                    self.path.display()
                );
            }
            return Ok(());
        }
        self.with(|c| {
            c.execute("DELETE FROM results WHERE key = ?1", [key.to_hex()])
                .map(drop)
        })
    }

    /// How many times each key was computed, over the cache's whole life: the evidence
    /// that concurrent runs never compute a task twice.
    pub fn execution_counts(&self) -> Result<Vec<(TaskKey, u64)>> {
        let raw: Vec<(String, i64)> = self.with(|c| {
            let mut st =
                c.prepare("SELECT key, COUNT(*) FROM executions GROUP BY key ORDER BY key")?;
            st.query_map([], |r| Ok((r.get(0)?, r.get(1)?)))?.collect()
        })?;
        raw.into_iter()
            .map(|(k, n)| Ok((parse_key(&k)?, n as u64)))
            .collect()
    }
}

/// Deletes the rows of runs whose process is gone, and their root sets.
fn sweep_dead_runs(tx: &rusqlite::Transaction<'_>) -> rusqlite::Result<()> {
    let rows: Vec<(i64, String, i64, i64, f64)> = {
        let mut st = tx.prepare("SELECT id, host, pid, start, heartbeat FROM runs")?;
        st.query_map([], |r| {
            Ok((r.get(0)?, r.get(1)?, r.get(2)?, r.get(3)?, r.get(4)?))
        })?
        .collect::<rusqlite::Result<_>>()?
    };
    for (id, host, pid, start, heartbeat) in rows {
        let owner = Owner {
            host,
            pid: pid as u32,
            start: start as u64,
        };
        if !alive(&owner, heartbeat) {
            tracing::debug!(?owner, "forgetting the hold of a run that is gone");
            tx.execute("DELETE FROM run_roots WHERE run = ?1", [id])?;
            tx.execute("DELETE FROM runs WHERE id = ?1", [id])?;
        }
    }
    Ok(())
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

/// A results row as SQLite returns it, before parsing keys.
type RawResult = (String, String, String, String, i64, f64, f64, String, i64);

fn parse_key(s: &str) -> Result<TaskKey> {
    s.parse().map_err(|_| Error::Metadata {
        key: s.to_string(),
        msg: "bad task key".into(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(key: TaskKey) -> ResultRow {
        ResultRow {
            key,
            stage: "s".into(),
            label: "l".into(),
            artifact: ContentHash::of(b"a"),
            size: 1,
            started: 1.0,
            finished: 2.0,
            host: "h".into(),
            pid: 1,
        }
    }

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
    fn silent_claims_expire_only_for_other_hosts() {
        let dir = tempfile::tempdir().unwrap();
        let ix = Index::open(&dir.path().join("index.sqlite")).unwrap();
        let me = Owner::current();
        let neighbour = Owner {
            pid: 1,
            start: 0,
            host: me.host.clone(),
        };
        let remote = Owner {
            pid: 7,
            start: 7,
            host: "node-b".into(),
        };
        let (k1, k2) = (TaskKey::of(b"long"), TaskKey::of(b"remote"));
        assert_eq!(ix.claim(&k1, &me).unwrap(), Claim::Acquired);
        assert_eq!(ix.claim(&k2, &remote).unwrap(), Claim::Acquired);
        ix.with(|c| c.execute("UPDATE claims SET heartbeat = 0", []).map(drop))
            .unwrap();
        // A live process on this host keeps its claim however long it is silent.
        assert!(matches!(
            ix.claim(&k1, &neighbour).unwrap(),
            Claim::HeldBy(_)
        ));
        // A silent claim from another host is taken over.
        assert_eq!(ix.claim(&k2, &me).unwrap(), Claim::Acquired);
        // The first holder's late result does not delete the new holder's claim.
        let mut late = row(k2);
        late.host = remote.host.clone();
        late.pid = remote.pid;
        ix.record(&late).unwrap();
        let held: i64 = ix
            .with(|c| {
                c.query_row(
                    "SELECT COUNT(*) FROM claims WHERE key = ?1",
                    [k2.to_hex()],
                    |r| r.get(0),
                )
            })
            .unwrap();
        assert_eq!(held, 1);
    }

    #[test]
    fn claim_record_and_take_over_dead_claims() {
        let dir = tempfile::tempdir().unwrap();
        let ix = Index::open(&dir.path().join("index.sqlite")).unwrap();
        let k = TaskKey::of(b"k");
        let me = Owner::current();
        assert_eq!(ix.claim(&k, &me).unwrap(), Claim::Acquired);
        assert_eq!(ix.claim(&k, &me).unwrap(), Claim::Acquired);
        let other = Owner {
            pid: me.pid,
            start: me.start,
            host: "other".into(),
        };
        assert!(matches!(ix.claim(&k, &other).unwrap(), Claim::HeldBy(_)));
        ix.record(&row(k)).unwrap();
        assert_eq!(ix.claim(&k, &other).unwrap(), Claim::Done);
        assert_eq!(
            ix.result(&k).unwrap().unwrap().artifact,
            ContentHash::of(b"a")
        );

        let k2 = TaskKey::of(b"k2");
        let ghost = Owner {
            pid: u32::MAX - 1,
            ..me.clone()
        };
        assert_eq!(ix.claim(&k2, &ghost).unwrap(), Claim::Acquired);
        assert_eq!(
            ix.claim(&k2, &me).unwrap(),
            Claim::Acquired,
            "dead holder is taken over"
        );
        ix.release(&k2, &me).unwrap();
        ix.forget(&k).unwrap();
        assert!(ix.result(&k).unwrap().is_none());
        assert_eq!(ix.execution_counts().unwrap(), vec![(k, 1)]);
    }

    fn task(key: TaskKey) -> TaskRow {
        TaskRow {
            key,
            stage: "s".into(),
            label: "l".into(),
            ah: None,
            fingerprint: "{}".into(),
        }
    }

    #[test]
    fn gc_spares_what_a_live_run_holds_and_what_was_recorded_since_it_started() {
        let dir = tempfile::tempdir().unwrap();
        let ix = Index::open(&dir.path().join("index.sqlite")).unwrap();
        let [planned, dynamic, late, kept, loose] =
            [b"planned", b"dynamic", b"late!!!", b"kept!!!", b"loose!!"].map(|b| TaskKey::of(b));
        for k in [planned, dynamic, kept, loose] {
            ix.record(&row(k)).unwrap();
        }
        let run = ix.begin_run(&Owner::current(), &[planned]).unwrap();
        // A task registered during the run (one a stage asked for) joins its root set.
        ix.register(&[task(dynamic)]).unwrap();
        assert_eq!(ix.live_runs().unwrap().len(), 1);
        let since = now();
        ix.record(&row(late)).unwrap();
        let keep: HashSet<TaskKey> = [kept].into();
        let f = ix
            .forget_unreachable(&keep, &Default::default(), since)
            .unwrap();
        assert_eq!(
            f,
            Forgotten {
                dropped: 1,
                held: 3,
                live_runs: 1
            }
        );
        let left: HashSet<TaskKey> = ix.all_results().unwrap().iter().map(|r| r.key).collect();
        assert_eq!(left, [planned, dynamic, late, kept].into());
        // Once the run ends its hold is gone.
        drop(run);
        assert!(ix.live_runs().unwrap().is_empty());
        let f = ix
            .forget_unreachable(&keep, &Default::default(), now())
            .unwrap();
        assert_eq!(f.dropped, 3);
        ix.register(&[task(loose)]).unwrap();
        let n: i64 = ix
            .with(|c| c.query_row("SELECT COUNT(*) FROM run_roots", [], |r| r.get(0)))
            .unwrap();
        assert_eq!(n, 0, "registering outside a run holds nothing");
    }

    #[test]
    fn a_live_run_holds_what_is_computed_only_from_what_it_holds() {
        let dir = tempfile::tempdir().unwrap();
        let ix = Index::open(&dir.path().join("index.sqlite")).unwrap();
        let [data, all, train_all, truth, mixed, foreign, source] =
            [b"d", b"a", b"t", b"v", b"m", b"f", b"s"].map(|b| TaskKey::of(b));
        for k in [data, all, train_all, truth, mixed, foreign, source] {
            ix.record(&row(k)).unwrap();
        }
        let inputs: std::collections::HashMap<TaskKey, Vec<TaskKey>> = [
            (all, vec![data]),
            (train_all, vec![all]),
            (truth, vec![train_all, data]),
            (mixed, vec![train_all, foreign]),
            (foreign, vec![]),
            (source, vec![]),
        ]
        .into();
        let _run = ix.begin_run(&Owner::current(), &[data, all]).unwrap();
        let f = ix
            .forget_unreachable(&HashSet::new(), &inputs, now() + 1.0)
            .unwrap();
        let left: HashSet<TaskKey> = ix.all_results().unwrap().iter().map(|r| r.key).collect();
        assert_eq!(left, [data, all, train_all, truth].into(), "{f:?}");
    }

    #[test]
    fn runs_whose_process_is_gone_or_whose_host_is_silent_hold_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let ix = Index::open(&dir.path().join("index.sqlite")).unwrap();
        let me = Owner::current();
        let ghost = Owner {
            pid: u32::MAX - 1,
            ..me.clone()
        };
        let remote = Owner {
            host: "node-b".into(),
            pid: 7,
            start: 7,
        };
        let [a, b] = [b"a", b"b"].map(|x| TaskKey::of(x));
        ix.record(&row(a)).unwrap();
        ix.record(&row(b)).unwrap();
        std::mem::forget(ix.begin_run(&ghost, &[a]).unwrap()); // killed: never released
        let remote_run = ix.begin_run(&remote, &[b]).unwrap();
        ix.live.lock().unwrap().clear(); // these "runs" belong to other processes
        let live: Vec<Owner> = ix.live_runs().unwrap().into_iter().map(|r| r.0).collect();
        assert_eq!(live, vec![remote.clone()], "the dead local run is not live");
        let f = ix
            .forget_unreachable(&HashSet::new(), &Default::default(), now() + 1.0)
            .unwrap();
        assert_eq!((f.dropped, f.held, f.live_runs), (1, 1, 1), "{f:?}");
        // The remote run stops sending heartbeats.
        ix.with(|c| c.execute("UPDATE runs SET heartbeat = 0", []).map(drop))
            .unwrap();
        let f = ix
            .forget_unreachable(&HashSet::new(), &Default::default(), now() + 1.0)
            .unwrap();
        assert_eq!((f.dropped, f.live_runs), (1, 0), "{f:?}");
        drop(remote_run);
        // A heartbeat of this process refreshes its run.
        let mine = ix.begin_run(&me, &[]).unwrap();
        ix.with(|c| c.execute("UPDATE runs SET heartbeat = 0", []).map(drop))
            .unwrap();
        ix.heartbeat(&me).unwrap();
        let hb: f64 = ix
            .with(|c| {
                c.query_row(
                    "SELECT heartbeat FROM runs WHERE id = ?1",
                    [mine.id()],
                    |r| r.get(0),
                )
            })
            .unwrap();
        assert!(now() - hb < 60.0);
    }

    #[test]
    fn waiting_for_another_hosts_claim_is_said_once_with_its_deadline() {
        let dir = tempfile::tempdir().unwrap();
        let ix = Index::open(&dir.path().join("index.sqlite")).unwrap();
        let remote = Owner {
            host: "node-b".into(),
            pid: 7,
            start: 7,
        };
        let k = TaskKey::of(b"remote");
        assert_eq!(ix.claim(&k, &remote).unwrap(), Claim::Acquired);
        let hb = 86_400.0 * 20_000.0 + 3600.0 * 13.0 + 60.0 * 50.0 + 43.0;
        let msg = remote_wait_message(&k, &remote, hb, hb + 20.0);
        assert!(
            msg.contains("host node-b")
                && msg.contains("pid 7")
                && msg.contains(&k.short())
                && msg.contains(&clock(hb + STALE_AFTER_SECS))
                && msg.contains("in 100 s"),
            "{msg}"
        );
        assert_eq!(clock(hb), "13:50:43 UTC");
        assert_eq!(clock(hb + STALE_AFTER_SECS), "13:52:43 UTC");
        let me = Owner::current();
        assert!(matches!(ix.claim(&k, &me).unwrap(), Claim::HeldBy(_)));
        assert!(
            !ix.announce_remote_wait(&k, &remote, hb),
            "announced on the first claim"
        );
        assert!(matches!(ix.claim(&k, &me).unwrap(), Claim::HeldBy(_)));
        assert!(ix.announce_remote_wait(&TaskKey::of(b"other"), &remote, hb));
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

    #[test]
    fn artifacts_of_answers_per_key_in_order() {
        let dir = tempfile::tempdir().unwrap();
        let ix = Index::open(&dir.path().join("index.sqlite")).unwrap();
        let (a, b, c) = (TaskKey::of(b"a"), TaskKey::of(b"b"), TaskKey::of(b"c"));
        let own = |k: TaskKey| ResultRow {
            artifact: ContentHash::of(&k.0),
            ..row(k)
        };
        let rec = |k: TaskKey, stamp| Recorded {
            artifact: own(k).artifact,
            stamp,
            inline: false,
        };
        ix.record(&own(a)).unwrap();
        ix.record(&own(c)).unwrap();
        let found = ix.artifacts_of(&[c, b, a]).unwrap();
        assert_eq!(found, vec![Some(rec(c, None)), None, Some(rec(a, None))]);
        assert!(ix.artifacts_of(&[]).unwrap().is_empty());
        let stamp = FileStamp {
            dev: 1,
            ino: u64::MAX,
            size: 3,
            mtime_ns: -4,
            ctime_ns: 5,
        };
        // A stamp for an artifact the result no longer names is not kept.
        ix.remember_verified(&[(a, own(a).artifact, stamp), (c, own(a).artifact, stamp)])
            .unwrap();
        let found = ix.artifacts_of(&[a, c]).unwrap();
        assert_eq!(found, vec![Some(rec(a, Some(stamp))), Some(rec(c, None))]);
        // Recording the result again forgets the stamp: the file is another one.
        ix.record(&own(a)).unwrap();
        assert_eq!(ix.artifacts_of(&[a]).unwrap(), vec![Some(rec(a, None))]);
    }

    #[test]
    fn register_and_resolve_prefix() {
        let dir = tempfile::tempdir().unwrap();
        let ix = Index::open(&dir.path().join("index.sqlite")).unwrap();
        let k = TaskKey::of(b"x");
        let t = TaskRow {
            key: k,
            stage: "s".into(),
            label: "l".into(),
            ah: None,
            fingerprint: "{}".into(),
        };
        ix.register(&[t.clone(), t.clone()]).unwrap();
        assert_eq!(ix.task(&k).unwrap().unwrap(), t);
        assert_eq!(ix.resolve_prefix(&k.to_hex()[..8]).unwrap(), k);
        assert!(ix.resolve_prefix("abc").is_err());
    }

    /// A plan that asks for most results reads them in one walk of the table, a small
    /// one looks each up: both give what a lookup of each key alone gives.
    #[test]
    fn artifacts_of_many_keys_or_few_agree_with_one_at_a_time() {
        let dir = tempfile::tempdir().unwrap();
        let ix = Index::open(&dir.path().join("index.sqlite")).unwrap();
        let keys: Vec<TaskKey> = (0..100u32).map(|i| TaskKey::of(&i.to_le_bytes())).collect();
        for (i, k) in keys.iter().enumerate() {
            let mut r = row(*k);
            r.artifact = ContentHash::of(&[i as u8]);
            ix.record(&r).unwrap();
        }
        let unknown: Vec<TaskKey> = (0..5u8).map(|i| TaskKey::of(&[b'u', i])).collect();
        let one = |k: &TaskKey| {
            ix.artifacts_of(std::slice::from_ref(k))
                .unwrap()
                .pop()
                .unwrap()
        };
        // Many (the walk): every recorded key and a few unknown ones, interleaved.
        let mut many: Vec<TaskKey> = keys.clone();
        for (i, u) in unknown.iter().enumerate() {
            many.insert(i * 20, *u);
        }
        // Few (lookups): three recorded and one unknown.
        let few = vec![keys[3], unknown[0], keys[50], keys[99]];
        for asked in [many, few] {
            let got = ix.artifacts_of(&asked).unwrap();
            assert_eq!(got.len(), asked.len());
            for (k, g) in asked.iter().zip(&got) {
                assert_eq!(*g, one(k));
                assert_eq!(g.is_some(), !unknown.contains(k));
            }
        }
    }

    /// Registering a plan that holds most known tasks (one walk of the table) and a few
    /// keys (lookups) both insert exactly the unknown ones.
    #[test]
    fn register_inserts_only_unknown_tasks_for_many_keys_or_few() {
        let dir = tempfile::tempdir().unwrap();
        let ix = Index::open(&dir.path().join("index.sqlite")).unwrap();
        let keys: Vec<TaskKey> = (0..150u32).map(|i| TaskKey::of(&i.to_le_bytes())).collect();
        let built = std::cell::Cell::new(0);
        let row = |k: TaskKey| {
            built.set(built.get() + 1);
            task(k)
        };
        ix.register_with(&keys[..100], |i| row(keys[i])).unwrap();
        assert_eq!(built.replace(0), 100);
        ix.register_with(&keys, |i| row(keys[i])).unwrap(); // 150 keys: the walk
        assert_eq!(built.replace(0), 50);
        let few: Vec<TaskKey> = (0..3u8).map(|i| TaskKey::of(&[b'f', i])).collect();
        let asked = [few.clone(), keys[..2].to_vec()].concat(); // 5 keys: lookups
        ix.register_with(&asked, |i| row(asked[i])).unwrap();
        assert_eq!(built.get(), 3);
        assert_eq!(ix.all_tasks().unwrap().len(), 153);
    }
}
