//! What a new user meets (issue 26, the new-user half): a refused name says which letters
//! are allowed, AH labels show what the file writes, `flow plan --why` compares each task
//! with its own predecessor, a CSV dataset's missing truth is explained, the Theorem 1
//! figure claims the paper's number only on the chain, and a `command`'s training data
//! says how each episode ended.

use std::collections::BTreeMap;

use serde_json::Value;

use super::util::{Sandbox, text};

/// `flow ARGS`, which must succeed; its stdout.
fn ok(sb: &Sandbox, args: &[&str]) -> String {
    let o = sb.run(args);
    let (out, err) = text(&o);
    assert_eq!(o.status.code(), Some(0), "flow {args:?}\n{out}\n{err}");
    out
}

/// `flow ARGS`, which must exit 2; its stderr.
fn refused(sb: &Sandbox, args: &[&str]) -> String {
    let o = sb.run(args);
    let (out, err) = text(&o);
    assert_eq!(o.status.code(), Some(2), "flow {args:?}\n{out}\n{err}");
    err
}

/// A quick Sepsis pipeline: two RRS splits, the given `algorithms:` entries.
fn quick(name: &str, algorithms: &str, selectors: &str) -> String {
    format!(
        "name: {name}
seed: 5
dataset: {{env: sepsis-pomdp, trajectories: 60}}
splits:
  rrs: {{repeats: 2}}
algorithms:
{algorithms}ope: wis
selectors: [{selectors}]
truth: exact
"
    )
}

#[test]
fn a_name_with_a_non_ascii_letter_is_refused_as_not_ascii() {
    let sb = Sandbox::new();
    let bcq = "  - algo: pmdp\n";
    sb.write("p.yaml", &quick("caf\u{e9}", bcq, "one-split"));
    let err = refused(&sb, &["plan", "p.yaml"]);
    assert!(err.contains("'é' is not allowed"), "{err}");
    assert!(err.contains("use ASCII letters"), "{err}");
    assert!(!sb.path().join(".flow").exists());
}

/// `flow plan --json`'s tasks: key -> (stage, label).
fn plan(sb: &Sandbox, file: &str) -> BTreeMap<String, (String, String)> {
    let v: Value = serde_json::from_str(&ok(sb, &["plan", file, "--json"])).unwrap();
    v["tasks"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| {
            (
                t["key"].as_str().unwrap().to_string(),
                (
                    t["stage"].as_str().unwrap().to_string(),
                    t["label"].as_str().unwrap().to_string(),
                ),
            )
        })
        .collect()
}

#[test]
fn labels_show_the_parameters_the_file_writes_without_changing_a_key() {
    let sb = Sandbox::new();
    // `threshold: 0.3` is BCQ's default: it used to vanish from the label.
    let written = "  - algo: bcq\n    grid: {threshold: [0.3, 0.5]}\n    params: {hidden: [8, 8], epochs: 1}\n";
    let bare = "  - algo: bcq\n    params: {hidden: [8, 8], epochs: 1}\n  - algo: bcq\n    params: {hidden: [8, 8], epochs: 1, threshold: 0.5}\n";
    sb.write("w.yaml", &quick("lab", written, "one-split, rrs-2, oracle"));
    sb.write("b.yaml", &quick("lab", bare, "one-split, rrs-2, oracle"));
    let (w, b) = (plan(&sb, "w.yaml"), plan(&sb, "b.yaml"));
    assert!(
        w.values()
            .any(|(_, l)| l == "train bcq{epochs=1,hidden=[8,8],threshold=0.3} on rrs-1/train"),
        "{w:?}"
    );
    // The same pairs: every key but the report's (whose files show the labels) is equal.
    let keys = |p: &BTreeMap<String, (String, String)>| -> Vec<String> {
        p.iter()
            .filter(|(_, (s, _))| s != "report")
            .map(|(k, _)| k.clone())
            .collect()
    };
    assert_eq!(keys(&w), keys(&b));

    ok(&sb, &["run", "w.yaml", "-q"]);
    let results = sb.path().join("results/lab");
    for file in ["summary.md", "scores.csv", "ah.csv", "heatmap.csv"] {
        let t = std::fs::read_to_string(results.join(file)).unwrap();
        assert!(
            t.contains("bcq{epochs=1,hidden=[8,8],threshold=0.3}"),
            "{file}:\n{t}"
        );
        assert!(!t.contains("bcq{epochs=1,hidden=[8,8]}"), "{file}:\n{t}");
    }
    // The bare file shows its pair as it writes it; its trainings are the cached ones.
    let o = sb.run(&["run", "b.yaml"]);
    let (_, err) = text(&o);
    assert_eq!(o.status.code(), Some(0), "{err}");
    let summary = std::fs::read_to_string(results.join("summary.md")).unwrap();
    assert!(summary.contains("bcq{epochs=1,hidden=[8,8]}"), "{summary}");
    assert!(!summary.contains("threshold=0.3"), "{summary}");
}

/// The lines of `flow plan --why` under the pending task labelled `label`.
fn reason<'a>(plan: &'a str, label: &str) -> Vec<&'a str> {
    let mut lines = plan
        .lines()
        .skip_while(|l| !(l.starts_with("pending") && l.ends_with(label)));
    assert!(lines.next().is_some(), "no pending `{label}` in:\n{plan}");
    lines.take_while(|l| l.starts_with("    ")).collect()
}

#[test]
fn why_compares_each_task_with_its_own_pairs_earlier_task() {
    let sb = Sandbox::new();
    let grid = |t: &str| {
        format!(
            "  - algo: bcq\n    grid: {{hidden: [[8, 8], [16, 16]], threshold: [{t}]}}\n    params: {{epochs: 1}}\n"
        )
    };
    let sel = "one-split, bca, rrs-2, oracle";
    sb.write("a.yaml", &quick("why", &grid("0.5"), sel));
    sb.write("b.yaml", &quick("why", &grid("0.3"), sel));
    ok(&sb, &["run", "a.yaml", "-q"]);
    let plan = ok(&sb, &["plan", "b.yaml", "--why"]);
    let pair = "bcq{epochs=1,hidden=[8,8],threshold=0.3}";
    for label in [
        format!("train {pair} on rrs-1/train"),
        format!("evaluate {pair} on rrs-1/valid (wis)"),
        format!("truth of {pair} on rrs-1/train"),
        format!("bca {pair} on rrs-1/valid"),
    ] {
        let why = reason(&plan, &label);
        let changes: Vec<&str> = why
            .iter()
            .map(|l| l.trim())
            .filter(|l| l.starts_with("algo.") || l.starts_with("hidden"))
            .collect();
        // One change is real, and it is the only one named; nothing is `new`.
        assert_eq!(
            changes,
            ["algo.threshold: 0.5 -> 0.3"],
            "{label}:\n{why:#?}"
        );
        assert!(
            !why.iter().any(|l| l.contains("new:")),
            "{label}:\n{why:#?}"
        );
    }
}

#[test]
fn a_csv_without_truth_says_it_has_no_simulator_and_what_to_change() {
    let sb = Sandbox::new();
    ok(
        &sb,
        &[
            "env",
            "sample",
            "sepsis-pomdp",
            "--trajectories",
            "30",
            "--seed",
            "1",
            "--out",
            "d.csv",
        ],
    );
    sb.write(
        "p.yaml",
        "name: c
dataset: {csv: d.csv, format: ssr-sepsis}
splits:
  rrs: {repeats: 2}
algorithms:
  - algo: pmdp
selectors: [one-split, rrs-2, oracle]
",
    );
    let err = refused(&sb, &["plan", "p.yaml"]);
    for part in [
        "`oracle` needs true values",
        "a CSV dataset has no simulator of its own, so `truth` is none",
        "drop `oracle` from `selectors`",
        "set `truth: exact`",
        "sepsis-pomdp simulator",
    ] {
        assert!(err.contains(part), "`{part}` missing:\n{err}");
    }
}

#[test]
fn the_theorem_1_figure_claims_the_papers_number_only_on_the_chain() {
    let sb = Sandbox::new();
    sb.write(
        "p.yaml",
        &quick(
            "thm",
            "  - algo: pmdp\n    grid: {beta: [0, 0.5]}\n",
            "one-split, rrs-2, oracle",
        ),
    );
    ok(&sb, &["run", "p.yaml", "-q"]);
    let report = sb.path().join("results/thm/report");
    let csv = std::fs::read_to_string(report.join("theorem1.csv")).unwrap();
    assert!(!csv.contains("0.246"), "{csv}");
    let html = std::fs::read_to_string(report.join("index.html")).unwrap();
    assert!(!html.contains("On the chain MDP"), "{html}");
    assert!(html.contains("On sepsis-pomdp, how often"), "{html}");
}

#[test]
fn a_commands_training_data_says_how_each_episode_ended() {
    let sb = Sandbox::new();
    let probs = vec![vec![0.125; 8]; 144];
    let policy = sb.write(
        "uniform.json",
        &serde_json::json!({"n_obs": 144, "n_actions": 8, "probs": probs}).to_string(),
    );
    let keep = sb.path().join("seen.json");
    sb.write(
        "p.yaml",
        &format!(
            "name: cmd
seed: 3
dataset: {{env: sepsis-pomdp, trajectories: 200}}
splits: {{rrs: {{repeats: 1, valid_fraction: 0.5}}}}
algorithms:
  - algo: command
    params:
      command: 'cp {{train}} {keep}; cp {policy} {{policy}}'
ope: wis
selectors: [one-split]
",
            keep = keep.display(),
            policy = policy.display()
        ),
    );
    ok(&sb, &["run", "p.yaml", "-j", "1", "-q"]);
    let seen: Value = serde_json::from_str(&std::fs::read_to_string(&keep).unwrap()).unwrap();
    let (mut ended, mut cut) = (0, 0);
    for t in seen["trajectories"].as_array().unwrap() {
        let steps = t["steps"].as_array().unwrap();
        let last = steps.last().unwrap()["reward"].as_f64().unwrap();
        let (term, trunc) = (t["terminated"].as_bool(), t["truncated"].as_bool());
        assert_eq!(term.map(|x| !x), trunc, "exactly one is true: {t}");
        if trunc == Some(true) {
            assert!(steps.len() == 20 && last == 0.0, "cut at the horizon: {t}");
            cut += 1;
        } else {
            assert_ne!(last, 0.0, "died or discharged: {t}");
            ended += 1;
        }
    }
    assert!(ended > 0 && cut > 0, "{ended} ended, {cut} cut");
}

#[test]
fn the_benchmark_logs_name_no_absolute_path_of_the_machine_they_ran_on() {
    let bench = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("bench");
    let roots = [
        "/tmp/", "/work/", "/home/", "/root/", "/Users/", "/mnt/", "/var/",
    ];
    let mut seen = 0;
    for e in std::fs::read_dir(&bench).unwrap().flatten() {
        let path = e.path();
        if !matches!(
            path.extension().and_then(|x| x.to_str()),
            Some("txt" | "md")
        ) {
            continue;
        }
        seen += 1;
        let text = std::fs::read_to_string(&path).unwrap();
        for (n, line) in text.lines().enumerate() {
            for r in roots {
                assert!(
                    !line.contains(r),
                    "{}:{}: an absolute path: {line}",
                    path.display(),
                    n + 1
                );
            }
        }
    }
    assert!(seen > 0, "no log under {}", bench.display());
}
