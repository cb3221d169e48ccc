# expect: 12:18 `1e400` is out of range
name: bad
seed: 1
dataset:
  env: sepsis-pomdp
  trajectories: 40
splits:
  rrs: {repeats: 2, valid_fraction: 0.5}
  cv: [5]
algorithms:
  - algo: bc
    params: {lr: 1e400}
ope: wis
selectors: [one-split, rrs-2, cv-5, oracle]
