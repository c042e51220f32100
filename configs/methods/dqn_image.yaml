# Double DQN on SOC + the raw lookahead class image (one-hot, pooled 8x8) through a small CNN.
method: dqn_image
description: >-
  As dqn_features, but the network reads the env's lookahead class image (101 x 201, one-hot,
  averaged over 8 x 8 blocks: 3 x 13 x 26 class fractions) through two stride-2 3x3 conv layers
  (16, 32 channels) and a 64-unit embedding, plus SOC/100 in the split head (MLP 32-32).
  The planner embeds each step's image once and evaluates the head on all 101 SOC levels.
params:
  hidden: [32, 32]
  channels: [16, 32]
  embed: 64
  block: [8, 8]
  num_envs: 32
  steps_per_batch: 32
  horizon: 2000
  start_soc: random
  gamma: 0.995
  lr: 0.001
  reward_scale: 0.01
  batch_size: 256
  updates_per_batch: 8
  buffer_size: 100000
  learning_starts: 4096
  eps_init: 1.0
  eps_end: 0.02
  eps_frames: 40000
  target_update: soft
  tau: 0.005
  loss: smooth_l1
  n_steps: 16
  threads: 1
trainer:
  max_frames: 100000           # about 2 min on this 2-core CPU (shared); stays at always-sample (docs/deep.md)
  max_seconds: 170
  eval_every: null
  eval_every_frames: 50000
  log_every: 1
  select: best_val
quick:
  params: {learning_starts: 1024, updates_per_batch: 4, n_steps: 4}
  trainer: {max_frames: 2048, eval_every_frames: 2048, max_seconds: 5}
