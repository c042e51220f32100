# Q-learning, DP-inspired backward sweep (paper Algorithm 3, update rule (2)). Read by `dtlab train`
# and `dtlab reproduce`; every key is checked (see docs/learners.md for the meaning of each).
method: qlearning
description: >-
  Backward sweep over every step and every SOC of the training days, both actions, gamma 0.99.
  The paper chose its constant step size "based on a parameter search"; here the search runs over
  alpha_grid (0.4 = the paper's value) and the trainer keeps the table that is best on the
  validation days. configs/sweeps/qlearning_stepsize.yaml shows the paper's alpha alone and 1/n.
params:
  alpha: 0.4               # used when alpha_grid is null
  alpha_grid: [0.4, 0.2, 0.1, 0.05, 0.02, 0.01, 0.005]
  gamma: 0.99
  step_size: constant      # constant | 1/n
  sweeps: 1
  first_n: null            # train on the first N steps of each day (Figure 5); null = whole days
  mode: pooled             # pooled: one table over all training days | per_day: one per day, best on val
  day_order: given         # given | shuffled
  unvisited: nearest       # nearest | off   (policy at states never visited in training)
trainer:
  eval_every: 1            # evaluate after every day swept: every snapshot is a candidate
  select: best_val
  max_seconds: 300
