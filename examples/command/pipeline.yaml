# Your own algorithm next to built-in ones. Run from any folder, e.g.
#   flow run examples/command/pipeline.yaml
# `script` is relative to this file's folder. flow records its bytes in the cache (editing
# train.py retrains), copies it into each task's work folder and runs the command there.
name: command-example
seed: 1
dataset: {env: sepsis-pomdp, trajectories: 300}
splits: {rrs: {repeats: 3, valid_fraction: 0.5}}
algorithms:
  - algo: command
    params:
      command: python3 {script} --train {train} --policy {policy} --smoothing {smoothing} --seed {seed}
      script: train.py
      timeout: 600
    grid: {smoothing: [0.0, 1.0]}
  - algo: pmdp
ope: wis
selectors: [one-split, rrs-3, oracle]
