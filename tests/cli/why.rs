//! `flow plan --why` and `flow show A B`: what changed since a task was computed.

use serde_json::Value;

use super::pipelines::SMALL;
use super::util::{Sandbox, text};

fn ok(sb: &Sandbox, args: &[&str]) -> String {
    let o = sb.run(args);
    let (out, err) = text(&o);
    assert!(o.status.success(), "flow {args:?}: {out}\n{err}");
    out
}

/// The lines of `flow plan --why` that explain the pending task labelled `label`.
fn reason<'a>(plan: &'a str, label: &str) -> Vec<&'a str> {
    let mut lines = plan
        .lines()
        .skip_while(|l| !(l.starts_with("pending") && l.ends_with(label)));
    assert!(lines.next().is_some(), "no pending `{label}` in:\n{plan}");
    lines.take_while(|l| l.starts_with("    ")).collect()
}

#[test]
fn an_edited_ah_names_its_parameter_and_a_new_seed_names_the_seed() {
    let sb = Sandbox::new();
    sb.write("p.yaml", SMALL);
    ok(&sb, &["run", "p.yaml"]);

    let edited = SMALL.replace(
        "params: {hidden: [16, 16], epochs: 1}",
        "params: {hidden: [16, 16], epochs: 2}",
    );
    assert_ne!(edited, SMALL);
    sb.write("p2.yaml", &edited);
    let plan = ok(&sb, &["plan", "p2.yaml", "--why"]);
    let train = reason(&plan, "train bcq{epochs=2,hidden=[16,16]} on rrs-1/train");
    assert!(
        train
            .iter()
            .any(|l| l.contains("compared with") && l.contains("train bcq{epochs=1")),
        "{train:?}"
    );
    assert!(
        train.iter().any(|l| l.trim() == "algo.epochs: 1 -> 2"),
        "{train:?}"
    );
    // The evaluation reruns because its input did, and says so.
    let eval = reason(
        &plan,
        "evaluate bcq{epochs=2,hidden=[16,16]} on rrs-1/valid (wis)",
    );
    assert!(
        eval.iter().any(|l| l.contains("input 0 changed")),
        "{eval:?}"
    );
    assert!(
        eval.iter().any(|l| l.trim() == "algo.epochs: 1 -> 2"),
        "{eval:?}"
    );
    // Cached tasks get no explanation; the JSON plan carries the same text.
    assert!(
        !plan
            .lines()
            .any(|l| l.starts_with("cached") && l.contains("bcq{epochs=2"))
    );
    let json: Value =
        serde_json::from_str(&ok(&sb, &["plan", "p2.yaml", "--why", "--json"])).unwrap();
    let why = json["tasks"]
        .as_array()
        .unwrap()
        .iter()
        .find(|t| t["label"] == "train bcq{epochs=2,hidden=[16,16]} on rrs-1/train")
        .unwrap()["why"]
        .as_str()
        .unwrap()
        .to_string();
    assert!(why.contains("algo.epochs: 1 -> 2"), "{why}");

    sb.write("p3.yaml", &SMALL.replace("seed: 11", "seed: 12"));
    let plan = ok(&sb, &["plan", "p3.yaml", "--why"]);
    let data = reason(&plan, "simulate sepsis-pomdp x120 (behavior, epsilon 0.05)");
    assert!(
        data.iter().any(|l| l.trim() == "simulate.seed: 11 -> 12"),
        "{data:?}"
    );
    // A training deep in the graph names the first cause, through its inputs.
    let train = reason(&plan, "train pmdp{beta=0.5} on rrs-2/train");
    assert!(
        train.iter().any(|l| l.trim() == "simulate.seed: 11 -> 12"),
        "{train:?}"
    );
}

#[test]
fn show_of_two_keys_diffs_their_fingerprints() {
    let sb = Sandbox::new();
    sb.write("p.yaml", SMALL);
    ok(&sb, &["run", "p.yaml"]);
    let json: Value = serde_json::from_str(&ok(&sb, &["plan", "p.yaml", "--json"])).unwrap();
    let key = |label: &str| -> String {
        json["tasks"]
            .as_array()
            .unwrap()
            .iter()
            .find(|t| t["label"] == label)
            .unwrap_or_else(|| panic!("{label}"))["key"]
            .as_str()
            .unwrap()
            .to_string()
    };
    let a = key("train bc{epochs=1,hidden=[16,16]} on rrs-1/train");
    let b = key("train bc{epochs=2,hidden=[16,16]} on rrs-2/train");
    let out = ok(&sb, &["show", &a, &b]);
    assert!(out.contains("algo.epochs: 1 -> 2"), "{out}");
    assert!(out.contains("input 0 changed: subset rrs-2/train"), "{out}");
    let same = ok(&sb, &["show", &a, &a]);
    assert!(same.contains("identical fingerprints"), "{same}");
}
