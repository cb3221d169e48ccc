//! What a running stage sees ([`TaskContext`]): its inputs by typed handle, a seeded
//! random stream, a scratch folder, and a way to ask for tasks known only at run time.
//!
//! The context reaches the runner through the [`Host`] trait, so this module (and the
//! registry that builds contexts' runs) does not depend on the runner that implements it.

use std::path::{Path, PathBuf};
use std::sync::{Arc, OnceLock};

use flow_cache::{ContentHash, KeyMap, Owner, TaskKey};
use rand::SeedableRng;
use rand_chacha::ChaCha20Rng;

use crate::artifact::Artifact;
use crate::decoded::Decoded;
use crate::dep::Dep;
use crate::error::{Error, StageError};
use crate::fingerprint::TaskSpec;

/// What a context needs of the process running it (the [`crate::Runner`]).
pub(crate) trait Host: Sync {
    /// Computes (or reads from the cache) a task asked for at run time; its bytes.
    fn ensure_dynamic(&self, spec: &TaskSpec) -> Result<Arc<Vec<u8>>, Error>;
    /// Whether the run is being interrupted.
    fn cancelled(&self) -> bool;
    /// The cache's root folder, for scratch space.
    fn cache_root(&self) -> &Path;
    /// This process.
    fn owner(&self) -> &Owner;
    /// The verified bytes of `key`, an input of `consumer`, with their hash (recomputed
    /// from its registered fingerprint if missing or corrupt).
    fn input(&self, key: &TaskKey, consumer: &TaskSpec) -> Result<Input, Error>;
    /// Inputs decoded once per process.
    fn decoded(&self) -> &Decoded;
}

/// Above this many inputs, a handle's position is looked up in a map built once (a score
/// table reads tens of thousands), below it by a scan.
const SCAN_MAX: usize = 16;

/// A task of at most this many inputs has them all read (and verified) before its stage
/// runs; one of more (a score table of 15,000 evaluations, a report over replicates)
/// reads each when the stage asks for it and keeps its bytes only if the stage borrows
/// them ([`TaskContext::bytes`]), so its inputs are never all in memory at once.
pub(crate) const EAGER_MAX: usize = 16;

/// An input's verified bytes and the content hash they were checked against.
pub(crate) type Input = (ContentHash, Arc<Vec<u8>>);

/// What a running stage sees: its inputs' verified bytes, read through the handles of
/// its [`TaskKind::Inputs`], a seeded random stream, and a way to ask for further tasks
/// whose identity is only known at run time.
pub struct TaskContext<'a> {
    spec: &'a TaskSpec,
    /// Each input's bytes once read: all of them from the start for a task of at most
    /// [`EAGER_MAX`] inputs, else only those the stage borrowed.
    inputs: Vec<OnceLock<Input>>,
    host: &'a dyn Host,
    scratch: OnceLock<PathBuf>,
    positions: OnceLock<KeyMap<TaskKey, usize>>,
}

impl<'a> TaskContext<'a> {
    /// The context of `spec`, whose inputs `read` holds (every one, in order) or, for a
    /// task of more than [`EAGER_MAX`] inputs, none: those are read on demand.
    pub(crate) fn new(spec: &'a TaskSpec, read: Vec<Input>, host: &'a dyn Host) -> TaskContext<'a> {
        let n = spec.fingerprint.inputs.len();
        let mut inputs: Vec<OnceLock<Input>> = read.into_iter().map(OnceLock::from).collect();
        inputs.resize_with(n, OnceLock::new);
        TaskContext {
            spec,
            inputs,
            host,
            scratch: OnceLock::new(),
            positions: OnceLock::new(),
        }
    }

    pub(crate) fn spec(&self) -> &TaskSpec {
        self.spec
    }

    /// The scratch folder, if the stage made one (removed by the runner).
    pub(crate) fn scratch(&self) -> Option<&PathBuf> {
        self.scratch.get()
    }

    /// The task's key.
    pub fn key(&self) -> TaskKey {
        self.spec.key()
    }

    /// The task's label.
    pub fn label(&self) -> &str {
        &self.spec.label
    }

    /// The position of the input a handle names.
    fn position<T>(&self, dep: &Dep<T>) -> Result<usize, StageError> {
        let keys = &self.spec.fingerprint.inputs;
        let key = dep.key();
        let found = if keys.len() <= SCAN_MAX {
            keys.iter().position(|k| *k == key)
        } else {
            let map = self.positions.get_or_init(|| {
                let mut m = KeyMap::default();
                for (i, k) in keys.iter().enumerate() {
                    m.entry(*k).or_insert(i);
                }
                m
            });
            map.get(&key).copied()
        };
        found.ok_or_else(|| {
            StageError::msg(format!(
                "{dep:?} is not an input of task {}",
                self.key().short()
            ))
        })
    }

    /// The verified bytes of an input with their hash: those already read, or read now
    /// and not kept.
    fn input<T>(&self, dep: &Dep<T>) -> Result<Input, StageError> {
        let i = self.position(dep)?;
        match self.inputs[i].get() {
            Some(input) => Ok(input.clone()),
            None => Ok(self.host.input(&dep.key(), self.spec)?),
        }
    }

    /// An input's value.
    pub fn get<T: Artifact>(&self, dep: &Dep<T>) -> Result<T, StageError> {
        T::decode(&self.input(dep)?.1)
    }

    /// An input's value, decoded once per process: tasks that read the same bytes as the
    /// same type share one value (`decoded.rs`). For inputs many tasks read, like a
    /// subset's dataset. The bytes are verified per task all the same.
    pub fn get_shared<T: Artifact>(&self, dep: &Dep<T>) -> Result<Arc<T>, StageError> {
        let (hash, bytes) = self.input(dep)?;
        self.host
            .decoded()
            .get_or_decode(dep.key(), hash, bytes.len(), || T::decode(&bytes))
    }

    /// An input's stored bytes, undecoded and without a copy: a raw file (`Dep<Bytes>`), or
    /// an artifact handed as it is to an external program. Kept until the task ends.
    pub fn bytes<T>(&self, dep: &Dep<T>) -> Result<&[u8], StageError> {
        let i = self.position(dep)?;
        let slot = &self.inputs[i];
        if slot.get().is_none() {
            let input = self.host.input(&dep.key(), self.spec)?;
            let _ = slot.set(input);
        }
        match slot.get() {
            Some((_, bytes)) => Ok(bytes.as_slice()),
            None => Err(StageError::msg("an input read just now is gone")),
        }
    }

    /// A 64-bit seed derived from the key.
    pub fn seed(&self) -> u64 {
        let k = self.key().0;
        u64::from_le_bytes([k[0], k[1], k[2], k[3], k[4], k[5], k[6], k[7]])
    }

    /// The task's random stream: ChaCha20 seeded with the 32 key bytes. Every call returns
    /// the stream from its start.
    pub fn rng(&self) -> ChaCha20Rng {
        ChaCha20Rng::from_seed(self.key().0)
    }

    /// Computes (or reads from the cache) a task asked for at run time; its bytes.
    pub(crate) fn ensure_spec(&self, spec: &TaskSpec) -> Result<Arc<Vec<u8>>, StageError> {
        Ok(self.host.ensure_dynamic(spec)?)
    }

    /// A scratch directory private to this task, removed when the task ends.
    pub fn scratch_dir(&self) -> Result<PathBuf, StageError> {
        if let Some(p) = self.scratch.get() {
            return Ok(p.clone());
        }
        let me = self.host.owner();
        let p = self.host.cache_root().join("work").join(format!(
            "{}-{}-{}@{}",
            self.key().short(),
            me.pid,
            me.start,
            me.host
        ));
        std::fs::create_dir_all(&p)
            .map_err(|e| StageError::wrap(format!("creating {}", p.display()), e))?;
        Ok(self.scratch.get_or_init(|| p).clone())
    }

    /// Whether the run is being interrupted; long stages may check it and stop early.
    pub fn cancelled(&self) -> bool {
        self.host.cancelled()
    }
}

/// Removes the scratch folders (`work/<key>-<pid>-<start>@<host>`) of processes of this host
/// that are gone, e.g. killed with `kill -9` mid-task. Folders of other hosts (a shared
/// cluster cache) and of live processes are left alone.
pub(crate) fn sweep_dead_scratch(cache_root: &Path) {
    let Ok(entries) = std::fs::read_dir(cache_root.join("work")) else {
        return;
    };
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        let Some((rest, host)) = name.rsplit_once('@') else {
            continue;
        };
        let mut parts = rest.rsplitn(3, '-');
        let (Some(start), Some(pid)) = (parts.next(), parts.next()) else {
            continue;
        };
        let (Ok(start), Ok(pid)) = (start.parse::<u64>(), pid.parse::<u32>()) else {
            continue;
        };
        let owner = Owner {
            host: host.to_string(),
            pid,
            start,
        };
        if owner.is_dead_locally() {
            let _ = std::fs::remove_dir_all(e.path());
        }
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn dead_scratch_folders_of_this_host_are_swept_and_others_kept() {
        let dir = tempfile::tempdir().unwrap();
        let work = dir.path().join("work");
        let me = flow_cache::Owner::current();
        let live = format!("aaaa-{}-{}@{}", me.pid, me.start, me.host);
        let dead = format!("bbbb-{}-1@{}", u32::MAX - 1, me.host);
        let remote = format!("cccc-{}-1@some-other-host", u32::MAX - 1);
        for n in [&live, &dead, &remote, &"not-ours".to_string()] {
            std::fs::create_dir_all(work.join(n)).unwrap();
        }
        super::sweep_dead_scratch(dir.path());
        let left: std::collections::BTreeSet<String> = std::fs::read_dir(&work)
            .unwrap()
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .collect();
        assert!(left.contains(&live) && left.contains(&remote) && left.contains("not-ours"));
        assert!(!left.contains(&dead), "{left:?}");
    }
}
