# Issue 24 item 2(b): how the deployed form of a trained Q network moves BCQ's and MBS-QI's
# true values on Sepsis-POMDP N=1000 (the paper grid's 27 BCQ and 81 MBS-QI pairs, each
# exported greedy, as flow's default, and as a softmax over Q at three temperatures). Only
# the all-data trainings matter here (3 retrain seeds each, their mean true value per pair);
# the one RRS split exists because a pipeline needs one. No selection is made on these
# values: the experiment measures levels against the paper's (docs/level-gap/README.md).
name: level-gap-export-pomdp-1000
seed: 0
dataset:
  env: sepsis-pomdp
  trajectories: 1000
  behavior: {policy: behavior, epsilon: 0.05}
truth: exact
algorithms:
  - algo: bcq
    grid:
      hidden: [32, 64, 128]
      epochs: [15, 20, 25]
      threshold: [0.1, 0.3, 0.5]
      export: [greedy, {softmax: 0.01}, {softmax: 0.1}, {softmax: 1.0}]
  - algo: mbsqi
    grid:
      hidden: [32, 64, 128]
      epochs: [15, 20, 25]
      threshold: [0.1, 0.3, 0.5]
      beta: [1.0, 2.0, 4.0]
      export: [greedy, {softmax: 0.01}, {softmax: 0.1}, {softmax: 1.0}]
splits:
  rrs: {repeats: 1, valid_fraction: 0.5}
ope: wis
selectors: [oracle]
retrain: {seeds: 3}
