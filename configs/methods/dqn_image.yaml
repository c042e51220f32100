# Double DQN on SOC + the lookahead class image (pooled on 8 x 31 blocks: fraction + presence per class), linear encoder.
method: dqn_image
description: >-
  As dqn_features, but the network reads the env's lookahead class image (101 x 201) pooled on
  8 x 31 blocks (3 x 13 x 7 per-class counts), fed as class fraction AND class presence (count > 0:
  one class-2 pixel decides a sample's reward but is 1/248 of a block's fraction), 6 x 13 x 7,
  flattened through one linear layer into a 64-unit embedding (encoder: linear; the 8 x 8 conv
  encoder stayed at always-sample), plus SOC/100 in the split head (MLP 32-32).
  The planner embeds each step's image once and evaluates the head on all 101 SOC levels.
params:
  hidden: [32, 32]
  channels: [16, 32]
  embed: 64
  block: [8, 31]
  encoder: linear
  pixels: both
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
  eps_frames: 50000
  target_update: soft
  tau: 0.005
  loss: smooth_l1
  n_steps: 16
  threads: 1
trainer:
  max_frames: 300000           # 142-180 s per scenario on this shared 2-core CPU; val 82.3 % cloud / 62.4 % storm (full)
  max_seconds: 900              # safety cap only: the frame budget ends the run, so it is reproducible
  eval_every: null
  eval_every_frames: 50000
  log_every: 1
  select: best_val
quick:
  params: {learning_starts: 1024, updates_per_batch: 4, n_steps: 4}
  trainer: {max_frames: 2048, eval_every_frames: 2048, max_seconds: 60}
