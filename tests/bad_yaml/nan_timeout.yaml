# expect: 12:40 `.nan` is not a number
name: bad
seed: 1
dataset:
  env: sepsis-pomdp
  trajectories: 40
splits:
  rrs: {repeats: 2, valid_fraction: 0.5}
  cv: [5]
algorithms:
  - algo: command
    params: {command: "true", timeout: .nan}
ope: wis
selectors: [one-split, rrs-2, cv-5, oracle]
