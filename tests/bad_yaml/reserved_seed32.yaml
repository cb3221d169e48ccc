# expect: 12:56 `seed32` is a placeholder flow fills itself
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
    params: {command: "train --seed {seed32}", seed32: 7}
ope: wis
selectors: [one-split, rrs-2, cv-5, oracle]
