# Issue 23 item 9: the pipeline bench/continuous_compare.sh times against the plain d3rlpy
# loop of bench/continuous_loop.py. hopper-small's shape, smaller: 40 episodes of uniform
# random actions, BCQ [64, 64] at two learning rates, 200 gradient steps, FQE of 200 steps,
# 3 RRS halves, 10 rollouts a true value, and only the selectors the plain loop does too.
name: continuous-small
seed: 1
dataset:
  env: Hopper-v5
  episodes: 40
  max_steps: 1000
splits:
  rrs: {repeats: 3, pool: splits}   # no swaps: the plain loop trains none
algorithms:
  - algo: d3rlpy-bcq
    grid: {hidden: [[64, 64]], lr: [1.0e-3, 1.0e-4]}
    params: {steps: 200, action_samples: 10}
ope: fqe
fqe: {steps: 200}
truth: {rollouts: 10}
selectors: [one-split, rrs-3, oracle]
