//! The index's tables, and the columns a cache made by an older `flow` gains.
//!
//! `blobs_checked` lists the inline artifacts (`blobs`) whose bytes hashed right, so a run
//! need not rehash them: the file stamps' idea (`stamp.rs`) for bytes that live in the
//! index. Its triggers are part of the schema, so every writer of `blobs` (any `flow`,
//! the `sqlite3` shell, a test) drops a hash from it when that hash's row is inserted,
//! updated or deleted (an `INSERT OR REPLACE` fires the insert trigger); what they cannot
//! see is the disk flipping a bit under SQLite, which `flow verify` rehashes for.
//!
//! `generation` is one number that every insert, update or delete of `results`, `blobs`
//! or `tasks`, and every delete from `blobs_checked`, raises, through triggers of the same
//! kind. A [`Snapshot`](super::Snapshot) of those tables, read on another thread while a
//! pipeline expands, is used only while the number is still the one it was read with:
//! then nothing it holds can have changed, whichever process wrote.

use rusqlite::Connection;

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
CREATE TABLE IF NOT EXISTS blobs_checked (hash TEXT PRIMARY KEY) WITHOUT ROWID;
CREATE TRIGGER IF NOT EXISTS blobs_checked_on_insert AFTER INSERT ON blobs BEGIN
    DELETE FROM blobs_checked WHERE hash = new.hash; END;
CREATE TRIGGER IF NOT EXISTS blobs_checked_on_update AFTER UPDATE ON blobs BEGIN
    DELETE FROM blobs_checked WHERE hash = old.hash OR hash = new.hash; END;
CREATE TRIGGER IF NOT EXISTS blobs_checked_on_delete AFTER DELETE ON blobs BEGIN
    DELETE FROM blobs_checked WHERE hash = old.hash; END;
CREATE TABLE IF NOT EXISTS generation (n INTEGER NOT NULL);
INSERT INTO generation (n) SELECT 0 WHERE NOT EXISTS (SELECT 1 FROM generation);
";

/// The triggers that raise `generation`: (table, event) for each, named
/// `generation_on_<event>_<table>`. [`generation_kept`] checks that a cache has them all.
pub(super) const GENERATION_TRIGGERS: [(&str, &str); 10] = [
    ("results", "insert"),
    ("results", "update"),
    ("results", "delete"),
    ("blobs", "insert"),
    ("blobs", "update"),
    ("blobs", "delete"),
    ("tasks", "insert"),
    ("tasks", "update"),
    ("tasks", "delete"),
    ("blobs_checked", "delete"),
];

fn generation_trigger(table: &str, event: &str) -> String {
    format!(
        "CREATE TRIGGER IF NOT EXISTS generation_on_{event}_{table} AFTER {} ON {table} \
         BEGIN UPDATE generation SET n = n + 1; END;",
        event.to_uppercase()
    )
}

/// Whether the index holds `generation` and every trigger that keeps it (a cache an
/// older `flow` made and no newer one opened for writing lacks them).
pub(super) fn generation_kept(conn: &Connection) -> rusqlite::Result<bool> {
    let triggers: Vec<String> = GENERATION_TRIGGERS
        .iter()
        .map(|(t, e)| format!("'generation_on_{e}_{t}'"))
        .collect();
    let found: i64 = conn.query_row(
        &format!(
            "SELECT COUNT(*) FROM sqlite_schema WHERE (type = 'trigger' AND name IN ({})) \
             OR (type = 'table' AND name = 'generation')",
            triggers.join(", ")
        ),
        [],
        |r| r.get(0),
    )?;
    Ok(found as usize == GENERATION_TRIGGERS.len() + 1)
}

/// The index's generation; `None` when its row is gone (nothing can then be trusted to
/// be unchanged).
pub(super) fn generation(conn: &Connection) -> rusqlite::Result<Option<i64>> {
    use rusqlite::OptionalExtension;
    conn.query_row("SELECT n FROM generation", [], |r| r.get(0))
        .optional()
}

/// Creates the tables a fresh index lacks and adds the columns an older one lacks.
pub(super) fn create_or_upgrade(conn: &Connection) -> rusqlite::Result<()> {
    conn.execute_batch(SCHEMA)?;
    for (table, event) in GENERATION_TRIGGERS {
        conn.execute_batch(&generation_trigger(table, event))?;
    }
    // Caches made before results had a record time (NULL: long ago), runs kept their
    // plan in their row, or results the stamp of their artifact's file gain the
    // columns.
    add_column(conn, "results", "recorded REAL")?;
    add_column(conn, "runs", "roots BLOB")?;
    add_column(conn, "results", "stamp BLOB")?;
    add_column(conn, "results", "inline INTEGER")?;
    Ok(())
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
