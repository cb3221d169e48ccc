//! A pipeline of several replicates runs and plans a wave at a time (issue 25: memory flat
//! in the number of replicates): each replicate's tasks, then the report. The run says
//! which wave it is on, and what it runs, caches and counts is the whole graph's.

use super::run::ok_run;
use super::sittings::STUDY;
use super::util::Sandbox;

/// `N tasks: X cached, Y pending` (the plan's last line) as (N, X).
fn planned(sb: &Sandbox) -> (usize, usize) {
    let (out, _) = ok_run(sb, &["plan", "p.yaml"]);
    let last = out.lines().last().unwrap().to_string();
    let n: Vec<usize> = last
        .split(|c: char| !c.is_ascii_digit())
        .filter_map(|w| w.parse().ok())
        .collect();
    assert_eq!(n.len(), 3, "{last}");
    (n[0], n[1])
}

#[test]
fn replicates_run_a_wave_at_a_time_and_the_plan_agrees() {
    let sb = Sandbox::new();
    sb.write("p.yaml", STUDY);
    let (total, cached) = planned(&sb);
    assert_eq!(cached, 0);
    // The JSON plan lists every task once, with the same counts.
    let (json, _) = ok_run(&sb, &["plan", "p.yaml", "--json"]);
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    assert_eq!(v["tasks"].as_array().unwrap().len(), total);
    assert_eq!(v["counts"]["total"], total);
    let keys: std::collections::BTreeSet<&str> = v["tasks"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t["key"].as_str().unwrap())
        .collect();
    assert_eq!(keys.len(), total, "a task in two waves");

    let (out, err) = ok_run(&sb, &["run", "p.yaml", "-j", "2"]);
    for wave in [
        "replicate 1 (1 of 4)",
        "replicate 3 (3 of 4)",
        "the report (4 of 4): 1 tasks",
    ] {
        assert!(err.contains(wave), "no `{wave}` in\n{err}");
    }
    let line = format!("{total} tasks: 0 cached, {total} run, 0 failed");
    assert!(out.contains(&line), "no `{line}` in\n{out}");
    assert_eq!(planned(&sb), (total, total));
    let (again, _) = ok_run(&sb, &["run", "p.yaml", "-q"]);
    let line = format!("{total} tasks: {total} cached, 0 run, 0 failed");
    assert!(again.contains(&line), "no `{line}` in\n{again}");

    // A change every replicate shares reruns its tasks in every wave, and the plan says
    // why in the last replicate's as in the first's.
    sb.write("p.yaml", &STUDY.replace("hidden: [8]", "hidden: [9]"));
    let (why, _) = ok_run(&sb, &["plan", "p.yaml", "--why"]);
    let mut explained = 0;
    let mut lines = why.lines().peekable();
    while let Some(l) = lines.next() {
        if l.starts_with("pending") && l.contains("rep-3/") && l.contains("train bc") {
            let mut reason = String::new();
            while let Some(r) = lines.next_if(|r| r.starts_with(' ')) {
                reason.push_str(r);
                reason.push('\n');
            }
            assert!(reason.contains("hidden"), "`{l}` explained as\n{reason}");
            explained += 1;
        }
    }
    assert!(explained > 0, "{why}");
}
