//! Nothing lost, nothing stale: `flow gc` beside a running pipeline, result folders after
//! failed and killed runs, the messages of a damaged or misnamed cache, and read-only
//! caches.

use std::path::Path;
use std::process::Stdio;
use std::time::{Duration, Instant, SystemTime};

use serde_json::Value;

use super::pipelines::{SMALL, longer};
use super::run::{ok_run, plan_json, results, run_json, total};
use super::util::{Sandbox, text};

/// The key of a pipeline's report task: the plan `run.json` names.
fn report_key(sb: &Sandbox, file: &str) -> String {
    let plan = plan_json(sb, file);
    plan["tasks"]
        .as_array()
        .unwrap()
        .iter()
        .find(|t| t["stage"] == "report")
        .unwrap()["key"]
        .as_str()
        .unwrap()
        .to_string()
}

/// Names of the files in a folder.
fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

/// Every file under `dir` with its size and modification time.
fn snapshot(dir: &Path) -> Vec<(String, u64, SystemTime)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            let m = e.metadata().unwrap();
            if m.is_dir() {
                stack.push(e.path());
            }
            out.push((
                e.path().display().to_string(),
                m.len(),
                m.modified().unwrap(),
            ));
        }
    }
    out.sort();
    out
}

/// How often each key was computed, and whether any was computed twice.
fn executions(sb: &Sandbox) -> Vec<(flow_cache::TaskKey, u64)> {
    let cache = flow_cache::Cache::open(&sb.path().join(".flow")).unwrap();
    cache.index().execution_counts().unwrap()
}

/// A message that names no OS or SQLite error twice.
fn assert_said_once(err: &str) {
    let parts: Vec<&str> = err.split(": ").collect();
    for w in parts.windows(2) {
        assert_ne!(w[0].trim(), w[1].trim(), "repeated: {err}");
    }
    for needle in ["(os error", "malformed", "not a database"] {
        assert!(
            err.matches(needle).count() <= 1,
            "repeated `{needle}`: {err}"
        );
    }
}

fn chmod(args: &[&str], path: &Path) {
    let ok = std::process::Command::new("chmod")
        .args(args)
        .arg(path)
        .status()
        .unwrap()
        .success();
    assert!(ok, "chmod {args:?} {}", path.display());
}

#[test]
fn gc_in_a_loop_beside_a_running_pipeline_changes_neither_its_results_nor_its_executions() {
    // Without `oracle`, the retrains ask for their trainings on all data at run time.
    let base = longer().replace(", oracle]", "]");
    assert_ne!(base, longer());
    let grown = base.replace(
        "ope: wis",
        "  - algo: pmdp\n    grid: {beta: [0.2]}\nope: wis",
    );
    let third = SMALL
        .replace("name: small", "name: third")
        .replace("seed: 11", "seed: 12");
    let other = SMALL
        .replace("name: small", "name: other")
        .replace("seed: 11", "seed: 13");

    // What the grown pipeline does with nobody collecting beside it.
    let reference = Sandbox::new();
    reference.write("base.yaml", &base);
    reference.write("grown.yaml", &grown);
    ok_run(&reference, &["run", "base.yaml", "-j", "2", "-q"]);
    ok_run(&reference, &["run", "grown.yaml", "-j", "2", "-q"]);
    let want = results(reference.path(), "longer");
    let want_executed = total(&run_json(reference.path(), "longer"), "executed");
    assert!(want_executed > 0);

    let sb = Sandbox::new();
    for (f, p) in [
        ("base.yaml", &base),
        ("grown.yaml", &grown),
        ("third.yaml", &third),
        ("other.yaml", &other),
    ] {
        sb.write(f, p);
    }
    ok_run(&sb, &["run", "base.yaml", "-j", "2", "-q"]);
    ok_run(&sb, &["run", "third.yaml", "-j", "2", "-q"]);
    // Old objects: the ten-minute grace no longer protects any of them.
    let two_hours_ago = SystemTime::now() - Duration::from_secs(7200);
    for shard in std::fs::read_dir(sb.path().join(".flow/objects"))
        .unwrap()
        .flatten()
    {
        for f in std::fs::read_dir(shard.path()).unwrap().flatten() {
            std::fs::File::options()
                .write(true)
                .open(f.path())
                .unwrap()
                .set_modified(two_hours_ago)
                .unwrap();
        }
    }
    let grown_report = report_key(&sb, "grown.yaml");
    let mut child = sb
        .cmd(&["run", "grown.yaml", "-j", "2", "-q"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Collect only once the run has registered what it holds (it says so in run.json).
    let t0 = Instant::now();
    loop {
        let j = std::fs::read(sb.path().join("results/longer/run.json"))
            .ok()
            .and_then(|b| serde_json::from_slice::<Value>(&b).ok());
        if j.is_some_and(|j| j["status"] == "running" && j["report"] == grown_report.as_str()) {
            break;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(120),
            "the run never started"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let (mut calls, mut dropped) = (0, 0u64);
    while child.try_wait().unwrap().is_none() {
        let file = if calls % 2 == 0 {
            "other.yaml"
        } else {
            "grown.yaml"
        };
        let (out, _) = ok_run(&sb, &["gc", file]);
        calls += 1;
        dropped += out
            .split_whitespace()
            .nth(1)
            .and_then(|n| n.parse::<u64>().ok())
            .unwrap_or_else(|| panic!("{out}"));
    }
    let out = child.wait_with_output().unwrap();
    assert_eq!(out.status.code(), Some(0), "{}", text(&out).1);
    assert!(calls >= 3, "gc ran only {calls} times during the run");
    assert!(
        dropped > 0,
        "gc dropped nothing: the test would prove nothing"
    );
    assert_eq!(results(sb.path(), "longer"), want);
    assert_eq!(
        total(&run_json(sb.path(), "longer"), "executed"),
        want_executed,
        "gc made the run compute more"
    );
    let twice: Vec<_> = executions(&sb)
        .into_iter()
        .filter(|(_, n)| *n > 1)
        .collect();
    assert!(twice.is_empty(), "computed more than once: {twice:?}");
    // What gc dropped was the third pipeline's.
    assert!(
        plan_json(&sb, "third.yaml")["counts"]["pending"]
            .as_u64()
            .unwrap()
            > 0
    );
    // No check that grown.yaml is still fully cached here: the last gc of other.yaml may
    // have started after the run ended and released its hold, and then it rightly drops
    // grown's results. What a live run holds is checked above: identical results, no
    // extra execution.
}

/// Seed B of [`SMALL`] with one algorithm whose training always fails.
fn failing_seed_b() -> String {
    SMALL.replace("seed: 11", "seed: 12").replace(
        "ope: wis",
        "  - algo: command\n    params: {command: \"echo no model >&2; exit 3\"}\nope: wis",
    )
}

const RESULT_FILES: [&str; 4] = ["selection.json", "scores.csv", "summary.md", "ah.csv"];

#[test]
fn a_failed_run_leaves_no_result_file_of_an_older_plan() {
    let sb = Sandbox::new();
    sb.write("a.yaml", SMALL);
    sb.write("b.yaml", &failing_seed_b());
    ok_run(&sb, &["run", "a.yaml", "-j", "2", "-q"]);
    let a_files = results(sb.path(), "small");
    let a_report = report_key(&sb, "a.yaml");
    let a = run_json(sb.path(), "small");
    assert_eq!(
        (&a["status"], &a["complete"]),
        (&"complete".into(), &true.into())
    );
    assert_eq!(a["report"], a_report.as_str());

    let out = sb.run(&["run", "b.yaml", "-j", "2", "--keep-going", "-q"]);
    assert_eq!(out.status.code(), Some(1), "{}", text(&out).1);
    let dir = sb.path().join("results/small");
    assert_eq!(
        names(&dir),
        vec!["run.json"],
        "stale files of seed A remain"
    );
    let b = run_json(sb.path(), "small");
    assert_eq!(b["status"], "failed", "{b}");
    assert_eq!(b["complete"], false, "{b}");
    assert_eq!(b["report"], report_key(&sb, "b.yaml").as_str(), "{b}");
    assert_ne!(b["report"], a["report"]);
    assert!(b["failed"]["train"].as_u64().unwrap() >= 1, "{b}");
    // Seed A's files were moved aside whole, with the run.json that says what they are.
    let previous = sb.path().join("results/small.previous");
    assert_eq!(b["previous"], "results/small.previous");
    for f in RESULT_FILES {
        assert!(previous.join(f).is_file(), "{f} moved aside");
    }
    let prev: Value =
        serde_json::from_slice(&std::fs::read(previous.join("run.json")).unwrap()).unwrap();
    assert_eq!(prev["report"], a_report.as_str());

    // Seed A again: nothing to move, its files come back whole.
    ok_run(&sb, &["run", "a.yaml", "-j", "2", "-q"]);
    assert_eq!(results(sb.path(), "small"), a_files);
    assert!(
        !names(&dir).iter().any(|n| n.contains(".tmp-")),
        "{:?}",
        names(&dir)
    );
    assert_eq!(run_json(sb.path(), "small")["status"], "complete");
}

#[test]
fn a_killed_run_leaves_no_result_file_of_an_older_plan() {
    let sb = Sandbox::new();
    let a = longer();
    let b = a.replace("seed: 11", "seed: 12");
    sb.write("a.yaml", &a);
    sb.write("b.yaml", &b);
    ok_run(&sb, &["run", "a.yaml", "-j", "2", "-q"]);
    let b_report = report_key(&sb, "b.yaml");
    let mut child = sb
        .cmd(&["run", "b.yaml", "-j", "2", "-q"])
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let json = sb.path().join("results/longer/run.json");
    let t0 = Instant::now();
    loop {
        let j = std::fs::read(&json)
            .ok()
            .and_then(|b| serde_json::from_slice::<Value>(&b).ok());
        if j.is_some_and(|j| j["report"] == b_report.as_str()) {
            break;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(120),
            "the run never started"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    std::thread::sleep(Duration::from_millis(300));
    // `longer()` takes seconds: a run that is already over was not killed, and the test
    // would check nothing.
    assert!(
        child.try_wait().unwrap().is_none(),
        "the run finished before it could be killed: make `longer()` longer"
    );
    child.kill().unwrap(); // SIGKILL: no code of flow runs after this
    child.wait().unwrap();
    assert_eq!(names(&sb.path().join("results/longer")), vec!["run.json"]);
    let j = run_json(sb.path(), "longer");
    assert_eq!(
        (&j["status"], &j["complete"]),
        (&"running".into(), &false.into()),
        "{j}"
    );
    assert!(
        sb.path()
            .join("results/longer.previous/selection.json")
            .is_file()
    );
    ok_run(&sb, &["run", "b.yaml", "-j", "2", "-q"]);
    let j = run_json(sb.path(), "longer");
    assert_eq!(
        (&j["status"], &j["report"]),
        (&"complete".into(), &b_report.as_str().into())
    );
    for f in RESULT_FILES {
        assert!(sb.path().join("results/longer").join(f).is_file(), "{f}");
    }
}

#[test]
fn a_damaged_index_names_the_file_and_the_way_back() {
    let sb = Sandbox::new();
    sb.write("p.yaml", SMALL);
    let index = sb.path().join(".flow/index.sqlite");
    {
        let cache = flow_cache::Cache::open(&sb.path().join(".flow")).unwrap();
        let rows: Vec<flow_cache::TaskRow> = (0..3000u32)
            .map(|i| flow_cache::TaskRow {
                key: flow_cache::TaskKey::of(&i.to_le_bytes()),
                stage: "s".into(),
                label: format!("task number {i}"),
                ah: None,
                fingerprint: "{}".into(),
            })
            .collect();
        cache.index().register(&rows).unwrap();
    }
    let mut bytes = std::fs::read(&index).unwrap();
    let n = bytes.len();
    assert!(n > 4 * 4096, "{n}");
    bytes[4096..n - 4096].fill(0x5a);
    std::fs::write(&index, &bytes).unwrap();
    for args in [
        &["status"][..],
        &["plan", "p.yaml"],
        &["run", "p.yaml", "-q"],
    ] {
        let out = sb.run(args);
        let (_, err) = text(&out);
        assert_eq!(out.status.code(), Some(1), "{args:?}: {err}");
        assert!(
            err.contains("damaged")
                && err.contains("mv .flow/index.sqlite .flow/index.sqlite.damaged")
                && err.contains("objects/ are kept"),
            "{args:?}: {err}"
        );
        assert_said_once(&err);
    }
    // Doing what it says recovers.
    std::fs::rename(&index, sb.path().join(".flow/index.sqlite.damaged")).unwrap();
    let _ = std::fs::remove_file(sb.path().join(".flow/index.sqlite-wal"));
    let _ = std::fs::remove_file(sb.path().join(".flow/index.sqlite-shm"));
    ok_run(&sb, &["run", "p.yaml", "-q"]);
}

#[test]
fn a_cache_path_that_is_a_file_is_bad_input() {
    let sb = Sandbox::new();
    sb.write("p.yaml", SMALL);
    sb.write("afile", "not a cache");
    for args in [
        &["run", "p.yaml", "--cache", "afile"][..],
        &["status", "--cache", "afile"],
        &["plan", "p.yaml", "--cache", "afile"],
        &["verify", "--cache", "afile"],
        &["gc", "p.yaml", "--cache", "afile"],
    ] {
        let out = sb.run(args);
        let (_, err) = text(&out);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert_eq!(
            err.trim(),
            "error: --cache afile is a file, expected a directory",
            "{args:?}"
        );
    }
    assert_eq!(
        std::fs::read_to_string(sb.path().join("afile")).unwrap(),
        "not a cache"
    );
    // A directory below a file is no better.
    let out = sb.run(&["run", "p.yaml", "--cache", "afile/sub"]);
    assert_eq!(out.status.code(), Some(2), "{}", text(&out).1);
    assert_eq!(
        text(&out).1.trim(),
        "error: --cache afile/sub: afile is a file, expected a directory"
    );
}

#[test]
fn a_read_only_cache_serves_status_plan_verify_and_show_and_run_refuses() {
    let sb = Sandbox::new();
    sb.write("p.yaml", SMALL);
    ok_run(&sb, &["run", "p.yaml", "-j", "2", "-q"]);
    let cache_dir = sb.path().join(".flow");
    let plan = plan_json(&sb, "p.yaml");
    let train = plan["tasks"]
        .as_array()
        .unwrap()
        .iter()
        .find(|t| t["stage"] == "train")
        .unwrap()["key"]
        .as_str()
        .unwrap()
        .to_string();
    // One damaged artifact, so that verify has something to report and not repair.
    let object = {
        let cache = flow_cache::Cache::open(&cache_dir).unwrap();
        let k: flow_cache::TaskKey = train.parse().unwrap();
        cache.index().result(&k).unwrap().unwrap().artifact
    };
    super::util::tamper(&cache_dir, &object, |b| *b = b"garbage".to_vec());

    let check = |sb: &Sandbox, env: Option<(&str, &str)>| {
        let before = snapshot(&cache_dir);
        let run = |args: &[&str]| {
            let mut c = sb.cmd(args);
            if let Some((k, v)) = env {
                c.env(k, v);
            }
            c.output().unwrap()
        };
        let out = run(&["status"]);
        assert_eq!(out.status.code(), Some(0), "{}", text(&out).1);
        assert!(text(&out).0.contains("results"), "{}", text(&out).0);
        let out = run(&["plan", "p.yaml", "--json"]);
        assert_eq!(out.status.code(), Some(0), "{}", text(&out).1);
        let p: Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(
            p["counts"]["pending"], 0,
            "the read-only index is read whole"
        );
        let out = run(&["show", &train[..12]]);
        assert_eq!(out.status.code(), Some(0), "{}", text(&out).1);
        assert!(text(&out).0.contains("artifact:"), "{}", text(&out).0);
        for _ in 0..2 {
            let out = run(&["verify"]);
            let (o, e) = text(&out);
            assert_eq!(out.status.code(), Some(1), "{o}{e}");
            assert!(
                o.contains("1 corrupt"),
                "reported, and not repaired: {o}{e}"
            );
        }
        for args in [&["run", "p.yaml"][..], &["gc", "p.yaml"]] {
            let out = run(args);
            let (_, err) = text(&out);
            assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
            assert!(err.contains("read-only"), "{args:?}: {err}");
        }
        assert_eq!(snapshot(&cache_dir), before, "nothing in the cache changed");
    };

    // As root, chmod does not stop writes: flow must go by the mode bits itself.
    chmod(&["-R", "a-w"], &cache_dir);
    check(&sb, None);
    chmod(&["-R", "u+w"], &cache_dir);
    // The explicit switch, for mounts that look writable.
    check(&sb, Some((flow_cache::READ_ONLY_ENV, "1")));
    // Writable again: verify repairs.
    let out = sb.run(&["verify"]);
    assert_eq!(out.status.code(), Some(1));
    let (o, _) = ok_run(&sb, &["verify"]);
    assert!(o.contains("0 corrupt"), "{o}");
}
