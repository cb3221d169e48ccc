# Issue 24 item 2b: the study's sepsis-mdp-200 grid (pipelines/paper/sepsis-mdp-200.yaml: the same
# pairs, data, splits, seeds, selectors, 4 retrain seeds and 10 replicates) with ONE change:
# BCQ and MBS-QI deployed as softmax(Q) at temperature 0.01 (`export: {softmax: 0.01}`,
# stages/src/algo/q_export.rs). The temperatures 0.01, 0.1 and 1 were fixed before any run
# (docs/level-gap/README.md section 2). Run one replicate on the cache of that replicate's
# study slice, so only BCQ, MBS-QI and what reads them train:
#   flow run docs/level-gap/mdp-200-softmax-0.01.yaml --replicates R-R --cache <the slice's cache> --out docs/level-gap
# Results and the replicate used: docs/level-gap/README.md.
name: level-gap-mdp-200-softmax-0.01
seed: 0

dataset:
  env: sepsis-mdp
  trajectories: 200
  behavior: {policy: behavior, epsilon: 0.05}
  # The authors' file instead, with the same truth:
  #   csv: ../../../shared/reference/ssr-data/marginalized_sepsis_200_w_noise_05_full_states.csv
  #   format: ssr-sepsis-full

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
    params: {export: {softmax: 0.01}}
    grid:
      hidden: [32, 64, 128]
      epochs: [15, 20, 25]
      threshold: [0.1, 0.3, 0.5]
  # MBS-QI: 3 x 3 x 3 x 3 = 81
  - algo: mbsqi
    params: {export: {softmax: 0.01}}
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

splits:
  # The paper's figure procedure trains every AH pair on 10 RRS splits and their swaps;
  # rrs-2/rrs-5/nested-cv-5 read the first 2/5 of them.
  rrs: {repeats: 10, valid_fraction: 0.5}
  cv: [2, 5]

ope: wis

selectors: [one-split, bca, bvft-pi-x-fqe, bvft-pi-plus-fqe, cv-2, cv-5, nested-cv-5, rrs-2, rrs-5, oracle]

# Each AH pair is trained 4 times on all data; the deployed value is the mean (issue 10),
# and the oracle picks on seeds 1-2 and reports on seeds 3-4 (cross-fitted, issue 24).
retrain: {seeds: 4}

# The replicate study (issue 24): 10 datasets, each with its own splits and trainings.
# One replicate is about a quarter of an hour of 2 cores (README "Replicates in
# sittings"); run them in slices, `flow run FILE --replicates 1-3` and so on, each writing
# results/<name>.replicates-A-B/, and join them with `flow combine FILE`.
replicates: 10
