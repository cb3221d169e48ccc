//! Walking `objects/` and `tmp/` to list or delete, without ever leaving the cache.
//!
//! Whoever can write into a cache (a shared cluster cache, a copied folder) can plant
//! symbolic links in it: `objects/ee -> /home/someone/victim` would have `flow gc`
//! delete every 64-hex-named file there, and the sweep of `tmp/` would follow a linked
//! `tmp/` the same way. So these walks trust only real directories and regular files
//! (their type read without following links), an object only under the shard its hash
//! names, and they check again, just before deleting, that the path still is the regular
//! file they listed in the directory they listed. Anything else is skipped and said once
//! per walk through `tracing`. What remains is a race no portable `std` call closes: a
//! shard swapped for a link between that last check and the `unlink` (closing it takes
//! `unlinkat` on an open directory handle).

use std::fs::{self, FileType, Metadata};
use std::path::{Path, PathBuf};
use std::time::SystemTime;

use crate::ContentHash;
use crate::error::{Result, io};

/// A file of `objects/` as [`crate::Store::objects_on_disk`] found it: a regular file,
/// named by its hash, in the real shard directory that hash names.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StoredObject {
    /// The hash its name says.
    pub hash: ContentHash,
    /// Its size in bytes.
    pub size: u64,
    /// Its modification time when listed, if the platform gives one.
    pub modified: Option<SystemTime>,
    /// The identity of the file and of its shard directory when listed.
    pub(crate) id: (DirId, DirId),
}

/// A file's or directory's identity: device and inode where the platform has them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct DirId(u64, u64);

impl DirId {
    #[cfg(unix)]
    pub(crate) fn of(meta: &Metadata) -> DirId {
        use std::os::unix::fs::MetadataExt;
        DirId(meta.dev(), meta.ino())
    }

    #[cfg(not(unix))]
    pub(crate) fn of(_meta: &Metadata) -> DirId {
        DirId(0, 0)
    }
}

/// What an entry is, for a warning: `a symbolic link` or `not a regular file`.
fn what(ft: &FileType) -> &'static str {
    if ft.is_symlink() {
        "a symbolic link"
    } else if ft.is_dir() {
        "a directory"
    } else {
        "neither a regular file nor a directory"
    }
}

/// The metadata of `dir` if it is a real directory (not a link to one); else a warning
/// and `None`. A missing directory is `None` silently.
pub(crate) fn real_dir(dir: &Path) -> Option<Metadata> {
    match fs::symlink_metadata(dir) {
        Ok(m) if m.is_dir() => Some(m),
        Ok(m) => {
            tracing::warn!(
                "{} is {}, not a directory of the cache: skipped",
                dir.display(),
                what(&m.file_type())
            );
            None
        }
        Err(_) => None,
    }
}

/// Whether `path` is still the regular file `file` in the directory `dir` (identities as
/// listed), `dir` still a real directory: checked right before deleting it.
pub(crate) fn still_listed(path: &Path, file: DirId, dir: DirId) -> Option<Metadata> {
    let parent = path.parent()?;
    let d = fs::symlink_metadata(parent).ok()?;
    if !d.is_dir() || DirId::of(&d) != dir {
        return None;
    }
    let f = fs::symlink_metadata(path).ok()?;
    (f.file_type().is_file() && DirId::of(&f) == file).then_some(f)
}

/// Every trusted object under `objects`: see [`StoredObject`]. Entries that are links or
/// special files are skipped with a warning; files whose names are not hashes, silently.
pub(crate) fn objects(objects: &Path) -> Result<Vec<StoredObject>> {
    let mut out = Vec::new();
    if real_dir(objects).is_none() {
        // A missing `objects/` lists nothing, as a fresh store's; a linked one is skipped.
        fs::symlink_metadata(objects).map_err(io(objects))?;
        return Ok(out);
    }
    for shard in fs::read_dir(objects).map_err(io(objects))?.flatten() {
        let Ok(ft) = shard.file_type() else { continue };
        let path = shard.path();
        if !ft.is_dir() {
            if !ft.is_file() {
                untrusted(&path, &ft);
            }
            continue;
        }
        let Some(before) = real_dir(&path) else {
            continue;
        };
        let Ok(files) = fs::read_dir(&path) else {
            continue;
        };
        let dir = DirId::of(&before);
        // Swapped for a link between the check and the listing: trust none of it.
        if real_dir(&path).is_none_or(|m| DirId::of(&m) != dir) {
            continue;
        }
        let shard_name = shard.file_name();
        for f in files.flatten() {
            let Ok(hash) = f.file_name().to_string_lossy().parse::<ContentHash>() else {
                continue;
            };
            let Ok(ft) = f.file_type() else { continue };
            if !ft.is_file() {
                untrusted(&f.path(), &ft);
                continue;
            }
            if shard_name.to_str() != Some(hash.prefix().as_str()) {
                tracing::warn!(
                    "{} is not in the shard its name gives: skipped",
                    f.path().display()
                );
                continue;
            }
            // `DirEntry::metadata` does not follow links.
            let Ok(meta) = f.metadata() else { continue };
            out.push(StoredObject {
                hash,
                size: meta.len(),
                modified: meta.modified().ok(),
                id: (DirId::of(&meta), dir),
            });
        }
    }
    out.sort_by_key(|o| o.hash);
    Ok(out)
}

fn untrusted(path: &Path, ft: &FileType) {
    tracing::warn!(
        "{} is {}, not an object of the cache: skipped",
        path.display(),
        what(ft)
    );
}

/// The regular files directly in `tmp` (a real directory), each with its identity and
/// that of `tmp`, for [`still_listed`]. Links and special files are skipped with a warning.
pub(crate) fn tmp_files(tmp: &Path) -> Vec<(PathBuf, DirId, DirId)> {
    let Some(meta) = real_dir(tmp) else {
        return Vec::new();
    };
    let dir = DirId::of(&meta);
    let Ok(entries) = fs::read_dir(tmp) else {
        return Vec::new();
    };
    let mut out = Vec::new();
    for e in entries.flatten() {
        let Ok(ft) = e.file_type() else { continue };
        if !ft.is_file() {
            untrusted(&e.path(), &ft);
            continue;
        }
        if let Ok(m) = e.metadata() {
            out.push((e.path(), DirId::of(&m), dir));
        }
    }
    out
}

#[cfg(test)]
#[cfg(unix)]
mod tests {
    use std::fs;
    use std::os::unix::fs::symlink;
    use std::path::{Path, PathBuf};
    use std::time::{Duration, SystemTime};

    use crate::{ContentHash, Store};

    /// A hash whose shard is `prefix`.
    fn hash_in(prefix: &str) -> ContentHash {
        (0u32..)
            .map(|i| ContentHash::of(&i.to_le_bytes()))
            .find(|h| h.prefix() == prefix)
            .unwrap()
    }

    /// Writes `bytes` at `path`, last modified an hour ago (past any grace).
    fn old_file(path: &Path, bytes: &[u8]) {
        fs::write(path, bytes).unwrap();
        let hour_ago = SystemTime::now() - Duration::from_secs(3600);
        fs::File::options()
            .write(true)
            .open(path)
            .unwrap()
            .set_modified(hour_ago)
            .unwrap();
    }

    /// `<dir>/cache` and, beside it, `<dir>/victim`: someone else's folder.
    fn cache_and_victim() -> (tempfile::TempDir, PathBuf, PathBuf) {
        let dir = tempfile::tempdir().unwrap();
        let (cache, victim) = (dir.path().join("cache"), dir.path().join("victim"));
        fs::create_dir_all(&cache).unwrap();
        fs::create_dir_all(&victim).unwrap();
        (dir, cache, victim)
    }

    #[test]
    fn a_shard_linked_out_of_the_cache_is_neither_listed_nor_deleted_through() {
        let (_dir, cache, victim) = cache_and_victim();
        let store = Store::open(&cache).unwrap();
        let kept = store.put(b"a real object").unwrap();
        let h = hash_in("ee");
        symlink("../../victim", cache.join("objects/ee")).unwrap();
        old_file(&victim.join(h.to_hex()), b"not the cache's");
        // A file in another shard under the same name: deleting "its" object by its
        // hash would go through the link.
        fs::create_dir_all(cache.join("objects/zz")).unwrap();
        old_file(&cache.join("objects/zz").join(h.to_hex()), b"misplaced");
        let listed: Vec<ContentHash> = store
            .objects_on_disk()
            .unwrap()
            .iter()
            .map(|o| o.hash)
            .collect();
        assert_eq!(listed, vec![kept]);
        assert_eq!(store.list().unwrap().len(), 1);
        store.remove(&h).unwrap();
        assert_eq!(
            fs::read(victim.join(h.to_hex())).unwrap(),
            b"not the cache's"
        );
    }

    #[test]
    fn an_object_linked_out_of_the_cache_is_not_listed() {
        let (_dir, cache, victim) = cache_and_victim();
        let store = Store::open(&cache).unwrap();
        let kept = store.put(b"a real object").unwrap();
        let h = ContentHash::of(b"planted");
        old_file(&victim.join("diary"), b"private");
        let link = store.path_of(&h);
        fs::create_dir_all(link.parent().unwrap()).unwrap();
        symlink(victim.join("diary"), &link).unwrap();
        let listed: Vec<ContentHash> = store
            .objects_on_disk()
            .unwrap()
            .iter()
            .map(|o| o.hash)
            .collect();
        assert_eq!(listed, vec![kept]);
        assert!(link.symlink_metadata().unwrap().file_type().is_symlink());
        assert_eq!(fs::read(victim.join("diary")).unwrap(), b"private");
    }

    #[test]
    fn remove_listed_deletes_only_the_untouched_file_it_listed() {
        let (_dir, cache, victim) = cache_and_victim();
        let store = Store::open(&cache).unwrap();
        let h = store.put(b"garbage").unwrap();
        let path = store.path_of(&h);
        let listed = store.objects_on_disk().unwrap().remove(0);
        // Touched since it was listed (stored again by a run): kept.
        old_file(&path, b"garbage");
        assert!(!store.remove_listed(&listed).unwrap());
        assert!(path.is_file());
        let listed = store.objects_on_disk().unwrap().remove(0);
        // The shard swapped for a link to a folder holding a file of that name.
        let shard = path.parent().unwrap().to_path_buf();
        let moved = cache.join("objects/moved");
        fs::rename(&shard, &moved).unwrap();
        symlink(&victim, &shard).unwrap();
        old_file(&victim.join(h.to_hex()), b"garbage");
        assert!(!store.remove_listed(&listed).unwrap());
        assert!(victim.join(h.to_hex()).is_file());
        fs::remove_file(&shard).unwrap();
        fs::rename(&moved, &shard).unwrap();
        assert!(store.remove_listed(&listed).unwrap());
        assert!(!path.exists());
    }

    #[test]
    fn the_sweep_of_tmp_never_follows_a_link() {
        let (_dir, cache, victim) = cache_and_victim();
        let host = crate::owner::hostname();
        // Named as a dead writer's temporary file of this host.
        let dead = |n: u32| format!("{}-5-{n}@{host}.part", u32::MAX - 1);
        old_file(&victim.join(dead(0)), b"someone's");
        symlink("../victim", cache.join("tmp")).unwrap();
        Store::open(&cache).unwrap();
        assert!(
            victim.join(dead(0)).is_file(),
            "swept through tmp -> victim"
        );
        // In a real tmp/, a link named like a dead writer's file stays too.
        fs::remove_file(cache.join("tmp")).unwrap();
        fs::create_dir(cache.join("tmp")).unwrap();
        symlink(victim.join(dead(0)), cache.join("tmp").join(dead(1))).unwrap();
        old_file(&cache.join("tmp").join(dead(2)), b"torn");
        Store::open(&cache).unwrap();
        assert!(cache.join("tmp").join(dead(1)).symlink_metadata().is_ok());
        assert!(
            !cache.join("tmp").join(dead(2)).exists(),
            "a real one is swept"
        );
        assert!(victim.join(dead(0)).is_file());
    }
}
