use std::fs::{self, File};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use crate::error::{Error, Result, io};
use crate::stamp::FileStamp;
use crate::{ContentHash, Owner};

mod walk;
pub use walk::StoredObject;

/// How [`Store::check`] found an object sound.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Checked {
    /// Its file is as it was when it last hashed right; not read.
    Unchanged,
    /// Read and hashed right; the stamp to remember, if the file had settled.
    Hashed(Option<FileStamp>),
}

/// Content-addressed artifact files under `<root>/objects/ab/<hash>`.
///
/// Writes follow write-sync-rename-sync: bytes go to `<root>/tmp/<pid>-<start>-<n>@<host>.part`, the file
/// is synced, renamed to its final name and the shard directory synced. Only then may the
/// caller record the artifact in the index, so a crash at any point leaves either nothing
/// or a complete object under its final name, never a torn one.
#[derive(Debug)]
pub struct Store {
    root: PathBuf,
    owner_tag: String,
    read_only: bool,
}

/// One counter for the whole process, so two `Store`s on one cache never pick the same
/// temporary name.
static TMP_COUNTER: AtomicU64 = AtomicU64::new(0);

impl Store {
    /// Opens (creating) the store under `root` and sweeps temporary files left by dead
    /// processes.
    pub fn open(root: &Path) -> Result<Store> {
        for d in ["objects", "tmp"] {
            let p = root.join(d);
            fs::create_dir_all(&p).map_err(io(&p))?;
        }
        let me = Owner::current();
        let store = Store {
            root: root.to_path_buf(),
            owner_tag: format!("{}-{}", me.pid, me.start),
            read_only: false,
        };
        store.sweep_tmp();
        Ok(store)
    }

    /// Opens the store under `root` for reading only: nothing is created, swept or
    /// removed, and [`Store::put`] fails with [`Error::ReadOnly`].
    pub fn open_read_only(root: &Path) -> Store {
        let me = Owner::current();
        Store {
            root: root.to_path_buf(),
            owner_tag: format!("{}-{}", me.pid, me.start),
            read_only: true,
        }
    }

    /// Removes `tmp/` files whose writer is no longer running. A live writer's file is
    /// left alone, and so is any file written on another host (a shared cluster cache):
    /// this host cannot tell whether that writer lives. Only regular files of a real
    /// `tmp/` directory are removed (see `walk`): never through a symbolic link.
    fn sweep_tmp(&self) {
        let host = crate::owner::hostname();
        for (path, file, dir) in walk::tmp_files(&self.root.join("tmp")) {
            let Some(name) = path.file_name() else {
                continue;
            };
            let name = name.to_string_lossy().to_string();
            let Some((owner, file_host)) =
                name.strip_suffix(".part").and_then(|n| n.split_once('@'))
            else {
                continue;
            };
            if file_host != host {
                continue;
            }
            let mut parts = owner.split('-');
            let (Some(Ok(pid)), Some(Ok(start))) = (
                parts.next().map(str::parse::<u32>),
                parts.next().map(str::parse::<u64>),
            ) else {
                continue;
            };
            let owner = Owner {
                host: host.clone(),
                pid,
                start,
            };
            if owner.is_dead_locally() && walk::still_listed(&path, file, dir).is_some() {
                let _ = fs::remove_file(&path);
            }
        }
    }

    /// The path an object of this hash lives at.
    pub fn path_of(&self, hash: &ContentHash) -> PathBuf {
        self.root
            .join("objects")
            .join(hash.prefix())
            .join(hash.to_hex())
    }

    /// Whether an object file exists (without checking its bytes).
    pub fn contains(&self, hash: &ContentHash) -> bool {
        self.path_of(hash).is_file()
    }

    /// Stores bytes and returns their hash. Storing bytes that are already present is a
    /// no-op.
    pub fn put(&self, bytes: &[u8]) -> Result<ContentHash> {
        if self.read_only {
            return Err(Error::ReadOnly {
                path: self.root.clone(),
            });
        }
        let hash = ContentHash::of(bytes);
        let dest = self.path_of(&hash);
        // An existing object is trusted only if it still hashes right; a corrupt one is
        // overwritten, or the task that found it corrupt would loop forever. It is touched
        // first: `flow gc` spares objects modified within its grace period, and this one
        // is about to be recorded again. If gc removed it just now, it is written anew.
        if dest.is_file() && touch(&dest) && self.get(&hash).is_ok() {
            return Ok(hash);
        }
        let n = TMP_COUNTER.fetch_add(1, Ordering::Relaxed);
        let host = crate::owner::hostname();
        let tmp = self
            .root
            .join("tmp")
            .join(format!("{}-{n}@{host}.part", self.owner_tag));
        let mut f = File::create(&tmp).map_err(io(&tmp))?;
        f.write_all(bytes).map_err(io(&tmp))?;
        f.sync_all().map_err(io(&tmp))?;
        drop(f);
        let shard = dest
            .parent()
            .map(Path::to_path_buf)
            .unwrap_or_else(|| self.root.join("objects"));
        if !shard.is_dir() {
            fs::create_dir_all(&shard).map_err(io(&shard))?;
            // A new shard directory must itself be durable in `objects/`.
            let objects = self.root.join("objects");
            File::open(&objects)
                .and_then(|d| d.sync_all())
                .map_err(io(&objects))?;
        }
        fs::rename(&tmp, &dest).map_err(io(&dest))?;
        File::open(&shard)
            .and_then(|d| d.sync_all())
            .map_err(io(&shard))?;
        Ok(hash)
    }

    /// Reads an object and checks that its bytes still hash to its name.
    pub fn get(&self, hash: &ContentHash) -> Result<Vec<u8>> {
        let path = self.path_of(hash);
        let bytes = fs::read(&path).map_err(|e| read_error(hash, path, e))?;
        hashes_to(hash, &bytes)?;
        Ok(bytes)
    }

    /// Checks that an object exists and still hashes to its name, without keeping its
    /// bytes (`buf` is reused across calls, so a scan allocates once). When `known` is the
    /// stamp the object had when it last hashed right and the file's stamp still equals
    /// it, the bytes are not read at all (see [`crate::stamp`]). Returns the stamp worth
    /// remembering: the file's, if it was hashed and had settled by `now`.
    pub fn check(
        &self,
        hash: &ContentHash,
        known: Option<&FileStamp>,
        buf: &mut Vec<u8>,
        now: std::time::SystemTime,
    ) -> Result<Checked> {
        use std::io::Read;
        let path = self.path_of(hash);
        let missing = |e| read_error(hash, path.clone(), e);
        if let Some(known) = known {
            let meta = fs::metadata(&path).map_err(missing)?;
            if FileStamp::of(&meta).as_ref() == Some(known) {
                return Ok(Checked::Unchanged);
            }
        }
        let mut f = File::open(&path).map_err(missing)?;
        let stamp = f.metadata().ok().as_ref().and_then(FileStamp::of);
        buf.clear();
        f.read_to_end(buf).map_err(missing)?;
        hashes_to(hash, buf)?;
        Ok(Checked::Hashed(stamp.filter(|s| s.settled(now))))
    }

    /// Deletes an object (a corrupt one, or one no pipeline reaches). Missing is fine. On a
    /// read-only store this does nothing: a read-only cache is reported on, never repaired.
    /// Nothing is deleted through an `objects/` or shard directory that is a symbolic
    /// link (it is said, through `tracing`): that would delete outside the cache.
    pub fn remove(&self, hash: &ContentHash) -> Result<()> {
        if self.read_only {
            return Ok(());
        }
        let path = self.path_of(hash);
        let objects = self.root.join("objects");
        let shard = objects.join(hash.prefix());
        if walk::real_dir(&objects).is_none() || walk::real_dir(&shard).is_none() {
            return Ok(());
        }
        match fs::remove_file(&path) {
            Err(error) if error.kind() != std::io::ErrorKind::NotFound => {
                Err(Error::Io { path, error })
            }
            _ => Ok(()),
        }
    }

    /// When an object was last written or touched, if it exists.
    pub fn modified(&self, hash: &ContentHash) -> Option<std::time::SystemTime> {
        fs::metadata(self.path_of(hash))
            .and_then(|m| m.modified())
            .ok()
    }

    /// Every object hash in the store and its size in bytes: those of
    /// [`Store::objects_on_disk`].
    pub fn list(&self) -> Result<Vec<(ContentHash, u64)>> {
        let mut out: Vec<_> = self
            .objects_on_disk()?
            .into_iter()
            .map(|o| (o.hash, o.size))
            .collect();
        out.sort();
        Ok(out)
    }

    /// Every object file of the store, with its size and modification time: regular
    /// files in real shard directories, found without following a symbolic link (any
    /// link or special file in `objects/` is skipped and said through `tracing`).
    pub fn objects_on_disk(&self) -> Result<Vec<StoredObject>> {
        walk::objects(&self.root.join("objects"))
    }

    /// Deletes an object listed by [`Store::objects_on_disk`] if it is still that file,
    /// untouched since (same inode, same modification time, in the same real shard
    /// directory); `false` if it was not deleted. For `flow gc`: a file touched since it
    /// was listed is about to be recorded again, and a shard swapped for a link is
    /// never followed. A read-only store deletes nothing.
    pub fn remove_listed(&self, object: &StoredObject) -> Result<bool> {
        if self.read_only {
            return Ok(false);
        }
        let path = self.path_of(&object.hash);
        let Some(now) = walk::still_listed(&path, object.id.0, object.id.1) else {
            return Ok(false);
        };
        if now.modified().ok() != object.modified {
            return Ok(false);
        }
        match fs::remove_file(&path) {
            Ok(()) => Ok(true),
            Err(error) if error.kind() == std::io::ErrorKind::NotFound => Ok(false),
            Err(error) => Err(Error::Io { path, error }),
        }
    }
}

/// `Ok` if `bytes` hash to `hash`; else the corruption, for every reader of the cache.
pub(crate) fn hashes_to(hash: &ContentHash, bytes: &[u8]) -> Result<()> {
    let actual = ContentHash::of(bytes);
    if actual != *hash {
        return Err(Error::Corrupt {
            expected: *hash,
            actual,
        });
    }
    Ok(())
}

/// An object that could not be read: missing, or an I/O error on its path.
fn read_error(hash: &ContentHash, path: PathBuf, error: std::io::Error) -> Error {
    if error.kind() == std::io::ErrorKind::NotFound {
        Error::Missing(*hash)
    } else {
        Error::Io { path, error }
    }
}

/// Sets a file's modification time to now; `false` if it could not (e.g. it is gone).
fn touch(path: &Path) -> bool {
    File::options()
        .write(true)
        .open(path)
        .and_then(|f| f.set_modified(std::time::SystemTime::now()))
        .is_ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_stores_in_one_process_never_share_a_temporary_file() {
        let dir = tempfile::tempdir().unwrap();
        let (a, b) = (
            Store::open(dir.path()).unwrap(),
            Store::open(dir.path()).unwrap(),
        );
        std::thread::scope(|s| {
            for (store, tag) in [(&a, 0u8), (&b, 1u8)] {
                s.spawn(move || {
                    for i in 0..200u32 {
                        let bytes = [&[tag][..], &i.to_le_bytes(), &[7; 4096]].concat();
                        let h = store.put(&bytes).unwrap();
                        assert_eq!(store.get(&h).unwrap(), bytes);
                    }
                });
            }
        });
    }

    #[test]
    fn put_get_and_detect_corruption() {
        let dir = tempfile::tempdir().unwrap();
        let s = Store::open(dir.path()).unwrap();
        let h = s.put(b"abc").unwrap();
        assert_eq!(s.put(b"abc").unwrap(), h);
        assert_eq!(s.get(&h).unwrap(), b"abc");
        let mut bytes = fs::read(s.path_of(&h)).unwrap();
        bytes[0] ^= 1;
        fs::write(s.path_of(&h), bytes).unwrap();
        assert!(matches!(s.get(&h), Err(Error::Corrupt { .. })));
        s.remove(&h).unwrap();
        assert!(matches!(s.get(&h), Err(Error::Missing(_))));
        assert!(
            fs::read_dir(dir.path().join("tmp"))
                .unwrap()
                .next()
                .is_none()
        );
    }

    #[test]
    fn check_rehashes_only_a_changed_file_and_remembers_only_a_settled_one() {
        let dir = tempfile::tempdir().unwrap();
        let s = Store::open(dir.path()).unwrap();
        let h = s.put(b"abcd").unwrap();
        let mut buf = vec![9; 10];
        let now = std::time::SystemTime::now();
        assert_eq!(
            s.check(&h, None, &mut buf, now).unwrap(),
            Checked::Hashed(None)
        );
        let later = now + crate::stamp::SETTLE + std::time::Duration::from_secs(1);
        let Checked::Hashed(Some(stamp)) = s.check(&h, None, &mut buf, later).unwrap() else {
            return; // no stamps on this platform
        };
        assert_eq!(
            s.check(&h, Some(&stamp), &mut buf, later).unwrap(),
            Checked::Unchanged
        );
        // The same size, one byte flipped, written past a tick of the file clock: the
        // stamp no longer matches, so the bytes are read and found corrupt.
        std::thread::sleep(std::time::Duration::from_millis(50));
        fs::write(s.path_of(&h), b"abce").unwrap();
        assert!(matches!(
            s.check(&h, Some(&stamp), &mut buf, later),
            Err(Error::Corrupt { .. })
        ));
        s.remove(&h).unwrap();
        assert!(matches!(
            s.check(&h, Some(&stamp), &mut buf, later),
            Err(Error::Missing(_))
        ));
        assert!(matches!(
            s.check(&h, None, &mut buf, later),
            Err(Error::Missing(_))
        ));
    }

    #[test]
    fn storing_existing_bytes_again_refreshes_their_age() {
        let dir = tempfile::tempdir().unwrap();
        let s = Store::open(dir.path()).unwrap();
        let h = s.put(b"old").unwrap();
        let hour_ago = std::time::SystemTime::now() - std::time::Duration::from_secs(3600);
        File::options()
            .write(true)
            .open(s.path_of(&h))
            .unwrap()
            .set_modified(hour_ago)
            .unwrap();
        assert!(s.modified(&h).unwrap() <= hour_ago);
        assert_eq!(s.put(b"old").unwrap(), h);
        let age = s.modified(&h).unwrap().elapsed().unwrap_or_default();
        assert!(age.as_secs() < 60, "touched: {age:?}");
    }

    #[test]
    fn a_read_only_store_creates_writes_and_removes_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let h = Store::open(dir.path()).unwrap().put(b"kept").unwrap();
        let ro = Store::open_read_only(dir.path());
        assert!(matches!(ro.put(b"new"), Err(Error::ReadOnly { .. })));
        ro.remove(&h).unwrap();
        assert_eq!(ro.get(&h).unwrap(), b"kept");
        let nothing = tempfile::tempdir().unwrap();
        let gone = nothing.path().join("absent");
        let _ = Store::open_read_only(&gone);
        assert!(!gone.exists());
    }

    #[test]
    fn sweeps_tmp_of_dead_writers_only() {
        let dir = tempfile::tempdir().unwrap();
        let tmp = dir.path().join("tmp");
        fs::create_dir_all(&tmp).unwrap();
        let me = Owner::current();
        let host = crate::owner::hostname();
        fs::write(
            tmp.join(format!("{}-{}-0@{host}.part", u32::MAX - 1, 5)),
            b"torn",
        )
        .unwrap();
        fs::write(
            tmp.join(format!("{}-{}-0@{host}.part", me.pid, me.start)),
            b"mine",
        )
        .unwrap();
        fs::write(
            tmp.join(format!("{}-{}-0@other-node.part", u32::MAX - 1, 5)),
            b"theirs",
        )
        .unwrap();
        Store::open(dir.path()).unwrap();
        let left: Vec<String> = fs::read_dir(&tmp)
            .unwrap()
            .flatten()
            .map(|e| e.file_name().to_string_lossy().to_string())
            .collect();
        assert_eq!(left.len(), 2, "{left:?}");
        assert!(
            left.iter().any(|n| n.ends_with("@other-node.part")),
            "another host's file is kept: {left:?}"
        );
        assert!(
            !left
                .iter()
                .any(|n| n.starts_with(&format!("{}-", u32::MAX - 1)) && n.contains(&host))
        );
    }
}
