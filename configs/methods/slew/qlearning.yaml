# Q-learning in the slew variant: the backward sweep of Algorithm 3 with the pointing cell in the state
# (algos/slew_qlearning.py, docs/slew.md). Read by `dtlab train --variant slew` and reproduce_slew.yaml.
method: qlearning
description: >-
  State (6 presence bits, SOC, cell), actions move x sample (18 at rate 1). A step of the sweep is
  101 x 45 x 18 updates, so each training day is swept over its first 10,000 steps; the constant
  step size is searched on the validation days over alpha_grid.
params:
  alpha: 0.1
  alpha_grid: [0.1, 0.02]
  gamma: 0.99
  step_size: constant
  sweeps: 1
  first_n: 10000
  mode: pooled
  unvisited: nearest
trainer:
  eval_every: 1
  select: best_val
  max_seconds: 600
quick:
  params: {first_n: 3000, alpha_grid: [0.1]}
