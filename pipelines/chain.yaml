# Theorem 1's chain MDP (paper appendix, proof of Theorem 1): 6 states, start in s1, 6
# decisions, R(s1) = 1/6, R(s6) = 201. A_h plans h steps ahead on the MLE model of its
# training data; only h = 6 finds the always-up policy, and only if its training half holds
# an all-up episode (tau_h); its value is only seen if the validation half holds one too.
#
# The theorem's dataset: 200 uniform-behaviour episodes of which exactly 3 are tau_h. A
# 50/50 split then leaves all 3 on one side with probability 2 * (100/200)(99/199)(98/198)
# = 0.246: the failure rate of one split. `methods.csv` reports it per method
# (`split_failure`: no drawn split holds tau_h on both sides) beside `p_best` (the fraction
# of draws deploying a pair as good as the oracle's), with ties between the horizons that
# learned the same policy drawn at random. Averaging over K splits lowers both.
#
# The failure rate of one split is counted over all the splits built (`pool_failure`: the
# fraction of them that fail): 10 datasets x 1000 splits give a standard error of
# sqrt(0.246 x 0.754 / 10,000) = 0.0043, and `.ci/run` allows 4 of them.
name: chain
seed: 0

dataset:
  env: chain
  trajectories: 200
  behavior: {policy: uniform}
  optimal_episodes: 3

replicates: 10

truth: exact

algorithms:
  - algo: horizon
    grid:
      h: [1, 2, 3, 4, 5, 6]

splits:
  rrs: {repeats: 1000, valid_fraction: 0.5}

figure: {draws: 5000}

ope: wis

selectors: [one-split, cv-2, rrs-2, rrs-5, oracle]
