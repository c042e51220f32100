# Double DQN in the slew variant: Categorical over moves x sample (18 actions) with the world's mask
# (algos/dqn.py, docs/slew.md).
method: dqn_features
description: >-
  As configs/methods/dqn_features.yaml on the slew world's features (33 at rate 1) with 18 masked
  Q-values; n-step returns, soft target updates, linear epsilon annealing.
params:
  hidden: [64, 64]
  features: default
  num_envs: 64
  steps_per_batch: 32
  horizon: 2000
  start_soc: random
  gamma: 0.995
  lr: 0.001
  reward_scale: 0.01
  batch_size: 1024
  updates_per_batch: 32
  buffer_size: 200000
  learning_starts: 4096
  eps_init: 1.0
  eps_end: 0.02
  eps_frames: 100000
  target_update: soft
  tau: 0.005
  loss: smooth_l1
  n_steps: 16
  threads: 1
trainer:
  max_frames: 400000
  max_seconds: 300
  eval_every: null
  eval_every_frames: 100000
  log_every: 1
  select: best_val
quick:
  params: {learning_starts: 2048, updates_per_batch: 16, n_steps: 4}
  trainer: {max_frames: 8192, eval_every_frames: 8192, max_seconds: 60}
