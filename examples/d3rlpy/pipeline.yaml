# d3rlpy's BCQ trained by your own script (train.py) through `command`, on a small Hopper
# dataset: flow splits, scores each policy by FQE, rolls the retrained choice out and
# reports, as for its built-in d3rlpy-bcq. Needs scripts/python-env.sh; a few minutes on
# 2 cores (`flow run examples/d3rlpy/pipeline.yaml`).
name: d3rlpy-command
seed: 1
dataset: {env: Hopper-v5, episodes: 20, max_steps: 100}
splits: {rrs: {repeats: 2, pool: splits}}
algorithms:
  - algo: command
    params:
      command: >-
        {python} {script} --train {train} --policy {policy} --seed {seed32}
        --threads {threads} --steps {steps} --width {width} --lr {lr}
      script: train.py
      steps: 100
      lr: 0.001
    grid: {width: [16, 64]}
ope: fqe
fqe: {steps: 100, hidden: [64, 64], batch: 64}
truth: {rollouts: 3}
selectors: [one-split, rrs-2, oracle]
