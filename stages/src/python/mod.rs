//! flow's Python worker (`stages/python/flow_worker.py`, `docs/continuous-protocol.md`):
//! finding the interpreter, asking it which libraries it has, and running one verb of the
//! worker as a process group with a deadline, its request and outputs as files.
//!
//! The worker's source is compiled into the binary and written beside each task's files,
//! so an installed `flow` needs no checkout; its hash versions every task that runs it.

use std::path::{Path, PathBuf};
use std::time::Duration;

use serde::Deserialize;

use crate::algo::command::process;

/// The worker's source.
pub const WORKER: &str = include_str!("../../python/flow_worker.py");

/// What to run when no interpreter works: the set-up script of the continuous pipelines.
pub const SETUP: &str = "scripts/python-env.sh";

/// The worker's file name in a task's work directory.
const WORKER_FILE: &str = "flow_worker.py";

/// How much of the worker's stderr a failure shows.
const STDERR_TAIL: u64 = 4096;

/// How long the probe may take (it reads package metadata; a cold disk can be slow).
const PROBE_TIMEOUT: Duration = Duration::from_secs(120);

/// The worker's version: the first 16 hex digits of the blake3 hash of its source.
pub fn worker_version() -> String {
    blake3::hash(WORKER.as_bytes()).to_hex()[..16].to_string()
}

/// The interpreter flow runs the worker with: `$FLOW_PYTHON`, else the environment
/// [`SETUP`] makes (`$FLOW_PYTHON_ENV`, else `$XDG_CACHE_HOME/flow/python-env`, else
/// `~/.cache/flow/python-env`).
pub fn interpreter() -> PathBuf {
    if let Some(p) = std::env::var_os("FLOW_PYTHON").filter(|p| !p.is_empty()) {
        return PathBuf::from(p);
    }
    let env = std::env::var_os("FLOW_PYTHON_ENV")
        .filter(|p| !p.is_empty())
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            let cache = std::env::var_os("XDG_CACHE_HOME")
                .filter(|p| !p.is_empty())
                .map(PathBuf::from)
                .unwrap_or_else(|| {
                    PathBuf::from(std::env::var_os("HOME").unwrap_or_default()).join(".cache")
                });
            cache.join("flow").join("python-env")
        });
    env.join("bin").join("python")
}

/// The libraries the worker found, as the probe reports them (`None`: missing).
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
pub struct Libraries {
    /// Python's own version.
    pub python: Option<String>,
    /// numpy.
    pub numpy: Option<String>,
    /// gymnasium.
    pub gymnasium: Option<String>,
    /// mujoco.
    pub mujoco: Option<String>,
    /// h5py.
    pub h5py: Option<String>,
    /// torch.
    pub torch: Option<String>,
    /// d3rlpy.
    pub d3rlpy: Option<String>,
}

impl Libraries {
    /// The versions that can change what a task computes, one string for its key:
    /// `d3rlpy 2.8.1, torch 2.16.0, ...`.
    pub fn key(&self) -> String {
        self.named()
            .iter()
            .map(|(n, v)| format!("{n} {}", v.as_deref().unwrap_or("none")))
            .collect::<Vec<_>>()
            .join(", ")
    }

    fn named(&self) -> [(&'static str, &Option<String>); 7] {
        [
            ("python", &self.python),
            ("numpy", &self.numpy),
            ("gymnasium", &self.gymnasium),
            ("mujoco", &self.mujoco),
            ("h5py", &self.h5py),
            ("torch", &self.torch),
            ("d3rlpy", &self.d3rlpy),
        ]
    }

    /// The packages that are missing.
    pub fn missing(&self) -> Vec<&'static str> {
        self.named()
            .iter()
            .filter(|(_, v)| v.is_none())
            .map(|(n, _)| *n)
            .collect()
    }
}

/// Runs the worker's `probe` with `python`: the libraries it has, or why it could not
/// tell (no interpreter, a broken one), with what to run.
pub fn probe(python: &Path) -> Result<Libraries, String> {
    let hint = format!(
        "run `{SETUP}` (it prints the interpreter's path), or set FLOW_PYTHON to an \
         interpreter that has the packages of scripts/python-requirements.txt"
    );
    if !python.is_file() {
        return Err(format!(
            "the continuous-control pipelines need Python; there is no interpreter at {}: {hint}",
            python.display()
        ));
    }
    let dir =
        scratch("probe").map_err(|e| format!("could not make a folder for the probe: {e}"))?;
    let out = run_raw(python, &["probe".into()], &dir, PROBE_TIMEOUT, &|| false);
    let _ = std::fs::remove_dir_all(&dir);
    let out = out.map_err(|e| {
        format!(
            "the Python probe ({}) failed: {e}; {hint}",
            python.display()
        )
    })?;
    let line = out.lines().last().unwrap_or_default();
    let libs: Libraries = serde_json::from_str(line).map_err(|e| {
        format!(
            "the Python probe ({}) printed {line:?}, not its JSON ({e}); {hint}",
            python.display()
        )
    })?;
    let missing = libs.missing();
    if !missing.is_empty() {
        return Err(format!(
            "the Python at {} lacks {}: {hint}",
            python.display(),
            missing.join(", ")
        ));
    }
    Ok(libs)
}

/// A fresh folder under the system's temporary folder, for work outside any task.
pub fn scratch(what: &str) -> std::io::Result<PathBuf> {
    use std::sync::atomic::{AtomicU64, Ordering};
    static NEXT: AtomicU64 = AtomicU64::new(0);
    let n = NEXT.fetch_add(1, Ordering::Relaxed);
    let dir = std::env::temp_dir().join(format!("flow-{what}-{}-{n}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir)?;
    Ok(dir)
}

/// How a verb failed.
#[derive(Debug, Clone, PartialEq)]
pub enum WorkerError {
    /// The input was bad (exit 2): the worker's `FLOW-ERROR` line.
    Input {
        /// The file at fault, if any.
        file: Option<String>,
        /// The field at fault, if any.
        field: Option<String>,
        /// What is wrong.
        message: String,
    },
    /// The worker failed; the message carries the tail of its stderr.
    Failed(String),
    /// The task was cancelled; the worker's group was killed.
    Cancelled,
}

impl std::fmt::Display for WorkerError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            WorkerError::Input {
                file,
                field,
                message,
            } => {
                if let Some(file) = file {
                    write!(f, "{file}: ")?;
                }
                if let Some(field) = field {
                    write!(f, "`{field}`: ")?;
                }
                write!(f, "{message}")
            }
            WorkerError::Failed(m) => write!(f, "{m}"),
            WorkerError::Cancelled => write!(f, "cancelled"),
        }
    }
}

/// The `FLOW-ERROR {...}` line the worker prints last on a bad input.
#[derive(Deserialize)]
struct FlowError {
    file: Option<String>,
    field: Option<String>,
    message: String,
}

/// Runs `verb` with `request` (a JSON object) in `workdir` (created if missing), with
/// `$FLOW_PYTHON` or the default environment's interpreter, at most `timeout`.
pub fn run_verb(
    verb: &str,
    request: &serde_json::Value,
    workdir: &Path,
    timeout: Duration,
    cancelled: &dyn Fn() -> bool,
) -> Result<(), WorkerError> {
    let python = interpreter();
    let io = |what: &str, e: std::io::Error| WorkerError::Failed(format!("{what}: {e}"));
    std::fs::create_dir_all(workdir).map_err(|e| io("could not make the work folder", e))?;
    let workdir = &std::path::absolute(workdir).map_err(|e| io("the work folder", e))?;
    let req = workdir.join(format!("{verb}-request.json"));
    std::fs::write(&req, serde_json::to_vec_pretty(request).expect("JSON"))
        .map_err(|e| io("could not write the request", e))?;
    run_raw(
        &python,
        &[verb.into(), req.display().to_string()],
        workdir,
        timeout,
        cancelled,
    )
    .map(|_| ())
}

/// Single-quoted for `sh`.
fn quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

/// Runs the worker with `args`; its stdout on success.
fn run_raw(
    python: &Path,
    args: &[String],
    workdir: &Path,
    timeout: Duration,
    cancelled: &dyn Fn() -> bool,
) -> Result<String, WorkerError> {
    let io = |what: &str, e: std::io::Error| WorkerError::Failed(format!("{what}: {e}"));
    // The process starts in `workdir`: every path it is given must not depend on that.
    let workdir = &std::path::absolute(workdir).map_err(|e| io("the work folder", e))?;
    let worker = workdir.join(WORKER_FILE);
    std::fs::write(&worker, WORKER).map_err(|e| io("could not write the worker", e))?;
    let stdout = workdir.join("worker.stdout");
    let stderr = workdir.join("worker.stderr");
    let mut cmdline = format!(
        "exec {} {}",
        quote(&python.display().to_string()),
        quote(&worker.display().to_string())
    );
    for a in args {
        cmdline.push(' ');
        cmdline.push_str(&quote(a));
    }
    let ended = process::run(
        &process::REGISTRY,
        &cmdline,
        workdir,
        (&stdout, &stderr),
        &[],
        timeout,
        cancelled,
    )
    .map_err(|e| io(&format!("could not start {}", python.display()), e))?;
    let tail = process::tail(&stderr, STDERR_TAIL);
    let verb = args.first().map(String::as_str).unwrap_or_default();
    match ended {
        process::Ended::Cancelled => Err(WorkerError::Cancelled),
        process::Ended::TimedOut => Err(WorkerError::Failed(format!(
            "the Python worker's `{verb}` was still running after {} s; its process group \
             was killed\n{tail}",
            timeout.as_secs_f64()
        ))),
        process::Ended::Exited(status) if status.code() == Some(2) => {
            let line = tail
                .lines()
                .rev()
                .find_map(|l| l.strip_prefix("FLOW-ERROR "))
                .and_then(|j| serde_json::from_str::<FlowError>(j).ok());
            Err(match line {
                Some(e) => WorkerError::Input {
                    file: e.file,
                    field: e.field,
                    message: e.message,
                },
                None => WorkerError::Failed(format!(
                    "the Python worker's `{verb}` exited with status 2 without its \
                     FLOW-ERROR line\n{tail}"
                )),
            })
        }
        process::Ended::Exited(status) if !status.success() => {
            let status = match status.code() {
                Some(c) => format!("exit status {c}"),
                None => "a signal".to_string(),
            };
            Err(WorkerError::Failed(format!(
                "the Python worker's `{verb}` ended with {status}:\n{tail}"
            )))
        }
        process::Ended::Exited(_) => {
            let out = std::fs::read(&stdout).map_err(|e| io("could not read stdout", e))?;
            Ok(String::from_utf8_lossy(&out).into_owned())
        }
    }
}

/// Reads a file the worker wrote: a regular file of at most `max` bytes.
pub fn read_output(what: &str, path: &Path, max: u64) -> Result<Vec<u8>, WorkerError> {
    process::read_output(what, path, max).map_err(WorkerError::Failed)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quoting_survives_quotes_and_spaces() {
        assert_eq!(quote("a b"), "'a b'");
        assert_eq!(quote("it's"), r"'it'\''s'");
    }

    #[test]
    fn a_missing_interpreter_says_what_to_run() {
        let e = probe(Path::new("/nonexistent/python")).unwrap_err();
        assert!(e.contains("no interpreter at /nonexistent/python"), "{e}");
        assert!(e.contains(SETUP), "{e}");
    }

    #[test]
    fn the_libraries_key_names_every_version() {
        let l = Libraries {
            python: Some("3.11.7".into()),
            numpy: Some("2".into()),
            gymnasium: Some("1.0.0".into()),
            mujoco: Some("4".into()),
            h5py: Some("3".into()),
            torch: None,
            d3rlpy: Some("2.8.1".into()),
        };
        assert_eq!(l.missing(), vec!["torch"]);
        assert!(l.key().contains("torch none, d3rlpy 2.8.1"), "{}", l.key());
    }
}
