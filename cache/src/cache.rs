use std::path::{Path, PathBuf};

use crate::error::{Error, Result, io};
use crate::index::INLINE_MAX;
use crate::store::hashes_to;
use crate::{Checked, ContentHash, Index, Recorded, ResultRow, Staged, Store};

/// Set (to anything but `0`) to open every cache read-only, as if its directory were not
/// writable. It exists because a process running as root writes through `chmod a-w`.
pub const READ_ONLY_ENV: &str = "FLOW_CACHE_READ_ONLY";

/// A cache directory: `objects/` and `tmp/` (the [`Store`]) and `index.sqlite` (the
/// [`Index`]).
#[derive(Debug)]
pub struct Cache {
    root: PathBuf,
    store: Store,
    index: Index,
    /// Whether small artifacts go into the index (`false` over a scratch index).
    inline: bool,
}

impl Cache {
    /// Opens (creating) the cache at `root` for reading and writing. A `root` that is a
    /// file gives [`Error::NotADirectory`]; one that cannot be written,
    /// [`Error::ReadOnly`].
    pub fn open(root: &Path) -> Result<Cache> {
        not_a_file(root)?;
        std::fs::create_dir_all(root).map_err(|e| {
            if matches!(
                e.kind(),
                std::io::ErrorKind::AlreadyExists | std::io::ErrorKind::NotADirectory
            ) {
                // Name the file in the way: `root` itself or one of its parents.
                let file = root
                    .ancestors()
                    .find(|a| a.is_file())
                    .unwrap_or(root)
                    .to_path_buf();
                Error::NotADirectory { path: file }
            } else if is_read_only_error(&e) {
                Error::ReadOnly {
                    path: root.to_path_buf(),
                }
            } else {
                io(root)(e)
            }
        })?;
        if !writable(root) {
            return Err(Error::ReadOnly {
                path: root.to_path_buf(),
            });
        }
        let store = Store::open(root)?;
        let index = Index::open(&root.join("index.sqlite"))?;
        Ok(Cache {
            root: root.to_path_buf(),
            store,
            index,
            inline: true,
        })
    }

    /// The store at `root` with an index of its own at `index`, never the shared
    /// `root/index.sqlite`. A cluster worker uses it: the store sits on a filesystem the
    /// nodes share, which does not give SQLite's WAL the shared memory it needs, so a
    /// worker keeps a node-local scratch index and the coordinator records the results.
    pub fn open_with_index(root: &Path, index: &Path) -> Result<Cache> {
        not_a_file(root)?;
        let store = Store::open(root)?;
        let index = Index::open(index)?;
        Ok(Cache {
            root: root.to_path_buf(),
            store,
            index,
            inline: false,
        })
    }

    /// Opens the cache at `root` if it exists (`None` if it does not, so reading never
    /// creates one). A cache this process cannot write, or any cache while
    /// [`READ_ONLY_ENV`] is set, is opened read-only: nothing is created in it, and
    /// nothing is repaired ([`Index::forget`] and [`Store::remove`] only report).
    pub fn open_existing(root: &Path) -> Result<Option<Cache>> {
        not_a_file(root)?;
        let index_path = root.join("index.sqlite");
        if !index_path.is_file() {
            return Ok(None);
        }
        if writable(root) {
            return Cache::open(root).map(Some);
        }
        tracing::debug!("opening {} read-only", root.display());
        Ok(Some(Cache {
            root: root.to_path_buf(),
            store: Store::open_read_only(root),
            index: Index::open_read_only(&index_path)?,
            inline: false,
        }))
    }

    /// Whether the cache was opened read-only.
    pub fn is_read_only(&self) -> bool {
        self.index.is_read_only()
    }

    /// The cache directory.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// The artifact store.
    pub fn store(&self) -> &Store {
        &self.store
    }

    /// The index.
    pub fn index(&self) -> &Index {
        &self.index
    }

    /// Stores a finished task's artifact and records its result: bytes up to
    /// [`INLINE_MAX`] in the index, in the same transaction as the row; larger ones in the
    /// store (written, synced and renamed) before the row. A cache over another index (a
    /// cluster worker's scratch index) keeps every artifact in the shared store, where the
    /// coordinator can read it. `row` builds the result from the artifact's hash.
    pub fn record(
        &self,
        bytes: &[u8],
        row: impl FnOnce(ContentHash) -> ResultRow,
    ) -> Result<ContentHash> {
        let staged = self.stage(bytes, row)?;
        self.index.record_staged(std::slice::from_ref(&staged))?;
        Ok(staged.row.artifact)
    }

    /// The first half of [`Cache::record`]: a large artifact is written, synced and
    /// renamed into the store now, a small one kept for the index; the row is written
    /// later by [`Index::record_and_claim`], possibly with others.
    pub fn stage(
        &self,
        bytes: &[u8],
        row: impl FnOnce(ContentHash) -> ResultRow,
    ) -> Result<Staged> {
        if self.inline && bytes.len() <= INLINE_MAX {
            Ok(Staged {
                row: row(ContentHash::of(bytes)),
                inline: Some(bytes.to_vec()),
            })
        } else {
            let hash = self.store.put(bytes)?;
            Ok(Staged {
                row: row(hash),
                inline: None,
            })
        }
    }

    /// An artifact's bytes, from the index or the store, checked against their hash.
    pub fn get(&self, hash: &ContentHash) -> Result<Vec<u8>> {
        match self.index.blob(hash)? {
            Some(bytes) => hashes_to(hash, &bytes).map(|()| bytes),
            None => self.store.get(hash),
        }
    }

    /// [`Cache::get`] for an artifact as the index recorded it: only where it is kept.
    pub fn read(&self, recorded: &Recorded) -> Result<Vec<u8>> {
        if !recorded.inline {
            return self.store.get(&recorded.artifact);
        }
        match self.index.blob(&recorded.artifact)? {
            Some(bytes) => hashes_to(&recorded.artifact, &bytes).map(|()| bytes),
            None => Err(Error::Missing(recorded.artifact)),
        }
    }

    /// [`Store::check`] for an artifact as the index recorded it. An inline one (no file,
    /// hence no stamp) is `Unchanged` if it hashed right before and nothing has written it
    /// since (`blobs_checked`); else it is read, rehashed and, if right, noted.
    pub fn check(
        &self,
        recorded: &Recorded,
        buf: &mut Vec<u8>,
        now: std::time::SystemTime,
    ) -> Result<Checked> {
        if recorded.inline {
            if self.index.blob_checked(&recorded.artifact)? {
                return Ok(Checked::Unchanged);
            }
            self.read(recorded)?;
            self.index.mark_blobs_checked(&[recorded.artifact])?;
            return Ok(Checked::Hashed(None));
        }
        self.store
            .check(&recorded.artifact, recorded.stamp.as_ref(), buf, now)
    }

    /// [`Cache::check`] of every recorded artifact in `recorded` (`None`: no result, left
    /// `None`), on `jobs` threads. Inline artifacts not checked before are read from the
    /// index a chunk at a time, each chunk in one transaction, hashed on the threads and,
    /// if right, noted; files are checked by their stamps as `check` does. An error
    /// reading the index fails the whole call.
    pub fn check_many(
        &self,
        recorded: &[Option<Recorded>],
        jobs: usize,
        now: std::time::SystemTime,
    ) -> Result<Vec<Option<Result<Checked>>>> {
        /// Artifacts per chunk: bounds the inline bytes held at once.
        const CHUNK: usize = 2048;
        // Inline artifacts hashed right before, and not written since, are not read again
        // (`blobs_checked`); the rest are, and those that hash right are noted.
        let checked = self.index.checked_blobs()?;
        let needed: crate::KeySet<ContentHash> = recorded
            .iter()
            .flatten()
            .filter(|r| r.inline && !checked.contains(&r.artifact))
            .map(|r| r.artifact)
            .collect();
        // When the plan holds most of the index's inline artifacts still to read, read
        // them all in one walk of the table and hash them there; else look each up.
        let scanned = if self.index.blobs_walk_pays(needed.len())? {
            Some(self.scan_and_hash(&needed, jobs, Batch::FULL)?)
        } else {
            None
        };
        let mut out = Vec::with_capacity(recorded.len());
        for chunk in recorded.chunks(CHUNK) {
            let inline: Vec<ContentHash> = match scanned {
                Some(_) => Vec::new(),
                None => chunk
                    .iter()
                    .flatten()
                    .filter(|r| r.inline && needed.contains(&r.artifact))
                    .map(|r| r.artifact)
                    .collect(),
            };
            let mut blobs = self.index.blobs_of(&inline)?.into_iter();
            // Per artifact: its record, and for an inline one the bytes found (or none),
            // or, after a scan, the hash its bytes have (or none).
            let work: Vec<Option<(&Recorded, Fetched)>> = chunk
                .iter()
                .map(|r| {
                    r.as_ref().map(|r| {
                        let fetched = match (r.inline, &scanned) {
                            (true, _) if !needed.contains(&r.artifact) => Fetched::Checked,
                            (true, Some(actual)) => {
                                Fetched::Scanned(actual.get(&r.artifact).copied())
                            }
                            (true, None) => Fetched::Inline(blobs.next().flatten()),
                            (false, _) => Fetched::File,
                        };
                        (r, fetched)
                    })
                })
                .collect();
            let next = std::sync::atomic::AtomicUsize::new(0);
            let results: Vec<std::sync::Mutex<Option<Result<Checked>>>> =
                work.iter().map(|_| Default::default()).collect();
            std::thread::scope(|s| {
                for _ in 0..jobs.max(1) {
                    s.spawn(|| {
                        let mut buf = Vec::new();
                        loop {
                            let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                            let Some(item) = work.get(i) else { break };
                            let Some((r, blob)) = item else { continue };
                            let check = match blob {
                                Fetched::Checked => Ok(Checked::Unchanged),
                                Fetched::Inline(Some(bytes)) => {
                                    hashes_to(&r.artifact, bytes).map(|()| Checked::Hashed(None))
                                }
                                Fetched::Inline(None) | Fetched::Scanned(None) => {
                                    Err(Error::Missing(r.artifact))
                                }
                                Fetched::Scanned(Some(actual)) if actual == &r.artifact => {
                                    Ok(Checked::Hashed(None))
                                }
                                Fetched::Scanned(Some(actual)) => Err(Error::Corrupt {
                                    expected: r.artifact,
                                    actual: *actual,
                                }),
                                Fetched::File => {
                                    self.store
                                        .check(&r.artifact, r.stamp.as_ref(), &mut buf, now)
                                }
                            };
                            *results[i].lock().unwrap_or_else(|p| p.into_inner()) = Some(check);
                        }
                    });
                }
            });
            let results: Vec<Option<Result<Checked>>> = results
                .into_iter()
                .map(|m| m.into_inner().unwrap_or_else(|p| p.into_inner()))
                .collect();
            let hashed_right: Vec<ContentHash> = work
                .iter()
                .zip(&results)
                .filter_map(|(w, c)| match (w, c) {
                    (Some((r, Fetched::Inline(_) | Fetched::Scanned(_))), Some(Ok(_))) => {
                        Some(r.artifact)
                    }
                    _ => None,
                })
                .collect();
            self.index.mark_blobs_checked(&hashed_right)?;
            out.extend(results);
        }
        Ok(out)
    }

    /// Makes sure an artifact is also a file of the store: a cluster worker reads its
    /// inputs from the shared store and never sees this index's inline artifacts.
    pub fn to_file(&self, hash: &ContentHash) -> Result<()> {
        if self.store.contains(hash) {
            return Ok(());
        }
        match self.index.blob(hash)? {
            Some(bytes) => {
                hashes_to(hash, &bytes)?;
                self.store.put(&bytes).map(drop)
            }
            None => Ok(()), // a file that went missing: the worker says so
        }
    }

    /// Deletes an artifact (a corrupt one) wherever it is kept.
    pub fn remove(&self, hash: &ContentHash) -> Result<()> {
        self.index.remove_blob(hash)?;
        self.store.remove(hash)
    }

    /// Every artifact, in the index and in the store, and its size in bytes.
    pub fn objects(&self) -> Result<Vec<(ContentHash, u64)>> {
        let mut all = self.index.blobs()?;
        all.extend(self.store.list()?);
        all.sort();
        Ok(all)
    }
}

fn not_a_file(root: &Path) -> Result<()> {
    match std::fs::metadata(root) {
        Ok(m) if !m.is_dir() => Err(Error::NotADirectory {
            path: root.to_path_buf(),
        }),
        _ => Ok(()),
    }
}

fn forced_read_only() -> bool {
    std::env::var_os(READ_ONLY_ENV).is_some_and(|v| !v.is_empty() && v != "0")
}

fn is_read_only_error(e: &std::io::Error) -> bool {
    matches!(
        e.kind(),
        std::io::ErrorKind::PermissionDenied | std::io::ErrorKind::ReadOnlyFilesystem
    )
}

/// Whether this process may create files in `dir`. The mode bits are consulted first, so
/// `chmod -R a-w` makes a cache read-only even for root; a read-only mount or another
/// user's directory shows only when a file is tried, so one is created and removed.
fn writable(dir: &Path) -> bool {
    if forced_read_only() {
        return false;
    }
    match std::fs::metadata(dir) {
        Ok(m) if m.permissions().readonly() => return false,
        Err(_) => return false,
        Ok(_) => {}
    }
    let probe = dir.join(format!(".write-probe-{}", std::process::id()));
    match std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&probe)
    {
        Ok(_) => {
            let _ = std::fs::remove_file(&probe);
            true
        }
        Err(e) => !is_read_only_error(&e),
    }
}

/// What [`Cache::check_many`] fetched for one artifact before checking it.
enum Fetched {
    /// A file of the store, checked in place.
    File,
    /// An inline artifact that hashed right before and has not been written since.
    Checked,
    /// An inline artifact's bytes, if the index had them.
    Inline(Option<Vec<u8>>),
    /// An inline artifact already read and hashed by a scan of the table: the hash of its
    /// bytes, if the index had them.
    Scanned(Option<ContentHash>),
}

/// Inline artifacts copied out of SQLite's buffers, end to end, for hashing elsewhere.
#[derive(Default)]
struct Batch {
    bytes: Vec<u8>,
    /// Each artifact's recorded hash and where its bytes end in `bytes`.
    ends: Vec<(ContentHash, usize)>,
}

impl Batch {
    /// Bytes a batch holds before it is handed on: large enough that the hand-over costs
    /// nothing, small enough that the reader and the hashers overlap.
    const FULL: usize = 4 << 20;

    fn hash(&self) -> impl Iterator<Item = (ContentHash, ContentHash)> + '_ {
        let mut start = 0;
        self.ends.iter().map(move |&(h, end)| {
            let actual = ContentHash::of(&self.bytes[start..end]);
            start = end;
            (h, actual)
        })
    }
}

impl Cache {
    /// The hash each inline artifact in `needed` actually has: one walk of the table on
    /// this thread, which copies the bytes into a few reused batches, while `jobs` threads
    /// hash the batches already read (with `jobs` = 1, this thread does both). Reading
    /// and hashing took about as long each, one after the other; now they overlap, and no
    /// allocation or fresh page is taken per artifact.
    fn scan_and_hash(
        &self,
        needed: &crate::KeySet<ContentHash>,
        jobs: usize,
        batch_bytes: usize,
    ) -> Result<crate::KeyMap<ContentHash, ContentHash>> {
        use std::sync::mpsc;
        let mut actual = crate::KeyMap::with_capacity_and_hasher(needed.len(), Default::default());
        if jobs <= 1 {
            // One thread asked for: it reads and hashes in turn.
            self.index.scan_blobs(|h, bytes| {
                if needed.contains(&h) {
                    actual.insert(h, ContentHash::of(bytes));
                }
            })?;
            return Ok(actual);
        }
        // Only the hashers hold the receiving end and the empty batches' sender, so the
        // reader can never wait on a thread that is gone.
        let (full_tx, full_rx) = mpsc::sync_channel::<Batch>(jobs);
        let full_rx = std::sync::Arc::new(std::sync::Mutex::new(full_rx));
        let (empty_tx, empty_rx) = mpsc::channel::<Batch>();
        for _ in 0..jobs + 1 {
            let _ = empty_tx.send(Batch::default());
        }
        std::thread::scope(|s| {
            let hashers: Vec<_> = (0..jobs)
                .map(|_| {
                    let (full_rx, empty_tx) = (full_rx.clone(), empty_tx.clone());
                    s.spawn(move || {
                        let mut found = Vec::new();
                        loop {
                            let next = full_rx.lock().unwrap_or_else(|p| p.into_inner()).recv();
                            let Ok(mut batch) = next else { break };
                            found.extend(batch.hash());
                            batch.bytes.clear();
                            batch.ends.clear();
                            let _ = empty_tx.send(batch);
                        }
                        found
                    })
                })
                .collect();
            drop((full_rx, empty_tx));
            let mut batch = empty_rx.recv().unwrap_or_default();
            let read = self.index.scan_blobs(|h, bytes| {
                if !needed.contains(&h) {
                    return;
                }
                batch.bytes.extend_from_slice(bytes);
                batch.ends.push((h, batch.bytes.len()));
                if batch.bytes.len() >= batch_bytes {
                    let next = empty_rx.recv().unwrap_or_default();
                    let _ = full_tx.send(std::mem::replace(&mut batch, next));
                }
            });
            let _ = full_tx.send(batch);
            drop(full_tx);
            for h in hashers {
                actual.extend(h.join().unwrap_or_default());
            }
            read.map(|()| actual)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(key: &[u8], artifact: ContentHash, size: usize) -> ResultRow {
        ResultRow {
            key: crate::TaskKey::of(key),
            stage: "s".into(),
            label: "l".into(),
            artifact,
            size: size as u64,
            started: 1.0,
            finished: 2.0,
            host: crate::Owner::current().host,
            pid: std::process::id(),
        }
    }

    /// Damages an inline artifact behind the cache's back.
    fn overwrite_blob(cache: &Cache, hash: &ContentHash, bytes: &[u8]) {
        cache
            .index
            .with(|c| {
                c.execute(
                    "UPDATE blobs SET bytes = ?1 WHERE hash = ?2",
                    rusqlite::params![bytes, hash.to_hex()],
                )
            })
            .unwrap();
    }

    #[test]
    fn check_many_gives_each_artifact_the_verdict_check_gives_it() {
        let dir = tempfile::tempdir().unwrap();
        let cache = Cache::open(dir.path()).unwrap();
        let large = vec![9u8; INLINE_MAX + 1];
        let mut recorded = vec![None];
        for (i, bytes) in [vec![1u8; 10], vec![2u8; 20], vec![3u8; 30], large]
            .iter()
            .enumerate()
        {
            let key = [i as u8];
            cache.record(bytes, |h| row(&key, h, bytes.len())).unwrap();
            recorded.push(
                cache
                    .index()
                    .artifacts_of(&[crate::TaskKey::of(&key)])
                    .unwrap()
                    .pop()
                    .unwrap(),
            );
        }
        // Damage the second inline artifact and delete the third.
        let (bad, gone) = (recorded[2].unwrap().artifact, recorded[3].unwrap().artifact);
        overwrite_blob(&cache, &bad, &[0u8; 20]);
        cache
            .index
            .with(|c| c.execute("DELETE FROM blobs WHERE hash = ?1", [gone.to_hex()]))
            .unwrap();
        // 64 more good inline artifacts, so that the plan is large enough to walk.
        for i in 0..64u8 {
            let (key, bytes) = ([b'p', i], vec![i; 40]);
            cache.record(&bytes, |h| row(&key, h, 40)).unwrap();
            let found = cache
                .index()
                .artifacts_of(&[crate::TaskKey::of(&key)])
                .unwrap();
            recorded.extend(found);
        }
        let inline = recorded.iter().flatten().filter(|r| r.inline).count();
        let now = std::time::SystemTime::now();
        // First the plan holds most inline artifacts (they are read in one scan of the
        // table), then, after 100 others are added, too few (each is looked up).
        for (round, jobs) in [(0, 1), (0, 3), (1, 1), (1, 3)] {
            if round == 1 && jobs == 1 {
                for i in 0..100u8 {
                    let (key, bytes) = ([b'o', i], vec![i; 5]);
                    cache.record(&bytes, |h| row(&key, h, 5)).unwrap();
                }
            }
            let scans = cache.index().blobs_walk_pays(inline).unwrap();
            assert_eq!(scans, round == 0);
            // As if none had been checked (a cache made before `blobs_checked`), so that
            // every inline artifact is read, by a scan in round 0.
            forget_checks(&cache);
            let many = cache.check_many(&recorded, jobs, now).unwrap();
            assert_eq!(many.len(), recorded.len());
            assert!(many[0].is_none());
            forget_checks(&cache);
            for (r, verdict) in recorded.iter().zip(&many).skip(1) {
                let one = cache.check(r.as_ref().unwrap(), &mut Vec::new(), now);
                let verdict = verdict.as_ref().unwrap();
                assert_eq!(format!("{one:?}"), format!("{verdict:?}"));
            }
            assert!(matches!(many[2], Some(Err(Error::Corrupt { .. }))));
            assert!(matches!(many[3], Some(Err(Error::Missing(_)))));
            assert!(matches!(many[1], Some(Ok(Checked::Hashed(None)))));
            assert!(matches!(many[4], Some(Ok(_))));
            // Now each sound inline artifact is noted as checked and not read again; the
            // damaged and the deleted ones are still found.
            let again = cache.check_many(&recorded, jobs, now).unwrap();
            assert!(matches!(again[1], Some(Ok(Checked::Unchanged))));
            assert!(matches!(again[2], Some(Err(Error::Corrupt { .. }))));
            assert!(matches!(again[3], Some(Err(Error::Missing(_)))));
        }
    }

    fn forget_checks(cache: &Cache) {
        cache
            .index
            .with(|c| c.execute("DELETE FROM blobs_checked", []))
            .unwrap();
    }

    /// The marks of `blobs_checked` follow every write of `blobs`, by this process or any
    /// other, through the schema's triggers.
    #[test]
    fn an_inline_artifact_is_rehashed_after_any_write_to_it_and_only_then() {
        let dir = tempfile::tempdir().unwrap();
        let cache = Cache::open(dir.path()).unwrap();
        let (mut buf, now) = (Vec::new(), std::time::SystemTime::now());
        let rec = |key: &[u8], bytes: &[u8]| {
            cache.record(bytes, |h| row(key, h, bytes.len())).unwrap();
            cache
                .index()
                .artifacts_of(&[crate::TaskKey::of(key)])
                .unwrap()
                .pop()
                .unwrap()
                .unwrap()
        };
        let a = rec(b"a", b"alpha");
        let b = rec(b"b", b"beta");
        // Written by this process: hashed as it was written, so checked.
        assert_eq!(cache.check(&a, &mut buf, now).unwrap(), Checked::Unchanged);
        let raw = rusqlite::Connection::open(dir.path().join("index.sqlite")).unwrap();
        // Any other connection's update, replace or delete drops the mark.
        raw.execute(
            "UPDATE blobs SET bytes = x'00' WHERE hash = ?1",
            [a.artifact.to_hex()],
        )
        .unwrap();
        assert!(matches!(
            cache.check(&a, &mut buf, now),
            Err(Error::Corrupt { .. })
        ));
        raw.execute(
            "INSERT OR REPLACE INTO blobs (hash, bytes) VALUES (?1, x'01')",
            [b.artifact.to_hex()],
        )
        .unwrap();
        let many = cache.check_many(&[Some(a), Some(b)], 2, now).unwrap();
        assert!(matches!(many[0], Some(Err(Error::Corrupt { .. }))));
        assert!(matches!(many[1], Some(Err(Error::Corrupt { .. }))));
        // Sound bytes put back by hand are rehashed once, then trusted.
        raw.execute(
            "UPDATE blobs SET bytes = ?2 WHERE hash = ?1",
            rusqlite::params![b.artifact.to_hex(), b"beta".to_vec()],
        )
        .unwrap();
        assert_eq!(
            cache.check(&b, &mut buf, now).unwrap(),
            Checked::Hashed(None)
        );
        assert_eq!(cache.check(&b, &mut buf, now).unwrap(), Checked::Unchanged);
        raw.execute("DELETE FROM blobs WHERE hash = ?1", [b.artifact.to_hex()])
            .unwrap();
        assert!(matches!(
            cache.check(&b, &mut buf, now),
            Err(Error::Missing(_))
        ));
        // No mark is left: a's went with its update, b's with its delete.
        let marks: i64 = raw
            .query_row("SELECT COUNT(*) FROM blobs_checked", [], |r| r.get(0))
            .unwrap();
        assert_eq!(marks, 0);
    }

    /// Many small batches, so that the reader waits for batches coming back and several
    /// hashers share the work: every needed artifact gets its bytes' hash, damaged or not,
    /// and none that was not asked for.
    #[test]
    fn scan_and_hash_gives_every_needed_artifact_its_actual_hash_whatever_the_batches() {
        let dir = tempfile::tempdir().unwrap();
        let cache = Cache::open(dir.path()).unwrap();
        let mut hashes = Vec::new();
        for i in 0..200u8 {
            let (key, bytes) = ([b'b', i], vec![i; 1 + i as usize]);
            hashes.push(cache.record(&bytes, |h| row(&key, h, bytes.len())).unwrap());
        }
        let damaged = hashes[8];
        overwrite_blob(&cache, &damaged, &[0u8; 8]);
        let needed: crate::KeySet<ContentHash> = hashes.iter().step_by(2).copied().collect();
        assert!(needed.contains(&damaged));
        for (jobs, batch_bytes) in [(1, 64), (2, 1), (2, 64), (3, 300), (2, Batch::FULL)] {
            let actual = cache.scan_and_hash(&needed, jobs, batch_bytes).unwrap();
            assert_eq!(
                actual.len(),
                needed.len(),
                "jobs {jobs}, batches {batch_bytes}"
            );
            for h in &needed {
                let expected = if *h == damaged {
                    ContentHash::of(&[0u8; 8])
                } else {
                    *h
                };
                assert_eq!(actual[h], expected, "jobs {jobs}, batches {batch_bytes}");
            }
        }
    }

    #[test]
    fn small_artifacts_live_in_the_index_large_ones_in_files_and_both_are_checked() {
        let dir = tempfile::tempdir().unwrap();
        let cache = Cache::open(dir.path()).unwrap();
        let small = vec![7u8; 100];
        let large = vec![9u8; INLINE_MAX + 1];
        let hs = cache.record(&small, |h| row(b"small", h, 100)).unwrap();
        let hl = cache
            .record(&large, |h| row(b"large", h, large.len()))
            .unwrap();
        assert!(!cache.store().contains(&hs) && cache.store().contains(&hl));
        assert_eq!(cache.get(&hs).unwrap(), small);
        assert_eq!(cache.get(&hl).unwrap(), large);
        let found = cache
            .index()
            .artifacts_of(&[crate::TaskKey::of(b"small"), crate::TaskKey::of(b"large")])
            .unwrap();
        assert_eq!(
            found.iter().map(|r| r.unwrap().inline).collect::<Vec<_>>(),
            [true, false]
        );
        let objects: Vec<ContentHash> = cache.objects().unwrap().into_iter().map(|o| o.0).collect();
        assert!(objects.contains(&hs) && objects.contains(&hl) && objects.len() == 2);
        let (mut buf, now) = (Vec::new(), std::time::SystemTime::now());
        let small_rec = found[0].unwrap();
        // Hashed as it was written, and nothing has written it since.
        assert_eq!(
            cache.check(&small_rec, &mut buf, now).unwrap(),
            Checked::Unchanged
        );

        // One flipped byte in the index is caught by every reader.
        cache
            .index
            .with(|c| c.execute("UPDATE blobs SET bytes = ?1", [vec![8u8; 100]]))
            .unwrap();
        assert!(matches!(cache.get(&hs), Err(Error::Corrupt { .. })));
        assert!(matches!(
            cache.check(&small_rec, &mut buf, now),
            Err(Error::Corrupt { .. })
        ));
        cache.remove(&hs).unwrap();
        assert!(matches!(
            cache.check(&small_rec, &mut buf, now),
            Err(Error::Missing(_))
        ));

        // A cluster worker's cache over a scratch index writes every artifact as a file,
        // and reads its inputs from files: an inline one is written out for it.
        let hs2 = cache.record(&[5u8; 10], |h| row(b"again", h, 10)).unwrap();
        assert!(!cache.store().contains(&hs2));
        cache.to_file(&hs2).unwrap();
        assert!(cache.store().contains(&hs2));
        assert_eq!(cache.store().get(&hs2).unwrap(), [5u8; 10]);
        let worker =
            Cache::open_with_index(dir.path(), &dir.path().join("scratch.sqlite")).unwrap();
        let h = worker.record(b"tiny", |h| row(b"w", h, 4)).unwrap();
        assert!(worker.store().contains(&h));
    }

    #[test]
    fn gc_drops_an_inline_artifact_with_the_last_result_naming_it() {
        let dir = tempfile::tempdir().unwrap();
        let cache = Cache::open(dir.path()).unwrap();
        let h = cache.record(b"shared", |h| row(b"a", h, 6)).unwrap();
        cache.record(b"shared", |h| row(b"b", h, 6)).unwrap();
        let later = crate::now() + 3600.0;
        let keep = [crate::TaskKey::of(b"a")].into();
        cache
            .index()
            .forget_unreachable(&keep, &Default::default(), later)
            .unwrap();
        assert_eq!(cache.get(&h).unwrap(), b"shared", "still named by `a`");
        cache
            .index()
            .forget_unreachable(&Default::default(), &Default::default(), later)
            .unwrap();
        assert!(cache.index().blob(&h).unwrap().is_none());
        assert!(cache.objects().unwrap().is_empty());
    }

    #[test]
    fn a_file_is_not_a_cache() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("f");
        std::fs::write(&f, b"x").unwrap();
        for r in [
            Cache::open(&f).map(drop),
            Cache::open_existing(&f).map(drop),
        ] {
            let e = r.unwrap_err();
            assert!(matches!(e, Error::NotADirectory { .. }), "{e}");
            assert_eq!(
                e.to_string(),
                format!("{} is a file, expected a directory", f.display())
            );
        }
        let e = Cache::open(&f.join("below")).unwrap_err();
        assert!(
            matches!(&e, Error::NotADirectory { path } if *path == f),
            "{e}"
        );
    }

    #[test]
    fn a_write_protected_cache_opens_read_only_and_stays_untouched() {
        use std::os::unix::fs::PermissionsExt;
        let dir = tempfile::tempdir().unwrap();
        let root = dir.path().join("c");
        {
            let c = Cache::open(&root).unwrap();
            let h = c.store().put(b"x").unwrap();
            c.index()
                .record(&crate::ResultRow {
                    key: crate::TaskKey::of(b"k"),
                    stage: "s".into(),
                    label: "l".into(),
                    artifact: h,
                    size: 1,
                    started: 0.0,
                    finished: 0.0,
                    host: "h".into(),
                    pid: 1,
                })
                .unwrap();
        }
        let listing = || {
            let mut v: Vec<String> = std::fs::read_dir(&root)
                .unwrap()
                .flatten()
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .collect();
            v.sort();
            v
        };
        let before = listing();
        assert!(!before.iter().any(|n| n.ends_with("-wal")), "{before:?}");
        std::fs::set_permissions(&root, std::fs::Permissions::from_mode(0o555)).unwrap();
        let c = Cache::open_existing(&root).unwrap().unwrap();
        assert!(c.is_read_only());
        assert_eq!(c.index().all_results().unwrap().len(), 1);
        c.index().forget(&crate::TaskKey::of(b"k")).unwrap();
        assert_eq!(
            c.index().all_results().unwrap().len(),
            1,
            "nothing repaired"
        );
        let e = c
            .index()
            .claim(&crate::TaskKey::of(b"j"), &crate::Owner::current());
        assert!(matches!(e, Err(Error::ReadOnly { .. })), "{e:?}");
        drop(c);
        assert_eq!(listing(), before);
        assert!(matches!(Cache::open(&root), Err(Error::ReadOnly { .. })));
        std::fs::set_permissions(&root, std::fs::Permissions::from_mode(0o755)).unwrap();
    }
}
