# expect: 10:13 lists no algorithm
name: bad
seed: 1
dataset:
  env: sepsis-pomdp
  trajectories: 40
splits:
  rrs: {repeats: 2, valid_fraction: 0.5}
  cv: [5]
algorithms: []
ope: wis
selectors: [one-split, rrs-2, cv-5, oracle]