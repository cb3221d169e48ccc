# Sepsis-MDP (1440 full states observed), N=200, a small grid over the paper's algorithms:
# the run whose deployed policies bench/authors_sepsis_eval.py evaluates with the authors'
# simulator (docs/reproduction.md, "The Sepsis truth, checked with the authors' simulator").
name: authors-sepsis-mdp-200
seed: 7
dataset:
  env: sepsis-mdp
  trajectories: 200
  behavior: {policy: behavior, epsilon: 0.05}
splits:
  rrs: {repeats: 5, valid_fraction: 0.5}
  cv: [2, 5]
algorithms:
  - algo: pmdp
    grid: {beta: [0, 0.5], temperature: [0.05, 0.2]}
    params: {ensembles: 3}
  - algo: bc
    grid: {safety: [0, 0.05]}
    params: {hidden: [32, 32], epochs: 15}
  - algo: bcq
    grid: {threshold: [0.1, 0.5]}
    params: {hidden: 32, epochs: 15}
  - algo: mbsqi
    grid: {beta: [1, 4]}
    params: {hidden: 32, epochs: 15}
  - algo: pois
    grid: {ess_penalty: [0, 0.05]}
    params: {hidden: [32, 32], epochs: 15}
  - algo: bc_pois
    params: {hidden: [32, 32], epochs: 15}
ope: wis
selectors: [one-split, bca, cv-2, cv-5, nested-cv-5, rrs-2, rrs-5, oracle]
truth: exact
