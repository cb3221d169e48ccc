# Issue 24 item 2c: MBS-QI's beta as the paper's appendix defines it (a threshold on a state
# VAE's reconstruction loss, `density: vae`, stages/src/algo/state_vae.rs) beside flow's
# visit count (`density: count`, the default), on the paper's Sepsis-POMDP N=1000 data
# (pipelines/paper/sepsis-pomdp-1000.yaml's dataset and seed) and its 81 MBS-QI pairs,
# deployed greedy as in the paper pipeline. Two RRS splits only: the question is the
# all-data policies' true values (ah.csv), not a selection. Results: docs/level-gap/README.md.
name: level-gap-mbsqi-vae-pomdp-1000
seed: 0

dataset:
  env: sepsis-pomdp
  trajectories: 1000
  behavior: {policy: behavior, epsilon: 0.05}

truth: exact

algorithms:
  - algo: mbsqi
    grid: &mbsqi
      hidden: [32, 64, 128]
      epochs: [15, 20, 25]
      threshold: [0.1, 0.3, 0.5]
      beta: [1.0, 2.0, 4.0]
  - algo: mbsqi
    params: {density: vae}
    grid: *mbsqi

splits:
  rrs: {repeats: 2, valid_fraction: 0.5}

ope: wis
selectors: [rrs-2, oracle]
retrain: {seeds: 3}
