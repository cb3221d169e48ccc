# Sepsis-POMDP, N=1000 patients: the paper's 540 AH pairs (appendix "Sepsis-POMDP and
# Sepsis-MDP Experiment Details"; BC 27, BCQ 27, MBS-QI 81, POIS 81, BC+POIS 81,
# BC+mini-POIS 81, P-MDP 81, MOPO 81). Data: 1000 trajectories simulated from the
# marginalised epsilon-optimal behaviour policy (epsilon 0.05), as in the authors'
# marginalized_sepsis_1000_w_noise_05.csv. Truth: exact value on the simulator's model.
# Notes on our implementations (stages/src/algo/): MOPO is tabular here, so its `hidden`
# dimension does not change the trained policy's distribution (81 pairs, 27 distinct
# settings); P-MDP's value iteration stops at convergence, usually well before the
# grid's 1000 sweeps, so `iterations` rarely matters. Both are kept to match the count.
# Train tasks per replicate: 540 x (2 x 10 + 5 + 4) = 15660 (20 halves, 5 folds, 4 all-data seeds).
name: paper-sepsis-pomdp-1000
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
    grid:
      hidden: [32, 64, 128]
      epochs: [15, 20, 25]
      threshold: [0.1, 0.3, 0.5]
  # MBS-QI: 3 x 3 x 3 x 3 = 81
  - algo: mbsqi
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

selectors: [one-split, bca, bvft-pi-x-fqe, bvft-pi-plus-fqe, cv-2, cv-5, nested-cv-5, rrs-2, rrs-5, oracle]

# Each AH pair is trained 4 times on all data; the deployed value is the mean (issue 10),
# and the oracle picks on seeds 1-2 and reports on seeds 3-4 (cross-fitted, issue 24).
retrain: {seeds: 4}

# The replicate study (issue 24): 10 datasets, each with its own splits and trainings.
# One replicate is about a quarter of an hour of 2 cores (README "Replicates in
# sittings"); run them in slices, `flow run FILE --replicates 1-3` and so on, each writing
# results/<name>.replicates-A-B/, and join them with `flow combine FILE`.
replicates: 10
