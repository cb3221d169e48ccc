//! `flow gc` on planted files: symbolic links out of the cache, future modification
//! times, and what it says about the artifacts its grace keeps back.

use std::fs;
use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime};

use flow_cache::{Cache, ContentHash};

use super::util::{Sandbox, text};

/// A pipeline gc keeps (never run here: gc only plans it).
const KEPT: &str = "name: kept
seed: 3
dataset:
  env: sepsis-pomdp
  trajectories: 40
  behavior: {policy: behavior, epsilon: 0.05}
splits:
  rrs: {repeats: 2, valid_fraction: 0.5}
algorithms:
  - algo: pmdp
    grid: {beta: [0, 0.5]}
ope: wis
selectors: [one-split, rrs-2]
truth: exact
";

/// `flow ARGS`, which must succeed; its stdout and stderr.
fn ok(sb: &Sandbox, args: &[&str]) -> (String, String) {
    let out = sb.run(args);
    let t = text(&out);
    assert_eq!(
        out.status.code(),
        Some(0),
        "flow {args:?}\n{}\n{}",
        t.0,
        t.1
    );
    t
}

/// Sets a file's modification time (not following a link).
fn set_mtime(path: &Path, t: SystemTime) {
    fs::File::options()
        .write(true)
        .open(path)
        .unwrap()
        .set_modified(t)
        .unwrap();
}

fn hour_ago() -> SystemTime {
    SystemTime::now() - Duration::from_secs(3600)
}

/// A sandbox with `kept.yaml` and an empty cache in `.flow/`.
fn sandbox() -> (Sandbox, PathBuf) {
    let sb = Sandbox::new();
    sb.write("kept.yaml", KEPT);
    let cache = sb.path().join(".flow");
    Cache::open(&cache).unwrap();
    (sb, cache)
}

/// Stores `bytes` as an artifact no result names, last modified at `t`.
fn garbage(cache: &Path, bytes: &[u8], t: SystemTime) -> PathBuf {
    let c = Cache::open(cache).unwrap();
    let h = c.store().put(bytes).unwrap();
    let path = c.store().path_of(&h);
    set_mtime(&path, t);
    path
}

/// A hash whose shard is `prefix`.
fn hash_in(prefix: &str) -> ContentHash {
    (0u32..)
        .map(|i| ContentHash::of(&i.to_le_bytes()))
        .find(|h| h.prefix() == prefix)
        .unwrap()
}

#[cfg(unix)]
#[test]
fn gc_never_deletes_through_a_symbolic_link_out_of_the_cache() {
    use std::os::unix::fs::symlink;
    let (sb, cache) = sandbox();
    let victim = sb.path().join("victim");
    fs::create_dir(&victim).unwrap();
    // A shard folder linked to someone else's folder, which holds a file named like an
    // object of that shard.
    let h = hash_in("ee");
    let theirs = victim.join(h.to_hex());
    fs::write(&theirs, b"theirs").unwrap();
    set_mtime(&theirs, hour_ago());
    symlink("../../victim", cache.join("objects/ee")).unwrap();
    // An object file linked to a file outside.
    let diary = victim.join("diary");
    fs::write(&diary, b"private").unwrap();
    set_mtime(&diary, hour_ago());
    let planted = ContentHash::of(b"planted");
    let link = cache
        .join("objects")
        .join(planted.prefix())
        .join(planted.to_hex());
    fs::create_dir_all(link.parent().unwrap()).unwrap();
    symlink(&diary, &link).unwrap();
    // Real garbage, old enough: gc does run.
    let old = garbage(&cache, b"old garbage", hour_ago());

    let (out, err) = ok(&sb, &["gc", "kept.yaml"]);
    assert!(!old.exists(), "{out}");
    assert_eq!(fs::read(&theirs).unwrap(), b"theirs", "{out}");
    assert_eq!(fs::read(&diary).unwrap(), b"private");
    assert!(link.symlink_metadata().unwrap().file_type().is_symlink());
    assert!(
        err.contains("objects/ee") && err.contains("symbolic link"),
        "the skipped link is said: {err}"
    );
}

#[test]
fn a_far_future_modification_time_does_not_pin_garbage() {
    let (sb, cache) = sandbox();
    let year = Duration::from_secs(365 * 86_400);
    let far = garbage(&cache, b"from the future", SystemTime::now() + year);
    // A clock a little ahead (another host's): within the grace, kept for now.
    let near = garbage(
        &cache,
        b"from a clock ahead",
        SystemTime::now() + Duration::from_secs(120),
    );
    let (out, _) = ok(&sb, &["gc", "kept.yaml"]);
    assert!(!far.exists(), "{out}");
    assert!(near.exists(), "{out}");
    assert!(
        out.starts_with("dropped 0 results and 1 artifacts"),
        "{out}"
    );
}
