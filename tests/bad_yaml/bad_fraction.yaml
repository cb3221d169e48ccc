# expect: 8:37 strictly between
name: bad
seed: 1
dataset:
  env: sepsis-pomdp
  trajectories: 40
splits:
  rrs: {repeats: 2, valid_fraction: 1.5}
  cv: [5]
algorithms:
  - algo: pmdp
    grid: {beta: [0, 0.1]}
ope: wis
selectors: [one-split, rrs-2, cv-5, oracle]