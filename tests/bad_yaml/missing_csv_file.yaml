# expect: 5:8 cannot read
name: bad
seed: 1
dataset:
  csv: does-not-exist.csv
  format: ssr-sepsis
splits:
  rrs: {repeats: 2, valid_fraction: 0.5}
  cv: [5]
algorithms:
  - algo: pmdp
    grid: {beta: [0, 0.1]}
ope: wis
selectors: [one-split, rrs-2, cv-5, oracle]