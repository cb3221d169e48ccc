# Cheap tasks for --jobs scaling (issue 12): 540 P-MDP pairs on 200 simulated
# Sepsis-POMDP trajectories, 5 RRS splits, exact truth; 17,310 tasks, about 100 s at -j 1.
# Run with bench/jobs_scaling.sh.
name: pmdp-540-cheap
seed: 3
dataset:
  env: sepsis-pomdp
  trajectories: 200
  behavior: {policy: behavior, epsilon: 0.05}
splits:
  rrs: {repeats: 5, valid_fraction: 0.5}
algorithms:
  - algo: pmdp
    grid: {beta: [0, 0.05, 0.1, 0.2, 0.5, 1], temperature: [0.02, 0.05, 0.1, 0.15, 0.2, 0.3, 0.5, 0.7, 1.0, 2.0], ensembles: [1, 2, 3, 4, 5, 6, 7, 8, 9]}
ope: wis
selectors: [one-split, rrs-5, oracle]
truth: exact
