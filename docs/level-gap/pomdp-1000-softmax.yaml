# Issue 24 item 2, the experiment docs/level-gap/README.md section 3 called for: the paper's
# Sepsis-POMDP N=1000 grid (pipelines/paper/sepsis-pomdp-1000.yaml before its replicate study:
# the same 540 pairs, data, splits, seeds and 3 retrain seeds) with ONE change: BCQ and MBS-QI
# deployed as softmax(Q) (`export: {softmax: 1.0}`, stages/src/algo/q_export.rs), everything
# else as the paper's text says (BC's safety mask applied, POIS's objective WIS - lambda/ESS).
# Section 2 measured that this export moves the Q-learners onto the paper's levels and section
# 3 that the authors' BC/POIS recipe moves the whole table below them; this run asks whether
# the deployed form of the Q-learners alone gives the paper's table. The temperature 1 is an
# assumption, not a fit (see pomdp-1000-as-authors.yaml). Results: docs/level-gap/README.md.
name: level-gap-pomdp-1000-softmax
seed: 0

dataset:
  env: sepsis-pomdp
  trajectories: 1000
  behavior: {policy: behavior, epsilon: 0.05}
  # The authors' file instead (same policy, their draw), with the same truth:
  #   csv: ../../../shared/reference/ssr-data/marginalized_sepsis_1000_w_noise_05.csv
  #   format: ssr-sepsis

truth: exact

algorithms:
  # BC: 3 x 3 x 3 = 27
  - algo: bc
    grid:
      hidden: [[32, 32], [64, 64], [128, 128]]
      epochs: [15, 20, 25]
      safety: [0, 0.01, 0.05]
  # BCQ: 3 x 3 x 3 = 27 (the paper's "dimension 32" is two layers of 32)
  - algo: bcq
    params: {export: {softmax: 1.0}}
    grid:
      hidden: [32, 64, 128]
      epochs: [15, 20, 25]
      threshold: [0.1, 0.3, 0.5]
  # MBS-QI: 3 x 3 x 3 x 3 = 81
  - algo: mbsqi
    params: {export: {softmax: 1.0}}
    grid:
      hidden: [32, 64, 128]
      epochs: [15, 20, 25]
      threshold: [0.1, 0.3, 0.5]
      beta: [1.0, 2.0, 4.0]
  # POIS, BC+POIS, BC+mini-POIS (batch of 4 trajectories): 81 each
  - algo: pois
    grid: &pois_grid
      hidden: [[32, 32], [64, 64], [128, 128]]
      epochs: [15, 20, 25]
      safety: [0, 0.01, 0.05]
      ess_penalty: [0, 0.01, 0.05]
  - algo: bc_pois
    grid: *pois_grid
  - algo: bc_mini_pois
    grid: *pois_grid
  # P-MDP: 3 x 3 x 3 x 3 = 81
  - algo: pmdp
    grid:
      iterations: [1000, 5000, 10000]
      beta: [0, 0.1, 0.5]
      ensembles: [3, 5, 7]
      temperature: [0.05, 0.1, 0.2]
  # MOPO: 3 x 3 x 3 x 3 = 81
  - algo: mopo
    grid:
      hidden: [[32, 32], [64, 64], [128, 128]]
      iterations: [1000, 2000, 3000]
      lambda: [0, 0.1, 0.2]
      ensembles: [3, 4, 5]

splits:
  # The paper's figure procedure trains every AH pair on 10 RRS splits and their swaps;
  # rrs-2/rrs-5/nested-cv-5 read the first 2/5 of them.
  rrs: {repeats: 10, valid_fraction: 0.5}
  cv: [2, 5]

ope: wis

selectors: [one-split, bca, cv-2, cv-5, nested-cv-5, rrs-2, rrs-5, oracle]

# Each AH pair is trained 3 times on all data; the deployed value is the mean (issue 10).
retrain: {seeds: 3}
