# expect: 5:8 unknown env `atari`
name: bad
seed: 1
dataset:
  env: atari
  trajectories: 40
splits:
  rrs: {repeats: 2, valid_fraction: 0.5}
  cv: [5]
algorithms:
  - algo: pmdp
    grid: {beta: [0, 0.1]}
ope: wis
selectors: [one-split, rrs-2, cv-5, oracle]