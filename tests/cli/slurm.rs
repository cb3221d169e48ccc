//! `flow run --executor slurm` against a real Slurm cluster (`.ci/slurm-up.sh` starts a
//! single-node one). Without one these tests print `skipped: no Slurm` and pass, unless
//! `FLOW_REQUIRE_SLURM=1`.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

use super::util::{Sandbox, text};

/// Whether a Slurm controller answers; panics if one is required and none does.
fn slurm() -> bool {
    let up = Command::new("sinfo")
        .args(["-h", "-o", "%t"])
        .output()
        .is_ok_and(|o| o.status.success() && !o.stdout.is_empty());
    if !up {
        assert!(
            std::env::var("FLOW_REQUIRE_SLURM").as_deref() != Ok("1"),
            "FLOW_REQUIRE_SLURM=1 but no Slurm answers (SLURM_CONF={:?}); run .ci/slurm-up.sh",
            std::env::var("SLURM_CONF")
        );
        eprintln!("skipped: no Slurm (run .ci/slurm-up.sh)");
    }
    up
}

/// Two P-MDP pairs and a BC pair, no oracle: each retrain asks for its training on all
/// data at run time, so the hand-back path runs too.
const TINY: &str = "name: tiny
seed: 5
dataset: {env: sepsis-pomdp, trajectories: 60}
splits: {rrs: {repeats: 2}}
algorithms:
  - algo: pmdp
    grid: {beta: [0, 0.5]}
    params: {iterations: 50}
  - algo: bc
    params: {hidden: [8], epochs: 1}
ope: wis
selectors: [one-split, rrs-2]
truth: exact
";

/// `flow ARGS` with a fast queue poll.
fn flow(sb: &Sandbox, args: &[&str]) -> Command {
    let mut c = sb.cmd(args);
    c.env("FLOW_SLURM_POLL_MS", "300");
    c
}

/// Every file of a results folder (its `report/` too) but `run.json`, by relative path.
fn results(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    fn walk(root: &Path, dir: &Path, out: &mut BTreeMap<String, Vec<u8>>) {
        for e in std::fs::read_dir(dir).unwrap().flatten() {
            let path = e.path();
            if path.is_dir() {
                walk(root, &path, out);
            } else if path != root.join("run.json") {
                let rel = path
                    .strip_prefix(root)
                    .unwrap()
                    .to_string_lossy()
                    .into_owned();
                out.insert(rel, std::fs::read(&path).unwrap());
            }
        }
    }
    let mut out = BTreeMap::new();
    walk(dir, dir, &mut out);
    out
}

/// How often each task key was computed, from the workers' `executed KEY job J` lines.
fn executions(cache: &Path) -> BTreeMap<String, usize> {
    let mut n = BTreeMap::new();
    for e in std::fs::read_dir(cache.join("slurm/logs"))
        .unwrap()
        .flatten()
    {
        for line in std::fs::read_to_string(e.path()).unwrap().lines() {
            if let Some(rest) = line.strip_prefix("executed ") {
                let key = rest.split(' ').next().unwrap().to_string();
                *n.entry(key).or_insert(0) += 1;
            }
        }
    }
    n
}

#[test]
fn slurm_results_are_byte_identical_to_local_ones() {
    if !slurm() {
        return;
    }
    let sb = Sandbox::new();
    sb.write("p.yaml", TINY);
    let local = flow(&sb, &["run", "p.yaml", "--cache", "lc", "--out", "lr"])
        .output()
        .unwrap();
    assert!(local.status.success(), "{:?}", text(&local));
    let t0 = Instant::now();
    let out = flow(
        &sb,
        &[
            "run",
            "p.yaml",
            "--executor",
            "slurm",
            "--cache",
            "sc",
            "--out",
            "sr",
            "--array-size",
            "3",
        ],
    )
    .output()
    .unwrap();
    let (o, e) = text(&out);
    assert!(out.status.success(), "{o}\n{e}");
    eprintln!("slurm run: {:.1} s", t0.elapsed().as_secs_f64());
    let a = results(&sb.path().join("lr/tiny"));
    let b = results(&sb.path().join("sr/tiny"));
    assert_eq!(a.keys().collect::<Vec<_>>(), b.keys().collect::<Vec<_>>());
    for (name, bytes) in &a {
        assert!(bytes == &b[name], "{name} differs between local and slurm");
    }
    let run: serde_json::Value =
        serde_json::from_slice(&std::fs::read(sb.path().join("sr/tiny/run.json")).unwrap())
            .unwrap();
    assert_eq!(run["complete"], true, "{run}");

    // Each task ran once, in one job or (the cheap kinds) in the coordinator, and the
    // coordinator recorded each once.
    let ran = executions(&sb.path().join("sc"));
    assert!(ran.values().all(|&n| n == 1), "{ran:?}");
    let cache = flow_cache::Cache::open(&sb.path().join("sc")).unwrap();
    let counts = cache.index().execution_counts().unwrap();
    let line = o.lines().last().unwrap();
    assert!(
        line.ends_with(&format!("{} run, 0 failed", counts.len())),
        "{line}"
    );
    assert!(counts.iter().all(|(_, n)| *n == 1), "{counts:?}");
    let recorded: BTreeSet<String> = counts.iter().map(|(k, _)| k.to_hex()).collect();
    assert!(ran.keys().all(|k| recorded.contains(k)), "{ran:?}");
    // Only the trainings (and the dataset) are jobs: one array element each, plus the
    // retrains' second submissions after they asked for their all-data trainings; the
    // millisecond kinds (split, subset, evaluate, truth, select, ...) ran in the
    // coordinator.
    let plan = sb.run(&["plan", "p.yaml", "--cache", "sc", "--json"]);
    let plan: serde_json::Value = serde_json::from_slice(&plan.stdout).unwrap();
    let stage_of: BTreeMap<String, String> = plan["tasks"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| {
            (
                t["key"].as_str().unwrap().to_string(),
                t["stage"].as_str().unwrap().to_string(),
            )
        })
        .collect();
    for key in ran.keys() {
        let stage = stage_of.get(key).map_or("train", String::as_str);
        assert!(
            ["dataset", "pretrain", "train", "retrain"].contains(&stage),
            "a `{stage}` task was a job"
        );
    }
    let heavy = stage_of
        .values()
        .filter(|s| ["dataset", "pretrain", "train", "retrain"].contains(&s.as_str()))
        .count();
    let elements = std::fs::read_dir(sb.path().join("sc/slurm/logs"))
        .unwrap()
        .count();
    assert!(
        elements <= heavy + 5,
        "{elements} array elements for {heavy} training-stage tasks"
    );
    assert!(cache.index().journaled_jobs().unwrap().is_empty());
    drop(cache);

    // Warm: nothing is submitted.
    let again = flow(
        &sb,
        &[
            "run",
            "p.yaml",
            "--executor",
            "slurm",
            "--cache",
            "sc",
            "--out",
            "sr",
        ],
    )
    .output()
    .unwrap();
    assert!(again.status.success(), "{:?}", text(&again));
    assert!(
        text(&again).0.contains(" 0 run, 0 failed"),
        "{:?}",
        text(&again)
    );
}

#[test]
fn a_killed_coordinator_reattaches_to_its_jobs_and_no_task_runs_twice() {
    if !slurm() {
        return;
    }
    let sb = Sandbox::new();
    sb.write("p.yaml", &TINY.replace("name: tiny", "name: killed"));
    let args = ["run", "p.yaml", "--executor", "slurm", "--array-size", "2"];
    let mut child = flow(&sb, &args)
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let cache_dir = sb.path().join(".flow");
    // Kill it with jobs in the queue, once a few results are in.
    let deadline = Instant::now() + Duration::from_secs(120);
    let journaled = loop {
        assert!(Instant::now() < deadline, "the run never got going");
        assert!(
            child.try_wait().unwrap().is_none(),
            "finished before the kill"
        );
        if cache_dir.join("index.sqlite").is_file() {
            let cache = flow_cache::Cache::open(&cache_dir).unwrap();
            let jobs = cache.index().journaled_jobs().unwrap();
            if cache.index().all_results().unwrap().len() >= 6 && !jobs.is_empty() {
                child.kill().unwrap(); // SIGKILL: no chance to cancel anything
                child.wait().unwrap();
                break jobs;
            }
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    assert!(!journaled.is_empty());

    let out = flow(&sb, &args).env("FLOW_LOG", "info").output().unwrap();
    let (o, e) = text(&out);
    assert!(out.status.success(), "{o}\n{e}");
    assert!(e.contains("re-attached to Slurm job"), "{e}");
    let ran = executions(&cache_dir);
    assert!(ran.values().all(|&n| n == 1), "a task ran twice: {ran:?}");
    let cache = flow_cache::Cache::open(&cache_dir).unwrap();
    let counts = cache.index().execution_counts().unwrap();
    assert!(counts.iter().all(|(_, n)| *n == 1), "{counts:?}");
    let recorded: BTreeSet<String> = counts.iter().map(|(k, _)| k.to_hex()).collect();
    assert!(
        ran.keys().all(|k| recorded.contains(k)),
        "every job's work recorded: {ran:?} {recorded:?}"
    );
    // The rest ran in the coordinators: the cheap kinds only.
    for (key, _) in counts
        .iter()
        .filter(|(k, _)| !ran.contains_key(&k.to_hex()))
    {
        let stage = cache.index().task(key).unwrap().unwrap().stage;
        assert!(
            !["dataset", "pretrain", "train", "retrain"].contains(&stage.as_str()),
            "a `{stage}` task ran outside a job"
        );
    }
    assert!(cache.index().journaled_jobs().unwrap().is_empty());
}

/// One `command` pair whose training is `COMMAND`; `retries` as given.
fn command_pipeline(name: &str, command: &str, retries: u32) -> String {
    format!(
        "name: {name}
seed: 2
dataset: {{env: sepsis-pomdp, trajectories: 40}}
splits: {{rrs: {{repeats: 1}}}}
algorithms:
  - algo: command
    params: {{command: \"{command}\", script: train.py}}
ope: wis
selectors: [one-split]
truth: exact
executor: {{kind: slurm, retries: {retries}, resources: {{train: {{cpus: 1, time: '5:00'}}}}}}
"
    )
}

#[test]
fn a_failing_task_is_retried_then_failed_with_its_slurm_state() {
    if !slurm() {
        return;
    }
    let sb = Sandbox::new();
    sb.write("train.py", "import sys\nsys.exit(3)\n");
    sb.write(
        "p.yaml",
        &command_pipeline("failing", "python3 {script} {train} {policy}", 1),
    );
    let out = flow(&sb, &["run", "p.yaml"]).output().unwrap();
    let (o, e) = text(&out);
    assert_eq!(out.status.code(), Some(1), "{o}\n{e}");
    assert!(
        e.contains("FAILED") && e.contains("after 2 attempts") && e.contains("status 3"),
        "{e}"
    );
    assert!(e.contains("submitting it again (attempt 2 of 2)"), "{e}");
    let run: serde_json::Value =
        serde_json::from_slice(&std::fs::read(sb.path().join("results/failing/run.json")).unwrap())
            .unwrap();
    assert_eq!(run["status"], "failed", "{run}");
}

#[test]
fn a_cancelled_job_is_reported_and_retried() {
    if !slurm() {
        return;
    }
    let sb = Sandbox::new();
    let flag = sb.path().join("slow");
    std::fs::write(&flag, "").unwrap();
    sb.write("train.py", include_str!("../../examples/command/train.py"));
    let command = format!(
        "if [ -e {} ]; then sleep 120; fi; python3 {{script}} --train {{train}} --policy {{policy}}",
        flag.display()
    );
    sb.write("p.yaml", &command_pipeline("cancelled", &command, 1));
    let plan = sb.run(&["plan", "p.yaml", "--json"]);
    let plan: serde_json::Value = serde_json::from_slice(&plan.stdout).unwrap();
    let train: flow_cache::TaskKey = plan["tasks"]
        .as_array()
        .unwrap()
        .iter()
        .find(|t| t["stage"] == "train")
        .unwrap()["key"]
        .as_str()
        .unwrap()
        .parse()
        .unwrap();
    let child = flow(&sb, &["run", "p.yaml"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let cache_dir = sb.path().join(".flow");
    let deadline = Instant::now() + Duration::from_secs(120);
    // Wait until the training's job runs, then cancel it as a user would.
    let job = loop {
        assert!(Instant::now() < deadline, "the training never started");
        if cache_dir.join("index.sqlite").is_file() {
            let cache = flow_cache::Cache::open(&cache_dir).unwrap();
            let jobs = cache.index().journaled_jobs().unwrap();
            if let Some(j) = jobs.iter().find(|j| j.key == train) {
                let q = Command::new("squeue")
                    .args(["-h", "-o", "%T", "-j", &j.job])
                    .output()
                    .unwrap();
                if String::from_utf8_lossy(&q.stdout).trim() == "RUNNING" {
                    break j.job.clone();
                }
            }
        }
        std::thread::sleep(Duration::from_millis(200));
    };
    let s = Command::new("scancel").arg(&job).status().unwrap();
    assert!(s.success());
    std::fs::remove_file(&flag).unwrap();
    let out = child.wait_with_output().unwrap();
    let (o, e) = text(&out);
    assert!(out.status.success(), "{o}\n{e}");
    assert!(
        e.contains(&format!("Slurm job {job} CANCELLED"))
            && e.contains("submitting it again (attempt 2 of 2)"),
        "{e}"
    );
    assert!(o.contains("0 failed"), "{o}");
}

/// An input's artifact deleted from the store while its consumer's jobs wait in the
/// queue: the job fails once, saying which input is gone, and is not submitted again
/// (the next attempt would read the same missing file).
#[test]
fn a_deleted_input_fails_its_job_once_with_a_clear_message() {
    if !slurm() {
        return;
    }
    let sb = Sandbox::new();
    sb.write(
        "p.yaml",
        &TINY
            .replace("name: tiny", "name: deleted")
            .replace("trajectories: 60", "trajectories: 400"),
    );
    let plan = sb.run(&["plan", "p.yaml", "--json"]);
    let plan: serde_json::Value = serde_json::from_slice(&plan.stdout).unwrap();
    let trains: BTreeSet<flow_cache::TaskKey> = plan["tasks"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|t| t["stage"] == "train")
        .map(|t| t["key"].as_str().unwrap().parse().unwrap())
        .collect();
    let child = flow(
        &sb,
        &[
            "run",
            "p.yaml",
            "--executor",
            "slurm",
            "--sbatch-arg=--begin=now+4",
        ],
    )
    .stdout(std::process::Stdio::piped())
    .stderr(std::process::Stdio::piped())
    .spawn()
    .unwrap();
    let cache_dir = sb.path().join(".flow");
    let deadline = Instant::now() + Duration::from_secs(120);
    loop {
        assert!(Instant::now() < deadline, "no training was ever submitted");
        if cache_dir.join("index.sqlite").is_file() {
            let cache = flow_cache::Cache::open(&cache_dir).unwrap();
            let jobs = cache.index().journaled_jobs().unwrap();
            if jobs.iter().any(|j| trains.contains(&j.key)) {
                break;
            }
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    // The trainings wait for `--begin`: delete every stored artifact under them.
    for shard in std::fs::read_dir(cache_dir.join("objects"))
        .unwrap()
        .flatten()
    {
        for f in std::fs::read_dir(shard.path()).unwrap().flatten() {
            std::fs::remove_file(f.path()).unwrap();
        }
    }
    let out = child.wait_with_output().unwrap();
    let (o, e) = text(&out);
    assert_eq!(out.status.code(), Some(1), "{o}\n{e}");
    assert!(
        e.contains("is no longer in the cache's store") && e.contains("not submitted again"),
        "{e}"
    );
    assert!(!e.contains("submitting it again"), "{e}");
}

/// The default pipeline under Slurm: one array element per training-stage task plus a
/// handful (the retrains' resubmissions), and results byte-identical to a local run's.
/// About a quarter of an hour on the two-core machine of `.ci/slurm-up.sh`, so run on
/// request: `cargo test --test tests the_default_pipeline -- --ignored`. Measured once:
/// 737 elements for 713 training-stage tasks (2,231 tasks in all), identical results.
#[test]
#[ignore]
fn the_default_pipeline_submits_a_job_per_training_and_matches_a_local_run() {
    if !slurm() {
        return;
    }
    let sb = Sandbox::new();
    let p = concat!(env!("CARGO_MANIFEST_DIR"), "/pipelines/sepsis.yaml");
    local_then_slurm(&sb, p, "sepsis-pomdp-1000");
    let plan = sb.run(&["plan", p, "--cache", "sc", "--json"]);
    let plan: serde_json::Value = serde_json::from_slice(&plan.stdout).unwrap();
    let heavy = plan["tasks"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|t| {
            ["dataset", "pretrain", "train", "retrain"].contains(&t["stage"].as_str().unwrap())
        })
        .count();
    let elements = std::fs::read_dir(sb.path().join("sc/slurm/logs"))
        .unwrap()
        .count();
    assert!(
        elements <= heavy + 30,
        "{elements} array elements for {heavy} training-stage tasks"
    );
}

/// Issue 25: a pipeline of replicates runs a wave at a time on Slurm too (a later wave
/// reads the earlier ones' results from the shared cache), with the local run's bytes.
#[test]
fn replicates_run_a_wave_at_a_time_on_slurm_as_locally() {
    if !slurm() {
        return;
    }
    let sb = Sandbox::new();
    sb.write("p.yaml", &format!("{TINY}replicates: 2\n"));
    let (_, e) = local_then_slurm(&sb, "p.yaml", "tiny");
    assert!(e.contains("the report (3 of 3): 1 tasks"), "{e}");
}

/// Runs `pipeline` locally (cache `lc`, results `lr`), then on Slurm (`sc`, `sr`); asserts
/// both succeed with the same files of the results folder `name`, and returns the Slurm
/// run's stdout and stderr.
fn local_then_slurm(sb: &Sandbox, pipeline: &str, name: &str) -> (String, String) {
    let local = flow(sb, &["run", pipeline, "--cache", "lc", "--out", "lr"])
        .output()
        .unwrap();
    assert!(local.status.success(), "{:?}", text(&local));
    let out = flow(
        sb,
        &[
            "run",
            pipeline,
            "--executor",
            "slurm",
            "--cache",
            "sc",
            "--out",
            "sr",
        ],
    )
    .output()
    .unwrap();
    let (o, e) = text(&out);
    assert!(out.status.success(), "{o}\n{e}");
    let a = results(&sb.path().join("lr").join(name));
    let b = results(&sb.path().join("sr").join(name));
    assert_eq!(a.keys().collect::<Vec<_>>(), b.keys().collect::<Vec<_>>());
    for (file, bytes) in &a {
        assert!(bytes == &b[file], "{file} differs between local and slurm");
    }
    (o, e)
}
