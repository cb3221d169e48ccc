//! `flow run` and friends on a small Sepsis pipeline: caching, determinism across
//! `--jobs`, resumption after SIGKILL, concurrent runs, corruption, incremental plans.

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Stdio;
use std::time::Duration;

use serde_json::Value;

use super::pipelines::{SMALL, SMALL_AHS, SMALL_K, SMALL_SELECTORS, longer};
use super::util::{Sandbox, text};

/// Every file of `<sandbox>/results/<name>/` except `run.json`, by name.
pub(super) fn results(dir: &Path, name: &str) -> BTreeMap<String, Vec<u8>> {
    results_in(&dir.join("results").join(name))
}

/// Every file of a results directory except `run.json`, by name (the `report/` folder is
/// compared by `report.rs`).
fn results_in(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut out = BTreeMap::new();
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let n = e.file_name().to_string_lossy().to_string();
        if n != "run.json" && e.path().is_file() {
            out.insert(n, std::fs::read(e.path()).unwrap());
        }
    }
    assert!(
        out.contains_key("selection.json") && out.contains_key("scores.csv"),
        "{:?}",
        out.keys()
    );
    out
}

pub(super) fn run_json(dir: &Path, name: &str) -> Value {
    serde_json::from_slice(&std::fs::read(dir.join("results").join(name).join("run.json")).unwrap())
        .unwrap()
}

pub(super) fn total(v: &Value, field: &str) -> u64 {
    v[field]
        .as_object()
        .map(|m| m.values().map(|n| n.as_u64().unwrap()).sum())
        .unwrap_or(0)
}

pub(super) fn ok_run(sb: &Sandbox, args: &[&str]) -> (String, String) {
    let out = sb.run(args);
    let t = text(&out);
    assert_eq!(
        out.status.code(),
        Some(0),
        "flow {args:?}\nstdout:\n{}\nstderr:\n{}",
        t.0,
        t.1
    );
    t
}

pub(super) fn plan_json(sb: &Sandbox, file: &str) -> Value {
    let (out, _) = ok_run(sb, &["plan", file, "--json"]);
    serde_json::from_str(&out).unwrap()
}

#[test]
fn second_run_executes_nothing_and_results_are_complete() {
    let sb = Sandbox::new();
    sb.write("p.yaml", SMALL);
    let (out, _) = ok_run(&sb, &["run", "p.yaml", "-j", "2"]);
    let first = run_json(sb.path(), "small");
    let n = first["tasks"].as_u64().unwrap();
    assert_eq!(total(&first, "executed"), n);
    assert!(
        out.contains("| rrs-3 |"),
        "the summary table is printed:\n{out}"
    );
    let (out, _) = ok_run(&sb, &["run", "p.yaml", "-j", "2"]);
    let second = run_json(sb.path(), "small");
    assert_eq!(total(&second, "executed"), 0, "{second}");
    assert!(
        out.trim_end()
            .ends_with(&format!("{n} tasks: {n} cached, 0 run, 0 failed")),
        "{out}"
    );

    let sel: Value = serde_json::from_slice(
        &std::fs::read(sb.path().join("results/small/selection.json")).unwrap(),
    )
    .unwrap();
    assert!(SMALL.contains(&format!("selectors: [{}]", SMALL_SELECTORS.join(", "))));
    for s in SMALL_SELECTORS {
        let e = &sel[s];
        assert!(
            e["ah"].is_string() && e["algo"].is_string() && e["params"].is_object(),
            "{s}: {e}"
        );
        let tv = e["true_value"].as_f64().unwrap();
        assert!((-1.0..=1.0).contains(&tv), "{s}: {tv}");
        assert!(
            tv <= sel["oracle"]["true_value"].as_f64().unwrap() + 1e-12,
            "oracle is the best retrained policy"
        );
    }
    let scores = std::fs::read_to_string(sb.path().join("results/small/scores.csv")).unwrap();
    assert_eq!(
        scores.lines().count(),
        1 + SMALL_AHS * (2 * SMALL_K + 5 + 1),
        "one row per AH x subset"
    );
}

#[test]
fn jobs_and_order_do_not_change_a_byte() {
    let a = Sandbox::new();
    a.write("p.yaml", SMALL);
    ok_run(&a, &["run", "p.yaml", "--jobs", "1"]);
    let b = Sandbox::new();
    b.write("p.yaml", SMALL);
    let out = b
        .cmd(&["run", "p.yaml", "--jobs", "2"])
        .env("FLOW_REVERSE_READY", "1")
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(0));
    assert_eq!(results(a.path(), "small"), results(b.path(), "small"));
    // Every artifact, trained policies included, is the same bytes under the same key.
    let artifacts = |sb: &Sandbox| -> BTreeMap<String, String> {
        let cache = flow_cache::Cache::open(&sb.path().join(".flow")).unwrap();
        let rows = cache.index().all_results().unwrap();
        rows.into_iter()
            .map(|r| (r.key.to_hex(), r.artifact.to_hex()))
            .collect()
    };
    let (aa, ab) = (artifacts(&a), artifacts(&b));
    assert!(aa.len() > 200, "{}", aa.len());
    assert_eq!(aa, ab);
}

#[test]
fn sigkill_at_any_point_resumes_to_the_same_results() {
    let reference = Sandbox::new();
    reference.write("p.yaml", &longer());
    ok_run(&reference, &["run", "p.yaml", "-j", "2"]);
    let want = results(reference.path(), "longer");

    let sb = Sandbox::new();
    sb.write("p.yaml", &longer());
    let mut kills = 0;
    for delay_ms in [150u64, 400, 700, 1000, 1300, 1700, 2200, 2800, 3500] {
        let mut child = sb
            .cmd(&["run", "p.yaml", "-j", "2", "-q"])
            .stdout(Stdio::null())
            .spawn()
            .unwrap();
        std::thread::sleep(Duration::from_millis(delay_ms));
        if child.try_wait().unwrap().is_some() {
            break;
        }
        child.kill().unwrap(); // SIGKILL
        child.wait().unwrap();
        kills += 1;
        let out = sb.run(&["verify"]);
        assert_eq!(
            out.status.code(),
            Some(0),
            "no corrupt artifact after a kill:\n{}",
            text(&out).0
        );
    }
    assert!(
        kills >= 2,
        "the run should be long enough to be killed at least twice (killed {kills}x)"
    );
    ok_run(&sb, &["run", "p.yaml", "-j", "2"]);
    assert_eq!(results(sb.path(), "longer"), want);
    let again = run_json(sb.path(), "longer");
    ok_run(&sb, &["run", "p.yaml"]);
    assert_eq!(
        total(&run_json(sb.path(), "longer"), "executed"),
        0,
        "{again}"
    );
}

#[test]
fn concurrent_runs_agree_and_compute_each_task_once() {
    let sb = Sandbox::new();
    sb.write("p.yaml", &longer());
    let a = sb
        .cmd(&["run", "p.yaml", "-j", "2", "--out", "ra", "-q"])
        .spawn()
        .unwrap();
    let b = sb
        .cmd(&["run", "p.yaml", "-j", "2", "--out", "rb", "-q"])
        .spawn()
        .unwrap();
    let (a, b) = (a.wait_with_output().unwrap(), b.wait_with_output().unwrap());
    assert_eq!(a.status.code(), Some(0), "{}", text(&a).1);
    assert_eq!(b.status.code(), Some(0), "{}", text(&b).1);
    let ra = results_in(&sb.path().join("ra/longer"));
    let rb = results_in(&sb.path().join("rb/longer"));
    assert_eq!(ra, rb);
    let cache = flow_cache::Cache::open(&sb.path().join(".flow")).unwrap();
    let counts = cache.index().execution_counts().unwrap();
    let twice: Vec<_> = counts.iter().filter(|(_, n)| *n > 1).collect();
    assert!(twice.is_empty(), "computed more than once: {twice:?}");
    let ja = serde_json::from_slice::<Value>(
        &std::fs::read(sb.path().join("ra/longer/run.json")).unwrap(),
    )
    .unwrap();
    let jb = serde_json::from_slice::<Value>(
        &std::fs::read(sb.path().join("rb/longer/run.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(
        total(&ja, "executed") + total(&jb, "executed"),
        counts.len() as u64,
        "{ja}\n{jb}"
    );
}

#[test]
fn a_flipped_byte_is_detected_and_recomputed() {
    let sb = Sandbox::new();
    sb.write("p.yaml", SMALL);
    ok_run(&sb, &["run", "p.yaml"]);
    let want = results(sb.path(), "small");
    let cache = flow_cache::Cache::open(&sb.path().join(".flow")).unwrap();
    let rows = cache.index().all_results().unwrap();
    drop(cache);
    // A training (a few kilobytes: kept in the index) and the report (a file).
    for stage in ["train", "report"] {
        let row = rows.iter().find(|r| r.stage == stage).unwrap();
        super::util::tamper(&sb.path().join(".flow"), &row.artifact, |b| {
            let mid = b.len() / 2;
            b[mid] ^= 0x20;
        });
    }
    let (_, err) = ok_run(&sb, &["run", "p.yaml", "-v"]);
    assert!(err.contains("corrupt"), "{err}");
    let j = run_json(sb.path(), "small");
    assert_eq!(j["executed"]["train"], 1, "{j}");
    assert_eq!(j["executed"]["report"], 1, "{j}");
    assert_eq!(results(sb.path(), "small"), want);
}

#[test]
fn a_flipped_byte_in_an_artifact_whose_stamp_is_remembered_is_still_detected() {
    let sb = Sandbox::new();
    sb.write("p.yaml", SMALL);
    ok_run(&sb, &["run", "p.yaml"]);
    let want = results(sb.path(), "small");
    // Once the files have settled, a rerun hashes them and remembers their stamps; from
    // then on a run reads only the files whose stamp moved.
    std::thread::sleep(flow_cache::stamp::SETTLE + Duration::from_millis(300));
    ok_run(&sb, &["run", "p.yaml"]);
    let cache = flow_cache::Cache::open(&sb.path().join(".flow")).unwrap();
    let rows = cache.index().all_results().unwrap();
    // The dataset: large enough to be a file of the store, and read by no task once
    // everything is cached, so only the scan can find it damaged.
    let row = rows.iter().find(|r| r.stage == "dataset").unwrap();
    let recorded = cache.index().artifacts_of(&[row.key]).unwrap();
    assert!(
        recorded[0].is_some_and(|r| !r.inline && (r.stamp.is_some() || cfg!(not(unix)))),
        "the rerun remembered the dataset file's stamp: {recorded:?}"
    );
    let artifact = row.artifact;
    drop(cache);
    super::util::tamper(&sb.path().join(".flow"), &artifact, |b| {
        let mid = b.len() / 2;
        b[mid] ^= 0x20;
    });
    let (_, err) = ok_run(&sb, &["run", "p.yaml", "-v"]);
    assert!(err.contains("corrupt"), "{err}");
    let j = run_json(sb.path(), "small");
    assert_eq!(j["executed"]["dataset"], 1, "{j}");
    assert_eq!(results(sb.path(), "small"), want);
}

#[test]
fn plan_shares_every_training_and_adding_ahs_runs_only_new_work() {
    let sb = Sandbox::new();
    sb.write("p.yaml", SMALL);
    let plan = plan_json(&sb, "p.yaml");
    let tasks = plan["tasks"].as_array().unwrap();
    let trains: Vec<&Value> = tasks.iter().filter(|t| t["stage"] == "train").collect();
    assert_eq!(trains.len(), SMALL_AHS * (2 * SMALL_K + 5 + 1));
    assert!(
        trains
            .iter()
            .all(|t| t["status"] == "pending" && t["ah"].is_string())
    );
    assert!(
        tasks
            .iter()
            .filter(|t| t["stage"] == "split")
            .all(|t| t["ah"].is_null())
    );
    assert!(tasks.iter().any(|t| {
        t["label"]
            .as_str()
            .unwrap()
            .starts_with("train bc{epochs=1,hidden=[16,16]} on rrs-3/train")
    }));
    assert!(!sb.path().join(".flow").exists(), "plan writes no cache");

    ok_run(&sb, &["run", "p.yaml"]);
    let grown = SMALL.replace(
        "ope: wis",
        "  - algo: pmdp\n    grid: {beta: [0.2]}\nope: wis",
    );
    sb.write("p2.yaml", &grown);
    let plan = plan_json(&sb, "p2.yaml");
    let pending: Vec<&Value> = plan["tasks"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|t| t["status"] == "pending")
        .collect();
    let new_ah = "pmdp{beta=0.2}";
    for t in &pending {
        let stage = t["stage"].as_str().unwrap();
        match stage {
            "train" | "evaluate" | "truth" | "bca" => assert_eq!(t["ah"], new_ah, "{t}"),
            "scores" | "select" | "retrain" | "report" => {}
            other => panic!("{other} should be cached: {t}"),
        }
    }
    let n_train = pending.iter().filter(|t| t["stage"] == "train").count();
    assert_eq!(n_train, 2 * SMALL_K + 5 + 1);
    ok_run(&sb, &["run", "p2.yaml"]);
    let j = run_json(sb.path(), "small");
    assert_eq!(
        j["executed"]["train"].as_u64().unwrap() as usize,
        n_train,
        "{j}"
    );
}

#[test]
fn a_failing_task_names_itself_and_keep_going_runs_the_rest() {
    let sb = Sandbox::new();
    let p = SMALL.replace(
        "ope: wis",
        "  - algo: command\n    params: {command: \"echo no model >&2; exit 3\"}\nope: wis",
    );
    sb.write("p.yaml", &p);
    let out = sb.run(&["run", "p.yaml", "-j", "1"]);
    let (_, err) = text(&out);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("train command") && err.contains("no model"),
        "{err}"
    );
    let out = sb.run(&["run", "p.yaml", "-j", "2", "--keep-going"]);
    assert_eq!(out.status.code(), Some(1));
    let j = run_json(sb.path(), "small");
    assert!(j["failed"]["train"].as_u64().unwrap() >= 1, "{j}");
    // Everything that does not depend on the broken pair ran.
    let plan = plan_json(&sb, "p.yaml");
    for t in plan["tasks"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|t| t["status"] == "pending")
    {
        let stage = t["stage"].as_str().unwrap();
        let broken = t["ah"].as_str().is_some_and(|a| a.starts_with("command"));
        assert!(
            broken || ["scores", "select", "retrain", "report"].contains(&stage),
            "should have run: {t}"
        );
    }
}

#[test]
fn show_status_verify_gc_dag_and_worker() {
    let sb = Sandbox::new();
    sb.write("p.yaml", SMALL);
    ok_run(&sb, &["run", "p.yaml"]);
    let plan = plan_json(&sb, "p.yaml");
    let train = plan["tasks"]
        .as_array()
        .unwrap()
        .iter()
        .find(|t| t["stage"] == "train")
        .unwrap()
        .clone();
    let key = train["key"].as_str().unwrap().to_string();

    let (show, _) = ok_run(&sb, &["show", &key[..10]]);
    assert!(
        show.contains(&key)
            && show.contains("stage:    train")
            && show.contains("artifact:")
            && show.contains("input 0"),
        "{show}"
    );
    let (status, _) = ok_run(&sb, &["status"]);
    assert!(
        status.contains("train") && status.contains("results"),
        "{status}"
    );
    let (dot, _) = ok_run(&sb, &["dag", "p.yaml", "--format", "dot"]);
    assert!(dot.starts_with("digraph") && dot.contains("->"));
    let (mm, _) = ok_run(&sb, &["dag", "p.yaml", "--format", "mermaid"]);
    assert!(mm.starts_with("flowchart") && mm.contains("-->"));

    // A corrupt artifact is recomputed bit-identically.
    let cache = flow_cache::Cache::open(&sb.path().join(".flow")).unwrap();
    let k: flow_cache::TaskKey = key.parse().unwrap();
    let before = cache.index().result(&k).unwrap().unwrap().artifact;
    drop(cache);
    super::util::tamper(&sb.path().join(".flow"), &before, |b| {
        *b = b"garbage".to_vec()
    });
    let out = sb.run(&["verify"]);
    assert_eq!(
        out.status.code(),
        Some(1),
        "verify reports the corrupt artifact"
    );
    assert!(text(&out).0.contains("1 corrupt"));
    // A worker runs only what a Slurm coordinator described (tests/cli/slurm.rs); it
    // never reads the index.
    let out = sb.run(&["worker", &key]);
    assert_eq!(out.status.code(), Some(2), "{:?}", text(&out));
    assert!(
        text(&out).1.contains("no task description"),
        "{:?}",
        text(&out)
    );
    ok_run(&sb, &["run", "p.yaml"]);
    let cache = flow_cache::Cache::open(&sb.path().join(".flow")).unwrap();
    assert_eq!(cache.index().result(&k).unwrap().unwrap().artifact, before);
    drop(cache);

    // gc with a smaller pipeline drops what only the bigger one reached.
    let smaller = SMALL.replace(
        "  - algo: bcq\n    params: {hidden: [16, 16], epochs: 1}\n",
        "",
    );
    assert_ne!(smaller, SMALL);
    sb.write("small.yaml", &smaller);
    ok_run(&sb, &["run", "small.yaml"]);
    let (gc, _) = ok_run(&sb, &["gc", "small.yaml"]);
    assert!(gc.contains("dropped"), "{gc}");
    let plan = plan_json(&sb, "small.yaml");
    assert_eq!(
        plan["counts"]["pending"], 0,
        "gc keeps everything the kept pipeline reaches"
    );
    let plan = plan_json(&sb, "p.yaml");
    assert!(plan["counts"]["pending"].as_u64().unwrap() > 0);
}

#[test]
fn ctrl_c_stops_cleanly_and_the_next_run_resumes() {
    let sb = Sandbox::new();
    sb.write("p.yaml", &longer());
    let child = sb
        .cmd(&["run", "p.yaml", "-j", "2", "-q"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(800));
    let status = std::process::Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    // `longer()` takes seconds: a run that exits 0 finished before Ctrl-C arrived, and
    // the test would check nothing.
    assert_eq!(
        out.status.code(),
        Some(130),
        "the run must be interrupted, not finish first: {err}"
    );
    assert!(err.contains("interrupt"), "{err}");
    let interrupted = run_json(sb.path(), "longer");
    assert_eq!(interrupted["interrupted"], true);
    let out = sb.run(&["verify"]);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out).0);
    ok_run(&sb, &["run", "p.yaml", "-j", "2"]);
    let resumed = run_json(sb.path(), "longer");
    assert!(
        total(&resumed, "cached") >= total(&interrupted, "executed"),
        "finished work is kept: {interrupted} then {resumed}"
    );
}

#[test]
fn the_authors_sepsis_file_runs_end_to_end_with_every_selector() {
    let data = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/reference/ssr-data/marginalized_sepsis_1000_w_noise_05.csv");
    if !data.is_file() {
        super::util::skip_without_data(&data);
        return;
    }
    let sb = Sandbox::new();
    let p = SMALL.replace("name: small", "name: authors").replace(
        "  env: sepsis-pomdp\n  trajectories: 120\n  behavior: {policy: behavior, epsilon: 0.05}",
        &format!("  csv: {}\n  format: ssr-sepsis", data.display()),
    );
    assert!(p.contains("format: ssr-sepsis"));
    sb.write("p.yaml", &p);
    let (out, _) = ok_run(&sb, &["run", "p.yaml", "-j", "2"]);
    assert!(out.contains("| oracle |"), "{out}");
    let sel: Value = serde_json::from_slice(
        &std::fs::read(sb.path().join("results/authors/selection.json")).unwrap(),
    )
    .unwrap();
    for s in SMALL_SELECTORS {
        assert!(sel[s]["true_value"].is_f64(), "{s}: {sel}");
    }
    // Without truth, the same data run with `truth: none` and the report says so.
    let none = p
        .replace("truth: exact", "truth: none")
        .replace(", oracle]", "]")
        .replace("name: authors", "name: authors-none");
    sb.write("none.yaml", &none);
    let (out, _) = ok_run(&sb, &["run", "none.yaml", "-j", "2"]);
    assert!(out.contains("No true values"), "{out}");
    let sel: Value = serde_json::from_slice(
        &std::fs::read(sb.path().join("results/authors-none/selection.json")).unwrap(),
    )
    .unwrap();
    assert!(sel["rrs-3"]["true_value"].is_null(), "{sel}");
}
