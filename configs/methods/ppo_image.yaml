# PPO on SOC + the raw lookahead class image (one-hot, pooled 8x8) through a small CNN.
method: ppo_image
description: >-
  As ppo_features, with the image network of dqn_image for the actor and for the critic.
params:
  hidden: [32, 32]
  channels: [16, 32]
  embed: 64
  block: [8, 8]
  num_envs: 32
  steps_per_batch: 64
  horizon: 2000
  start_soc: random
  gamma: 0.995
  lmbda: 0.95
  lr: 0.001
  reward_scale: 0.01
  clip_epsilon: 0.2
  entropy_coeff: 0.01
  critic_coeff: 0.5
  epochs: 4
  minibatch_size: 1024
  normalize_advantage: true
  max_grad_norm: 10.0
  threads: 1
trainer:
  max_frames: 100000           # about 2 min on this 2-core CPU (shared); stays at always-sample (docs/deep.md)
  max_seconds: 900              # safety cap only: the frame budget ends the run, so it is reproducible
  eval_every: null
  eval_every_frames: 50000
  log_every: 5
  select: best_val
quick:
  params: {epochs: 1}
  trainer: {max_frames: 2048, eval_every_frames: 2048, max_seconds: 60}
