//! Every size a user sets is bounded and every semantic check runs when the file is
//! loaded: a bad pipeline is refused with exit 2, a message at the right line, no panic,
//! and no cache or results written (issue: "nothing unbounded, refused late").

use super::util::{Sandbox, text};

const BASE: &str = "name: base
seed: 1
dataset:
  env: sepsis-pomdp
  trajectories: 40
  behavior: {policy: behavior, epsilon: 0.05}
splits:
  rrs: {repeats: 3, valid_fraction: 0.5}
  cv: [5]
algorithms:
  - algo: bc
    grid: {epochs: [1, 2]}
    params: {hidden: [8, 8]}
  - algo: pmdp
ope: wis
selectors: [one-split, bca, cv-2, cv-5, nested-cv-3, rrs-3, oracle]
truth: exact
bca: {resamples: 50, alpha: 0.05}
";

/// `(replace, with, line, text the message must contain)`.
type Case = (&'static str, String, usize, &'static str);

fn s(x: &str) -> String {
    x.to_string()
}

/// 11^4 = 14,641 points: over the limit, refused before any point is built.
fn huge_grid() -> String {
    let eleven = |f: &dyn Fn(usize) -> String| (1..=11).map(f).collect::<Vec<_>>().join(", ");
    format!(
        "grid: {{epochs: [{}], batch: [{}], lr: [{}], safety: [{}]}}",
        eleven(&|i| i.to_string()),
        eleven(&|i| i.to_string()),
        eleven(&|i| format!("0.00{i}")),
        eleven(&|i| format!("0.0{}", i - 1)),
    )
}

fn cases() -> Vec<Case> {
    let huge_grid = huge_grid();
    let mut cases = vec![
        // Sizes.
        (
            "trajectories: 40",
            s("trajectories: 1000000000000"),
            5,
            "above the limit of 200000",
        ),
        ("trajectories: 40", s("trajectories: 1"), 5, "at least 2"),
        (
            "repeats: 3",
            s("repeats: 100000000000"),
            8,
            "above the limit of 1000",
        ),
        ("repeats: 3", s("repeats: 0"), 8, "at least 1"),
        ("cv: [5]", s("cv: [5, 1000]"), 9, "above the limit of 100"),
        (
            "cv: [5]",
            s("cv: [50]"),
            9,
            "needs at least 50 trajectories",
        ),
        (
            "trajectories: 40",
            s("trajectories: 2"),
            9,
            "needs at least 5 trajectories",
        ),
        ("cv: [5]", s("cv: [1]"), 9, "at least 2 folds"),
        ("epochs: [1, 2]", s("epochs: [1000000000000]"), 12, "epochs"),
        ("epochs: [1, 2]", s("epochs: [0]"), 12, "epochs"),
        (
            "hidden: [8, 8]",
            s("hidden: [8, 8, 8, 8, 8, 8, 8, 8, 8]"),
            13,
            "hidden",
        ),
        ("hidden: [8, 8]", s("hidden: [0]"), 13, "hidden"),
        ("hidden: [8, 8]", s("hidden: [8, 8], batch: 0"), 13, "batch"),
        (
            "hidden: [8, 8]",
            s("hidden: [8, 8], batch: 100000000000"),
            13,
            "batch",
        ),
        ("hidden: [8, 8]", s("hidden: [8, 8], lr: 0"), 13, "lr"),
        (
            "hidden: [8, 8]",
            s("hidden: [8, 8], safety: 1.5"),
            13,
            "safety",
        ),
        (
            "grid: {epochs: [1, 2]}",
            huge_grid,
            12,
            "more than 10000 AH pairs",
        ),
        (
            "  - algo: pmdp",
            s("  - algo: pmdp\n    params: {iterations: 100000000000}"),
            15,
            "iterations",
        ),
        (
            "  - algo: pmdp",
            s("  - algo: pmdp\n    params: {ensembles: 1000}"),
            15,
            "ensembles",
        ),
        (
            "  - algo: pmdp",
            s("  - algo: pmdp\n    params: {beta: -1}"),
            15,
            "beta",
        ),
        (
            "  - algo: pmdp",
            s("  - algo: pmdp\n    params: {temperature: 0}"),
            15,
            "temperature",
        ),
        (
            "  - algo: pmdp",
            s("  - algo: mopo\n    params: {iterations: 100000000000}"),
            15,
            "iterations",
        ),
        (
            "  - algo: pmdp",
            s("  - algo: mopo\n    params: {lambda: -0.5}"),
            15,
            "lambda",
        ),
        (
            "  - algo: pmdp",
            s("  - algo: bcq\n    params: {threshold: 1.5}"),
            15,
            "threshold",
        ),
        (
            "  - algo: pmdp",
            s("  - algo: mbsqi\n    params: {beta: -2}"),
            15,
            "beta",
        ),
        (
            "  - algo: pmdp",
            s("  - algo: pois\n    params: {ess_penalty: -1}"),
            15,
            "ess_penalty",
        ),
        (
            "  - algo: pmdp",
            s("  - algo: horizon\n    params: {h: 7}"),
            15,
            "1..=6",
        ),
        (
            "  - algo: pmdp",
            s("  - algo: pmdp\n    params: {epochs: 3}"),
            15,
            "epochs",
        ),
        (
            "resamples: 50",
            s("resamples: 1000000000000"),
            18,
            "above the limit of 100000",
        ),
        ("resamples: 50", s("resamples: 1"), 18, "at least 2"),
        ("alpha: 0.05", s("alpha: 0.7"), 18, "alpha"),
        (
            "truth: exact",
            s("truth: {rollouts: 1000000000000000}"),
            17,
            "above the limit of 10000000",
        ),
        ("truth: exact", s("truth: {rollouts: 0}"), 17, "positive"),
        ("truth: exact", s("truth: sometimes"), 17, "unknown truth"),
    ];
    cases.extend(named_cases());
    cases
}

/// Bad names: of the pipeline (which becomes a folder), of algorithms, selectors and the
/// like, and names that do not fit their domain.
fn named_cases() -> Vec<Case> {
    vec![
        // Names that would leave or break results/.
        ("name: base", s("name: \"a\\nb\""), 1, "not allowed"),
        ("name: base", s("name: \"a\\0b\""), 1, "not allowed"),
        ("name: base", s("name: ../x"), 1, "must not start with"),
        ("name: base", s("name: a/b"), 1, "not allowed"),
        ("name: base", s("name: \"a b\""), 1, "not allowed"),
        (
            "name: base",
            format!("name: {}", "n".repeat(300)),
            1,
            "the limit is 100",
        ),
        ("name: base", s("name: \"\""), 1, "must not be empty"),
        // Names of things.
        (
            "env: sepsis-pomdp",
            s("env: atari"),
            4,
            "unknown env `atari`",
        ),
        (
            "policy: behavior",
            s("policy: greedy"),
            6,
            "unknown behaviour policy `greedy`",
        ),
        ("epsilon: 0.05", s("epsilon: 2"), 6, "epsilon"),
        (
            "valid_fraction: 0.5",
            s("valid_fraction: 1.5"),
            8,
            "strictly between",
        ),
        ("ope: wis", s("ope: magic"), 15, "unknown estimator `magic`"),
        ("rrs-3, oracle", s("rrs-9, oracle"), 16, "needs 9 RRS"),
        ("rrs-3, oracle", s("rrs-3, cv-10, oracle"), 16, "10-fold"),
        ("rrs-3, oracle", s("rrs-3, best"), 16, "unknown selector"),
        (
            "truth: exact",
            s("truth: none"),
            16,
            "`oracle` needs true values",
        ),
        (
            "selectors: [one-split, bca, cv-2, cv-5, nested-cv-3, rrs-3, oracle]",
            s("selectors: []"),
            16,
            "lists no selector",
        ),
        (
            "  - algo: bc",
            s("  - algo: dqn"),
            11,
            "unknown algorithm `dqn`",
        ),
        (
            "params: {hidden: [8, 8]}",
            s("params: {hidden: [8, 8], epochs: 3}"),
            13,
            "both in `grid` and in `params`",
        ),
        (
            "params: {hidden: [8, 8]}",
            s("params: {hiden: [8, 8]}"),
            13,
            "hiden",
        ),
        (
            "grid: {epochs: [1, 2]}",
            s("grid: {epochs: []}"),
            12,
            "empty",
        ),
        // A tabular-only algorithm on continuous observations.
        (
            "env: sepsis-pomdp",
            s("env: tutorbot"),
            14,
            "`pmdp` needs a tabular domain",
        ),
    ]
}

#[test]
fn every_bad_size_name_and_combination_is_refused_at_load_time() {
    let cases = cases();
    assert!(cases.len() >= 50, "{}", cases.len());
    let mut problems = Vec::new();
    for (from, to, line, needle) in &cases {
        assert!(BASE.contains(from), "{from}");
        let mut body = BASE.replacen(from, to, 1);
        if *from == "env: sepsis-pomdp" && to.contains("tutorbot") {
            body = body.replace("truth: exact", "truth: {rollouts: 10}");
        }
        let sb = Sandbox::new();
        sb.write("p.yaml", &body);
        for cmd in ["run", "plan"] {
            let out = sb.run(&[cmd, "p.yaml"]);
            let (_, err) = text(&out);
            let at = format!("p.yaml:{line}:");
            if out.status.code() != Some(2)
                || !err.contains(&at)
                || !err.contains(needle)
                || err.contains("panicked")
            {
                problems.push(format!(
                    "`{to}`: flow {cmd} exited {:?}; wanted `{at}` and `{needle}` in:\n{err}",
                    out.status.code()
                ));
            }
            if sb.path().join(".flow").exists() || sb.path().join("results").exists() {
                problems.push(format!("`{to}`: flow {cmd} wrote a cache or results"));
            }
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n\n"));
}

#[test]
fn base_pipeline_is_good() {
    let sb = Sandbox::new();
    sb.write("p.yaml", BASE);
    let out = sb.run(&["plan", "p.yaml"]);
    assert!(out.status.success(), "{}", text(&out).1);
}

#[test]
fn negative_zero_is_the_same_pair_as_zero() {
    let sb = Sandbox::new();
    sb.write(
        "p.yaml",
        &BASE.replace(
            "  - algo: pmdp",
            "  - algo: pmdp\n    grid: {beta: [0, -0.0]}",
        ),
    );
    let out = sb.run(&["plan", "p.yaml", "--json"]);
    assert!(out.status.success(), "{}", text(&out).1);
    let plan: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let mut ahs: Vec<&str> = plan["tasks"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|t| t["ah"].as_str())
        .filter(|a| a.starts_with("pmdp"))
        .collect();
    ahs.sort();
    ahs.dedup();
    // One pair, labelled as the file first writes it.
    assert_eq!(ahs, vec!["pmdp{beta=0}"]);
}

#[test]
fn flags_out_of_range_are_refused() {
    let sb = Sandbox::new();
    sb.write("p.yaml", BASE);
    for args in [
        vec!["run", "p.yaml", "--jobs", "100000"],
        vec!["run", "p.yaml", "--jobs", "0"],
        vec![
            "env",
            "sample",
            "sepsis-pomdp",
            "--trajectories",
            "100000000000",
            "--out",
            "x.csv",
        ],
    ] {
        let out = sb.run(&args);
        let (_, err) = text(&out);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{err}");
        assert!(!sb.path().join(".flow").exists());
    }
}

/// `data.csv` with `n` simulated Sepsis-POMDP trajectories, `edit` applied to its rows
/// (header first), and a pipeline that imports it.
fn logged(sb: &Sandbox, n: usize, edit: impl FnOnce(&mut Vec<Vec<String>>)) {
    let out = sb.run(&[
        "env",
        "sample",
        "sepsis-pomdp",
        "--trajectories",
        &n.to_string(),
        "--out",
        "data.csv",
    ]);
    assert!(out.status.success(), "{}", text(&out).1);
    let body = std::fs::read_to_string(sb.path().join("data.csv")).unwrap();
    let mut rows: Vec<Vec<String>> = body
        .lines()
        .map(|l| l.split(',').map(String::from).collect())
        .collect();
    edit(&mut rows);
    let body: Vec<String> = rows.iter().map(|r| r.join(",")).collect();
    sb.write("data.csv", &(body.join("\n") + "\n"));
    sb.write(
        "p.yaml",
        "name: logged\ndataset: {csv: data.csv, format: ssr-sepsis}\nsplits: {rrs: {repeats: 2}}\n\
         algorithms: [{algo: pmdp}]\nselectors: [rrs-2]\n",
    );
}

#[test]
fn a_data_file_with_one_trajectory_or_an_impossible_action_is_refused_at_load_time() {
    let sb = Sandbox::new();
    logged(&sb, 1, |_| {});
    for cmd in ["run", "plan"] {
        let out = sb.run(&[cmd, "p.yaml"]);
        let (_, err) = text(&out);
        assert_eq!(out.status.code(), Some(2), "{err}");
        assert!(err.contains("holds 1 trajectory"), "{err}");
        assert!(err.contains("p.yaml:2:"), "{err}");
        assert!(!sb.path().join(".flow").exists());
    }

    // Row 2 (the first data row): move the logged action's probability to another action.
    let sb = Sandbox::new();
    let mut moved = None;
    logged(&sb, 3, |rows| {
        let col = |name: &str| rows[0].iter().position(|h| h == name).unwrap();
        let a: usize = rows[1][col("Action_taken")].parse().unwrap();
        let (pa, pb) = (
            col(&format!("beh_p_{a}")),
            col(&format!("beh_p_{}", (a + 1) % 8)),
        );
        let sum: f64 = rows[1][pa].parse::<f64>().unwrap() + rows[1][pb].parse::<f64>().unwrap();
        rows[1][pa] = "0".into();
        rows[1][pb] = sum.to_string();
        moved = Some(a);
    });
    let out = sb.run(&["plan", "p.yaml"]);
    let (_, err) = text(&out);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("data.csv:2"), "names the file and row: {err}");
    let column = format!("beh_p_{}", moved.unwrap());
    assert!(
        err.contains(&column) && err.contains("probability 0"),
        "{err}"
    );
    assert!(!sb.path().join(".flow").exists());
}
