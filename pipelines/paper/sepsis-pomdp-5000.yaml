# Sepsis-POMDP, N=5000 patients: the paper's 148 AH pairs (Table "domain-details":
# BC, POIS, BCQ, MBS-QI, pMDP; 148 = BC 27 + POIS 81 + the N=5000 tables' extra grids
# BCQ 6 + MBS-QI 18 + P-MDP 16). The count only adds up if the N=5000 run used the extra
# grids of BCQ, MBS-QI and P-MDP *instead of* their N=200/1000 grids, so that is what is
# written here.
#
# Left out / not expressible:
# - MOPO: listed in the table, but the text says "We did not evaluate it for Sepsis-POMDP
#   N=5000" (and the count of 148 has no room for it).
# - "VAE Latent Dim 512" of the BCQ and MBS-QI N=5000 tables: our BCQ/MBS-QI have no
#   separate latent-width parameter (the imitation network uses `hidden`), so it is not set.
# Train tasks: 148 x (2 x 10 + 5 + 3) = 4144 (20 halves, 5 folds, 3 all-data seeds).
name: paper-sepsis-pomdp-5000
seed: 0

dataset:
  env: sepsis-pomdp
  trajectories: 5000
  behavior: {policy: behavior, epsilon: 0.05}

truth: exact

algorithms:
  # BC: 27 (same table as N=200, 1000)
  - algo: bc
    grid:
      hidden: [[32, 32], [64, 64], [128, 128]]
      epochs: [15, 20, 25]
      safety: [0, 0.01, 0.05]
  # POIS: 81 (same table as N=200, 1000)
  - algo: pois
    grid:
      hidden: [[32, 32], [64, 64], [128, 128]]
      epochs: [15, 20, 25]
      safety: [0, 0.01, 0.05]
      ess_penalty: [0, 0.01, 0.05]
  # BCQ, N=5000 table: 3 x 2 = 6
  - algo: bcq
    params: {epochs: 25}
    grid:
      hidden: [[256, 256], [512, 512], [1024, 1024]]
      threshold: [0.3, 0.4]
  # MBS-QI, N=5000 table: 3 x 2 x 3 = 18
  - algo: mbsqi
    params: {epochs: 25}
    grid:
      hidden: [[256, 256], [512, 512], [1024, 1024]]
      threshold: [0.3, 0.4]
      beta: [1.0, 2.0, 4.0]
  # P-MDP, N=5000 table: 2 x 2 x 2 x 2 = 16
  - algo: pmdp
    grid:
      iterations: [20000, 40000]
      beta: [0.05, 0.1]
      ensembles: [15, 25]
      temperature: [0.01, 0.05]

splits:
  # The paper's figure procedure trains every AH pair on 10 RRS splits and their swaps;
  # rrs-2/rrs-5/nested-cv-5 read the first 2/5 of them.
  rrs: {repeats: 10, valid_fraction: 0.5}
  cv: [2, 5]

ope: wis

selectors: [one-split, bca, bvft-pi-x-fqe, bvft-pi-plus-fqe, cv-2, cv-5, nested-cv-5, rrs-2, rrs-5, oracle]

# Each AH pair is trained 3 times on all data; the deployed value is the mean (issue 10).
retrain: {seeds: 3}
