//! The index's tables, and the columns a cache made by an older `flow` gains.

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
