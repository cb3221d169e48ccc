//! The index's tables, and the columns a cache made by an older `flow` gains.
//!
//! `blobs_checked` lists the inline artifacts (`blobs`) whose bytes hashed right, so a run
//! need not rehash them: the file stamps' idea (`stamp.rs`) for bytes that live in the
//! index. Its triggers are part of the schema, so every writer of `blobs` (any `flow`,
//! the `sqlite3` shell, a test) drops a hash from it when that hash's row is inserted,
//! updated or deleted (an `INSERT OR REPLACE` fires the insert trigger); what they cannot
//! see is the disk flipping a bit under SQLite, which `flow verify` rehashes for.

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
";

/// Creates the tables a fresh index lacks and adds the columns an older one lacks.
pub(super) fn create_or_upgrade(conn: &Connection) -> rusqlite::Result<()> {
    conn.execute_batch(SCHEMA)?;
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
