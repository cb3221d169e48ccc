//! A generated mixture of behaviour policies (`dataset.mixture`, D4RL's `medium-expert`
//! kind) through the binary: its episodes come from each policy in turn, a rerun executes
//! nothing, and a bad mixture is a located error before anything runs.

use super::continuous::{python, run};
use super::util::{Sandbox, text};

/// A JSON policy of the protocol whose every Hopper action is `value` in each dimension
/// (a zero layer, a bias beyond the bounds, clipped).
fn constant_policy(value: f64) -> String {
    let zeros = vec![vec![0.0; 11]; 3];
    let (bias, low, high) = ([value * 5.0; 3], [-1.0; 3], [1.0; 3]);
    serde_json::json!({
        "kind": "mlp",
        "layers": [{"weight": zeros, "bias": bias}],
        "output": "clip",
        "action_low": low,
        "action_high": high,
    })
    .to_string()
}

/// Three episodes of a policy that always pushes -1, then two of one that pushes +1; one
/// small BCQ pair on one split, so that the dataset is the most of the run.
const MIXED: &str = "name: mixed
seed: 2
dataset:
  env: Hopper-v5
  max_steps: 15
  mixture:
    - {policy: low.json, episodes: 3}
    - {policy: high.json, episodes: 2}
splits: {rrs: {repeats: 1}}
algorithms:
  - algo: d3rlpy-bcq
    grid: {hidden: [[8]]}
    params: {steps: 5, batch: 16, action_samples: 2}
ope: fqe
fqe: {steps: 5, hidden: [8], batch: 16}
truth: {rollouts: 1}
selectors: [one-split]
";

/// The `gym-data` task of the plan of `p.yaml`: (key, label, status).
fn data_task(sb: &Sandbox, py: &std::path::Path) -> (String, String, String) {
    let o = run(sb, py, &["plan", "p.yaml", "--json"]);
    assert!(o.status.success(), "{}", text(&o).1);
    let plan: serde_json::Value = serde_json::from_str(&text(&o).0).unwrap();
    let t = plan["tasks"]
        .as_array()
        .unwrap()
        .iter()
        .find(|t| t["stage"] == "gym-data")
        .unwrap();
    let s = |f: &str| t[f].as_str().unwrap().to_string();
    (s("key"), s("label"), s("status"))
}

#[test]
fn a_mixture_holds_each_policys_episodes_in_order_and_reruns_nothing() {
    let Some(py) = python() else { return };
    let sb = Sandbox::new();
    sb.write("low.json", &constant_policy(-1.0));
    sb.write("high.json", &constant_policy(1.0));
    sb.write("p.yaml", MIXED);
    let o = run(&sb, &py, &["run", "p.yaml", "-q"]);
    let (out, err) = text(&o);
    assert!(o.status.success(), "{out}\n{err}");

    let (key, label, status) = data_task(&sb, &py);
    assert_eq!(label, "generate Hopper-v5 x5 (low.json x3 + high.json x2)");
    assert_eq!(status, "cached");
    let o = run(&sb, &py, &["export", &key, "--out", "data.bin"]);
    assert!(o.status.success(), "{}", text(&o).1);
    let bytes = std::fs::read(sb.path().join("data.bin")).unwrap();
    let e = flow_stages::data::Episodes::parse(&bytes).unwrap();
    assert_eq!(e.len(), 5);
    // Each episode's actions are its policy's: -1 everywhere for the first three, +1 for
    // the last two.
    let mut at = 0;
    for (i, ep) in e.header.episodes.iter().enumerate() {
        let want = if i < 3 { -1.0 } else { 1.0 };
        let acts = &e.actions[at * 3..(at + ep.len) * 3];
        assert!(acts.iter().all(|&a| a == want), "episode {i}: {acts:?}");
        at += ep.len;
    }

    let again = run(&sb, &py, &["run", "p.yaml"]);
    let (out, err) = text(&again);
    assert!(again.status.success(), "{err}");
    assert!(
        out.lines()
            .last()
            .unwrap_or_default()
            .contains(" 0 run, 0 failed"),
        "{out}"
    );

    // Another count for one component is another dataset: planned anew, the old one kept.
    sb.write("p.yaml", &MIXED.replace("episodes: 2}", "episodes: 3}"));
    let (key2, label2, status2) = data_task(&sb, &py);
    assert_ne!(key2, key);
    assert_eq!(label2, "generate Hopper-v5 x6 (low.json x3 + high.json x3)");
    assert_eq!(status2, "pending");
}

#[test]
fn a_bad_mixture_is_refused_at_its_line_before_anything_runs() {
    let sb = Sandbox::new();
    sb.write("low.json", &constant_policy(-1.0));
    sb.write("p.yaml", &MIXED.replace("episodes: 3}", "episodes: 0}"));
    // No Python is asked: the mixture is checked before the interpreter is probed.
    let o = sb
        .cmd(&["run", "p.yaml"])
        .env("FLOW_PYTHON", "/nonexistent/bin/python")
        .output()
        .unwrap();
    let (_, err) = text(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("p.yaml:7"), "{err}");
    assert!(err.contains("dataset.mixture[0].episodes"), "{err}");
    assert!(!sb.path().join(".flow").exists(), "nothing may be cached");
    sb.write("p.yaml", MIXED);
    let o = sb
        .cmd(&["run", "p.yaml"])
        .env("FLOW_PYTHON", "/nonexistent/bin/python")
        .output()
        .unwrap();
    let (_, err) = text(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("p.yaml:8"), "{err}");
    assert!(err.contains("dataset.mixture[1].policy"), "{err}");
    assert!(err.contains("high.json"), "{err}");
}
