# expect: 15:8 no exact model
name: bad
seed: 1
dataset:
  env: tutorbot
  trajectories: 40
splits:
  rrs: {repeats: 2, valid_fraction: 0.5}
  cv: [5]
algorithms:
  - algo: bc
    grid: {epochs: [1]}
ope: wis
selectors: [one-split, rrs-2, cv-5, oracle]
truth: exact