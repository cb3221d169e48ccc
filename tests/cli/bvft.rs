//! The BVFT-FQE selectors end to end: planned, run, selected and reported by the `flow`
//! binary, with their columns in Table *alldomains* and the same choice at any `--jobs`.

use super::run::ok_run;
use super::util::Sandbox;

const BVFT: &str = "name: bvft
seed: 5
dataset:
  env: sepsis-pomdp
  trajectories: 80
  behavior: {policy: behavior, epsilon: 0.05}
splits:
  rrs: {repeats: 2, valid_fraction: 0.5}
algorithms:
  - algo: pmdp
    grid: {beta: [0, 0.5], temperature: [0.05, 1.0]}
  - algo: bc
    grid: {epochs: [1, 2]}
    params: {hidden: [8]}
ope: wis
selectors: [one-split, bvft-pi-x-fqe, bvft-pi-plus-fqe, rrs-2, oracle]
truth: exact
figure: {draws: 20}
";

fn read(sb: &Sandbox, file: &str) -> String {
    std::fs::read_to_string(sb.path().join("results/bvft").join(file)).unwrap()
}

#[test]
fn bvft_selectors_fill_their_alldomains_columns_and_choose_the_same_at_any_jobs() {
    let a = Sandbox::new();
    a.write("p.yaml", BVFT);
    ok_run(&a, &["run", "p.yaml", "--jobs", "1"]);
    let b = Sandbox::new();
    b.write("p.yaml", BVFT);
    ok_run(&b, &["run", "p.yaml", "--jobs", "2"]);

    let methods = read(&a, "methods.csv");
    let listed: Vec<&str> = methods
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap())
        .collect();
    assert_eq!(
        listed,
        [
            "one-split",
            "bvft-pi-x-fqe",
            "bvft-pi-plus-fqe",
            "rrs-2",
            "oracle"
        ],
        "{methods}"
    );
    // Deterministic: the same rows and the same choices whatever the threads.
    assert_eq!(methods, read(&b, "methods.csv"));
    assert_eq!(read(&a, "selection.json"), read(&b, "selection.json"));
    let selection = read(&a, "selection.json");
    for s in ["bvft-pi-x-fqe", "bvft-pi-plus-fqe"] {
        assert!(selection.contains(&format!("\"{s}\"")), "{selection}");
    }

    // Table alldomains: both columns, headed by the selectors' names, with a value.
    let md = read(&a, "report/alldomains.md");
    let header = md.lines().find(|l| l.starts_with("| pipeline")).unwrap();
    let cols: Vec<&str> = header.split('|').map(str::trim).collect();
    let at = |name: &str| cols.iter().position(|c| *c == name).unwrap();
    let (x, plus) = (at("bvft-pi-x-fqe"), at("bvft-pi-plus-fqe"));
    assert!(x < plus && plus < at("cv-2"), "{header}");
    let row = md.lines().find(|l| l.starts_with("| bvft |")).unwrap();
    let cells: Vec<&str> = row.split('|').map(str::trim).collect();
    for i in [x, plus] {
        assert!(
            cells[i].parse::<f64>().is_ok() || cells[i].contains('†'),
            "{row}"
        );
    }
    assert_eq!(md, read(&b, "report/alldomains.md"));
}

/// A gymnasium pipeline has no flow FQE to give BVFT its Q-functions: refused at load,
/// naming the line of the selector, exit 2.
#[test]
fn bvft_on_a_gymnasium_pipeline_is_refused_naming_the_selector() {
    let sb = Sandbox::new();
    sb.write(
        "p.yaml",
        "name: hopper-bvft
seed: 5
dataset: {env: Hopper-v5, episodes: 8, max_steps: 30}
splits: {rrs: {repeats: 2, pool: splits}}
algorithms:
  - algo: d3rlpy-bcq
    params: {steps: 20, batch: 32}
ope: fqe
truth: {rollouts: 2}
selectors: [one-split, bvft-pi-plus-fqe]
",
    );
    let o = sb.run(&["plan", "p.yaml"]);
    let (_, err) = super::util::text(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("p.yaml:10"), "{err}");
    assert!(err.contains("`bvft-pi-plus-fqe` runs on tabular"), "{err}");
}
