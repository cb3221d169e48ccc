# Hopper-v5 medium data on 2 cores: 50 episodes of the SAC behaviour policy
# pipelines/behavior/hopper-medium.json (D4RL's `medium` kind, made by
# scripts/train-behavior.py), the paper's four BCQ pairs with few gradient steps, FQE
# scores, 10 rollouts a true value. Like hopper-small.yaml, a small stand-in for the
# paper's row (pipelines/paper/hopper-medium.yaml), not the row itself; measured in
# docs/reproduction.md. Needs the Python of scripts/python-env.sh.
name: hopper-medium-small
seed: 1
dataset:
  env: Hopper-v5
  episodes: 50
  max_steps: 1000
  behavior: {policy: behavior/hopper-medium.json}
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
