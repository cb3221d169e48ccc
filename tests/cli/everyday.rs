//! Everyday use of the binary (issue 26): the scheduler counting a command's threads, the
//! final line's counts, the progress line off a terminal, exporting an artifact, the
//! stage-level graph and what gc leaves behind.

use super::util::{Sandbox, text};

/// A one-split Sepsis pipeline of `command` pairs with the given `params:` lines (YAML,
/// indented by six spaces) and a grid over `n`.
fn command_pipeline(params: &str) -> String {
    format!(
        "name: cmd
seed: 3
dataset: {{env: sepsis-pomdp, trajectories: 40}}
splits: {{rrs: {{repeats: 1, valid_fraction: 0.5}}}}
algorithms:
  - algo: command
    grid: {{n: [1, 2]}}
    params:
{params}
ope: wis
selectors: [one-split]
"
    )
}

/// A uniform Sepsis-POMDP policy file in the sandbox, for commands to copy.
fn uniform_policy(sb: &Sandbox) -> String {
    let probs = vec![vec![0.125; 8]; 144];
    let json = serde_json::json!({"n_obs": 144, "n_actions": 8, "probs": probs});
    let p = sb.write("uniform.json", &json.to_string());
    p.to_string_lossy().into_owned()
}

/// `threads: 2` under `-j 2`: no two trainings run at once (each takes both slots), and
/// each sees its thread count; under `-j 1` they still run.
#[test]
fn a_command_of_two_threads_takes_two_jobs() {
    let sb = Sandbox::new();
    let policy = uniform_policy(&sb);
    let lock = sb.path().join("lock").to_string_lossy().into_owned();
    let log = sb.path().join("log").to_string_lossy().into_owned();
    sb.write(
        "p.yaml",
        &command_pipeline(&format!(
            "      threads: 2
      command: 'mkdir {lock} || echo overlap >> {log}; echo \"$OMP_NUM_THREADS {{threads}}\" >> {log}; sleep 0.3; rmdir {lock}; cp {policy} {{policy}}'"
        )),
    );
    let out = sb.run(&["run", "p.yaml", "-j", "2"]);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out).1);
    let seen = std::fs::read_to_string(&log).unwrap();
    assert!(
        !seen.contains("overlap"),
        "two trainings ran at once:\n{seen}"
    );
    assert!(seen.lines().count() >= 4, "{seen}");
    assert!(seen.lines().all(|l| l == "2 2"), "{seen}");
    let out = sb.run(&["run", "p.yaml", "-j", "1", "--cache", "c1"]);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out).1);
}

/// A small tmpfs, unmounted on drop; `None` where this process may not mount one.
struct Tmpfs(std::path::PathBuf);

impl Tmpfs {
    fn mount(at: &std::path::Path, size: &str) -> Option<Tmpfs> {
        std::fs::create_dir_all(at).unwrap();
        let ok = std::process::Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(at)
            .stderr(std::process::Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
        if !ok {
            eprintln!("skipped: cannot mount a tmpfs here");
        }
        ok.then(|| Tmpfs(at.to_path_buf()))
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = std::process::Command::new("umount").arg(&self.0).status();
    }
}

/// A cache on a full disk: the run fails, and `run.json` (written elsewhere) counts the
/// tasks that ran before it, as the cache recorded them, instead of `"tasks": 0`.
#[test]
fn after_a_disk_full_failure_run_json_counts_what_ran() {
    let sb = Sandbox::new();
    let Some(_disk) = Tmpfs::mount(&sb.path().join("small"), "3m") else {
        return;
    };
    sb.write(
        "p.yaml",
        "name: full
seed: 5
dataset: {env: sepsis-pomdp, trajectories: 400}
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
",
    );
    let out = sb.run(&["run", "p.yaml", "--cache", "small/c", "-j", "2"]);
    let (_, err) = text(&out);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("full"), "{err}");
    let run: serde_json::Value =
        serde_json::from_slice(&std::fs::read(sb.path().join("results/full/run.json")).unwrap())
            .unwrap();
    assert_eq!(run["status"], "failed", "{run}");
    let executed: u64 = run["executed"]
        .as_object()
        .unwrap()
        .values()
        .map(|v| v.as_u64().unwrap())
        .sum();
    assert!(executed > 0, "{run}");
    assert!(run["tasks"].as_u64().unwrap() >= executed, "{run}");
}

/// The number after `flow: N tasks,` on a run's opening line.
fn opening_cached(err: &str) -> u64 {
    let line = err
        .lines()
        .find(|l| l.starts_with("flow: ") && l.contains(" to run"))
        .unwrap_or_else(|| panic!("no opening line in\n{err}"));
    line.split(", ")
        .nth(1)
        .unwrap()
        .split(' ')
        .next()
        .unwrap()
        .parse()
        .unwrap()
}

/// On a fresh cache, `flow plan` and the run's opening line agree on what is cached: the
/// pair's script, recorded from its file before anything runs, counts in both.
#[test]
fn plan_and_run_agree_on_what_a_fresh_cache_holds() {
    let sb = Sandbox::new();
    let policy = uniform_policy(&sb);
    sb.write("train.sh", &format!("cp {policy} \"$1\"\n"));
    sb.write(
        "p.yaml",
        &command_pipeline("      script: train.sh\n      command: 'sh {script} {policy}'"),
    );
    let plan = sb.run(&["plan", "p.yaml", "--json"]);
    assert_eq!(plan.status.code(), Some(0), "{}", text(&plan).1);
    let plan: serde_json::Value = serde_json::from_slice(&plan.stdout).unwrap();
    let cached = plan["counts"]["cached"].as_u64().unwrap();
    let out = sb.run(&["run", "p.yaml"]);
    let (_, err) = text(&out);
    assert_eq!(out.status.code(), Some(0), "{err}");
    assert_eq!(opening_cached(&err), cached, "{err}");
    assert_eq!(cached, 1, "the script's file task");
}

/// A failing command's standard error reaches the terminal once, in the failure printed
/// at the end; the log line at the moment of failure gives only the first line.
#[test]
fn a_failing_commands_stderr_is_printed_once() {
    let sb = Sandbox::new();
    sb.write(
        "p.yaml",
        &command_pipeline("      command: 'printf \"UNIQUE-%s\\\\n\" STDERR >&2; exit 3'"),
    );
    let out = sb.run(&["run", "p.yaml", "-j", "1"]);
    let (_, err) = text(&out);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert_eq!(err.matches("UNIQUE-STDERR").count(), 1, "{err}");
    assert!(err.contains("ended with exit status 3"), "{err}");
}

/// `flow export KEY --out FILE` writes a trained policy's bytes as the cache holds them;
/// an unknown key exits 2 and writes nothing.
#[test]
fn export_writes_an_artifact_and_refuses_an_unknown_key() {
    let sb = Sandbox::new();
    let policy = uniform_policy(&sb);
    sb.write(
        "p.yaml",
        &command_pipeline(&format!("      command: 'cp {policy} {{policy}}'")),
    );
    let out = sb.run(&["run", "p.yaml"]);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out).1);
    let plan = sb.run(&["plan", "p.yaml", "--json"]);
    let plan: serde_json::Value = serde_json::from_slice(&plan.stdout).unwrap();
    let train = plan["tasks"]
        .as_array()
        .unwrap()
        .iter()
        .find(|t| t["stage"] == "train")
        .unwrap()["key"]
        .as_str()
        .unwrap()
        .to_string();
    let out = sb.run(&["export", &train[..12], "--out", "policy.json"]);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out).1);
    let bytes = std::fs::read(sb.path().join("policy.json")).unwrap();
    serde_json::from_slice::<serde_json::Value>(&bytes).expect("the policy's JSON");
    let show = sb.run(&["show", &train]);
    let (show, _) = text(&show);
    assert!(
        show.contains(&format!("({} bytes)", bytes.len())),
        "{} bytes exported; {show}",
        bytes.len()
    );
    let out = sb.run(&["export", "abcdef123456", "--out", "x.json"]);
    assert_eq!(out.status.code(), Some(2), "{}", text(&out).1);
    assert!(!sb.path().join("x.json").exists());
}

/// `flow dag --stages`: the default pipeline's graph of kinds, a node per kind with its
/// task count and an edge per pair of kinds, a few dozen lines instead of thousands.
#[test]
fn dag_stages_is_the_graph_of_kinds() {
    let sb = Sandbox::new();
    let p = concat!(env!("CARGO_MANIFEST_DIR"), "/pipelines/sepsis.yaml");
    let out = sb.run(&["dag", p, "--format", "mermaid", "--stages"]);
    let (o, e) = text(&out);
    assert_eq!(out.status.code(), Some(0), "{e}");
    assert!(o.starts_with("flowchart TD\n"), "{o}");
    assert!(o.lines().count() < 60, "{o}");
    let node = |kind: &str| {
        o.lines()
            .find(|l| l.contains(&format!("[\"{kind} (")))
            .unwrap_or_else(|| panic!("no {kind} node in\n{o}"))
            .trim()
            .split('[')
            .next()
            .unwrap()
            .to_string()
    };
    // 576 trainings a replicate, 3 replicates.
    assert!(o.contains("[\"train (1728)\"]"), "{o}");
    let (train, evaluate, dataset) = (node("train"), node("evaluate"), node("dataset"));
    assert!(o.contains(&format!("{train} --> {evaluate}\n")), "{o}");
    assert!(!o.contains(&format!("{dataset} --> {evaluate}\n")), "{o}");
    let dot = sb.run(&["dag", p, "--stages"]);
    assert!(
        text(&dot).0.starts_with("digraph stages {"),
        "{:?}",
        text(&dot)
    );
}

/// A small P-MDP pipeline called `name`.
fn small(name: &str, seed: u32) -> String {
    format!(
        "name: {name}
seed: {seed}
dataset: {{env: sepsis-pomdp, trajectories: 40}}
splits: {{rrs: {{repeats: 1, valid_fraction: 0.5}}}}
algorithms:
  - algo: pmdp
ope: wis
selectors: [one-split]
"
    )
}

/// gc of one pipeline names the results folder of the other, whose plan it drops, as
/// possibly stale, and leaves it (and a folder flow never wrote) where they are.
#[test]
fn gc_names_the_results_folders_whose_plan_it_drops_and_deletes_none() {
    let sb = Sandbox::new();
    sb.write("a.yaml", &small("a", 1));
    sb.write("b.yaml", &small("b", 2));
    for p in ["a.yaml", "b.yaml"] {
        let out = sb.run(&["run", p]);
        assert_eq!(out.status.code(), Some(0), "{}", text(&out).1);
    }
    std::fs::create_dir_all(sb.path().join("results/mine")).unwrap();
    sb.write("results/mine/notes.txt", "precious");
    let dry = sb.run(&["gc", "a.yaml", "--dry-run"]);
    let (o, e) = text(&dry);
    assert_eq!(dry.status.code(), Some(0), "{e}");
    assert!(
        o.contains("results/b/ may now be stale") && o.contains("would no longer be"),
        "{o}"
    );
    let out = sb.run(&["gc", "a.yaml"]);
    let (o, e) = text(&out);
    assert_eq!(out.status.code(), Some(0), "{e}");
    assert!(o.contains("results/b/ may now be stale"), "{o}");
    assert!(
        !o.contains("results/a/") && !o.contains("results/mine"),
        "{o}"
    );
    assert!(sb.path().join("results/b/run.json").is_file());
    assert!(sb.path().join("results/mine/notes.txt").is_file());
}

/// The new settings' bad values exit 2 before a cache exists, naming the field.
#[test]
fn bad_threads_and_per_algorithm_resources_exit_2() {
    let cases = [
        (
            command_pipeline("      threads: 0\n      command: 'true'"),
            "threads",
        ),
        (
            command_pipeline("      threads: 2000\n      command: 'true'"),
            "threads",
        ),
        (
            small("r", 1) + "executor:\n  resources:\n    train.bqc: {gres: 'gpu:1'}\n",
            "unknown algorithm `bqc`",
        ),
        (
            small("r", 1) + "executor:\n  resources:\n    train: {gres: 'gpu 1'}\n",
            "executor.resources.train.gres",
        ),
    ];
    for (yaml, want) in cases {
        let sb = Sandbox::new();
        sb.write("p.yaml", &yaml);
        let out = sb.run(&["run", "p.yaml"]);
        let (_, err) = text(&out);
        assert_eq!(out.status.code(), Some(2), "{yaml}: {err}");
        assert!(err.contains(want), "{yaml}: expected {want:?} in\n{err}");
        assert!(
            !sb.path().join(".flow").exists(),
            "{yaml}: a cache was created"
        );
    }
}
