//! The pipeline files we ship plan cleanly and hold the grids they claim.

use std::collections::HashSet;

use serde_json::Value;

use super::util::{Sandbox, text};

fn plan(file: &str) -> Value {
    let sb = Sandbox::new();
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(file);
    let out = sb.run(&["plan", path.to_str().unwrap(), "--json"]);
    assert_eq!(out.status.code(), Some(0), "{file}: {}", text(&out).1);
    serde_json::from_str(&text(&out).0).unwrap()
}

/// (AH pairs, train tasks) of a plan.
fn counts(plan: &Value) -> (usize, usize) {
    let tasks = plan["tasks"].as_array().unwrap();
    let trains: Vec<&Value> = tasks.iter().filter(|t| t["stage"] == "train").collect();
    let ahs: HashSet<&str> = trains.iter().map(|t| t["ah"].as_str().unwrap()).collect();
    (ahs.len(), trains.len())
}

#[test]
fn shipped_pipelines_hold_the_papers_grids() {
    // (file, AH pairs, RRS repeats K, extra CV folds M, retrain seeds R, replicates N):
    // train tasks = N x H x (2K + M + R), the halves of every split (the figure pool holds
    // their swaps), the CV folds and R all-data trainings of every AH (for the oracle).
    for (file, h, k, m, r, n) in [
        ("pipelines/paper/sepsis-pomdp-1000.yaml", 540, 10, 5, 4, 10),
        ("pipelines/paper/sepsis-pomdp-200.yaml", 540, 10, 5, 3, 1),
        ("pipelines/paper/sepsis-pomdp-5000.yaml", 148, 10, 5, 3, 1),
        ("pipelines/paper/sepsis-mdp-200.yaml", 459, 10, 5, 4, 10),
        ("pipelines/paper/tutorbot-200.yaml", 270, 10, 5, 4, 10),
        ("pipelines/chain.yaml", 6, 1000, 0, 1, 10),
        ("pipelines/sepsis.yaml", 36, 5, 5, 1, 3),
    ] {
        let p = plan(file);
        assert_eq!(counts(&p), (h, n * h * (2 * k + m + r)), "{file}");
    }
}

/// The continuous paper pipelines hold the paper's D4RL shape (4 BCQ pairs, 10 RRS splits,
/// CV-2 and CV-5, 3 retrain seeds) and plan without running anything; they need the
/// interpreter only for the load-time probe.
#[test]
fn shipped_continuous_pipelines_hold_the_papers_shape() {
    let Some(py) = super::continuous::python() else {
        return;
    };
    for file in [
        "pipelines/paper/hopper-random.yaml",
        "pipelines/paper/hopper-medium.yaml",
        "pipelines/paper/hopper-medium-expert.yaml",
        "pipelines/paper/halfcheetah-random.yaml",
    ] {
        let sb = Sandbox::new();
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(file);
        let out = super::continuous::run(&sb, &py, &["plan", path.to_str().unwrap(), "--json"]);
        assert_eq!(out.status.code(), Some(0), "{file}: {}", text(&out).1);
        let plan: Value = serde_json::from_str(&text(&out).0).unwrap();
        let tasks = plan["tasks"].as_array().unwrap();
        let trains: Vec<&Value> = tasks.iter().filter(|t| t["stage"] == "gym-train").collect();
        let ahs: HashSet<&str> = trains.iter().map(|t| t["ah"].as_str().unwrap()).collect();
        // 4 pairs x (2 x 10 halves + 5 folds + 3 all-data seeds).
        assert_eq!(
            (ahs.len(), trains.len()),
            (4, 4 * (2 * 10 + 5 + 3)),
            "{file}"
        );
        // Nothing is computed at plan time; only a file read at load time (the behaviour
        // policy) is recorded, as its bytes are.
        assert!(
            tasks
                .iter()
                .all(|t| t["status"] == "pending" || t["stage"] == "file"),
            "{file}"
        );
    }
}
