# Q-learning, epsilon-greedy forward (paper Algorithm 2) through the batched torchrl env: the
# weaker variant the paper reports (it does not visit enough states to generalise).
method: qlearning_egreedy
description: >-
  A torchrl Collector runs an epsilon-greedy policy over the Q-table on num_envs rows of the env
  (windows of `horizon` steps of the training days, starting full); rule (2) with the paper's
  alpha 0.4 and gamma 0.99 is applied to every transition. The budget is `episodes` passes worth of
  frames over the training days. driver: tables runs the same algorithm in numba over whole days.
params:
  alpha: 0.4
  gamma: 0.99
  step_size: constant
  epsilon: 0.1
  episodes: 1
  driver: env              # env (torchrl) | tables (numba, whole days)
  num_envs: 128            # rows stepped together (116k frames/s on this CPU; 32 rows: 23k)
  steps_per_batch: 250
  horizon: 5000
  start_soc: full          # full (S0 of the paper) | random
  unvisited: nearest
trainer:
  eval_every: 4
  select: best_val
  max_seconds: 300
quick:                     # 2 short days: fewer rows so that each row plays a long stretch of a day
  params: {episodes: 4, num_envs: 16}
