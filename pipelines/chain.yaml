# Theorem 1's chain MDP: 6 states, start in s1, 6 decisions, R(s1) = 1/6, R(s6) = 201.
# A_h plans h steps ahead on the MLE model of the training data; only h = 6 finds the
# always-up policy, and only if the training half holds an all-up trajectory. With 200
# uniform-behaviour episodes (about 3 all-up ones), a single 50/50 split misses them
# with noticeable probability; averaging over 5 RRS splits does not.
name: chain
seed: 0

dataset:
  env: chain
  trajectories: 200
  behavior: {policy: uniform}

truth: exact

algorithms:
  - algo: horizon
    grid:
      h: [1, 2, 3, 4, 5, 6]

splits:
  rrs: {repeats: 5, valid_fraction: 0.5}
  cv: [2, 5]

ope: wis

selectors: [one-split, bca, cv-2, cv-5, nested-cv-5, rrs-2, rrs-5, oracle]
