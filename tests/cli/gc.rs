//! `flow gc` on planted files: symbolic links out of the cache, future modification
//! times, and what it says about the artifacts its grace keeps back; and `flow status`
//! on the runs in progress, whose hold gc honours.

use std::fs;
use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime};

use flow_cache::{Cache, ContentHash, Owner, TaskKey};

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

#[test]
fn gc_says_what_its_grace_keeps_back_and_until_when() {
    let (sb, cache) = sandbox();
    let old = garbage(&cache, b"old", hour_ago());
    let fresh = garbage(&cache, &[7u8; 3 << 20], SystemTime::now());
    let (out, _) = ok(&sb, &["gc", "kept.yaml"]);
    assert!(!old.exists() && fresh.exists(), "{out}");
    let lines: Vec<&str> = out.lines().collect();
    assert_eq!(
        lines[0], "dropped 0 results and 1 artifacts (0.0 MiB)",
        "{out}"
    );
    let kept = lines
        .iter()
        .find(|l| l.starts_with("kept 1 artifacts no result names (3.0 MiB)"))
        .unwrap_or_else(|| panic!("the grace is said: {out}"));
    assert!(
        kept.contains("less than 10 min ago")
            && kept.contains("all by 20")
            && kept.contains("(in "),
        "{kept}"
    );
}

/// Results and artifacts of the cache, as a `flow gc --dry-run` must leave them.
fn contents(cache: &Path) -> (Vec<flow_cache::ResultRow>, Vec<(ContentHash, u64)>) {
    let c = Cache::open(cache).unwrap();
    (c.index().all_results().unwrap(), c.objects().unwrap())
}

#[test]
fn gc_dry_run_says_what_gc_drops_and_changes_nothing() {
    let (sb, cache) = sandbox();
    sb.write("other.yaml", &KEPT.replace("seed: 3", "seed: 4"));
    ok(&sb, &["run", "kept.yaml"]);
    ok(&sb, &["run", "other.yaml"]);
    let old = garbage(&cache, b"old", hour_ago());
    let before = contents(&cache);
    let (dry, _) = ok(&sb, &["gc", "kept.yaml", "--dry-run"]);
    assert_eq!(contents(&cache), before, "{dry}");
    assert!(old.exists());
    let summary = dry
        .lines()
        .find(|l| l.starts_with("would drop ") && l.contains(" results and "))
        .unwrap_or_else(|| panic!("{dry}"));
    assert!(
        summary.ends_with("nothing was changed (--dry-run)"),
        "{summary}"
    );
    let counts = |line: &str| -> (u64, u64) {
        let words: Vec<&str> = line.split_whitespace().collect();
        let at = words.iter().position(|w| *w == "results").unwrap();
        (
            words[at - 1].parse().unwrap(),
            words[at + 2].parse().unwrap(),
        )
    };
    let (results, artifacts) = counts(summary);
    assert!(results > 0 && artifacts > 0, "{dry}");
    let listed = dry
        .lines()
        .filter(|l| l.starts_with("would drop result "))
        .count();
    assert_eq!(listed as u64, results, "{dry}");
    let other: Vec<String> = {
        let (o, _) = ok(&sb, &["plan", "other.yaml", "--json"]);
        let v: serde_json::Value = serde_json::from_str(&o).unwrap();
        v["tasks"]
            .as_array()
            .unwrap()
            .iter()
            .map(|t| t["key"].as_str().unwrap()[..12].to_string())
            .collect()
    };
    for l in dry.lines().filter(|l| l.starts_with("would drop result ")) {
        let key = l.split_whitespace().nth(3).unwrap();
        assert!(other.iter().any(|k| k == key), "only other.yaml's: {l}");
    }
    assert!(
        dry.contains(&format!(
            "would drop artifact {}",
            old.file_name().unwrap().to_string_lossy()
        )),
        "{dry}"
    );
    // The real collection drops just that.
    let (out, _) = ok(&sb, &["gc", "kept.yaml"]);
    assert_eq!(
        counts(out.lines().next().unwrap()),
        (results, artifacts),
        "{out}"
    );
    assert!(!old.exists());
    let (again, _) = ok(&sb, &["gc", "kept.yaml", "--dry-run"]);
    assert!(
        again.contains("would drop 0 results and 0 artifacts"),
        "{again}"
    );
}

#[test]
fn status_lists_the_runs_in_progress_that_hold_the_cache() {
    let (sb, cache) = sandbox();
    let (out, _) = ok(&sb, &["status"]);
    assert!(!out.contains("in progress"), "{out}");
    let c = Cache::open(&cache).unwrap();
    let me = Owner::current();
    let _run = c.index().begin_run(&me, &[TaskKey::of(b"x")]).unwrap();
    // A run killed without releasing its hold: its process is gone, so it holds nothing.
    let ghost = Owner {
        pid: u32::MAX - 1,
        ..me.clone()
    };
    std::mem::forget(c.index().begin_run(&ghost, &[]).unwrap());
    let (out, _) = ok(&sb, &["status"]);
    assert!(
        out.contains("1 run(s) in progress hold the cache")
            && out.contains(&format!("pid {} on {}, started 20", me.pid, me.host)),
        "{out}"
    );
    assert!(!out.contains(&format!("pid {}", ghost.pid)), "{out}");
}
