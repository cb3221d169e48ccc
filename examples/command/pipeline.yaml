# Your own algorithm next to built-in ones. Run from the repository root:
#   flow run examples/command/pipeline.yaml
name: command-example
seed: 1
dataset: {env: sepsis-pomdp, trajectories: 300}
splits: {rrs: {repeats: 3, valid_fraction: 0.5}}
algorithms:
  - algo: command
    params:
      command: python3 {script} --train {train} --policy {policy} --smoothing {smoothing} --seed {seed}
      script: examples/command/train.py
    grid: {smoothing: [0.0, 1.0]}
  - algo: pmdp
ope: wis
selectors: [one-split, rrs-3, oracle]
