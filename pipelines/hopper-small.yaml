# Hopper-v5 on 2 cores: 100 episodes of uniform random actions (D4RL's `random` kind),
# the paper's four BCQ pairs (policy sizes [512,512] and [64,64], learning rates 1e-3 and
# 1e-4) with few gradient steps, FQE scores, 10 rollouts a true value (9 min 35 s cold on 2
# cores, docs/reproduction.md). It needs the Python
# of scripts/python-env.sh. A small stand-in for the paper's D4RL rows, not them: the paper
# trains 500 episodes for far longer (see docs/reproduction.md).
name: hopper-small
seed: 1
dataset:
  env: Hopper-v5
  episodes: 100
  max_steps: 1000
splits:
  rrs: {repeats: 5}
algorithms:
  - algo: d3rlpy-bcq
    grid: {hidden: [[512, 512], [64, 64]], lr: [1.0e-3, 1.0e-4]}
    params: {steps: 300, action_samples: 10}
ope: fqe
fqe: {steps: 300}
truth: {rollouts: 10}
selectors: [one-split, bca, cv-2, nested-cv-2, rrs-2, rrs-5, oracle]
