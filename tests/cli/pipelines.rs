//! Small Sepsis pipelines for the end-to-end tests.

/// Three algorithms, 3 RRS splits, 5-fold CV, every selector: a few seconds of work.
pub const SMALL: &str = "name: small
seed: 11
dataset:
  env: sepsis-pomdp
  trajectories: 120
  behavior: {policy: behavior, epsilon: 0.05}
splits:
  rrs: {repeats: 3, valid_fraction: 0.5}
  cv: [2, 5]
algorithms:
  - algo: pmdp
    grid: {beta: [0, 0.5]}
  - algo: bc
    grid: {epochs: [1, 2]}
    params: {hidden: [16, 16]}
  - algo: bcq
    params: {hidden: [16, 16], epochs: 1}
ope: wis
selectors: [one-split, bca, cv-2, cv-5, nested-cv-3, rrs-2, rrs-3, oracle]
truth: exact
";

/// Selectors of [`SMALL`], in file order.
pub const SMALL_SELECTORS: [&str; 8] = [
    "one-split",
    "bca",
    "cv-2",
    "cv-5",
    "nested-cv-3",
    "rrs-2",
    "rrs-3",
    "oracle",
];

/// AH pairs in [`SMALL`].
pub const SMALL_AHS: usize = 5;
/// RRS repeats in [`SMALL`].
pub const SMALL_K: usize = 3;

/// More training work, so a run lasts long enough to be killed at several points.
pub fn longer() -> String {
    SMALL
        .replace("name: small", "name: longer")
        .replace("trajectories: 120", "trajectories: 300")
        .replace("grid: {epochs: [1, 2]}", "grid: {epochs: [4, 6, 8]}")
}
