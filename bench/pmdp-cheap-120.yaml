# Cheap tasks for --jobs scaling (issue 12): 120 P-MDP pairs on 200 simulated
# Sepsis-POMDP trajectories, 5 RRS splits, exact truth; 3,870 tasks, about 20 s at -j 1.
# Run with bench/jobs_scaling.sh.
name: pmdp-120-cheap
seed: 3
dataset:
  env: sepsis-pomdp
  trajectories: 200
  behavior: {policy: behavior, epsilon: 0.05}
splits:
  rrs: {repeats: 5, valid_fraction: 0.5}
algorithms:
  - algo: pmdp
    grid: {beta: [0, 0.05, 0.1, 0.2, 0.5, 1], temperature: [0.02, 0.05, 0.1, 0.15, 0.2, 0.3, 0.5, 0.7, 1.0, 2.0], ensembles: [3, 5]}
ope: wis
selectors: [one-split, rrs-5, oracle]
truth: exact
