# D4RL Hopper, medium: 500 episodes of Hopper-v5 under the behaviour policy
# pipelines/behavior/hopper-medium.json, a SAC actor trained online by
# scripts/train-behavior.py (seed 0) for 80,000 steps: a mean return of 955 (episodes of
# about 300 steps), 0.30 of the same run's expert (hopper-expert.json, 3,148); its learning
# curve is beside it in hopper-medium.curve.tsv. It acts deterministically. D4RL's hopper-medium came from an
# early-stopped SAC policy too. Cluster scale (docs/reproduction.md).
name: paper-hopper-medium
seed: 0
dataset:
  env: Hopper-v5
  episodes: 500
  max_steps: 1000
  behavior: {policy: ../behavior/hopper-medium.json}
splits:
  # The paper's figure procedure: 10 RRS splits and their swaps; rrs-2/rrs-5 read the
  # first 2/5 of them.
  rrs: {repeats: 10, valid_fraction: 0.5}
  cv: [2, 5]
algorithms:
  # The paper's 4 BCQ pairs (appendix "D4RL-Hopper Experiment Details": policy sizes
  # [512,512] and [64,64], policy learning rates 1e-3 and 1e-4). The paper does not give
  # the number of gradient steps; 50,000 is our choice (d3rlpy's own D4RL runs use
  # 500,000-1,000,000), and action_samples is d3rlpy's default.
  - algo: d3rlpy-bcq
    grid: {hidden: [[512, 512], [64, 64]], lr: [1.0e-3, 1.0e-4]}
    params: {steps: 50000}
  # CQL and AWAC with the appendix's grids. The paper's RRS and CV rows select among BCQ's
  # 4 pairs only; CQL and AWAC entered its BVFT "pi x FQE" column, which flow does not have
  # yet (issue 24). Uncomment to select among all 12:
  # - algo: d3rlpy-cql
  #   grid: {hidden: [[256, 256, 256], [64, 64, 64]], lr: [1.0e-3, 1.0e-4]}
  #   params: {steps: 50000}
  # - algo: d3rlpy-awac
  #   grid: {hidden: [[256, 256, 256, 256], [64, 64, 64, 64]], lr: [1.0e-3, 1.0e-4]}
  #   params: {steps: 50000}
ope: fqe
# FQE, "the OPE for continuous action domains"; the paper does not give its settings
# either (see docs/reproduction.md). d3rlpy's FQE defaults but for the step count.
fqe: {steps: 50000, lr: 1.0e-4, hidden: [256, 256], batch: 100, gamma: 0.99}
truth: {rollouts: 10}
selectors: [one-split, bca, cv-2, cv-5, nested-cv-5, rrs-2, rrs-5, oracle]
retrain: {seeds: 3}
