//! Replicates run in separate sittings (issue 24): `flow run --replicates A-B` on
//! machines that share nothing but the committed result folders, `flow combine` joining
//! them into the files one run of every replicate writes, and `flow report` drawing them
//! without a cache.

use super::run::ok_run;
use super::util::{Sandbox, refused};

pub(super) const STUDY: &str = "name: study
seed: 11
dataset: {env: sepsis-pomdp, trajectories: 60}
splits:
  rrs: {repeats: 3}
  cv: [5]
algorithms:
  - algo: pmdp
    grid: {beta: [0, 0.5], temperature: [0.05, 1.0]}
  - algo: bc
    grid: {epochs: [1, 2]}
    params: {hidden: [8]}
ope: wis
selectors: [one-split, cv-5, rrs-3, oracle]
truth: exact
retrain: {seeds: 2}
figure: {draws: 30}
replicates: 3
";

/// The files of `dir` (not its subfolders), by name.
fn files(dir: &std::path::Path) -> std::collections::BTreeMap<String, Vec<u8>> {
    std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .filter(|e| e.file_type().unwrap().is_file())
        .map(|e| {
            (
                e.file_name().to_string_lossy().into_owned(),
                std::fs::read(e.path()).unwrap(),
            )
        })
        .collect()
}

#[test]
fn sittings_on_two_machines_combine_into_the_files_of_one_run() {
    let one = Sandbox::new();
    one.write("p.yaml", STUDY);
    ok_run(&one, &["run", "p.yaml", "-j", "2"]);
    let whole = files(&one.path().join("results/study"));

    // Sitting 1, then a new machine (an empty cache) for sitting 2.
    let sb = Sandbox::new();
    sb.write("p.yaml", STUDY);
    let plan = |args: &[&str]| -> usize {
        let (out, _) = ok_run(&sb, args);
        let v: serde_json::Value = serde_json::from_str(&out).unwrap();
        v["tasks"].as_array().unwrap().len()
    };
    let all = plan(&["plan", "p.yaml", "--json"]);
    let first = plan(&["plan", "p.yaml", "--json", "--replicates", "1"]);
    assert!(first < all, "{first} of {all}");
    ok_run(&sb, &["run", "p.yaml", "--replicates", "1", "-j", "1"]);
    std::fs::remove_dir_all(sb.path().join(".flow")).unwrap();
    ok_run(&sb, &["run", "p.yaml", "--replicates", "2-3", "-j", "2"]);
    std::fs::remove_dir_all(sb.path().join(".flow")).unwrap();
    assert!(
        sb.path()
            .join("results/study.replicates-1-1/replicates.csv")
            .is_file()
    );
    assert!(!sb.path().join("results/study").exists());

    let (out, _) = ok_run(&sb, &["combine", "p.yaml"]);
    assert!(
        out.contains("combined replicates 1-3 (1-1, 2-3) of 3"),
        "{out}"
    );
    let combined = files(&sb.path().join("results/study"));
    for (name, bytes) in &whole {
        if name == "run.json" {
            continue;
        }
        assert_eq!(
            combined
                .get(name)
                .map(|b| String::from_utf8_lossy(b).into_owned()),
            Some(String::from_utf8_lossy(bytes).into_owned()),
            "{name}"
        );
    }
    let run: serde_json::Value = serde_json::from_slice(&combined["run.json"]).unwrap();
    let theirs: serde_json::Value = serde_json::from_slice(&whole["run.json"]).unwrap();
    assert_eq!(run["report"], theirs["report"], "the plan of the whole run");
    assert_eq!(run["written_by"], "flow combine");
    assert!(sb.path().join("results/study/report/index.html").is_file());

    // No cache at all: the report is drawn from the combined folder, with the other
    // pipeline's for Table alldomains.
    ok_run(&sb, &["report", "p.yaml"]);

    // A slice of another plan (the pipeline changed since) is refused, naming it.
    sb.write("q.yaml", &STUDY.replace("seed: 11", "seed: 12"));
    refused(
        &sb,
        &["combine", "q.yaml"],
        "study.replicates-1-1: its results are of another plan",
    );
    // A missing slice, and a slice past the pipeline's replicates.
    std::fs::remove_dir_all(sb.path().join("results/study.replicates-1-1")).unwrap();
    refused(
        &sb,
        &["combine", "p.yaml"],
        "replicate(s) 1-1 missing before 2-3",
    );
    refused(
        &sb,
        &["run", "p.yaml", "--replicates", "3-4"],
        "lists 3 replicate(s)",
    );
    refused(&sb, &["plan", "p.yaml", "--replicates", "0-2"], "from 1");
}
