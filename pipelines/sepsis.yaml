# The embedded default: Sepsis-POMDP, 1000 behaviour trajectories, 36 AH pairs over seven
# algorithms, every selection method of the paper, on 3 replicate datasets so that the
# summary can say which differences between methods are outside dataset and training noise
# (issue 24). A second run reads everything from the cache.
name: sepsis-pomdp-1000
seed: 7
replicates: 3
dataset:
  env: sepsis-pomdp
  trajectories: 1000
  behavior: {policy: behavior, epsilon: 0.05}
splits:
  rrs: {repeats: 5, valid_fraction: 0.5}
  cv: [2, 5]
algorithms:
  - algo: pmdp
    grid: {beta: [0, 0.1, 0.5], temperature: [0.05, 0.1, 0.2], ensembles: [3, 7]}
  - algo: bc
    grid: {hidden: [[32, 32], [64, 64]], safety: [0, 0.01, 0.05]}
    params: {epochs: 15}
  - algo: bcq
    grid: {hidden: [32, 64], threshold: [0.1, 0.5]}
    params: {epochs: 15}
  - algo: mbsqi
    grid: {beta: [1, 4]}
    params: {hidden: 32, epochs: 15}
  - algo: bc_mini_pois
    grid: {ess_penalty: [0, 0.05]}
    params: {hidden: [32, 32], epochs: 15}
  - algo: bc_pois
    params: {hidden: [32, 32], epochs: 15}
  - algo: mopo
    grid: {lambda: [0, 0.1, 0.2]}
ope: wis
selectors: [one-split, bca, cv-2, cv-5, nested-cv-5, rrs-2, rrs-5, oracle]
truth: exact
