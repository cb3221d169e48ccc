//! What the filesystem says of an object file, so a run need not rehash an artifact whose
//! file has not changed since it was last found to hash right.
//!
//! A run's scan of its plan checks every cached artifact, and the paper's grid holds
//! 1.4 GB of them: rehashing them all on each run cost more than everything else a no-op
//! rerun does. Like git's index, the index remembers, per verified object, the file's
//! device, inode, size, modification and status-change times. Any write through the
//! filesystem changes the status-change time (which no user call can set back), and a
//! replaced file has another inode, so a stamp that still matches means the bytes were
//! not rewritten. What a stamp cannot see is the disk itself flipping a bit under an
//! unchanged inode: `flow verify` rehashes every object for that.
//!
//! A stamp is remembered only once the file has been still for [`SETTLE`]: a file written
//! in the same clock tick as it was stamped could change without its times moving (git's
//! "racy" entries).

use std::fs::Metadata;
use std::time::{Duration, SystemTime};

/// How long a file must have gone unchanged before its stamp is trusted.
pub const SETTLE: Duration = Duration::from_secs(2);

/// Device, inode, size and times of an object file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FileStamp {
    /// Device number.
    pub dev: u64,
    /// Inode number.
    pub ino: u64,
    /// Size in bytes.
    pub size: u64,
    /// Modification time, nanoseconds since the epoch.
    pub mtime_ns: i64,
    /// Status-change time, nanoseconds since the epoch.
    pub ctime_ns: i64,
}

impl FileStamp {
    /// The stamp of a file, where the platform exposes inode and status-change time.
    #[cfg(unix)]
    pub fn of(meta: &Metadata) -> Option<FileStamp> {
        use std::os::unix::fs::MetadataExt;
        Some(FileStamp {
            dev: meta.dev(),
            ino: meta.ino(),
            size: meta.size(),
            mtime_ns: meta.mtime() * 1_000_000_000 + meta.mtime_nsec(),
            ctime_ns: meta.ctime() * 1_000_000_000 + meta.ctime_nsec(),
        })
    }

    /// Elsewhere no stamp: every check rehashes.
    #[cfg(not(unix))]
    pub fn of(_meta: &Metadata) -> Option<FileStamp> {
        None
    }

    /// Whether the file had been still for [`SETTLE`] at `now`.
    pub fn settled(&self, now: SystemTime) -> bool {
        let now_ns = now
            .duration_since(SystemTime::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos() as i64);
        let settle = SETTLE.as_nanos() as i64;
        self.mtime_ns.max(self.ctime_ns) + settle <= now_ns
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_fresh_file_is_not_settled_until_it_has_been_still() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("f");
        std::fs::write(&p, b"x").unwrap();
        let Some(s) = FileStamp::of(&std::fs::metadata(&p).unwrap()) else {
            return; // no stamps on this platform
        };
        assert!(!s.settled(SystemTime::now()));
        assert!(s.settled(SystemTime::now() + SETTLE + Duration::from_millis(50)));
        // Past one tick of the coarsest file clock; within one tick the times may not
        // move, which is why only settled stamps are remembered.
        std::thread::sleep(Duration::from_millis(50));
        std::fs::write(&p, b"y").unwrap();
        let t = FileStamp::of(&std::fs::metadata(&p).unwrap()).unwrap();
        assert_eq!((t.ino, t.size), (s.ino, s.size));
        assert_ne!(t, s, "rewriting the bytes moves the times");
    }
}
