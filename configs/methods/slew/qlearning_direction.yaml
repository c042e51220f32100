# Q-learning in the slew variant with the direction state: the backward sweep of Algorithm 3 over a
# table that names where the better targets are (algos/variants/slew/qdirection.py, docs/slew.md).
# `dtlab train --config slew/qlearning_direction --variant slew`.
method: qlearning
description: >-
  State (SOC, direction and best class of the cells one move reaches, first step towards and best
  class of the nearest cell holding the best class ahead), 131 k states x 18 actions. Every SOC,
  cell and feasible action of each step is swept (the first 10,000 steps of each training day);
  the constant step size is searched on the validation days over alpha_grid.
params:
  state: direction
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
  max_seconds: 1800
quick:
  params: {first_n: 3000, alpha_grid: [0.1]}
