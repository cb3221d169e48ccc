//! A user's own algorithm on a continuous pipeline (issue 23): `examples/d3rlpy/`, d3rlpy's
//! BCQ trained by a script through `command`, shrunk to seconds; a command that fails and
//! one that writes a policy the worker refuses; and torch's `threads:` setting.
//!
//! The pipelines need the interpreter of `scripts/python-env.sh` (skipped without it
//! unless `FLOW_REQUIRE_PYTHON` is set, as in `continuous.rs`).

use std::path::Path;

use super::continuous::{python, run};
use super::util::{Sandbox, text};

/// `examples/d3rlpy/pipeline.yaml` with its sizes cut: 6 episodes of 20 steps, one pair,
/// one split, 5 gradient steps.
fn tiny_example(sb: &Sandbox) {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/d3rlpy");
    let mut yaml = std::fs::read_to_string(dir.join("pipeline.yaml")).unwrap();
    for (from, to) in [
        ("episodes: 20, max_steps: 100", "episodes: 6, max_steps: 20"),
        ("repeats: 2", "repeats: 1"),
        ("steps: 100\n", "steps: 5\n"),
        ("width: [16, 64]", "width: [8]"),
        (
            "fqe: {steps: 100, hidden: [64, 64]",
            "fqe: {steps: 5, hidden: [8]",
        ),
        ("truth: {rollouts: 3}", "truth: {rollouts: 1}"),
        ("[one-split, rrs-2, oracle]", "[one-split, oracle]"),
    ] {
        assert!(yaml.contains(from), "the example no longer holds `{from}`");
        yaml = yaml.replace(from, to);
    }
    sb.write("pipeline.yaml", &yaml);
    sb.write(
        "train.py",
        &std::fs::read_to_string(dir.join("train.py")).unwrap(),
    );
}

/// The last line of a run: `N tasks: X cached, Y run, Z failed`.
fn last_line(o: &std::process::Output) -> String {
    text(o).0.lines().last().unwrap_or_default().to_string()
}

#[test]
fn the_d3rlpy_example_trains_bcq_through_command_scored_by_fqe_and_selected() {
    let Some(py) = python() else { return };
    let sb = Sandbox::new();
    tiny_example(&sb);
    let o = run(&sb, &py, &["run", "pipeline.yaml", "-j", "2", "-q"]);
    let (out, err) = text(&o);
    assert!(o.status.success(), "{out}\n{err}");
    let results = sb.path().join("results/d3rlpy-command");
    let scores = std::fs::read_to_string(results.join("scores.csv")).unwrap();
    let mut rows = csv::Reader::from_reader(scores.as_bytes());
    let header = rows.headers().unwrap().clone();
    let col = |name: &str| header.iter().position(|h| h == name).unwrap();
    let (ah, eval, estimate) = (col("ah"), col("eval"), col("estimate"));
    let mut scored = 0;
    for r in rows.records() {
        let r = r.unwrap();
        assert!(r[ah].starts_with("command{"), "{scores}");
        if &r[eval] == "rrs-1/valid" {
            let v: f64 = r[estimate].parse().unwrap();
            assert!(v.is_finite(), "{scores}");
            scored += 1;
        }
    }
    assert_eq!(scored, 1, "{scores}");
    let selection = std::fs::read_to_string(results.join("selection.json")).unwrap();
    let selection: serde_json::Value = serde_json::from_str(&selection).unwrap();
    for s in ["one-split", "oracle"] {
        let pick = &selection[s];
        assert_eq!(pick["algo"], "command", "{selection}");
        assert!(
            pick["true_value"].as_f64().unwrap().is_finite(),
            "{selection}"
        );
    }

    let again = run(&sb, &py, &["run", "pipeline.yaml"]);
    assert!(again.status.success(), "{}", text(&again).1);
    assert!(
        last_line(&again).contains(" 0 run, 0 failed"),
        "{}",
        last_line(&again)
    );

    // The script seeds everything from {seed32}: a fresh cache at one job, the same bytes.
    let args = [
        "run",
        "pipeline.yaml",
        "-j",
        "1",
        "-q",
        "--cache",
        "c1",
        "--out",
        "one",
    ];
    let one = run(&sb, &py, &args);
    assert!(one.status.success(), "{}", text(&one).1);
    for f in ["scores.csv", "summary.md"] {
        let a = std::fs::read(results.join(f)).unwrap();
        let b = std::fs::read(sb.path().join("one/d3rlpy-command").join(f)).unwrap();
        assert!(a == b, "{f} differs between two caches");
    }
}

/// The example with its command replaced by `command`, one pair on one split.
fn with_command(sb: &Sandbox, command: &str) {
    tiny_example(sb);
    let yaml = std::fs::read_to_string(sb.path().join("pipeline.yaml")).unwrap();
    let start = yaml.find("      command: >-").unwrap();
    let end = yaml.find("      script: train.py").unwrap();
    let yaml = format!(
        "{}      command: {}\n{}",
        &yaml[..start],
        serde_json::to_string(command).unwrap(),
        &yaml[end..]
    );
    sb.write("pipeline.yaml", &yaml);
}

#[test]
fn a_failing_command_and_a_refused_policy_fail_their_task_and_cache_nothing() {
    let Some(py) = python() else { return };
    let sb = Sandbox::new();
    with_command(
        &sb,
        "echo 'the trainer broke on purpose' >&2; exit 3 # {width} {steps} {lr}",
    );
    let o = run(&sb, &py, &["run", "pipeline.yaml", "-q"]);
    let (out, err) = text(&o);
    let all = format!("{out}\n{err}");
    assert_eq!(o.status.code(), Some(1), "{all}");
    assert!(all.contains("ended with exit status 3"), "{all}");
    assert!(all.contains("the trainer broke on purpose"), "{all}");
    assert!(!sb.path().join("results/d3rlpy-command/summary.md").exists());

    // A JSON network whose bias is one entry short of its weight's rows.
    let policy = r#"{"kind": "mlp", "layers": [{"weight": [[0,0,0,0,0,0,0,0,0,0,0],[0,0,0,0,0,0,0,0,0,0,0],[0,0,0,0,0,0,0,0,0,0,0]], "bias": [0, 0]}]}"#;
    let cmd = format!(
        "echo writing >&2; printf '%s' '{policy}' > {{policy}} # {{width}} {{steps}} {{lr}}"
    );
    with_command(&sb, &cmd);
    for _ in 0..2 {
        let o = run(&sb, &py, &["run", "pipeline.yaml", "-q"]);
        let (out, err) = text(&o);
        let all = format!("{out}\n{err}");
        assert_eq!(o.status.code(), Some(1), "{all}");
        assert!(all.contains("is refused at `layers[0].bias`"), "{all}");
        assert!(all.contains("must have 3 entries"), "{all}");
        assert!(all.contains("writing"), "the command's stderr: {all}");
        assert!(!all.contains("panicked"), "{all}");
    }
    let plan = run(&sb, &py, &["plan", "pipeline.yaml", "--json"]);
    let plan: serde_json::Value = serde_json::from_slice(&plan.stdout).unwrap();
    let pending_trains = plan["tasks"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|t| t["stage"] == "gym-train" && t["status"] == "pending")
        .count();
    assert!(
        pending_trains >= 1,
        "nothing of the refused policy is cached: {plan}"
    );
}

/// The keys of the `stage` tasks of `flow plan --json`.
fn plan_keys(sb: &Sandbox, py: &Path, stage: &str) -> Vec<String> {
    let o = run(sb, py, &["plan", "p.yaml", "--json"]);
    assert!(o.status.success(), "{}", text(&o).1);
    let plan: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let mut keys: Vec<String> = plan["tasks"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|t| t["stage"] == stage)
        .map(|t| t["key"].as_str().unwrap().to_string())
        .collect();
    keys.sort();
    keys
}

const GYM: &str = "name: t
dataset: {env: Hopper-v5, episodes: 4, max_steps: 10}
splits: {rrs: {repeats: 1}}
algorithms:
  - algo: d3rlpy-bcq
    params: {steps: 5}
ope: fqe
selectors: [one-split]
";

#[test]
fn torch_threads_are_a_setting_in_the_keys_and_a_bad_value_is_located() {
    let sb = Sandbox::new();
    for (value, needle) in [
        ("0", "must be in 1..=256, got 0"),
        ("300", "must be in 1..=256, got 300"),
        ("1.5", "threads"),
        ("-2", "threads"),
        ("two", "threads"),
    ] {
        sb.write("p.yaml", &format!("{GYM}threads: {value}\n"));
        let o = sb.run(&["plan", "p.yaml"]);
        let (_, err) = text(&o);
        assert_eq!(o.status.code(), Some(2), "{value}: {err}");
        assert!(err.contains("p.yaml:9:"), "{value}: located: {err}");
        assert!(err.contains(needle), "{value}: {err}");
    }
    assert!(!sb.path().join(".flow").exists(), "nothing may be cached");
    let tabular = "name: t\ndataset: {env: chain, trajectories: 20}\nsplits: {rrs: {repeats: 1}}\n\
                   algorithms:\n  - algo: bc\nselectors: [one-split]\nthreads: 2\n";
    sb.write("p.yaml", tabular);
    let o = sb.run(&["plan", "p.yaml"]);
    let (_, err) = text(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("p.yaml:7:") && err.contains("gymnasium"),
        "{err}"
    );

    let Some(py) = python() else { return };
    sb.write("p.yaml", GYM);
    let (train, fqe) = (
        plan_keys(&sb, &py, "gym-train"),
        plan_keys(&sb, &py, "gym-fqe"),
    );
    sb.write("p.yaml", &format!("{GYM}threads: 1\n"));
    assert_eq!(plan_keys(&sb, &py, "gym-train"), train, "1 is the default");
    sb.write("p.yaml", &format!("{GYM}threads: 2\n"));
    let (train2, fqe2) = (
        plan_keys(&sb, &py, "gym-train"),
        plan_keys(&sb, &py, "gym-fqe"),
    );
    assert_eq!(train.len(), train2.len());
    assert!(
        train.iter().all(|k| !train2.contains(k)),
        "{train:?} {train2:?}"
    );
    assert!(fqe.iter().all(|k| !fqe2.contains(k)), "{fqe:?} {fqe2:?}");
}
