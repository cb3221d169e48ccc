# expect: 12:17 `.inf` is infinite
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
    grid: {lr: [.inf]}
ope: wis
selectors: [one-split, rrs-2, cv-5, oracle]
