# TutorBot, N=200 students (uniform random behaviour policy, as in the authors'
# student_200_rand.csv). Algorithms as in the paper's Table "domain-details": BC, POIS,
# BC+POIS, BC+mini-POIS, with the appendix grids (the BC and POIS tables name TutorBot
# N=200): 27 + 81 + 81 + 81 = 270 AH pairs.
#
# The paper reports 81 pairs for TutorBot, which is one POIS-family grid; the appendix
# does not say which algorithms/grid points make up those 81 (the TutorBot section only
# says "We trained BC+POIS, POIS, and BC+mini-POIS"). All four listed grids are kept;
# keep only one POIS-family entry for an 81-pair run.
# Truth: the exact expected return (dynamic programming over TutorBot's finite model;
# issue 24). The authors used the mean return of 1000 simulated students per policy, a
# standard error of 0.015-0.03 per policy: `truth: exact` for theirs.
# Train tasks per replicate: 270 x (2 x 10 + 5 + 4) = 7830 (20 halves, 5 folds, 4 all-data seeds).
name: paper-tutorbot-200
seed: 0

dataset:
  env: tutorbot
  trajectories: 200
  behavior: {policy: uniform}
  # The authors' file instead (then `truth` must be set: exact or {rollouts: N}):
  #   csv: ../../../shared/reference/ssr-data/student_200_rand.csv
  #   format: ssr-tutorbot

truth: exact

algorithms:
  # BC: 27
  - algo: bc
    grid:
      hidden: [[32, 32], [64, 64], [128, 128]]
      epochs: [15, 20, 25]
      safety: [0, 0.01, 0.05]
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
