//! A temp directory per test and a `flow` command that runs in it.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// A scratch directory with its own cache (`.flow/`) and results (`results/`).
pub struct Sandbox {
    pub dir: tempfile::TempDir,
}

impl Sandbox {
    pub fn new() -> Sandbox {
        Sandbox {
            dir: tempfile::tempdir().unwrap(),
        }
    }

    pub fn path(&self) -> &Path {
        self.dir.path()
    }

    /// Writes a file relative to the sandbox.
    pub fn write(&self, name: &str, text: &str) -> PathBuf {
        let p = self.path().join(name);
        std::fs::write(&p, text).unwrap();
        p
    }

    /// `flow ARGS` in the sandbox, environment cleaned of `FLOW_*`.
    pub fn cmd(&self, args: &[&str]) -> Command {
        let mut c = Command::new(env!("CARGO_BIN_EXE_flow"));
        c.current_dir(self.path()).args(args);
        for (k, _) in std::env::vars() {
            if k.starts_with("FLOW_") {
                c.env_remove(k);
            }
        }
        c.env("FLOW_LOG", "warn");
        c
    }

    /// Runs `flow ARGS` to completion.
    pub fn run(&self, args: &[&str]) -> Output {
        self.cmd(args).output().unwrap()
    }
}

/// Runs `flow ARGS`, expects exit 2 and `needle` in stderr, no panic; returns stderr.
pub fn refused(sb: &Sandbox, args: &[&str], needle: &str) -> String {
    let out = sb.run(args);
    let (_, err) = text(&out);
    assert_eq!(out.status.code(), Some(2), "flow {args:?}: {err}");
    assert!(
        err.contains(needle),
        "flow {args:?}: wanted `{needle}` in:\n{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
    err
}

/// Stdout and stderr as text.
pub fn text(o: &Output) -> (String, String) {
    (
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

/// Rewrites an artifact's bytes with `edit`, wherever the cache keeps them: a file of the
/// store, or (small artifacts) a row of the index's `blobs` table. What a failing disk or
/// a stray write would do; a reader must notice.
pub fn tamper(
    cache_dir: &Path,
    artifact: &flow_cache::ContentHash,
    edit: impl FnOnce(&mut Vec<u8>),
) {
    let file = cache_dir
        .join("objects")
        .join(artifact.prefix())
        .join(artifact.to_hex());
    if file.is_file() {
        let mut bytes = std::fs::read(&file).unwrap();
        edit(&mut bytes);
        std::fs::write(&file, bytes).unwrap();
        return;
    }
    let db = rusqlite::Connection::open(cache_dir.join("index.sqlite")).unwrap();
    let mut bytes: Vec<u8> = db
        .query_row(
            "SELECT bytes FROM blobs WHERE hash = ?1",
            [artifact.to_hex()],
            |r| r.get(0),
        )
        .expect("the artifact is neither a file nor an inline blob");
    edit(&mut bytes);
    db.execute(
        "UPDATE blobs SET bytes = ?2 WHERE hash = ?1",
        rusqlite::params![artifact.to_hex(), bytes],
    )
    .unwrap();
}

/// Says that a test needing `../shared/` (absent on a user's fresh clone) is skipped, or,
/// with `FLOW_REQUIRE_DATA` set (CI, where the folder is always there), fails it.
pub fn skip_without_data(missing: &Path) {
    assert!(
        std::env::var_os("FLOW_REQUIRE_DATA").is_none(),
        "{} is absent and FLOW_REQUIRE_DATA is set",
        missing.display()
    );
    println!("skipped: {} is absent", missing.display());
}
