//! The figure procedure through the binary: one pool for every method, retrain seeds shared
//! with the oracle, replicates with paired intervals, and Theorem 1 on the chain.

use std::collections::BTreeMap;

use super::pipelines::SMALL;
use super::run::ok_run;
use super::util::Sandbox;

/// `methods.csv` of a run: selector -> column -> cell.
fn methods(sb: &Sandbox, name: &str) -> BTreeMap<String, BTreeMap<String, String>> {
    let path = sb.path().join("results").join(name).join("methods.csv");
    let mut rdr = csv::Reader::from_path(&path).unwrap();
    let header: Vec<String> = rdr.headers().unwrap().iter().map(String::from).collect();
    rdr.records()
        .map(|r| {
            let r = r.unwrap();
            let row: BTreeMap<String, String> = header
                .iter()
                .cloned()
                .zip(r.iter().map(String::from))
                .collect();
            (row["selector"].clone(), row)
        })
        .collect()
}

fn f(m: &BTreeMap<String, BTreeMap<String, String>>, sel: &str, col: &str) -> f64 {
    m[sel][col]
        .parse()
        .unwrap_or_else(|_| panic!("{sel}.{col} = {:?}", m[sel][col]))
}

fn csv_rows(sb: &Sandbox, name: &str, file: &str) -> Vec<csv::StringRecord> {
    let path = sb.path().join("results").join(name).join(file);
    csv::Reader::from_path(&path)
        .unwrap()
        .records()
        .map(Result::unwrap)
        .collect()
}

#[test]
fn the_pool_and_one_splits_figures_do_not_change_with_the_selector_list() {
    let sb = Sandbox::new();
    let few = SMALL.replace("name: small", "name: few").replace(
        "selectors: [one-split, bca, cv-2, cv-5, nested-cv-3, rrs-2, rrs-3, oracle]",
        "selectors: [one-split, rrs-2]",
    );
    sb.write("few.yaml", &few);
    sb.write("all.yaml", SMALL);
    ok_run(&sb, &["run", "few.yaml", "-j", "2"]);
    // The second pipeline adds selectors only: every training is the first one's.
    let plan = String::from_utf8_lossy(&sb.run(&["plan", "all.yaml"]).stdout).to_string();
    let pending_trains = plan
        .lines()
        .filter(|l| l.starts_with("pending") && l.split_whitespace().nth(2) == Some("train"))
        .count();
    assert_eq!(pending_trains, 0, "{plan}");
    ok_run(&sb, &["run", "all.yaml", "-j", "2"]);
    let (a, b) = (methods(&sb, "few"), methods(&sb, "small"));
    for sel in ["one-split", "rrs-2"] {
        for col in ["resampled_mean", "resampled_se", "p_best", "split_failure"] {
            assert_eq!(a[sel][col], b[sel][col], "{sel}.{col}");
        }
        assert_eq!(a[sel]["draws"], "500", "{sel} is drawn");
    }
    // rrs-3 with 3 splits is drawn from the 6 halves; cv-5 and oracle are not drawn.
    assert_eq!(b["rrs-3"]["draws"], "500");
    assert_eq!(b["bca"]["draws"], "500");
    assert_eq!(b["cv-5"]["draws"], "1");
    assert_eq!(b["oracle"]["p_best"], "1");
    let draws = csv_rows(&sb, "small", "draws.csv");
    assert_eq!(
        draws.iter().filter(|r| &r[1] == "one-split").count(),
        500,
        "every draw is listed"
    );
    let heat = csv_rows(&sb, "small", "heatmap.csv");
    let ks: std::collections::BTreeSet<&str> = heat.iter().map(|r| &r[1]).collect();
    assert_eq!(
        ks.into_iter().collect::<Vec<_>>(),
        ["1", "2", "5"],
        "K <= 6 halves"
    );
    let scores = std::fs::read_to_string(sb.path().join("results/small/scores.csv")).unwrap();
    assert!(scores.lines().next().unwrap().ends_with(",ess,replicate"));
}

#[test]
fn rrs_5_is_drawn_when_ten_splits_exist() {
    let sb = Sandbox::new();
    let p = SMALL
        .replace("name: small", "name: ten")
        .replace("repeats: 3", "repeats: 10")
        .replace("trajectories: 120", "trajectories: 60")
        .replace(
            "selectors: [one-split, bca, cv-2, cv-5, nested-cv-3, rrs-2, rrs-3, oracle]",
            "selectors: [rrs-5, nested-cv-5, oracle]",
        )
        .replace("  cv: [2, 5]\n", "")
        .replace("    grid: {epochs: [1, 2]}\n", "")
        .replace(
            "  - algo: bcq\n    params: {hidden: [16, 16], epochs: 1}\n",
            "",
        );
    sb.write("p.yaml", &p);
    ok_run(&sb, &["run", "p.yaml", "-j", "2"]);
    let m = methods(&sb, "ten");
    assert_eq!(m["rrs-5"]["draws"], "500");
    assert_eq!(m["nested-cv-5"]["draws"], "500");
    // methods.csv summarises draws.csv: the mean of the listed draws, inside their range.
    let values: Vec<f64> = csv_rows(&sb, "ten", "draws.csv")
        .iter()
        .filter(|r| &r[1] == "rrs-5")
        .map(|r| r[4].parse().unwrap())
        .collect();
    assert_eq!(values.len(), 500);
    let mean = values.iter().sum::<f64>() / values.len() as f64;
    assert!((f(&m, "rrs-5", "resampled_mean") - mean).abs() < 1e-9);
    let (min, max) = values
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
            (a.min(x), b.max(x))
        });
    let (lo, hi) = (
        f(&m, "rrs-5", "resampled_p05"),
        f(&m, "rrs-5", "resampled_p95"),
    );
    assert!(min <= lo && lo <= hi && hi <= max, "{min} {lo} {hi} {max}");
}

#[test]
fn retrain_seeds_are_trained_once_and_shared_with_the_oracle() {
    let sb = Sandbox::new();
    let p = SMALL
        .replace("name: small", "name: seeds")
        .replace("truth: exact", "truth: exact\nretrain: {seeds: 3}");
    sb.write("p.yaml", &p);
    ok_run(&sb, &["run", "p.yaml", "-j", "2"]);
    let sel: serde_json::Value = serde_json::from_slice(
        &std::fs::read(sb.path().join("results/seeds/selection.json")).unwrap(),
    )
    .unwrap();
    for (name, s) in sel.as_object().unwrap() {
        let v = s["true_values"].as_array().unwrap();
        assert_eq!(v.len(), 3, "{name}: {s}");
        // Every selector reports the mean over the 3 seeds; the cross-fitted oracle (issue
        // 24) the mean over seeds 2 and 3, which its pick (on seed 1) did not see.
        let reported = if name == "oracle" { &v[1..] } else { &v[..] };
        let mean =
            reported.iter().map(|x| x.as_f64().unwrap()).sum::<f64>() / reported.len() as f64;
        assert!(
            (mean - s["true_value"].as_f64().unwrap()).abs() < 1e-12,
            "{name}: {s}"
        );
    }
    // The all-data trainings: 5 pairs x 3 seeds, planned up front; the retrain stage finds
    // every one of them in the cache (no training runs at retrain time).
    let scores = csv_rows(&sb, "seeds", "scores.csv");
    let all: Vec<_> = scores.iter().filter(|r| r[2].starts_with("all")).collect();
    assert_eq!(all.len(), 5 * 3);
    let plan = sb.run(&["plan", "p.yaml"]);
    let text = String::from_utf8_lossy(&plan.stdout).to_string();
    assert!(text.contains(" 0 pending"), "{text}");
    // The oracle picks the pair with the best true value of its seed-1 training (the first
    // half of 3 seeds), the same trainings the score table holds, and reports its mean over
    // seeds 2 and 3 (issue 24: before, the best mean over all three, a winner's curse).
    let seed_1 = all
        .iter()
        .filter(|r| &r[2] == "all")
        .map(|r| (r[0].to_string(), r[6].parse::<f64>().unwrap()));
    let best = seed_1
        .clone()
        .map(|x| x.1)
        .fold(f64::NEG_INFINITY, f64::max);
    let picks: Vec<String> = seed_1.filter(|x| x.1 == best).map(|x| x.0).collect();
    let oracle = sel["oracle"]["ah"].as_str().unwrap();
    assert!(
        picks.iter().any(|p| p == oracle),
        "{oracle} not in {picks:?}"
    );
    let later: Vec<f64> = all
        .iter()
        .filter(|r| &r[0] == oracle && &r[2] != "all")
        .map(|r| r[6].parse::<f64>().unwrap())
        .collect();
    assert_eq!(later.len(), 2);
    let reported = sel["oracle"]["true_value"].as_f64().unwrap();
    assert!((reported - (later[0] + later[1]) / 2.0).abs() < 1e-12);
}

#[test]
fn replicates_give_standard_errors_and_paired_intervals() {
    let sb = Sandbox::new();
    let p = SMALL
        .replace("name: small", "name: reps")
        .replace("trajectories: 120", "trajectories: 60")
        .replace("truth: exact", "truth: exact\nreplicates: 3");
    sb.write("p.yaml", &p);
    ok_run(&sb, &["run", "p.yaml", "-j", "2"]);
    let m = methods(&sb, "reps");
    for sel in ["one-split", "rrs-3", "cv-5"] {
        assert_eq!(m[sel]["replicates"], "3");
        // Three datasets give three different values: a standard error, not a zero.
        assert!(f(&m, sel, "resampled_se") > 0.0, "{sel}");
        assert!(f(&m, sel, "p_best_se") >= 0.0);
        assert!(f(&m, sel, "regret_se") >= 0.0);
    }
    let paired = csv_rows(&sb, "reps", "paired.csv");
    let one = paired
        .iter()
        .find(|r| &r[0] == "rrs-3" && &r[1] == "one-split")
        .expect("rrs-3 against one-split");
    assert_eq!(&one[2], "3");
    let (mean, lo, hi): (f64, f64, f64) = (
        one[3].parse().unwrap(),
        one[5].parse().unwrap(),
        one[6].parse().unwrap(),
    );
    assert!(lo <= mean && mean <= hi);
    // The paired mean is the difference of the two methods' means over replicates.
    let d = f(&m, "rrs-3", "resampled_mean") - f(&m, "one-split", "resampled_mean");
    assert!((d - mean).abs() < 1e-9, "{d} vs {mean}");
    // Three datasets, and replicate 1 is the pipeline without replicates.
    let scores = csv_rows(&sb, "reps", "scores.csv");
    let reps: std::collections::BTreeSet<&str> = scores.iter().map(|r| &r[8]).collect();
    assert_eq!(reps.into_iter().collect::<Vec<_>>(), ["1", "2", "3"]);
    let single = p
        .replace("replicates: 3", "")
        .replace("name: reps", "name: single");
    sb.write("single.yaml", &single);
    let (out, _) = ok_run(&sb, &["run", "single.yaml", "-j", "2"]);
    assert!(out.contains(" 0 failed"), "{out}");
    let s = csv_rows(&sb, "single", "scores.csv");
    let first: Vec<_> = scores.iter().filter(|r| &r[8] == "1").collect();
    assert_eq!(s.len(), first.len());
    for (a, b) in s.iter().zip(first) {
        assert_eq!(a, b);
    }
}

/// A smaller Theorem 1 than `pipelines/chain.yaml` (which builds 10 x 1000 splits and is run
/// by `.ci/run`): 150 splits of one dataset with exactly 3 optimal episodes. One split fails
/// with probability 0.246 (standard error here about 0.035); RRS-5 lowers the failure rate
/// and raises the chance of deploying the best pair.
#[test]
fn theorem_1_on_the_chain() {
    let sb = Sandbox::new();
    let p = "name: chain-small
seed: 3
dataset: {env: chain, trajectories: 200, behavior: {policy: uniform}, optimal_episodes: 3}
truth: exact
algorithms:
  - algo: horizon
    grid: {h: [1, 2, 3, 4, 5, 6]}
splits:
  rrs: {repeats: 150}
figure: {draws: 3000}
ope: wis
selectors: [one-split, rrs-5, oracle]
";
    sb.write("p.yaml", p);
    ok_run(&sb, &["run", "p.yaml", "-j", "2"]);
    let m = methods(&sb, "chain-small");
    let fail = f(&m, "one-split", "split_failure");
    assert!((fail - 0.246).abs() < 0.11, "one-split failure {fail}");
    assert!(f(&m, "rrs-5", "split_failure") < fail / 10.0);
    assert!(f(&m, "rrs-5", "p_best") > f(&m, "one-split", "p_best"));
    // A failed split never deploys the best pair but through a tie: p_best >= 1 - failure.
    assert!(f(&m, "one-split", "p_best") >= 1.0 - fail - 1e-9);
    assert!(m["oracle"]["split_failure"].is_empty());
}
