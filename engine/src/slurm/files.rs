//! What the coordinator and its workers exchange, as files under `<cache>/slurm/` on the
//! shared filesystem, beside `objects/`:
//!
//! - `tasks/<key>.json`: a [`TaskDescription`], written before the job is submitted;
//! - `done/<key>.json`: a [`Marker`], the last thing a worker writes;
//! - `batches/<id>.keys` and `<id>.sh`: one job array's task keys and its script;
//! - `logs/<job>_<index>.out`: each array element's output.
//!
//! Every file is written to a temporary name, synced and renamed, so a reader sees all of
//! it or nothing.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};

use flow_cache::{ContentHash, TaskKey};
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::fingerprint::{Fingerprint, TaskSpec};

/// Everything a worker needs to compute a task without the index: the fingerprint and
/// the artifact hash of every task it reads (its inputs, and the tasks asked for at run
/// time that the coordinator has already computed for it).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskDescription {
    /// The task's key (checked against the fingerprint).
    pub key: TaskKey,
    /// Readable label.
    pub label: String,
    /// The AH pair, if one.
    #[serde(default)]
    pub ah: Option<String>,
    /// What the key hashes.
    pub fingerprint: Fingerprint,
    /// Artifact of every task it may read, by task key.
    pub artifacts: BTreeMap<TaskKey, ContentHash>,
}

impl TaskDescription {
    /// The task as the engine runs it; fails if the fingerprint does not hash to `key`.
    pub fn spec(&self) -> Result<TaskSpec> {
        let mut spec = TaskSpec::new(self.fingerprint.clone(), self.label.clone());
        spec.ah = self.ah.clone();
        if spec.key() != self.key {
            return Err(Error::Fingerprint {
                key: self.key.short(),
                msg: "the task description does not hash to its key".into(),
            });
        }
        Ok(spec)
    }
}

/// A task asked for at run time, as a worker hands it back.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NeededTask {
    /// Readable label.
    pub label: String,
    /// The AH pair, if one.
    #[serde(default)]
    pub ah: Option<String>,
    /// What its key hashes.
    pub fingerprint: Fingerprint,
}

impl NeededTask {
    /// The task.
    pub fn spec(&self) -> TaskSpec {
        let mut spec = TaskSpec::new(self.fingerprint.clone(), self.label.clone());
        spec.ah = self.ah.clone();
        spec
    }
}

/// How a worker's attempt at a task ended.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "outcome", rename_all = "snake_case")]
pub enum Outcome {
    /// The artifact is in the store.
    Done {
        /// Its hash.
        artifact: ContentHash,
        /// Its size in bytes.
        size: u64,
        /// Start and end, Unix seconds.
        started: f64,
        /// End.
        finished: f64,
    },
    /// The stage failed.
    Failed {
        /// The error chain.
        error: String,
    },
    /// The stage asked for tasks that are not computed yet: run them, then this again.
    Needs {
        /// Those tasks.
        tasks: Vec<NeededTask>,
    },
}

/// The completion marker: written last, after the artifact is durably stored. (Not
/// `deny_unknown_fields`: serde does not support it beside `flatten`.)
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Marker {
    /// The task.
    pub key: TaskKey,
    /// The Slurm job (`1234_5`), if the worker ran under Slurm.
    pub job: Option<String>,
    /// The node.
    pub host: String,
    /// The worker's process id.
    pub pid: u32,
    /// What happened.
    #[serde(flatten)]
    pub outcome: Outcome,
}

/// The `<cache>/slurm/` folder.
#[derive(Debug, Clone)]
pub struct SlurmDir {
    root: PathBuf,
}

impl SlurmDir {
    /// The folder of the cache at `cache_root`, as an absolute path: a job reads its key
    /// list and writes its log in its own working directory, which `--chdir` may move.
    pub fn new(cache_root: &Path) -> SlurmDir {
        let root = std::path::absolute(cache_root).unwrap_or_else(|_| cache_root.to_path_buf());
        SlurmDir {
            root: root.join("slurm"),
        }
    }

    /// The folder itself.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// Creates the sub-folders.
    pub fn create(&self) -> Result<()> {
        for d in ["tasks", "done", "batches", "logs"] {
            let p = self.root.join(d);
            std::fs::create_dir_all(&p).map_err(|e| io_error(&p, e))?;
        }
        Ok(())
    }

    /// Where a task's description goes.
    pub fn description(&self, key: &TaskKey) -> PathBuf {
        self.root
            .join("tasks")
            .join(format!("{}.json", key.to_hex()))
    }

    /// Where a task's completion marker goes.
    pub fn marker(&self, key: &TaskKey) -> PathBuf {
        self.root
            .join("done")
            .join(format!("{}.json", key.to_hex()))
    }

    /// The folder of job arrays' key lists and scripts.
    pub fn batches(&self) -> PathBuf {
        self.root.join("batches")
    }

    /// The folder of job output.
    pub fn logs(&self) -> PathBuf {
        self.root.join("logs")
    }

    /// The `sbatch --output` pattern: one log per array element, `<job>_<index>.out`.
    pub fn log_pattern(&self) -> PathBuf {
        self.logs().join("%A_%a.out")
    }

    /// The log of array element `job` (`12_3`), as [`SlurmDir::log_pattern`] names it.
    pub fn log(&self, job: &str) -> PathBuf {
        self.logs().join(format!("{job}.out"))
    }

    /// Writes a description.
    pub fn write_description(&self, d: &TaskDescription) -> Result<()> {
        write_json(&self.description(&d.key), d)
    }

    /// Reads a description.
    pub fn read_description(&self, key: &TaskKey) -> Result<TaskDescription> {
        read_json(&self.description(key))
    }

    /// Writes a marker (the worker's last step).
    pub fn write_marker(&self, m: &Marker) -> Result<()> {
        write_json(&self.marker(&m.key), m)
    }

    /// The marker of a task, if one is there.
    pub fn read_marker(&self, key: &TaskKey) -> Result<Option<Marker>> {
        let p = self.marker(key);
        match std::fs::read(&p) {
            Ok(bytes) => serde_json::from_slice(&bytes)
                .map(Some)
                .map_err(|e| Error::Slurm(format!("{}: {e}", p.display()))),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(io_error(&p, e)),
        }
    }

    /// Removes a task's marker and description (the task was recorded or given up).
    pub fn clear(&self, key: &TaskKey) {
        let _ = std::fs::remove_file(self.marker(key));
        let _ = std::fs::remove_file(self.description(key));
    }

    /// Removes only the marker (before another attempt).
    pub fn clear_marker(&self, key: &TaskKey) {
        let _ = std::fs::remove_file(self.marker(key));
    }
}

pub(crate) fn io_error(path: &Path, e: std::io::Error) -> Error {
    Error::Slurm(format!("{}: {e}", path.display()))
}

fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T> {
    let bytes = std::fs::read(path).map_err(|e| io_error(path, e))?;
    serde_json::from_slice(&bytes).map_err(|e| Error::Slurm(format!("{}: {e}", path.display())))
}

fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<()> {
    let bytes = serde_json::to_vec_pretty(value)
        .map_err(|e| Error::Slurm(format!("{}: {e}", path.display())))?;
    write_atomic(path, &bytes)
}

/// Write to a temporary name beside `path`, sync, rename, sync the folder.
pub(crate) fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = path.parent().unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = dir.join(format!(
        ".{name}.{}-{}.tmp",
        std::process::id(),
        flow_cache::Owner::current().host
    ));
    let written = std::fs::File::create(&tmp)
        .and_then(|mut f| f.write_all(bytes).and_then(|()| f.sync_all()))
        .and_then(|()| std::fs::rename(&tmp, path))
        .and_then(|()| std::fs::File::open(dir).and_then(|d| d.sync_all()));
    if written.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    written.map_err(|e| io_error(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn markers_round_trip_with_their_outcome_tag() {
        let dir = tempfile::tempdir().unwrap();
        let s = SlurmDir::new(dir.path());
        s.create().unwrap();
        let key = TaskKey::of(b"k");
        assert_eq!(s.read_marker(&key).unwrap(), None);
        let m = Marker {
            key,
            job: Some("3_1".into()),
            host: "n1".into(),
            pid: 9,
            outcome: Outcome::Failed {
                error: "boom".into(),
            },
        };
        s.write_marker(&m).unwrap();
        let text = std::fs::read_to_string(s.marker(&key)).unwrap();
        assert!(text.contains("\"outcome\": \"failed\""), "{text}");
        assert_eq!(s.read_marker(&key).unwrap(), Some(m));
        s.clear(&key);
        assert_eq!(s.read_marker(&key).unwrap(), None);
    }
}
