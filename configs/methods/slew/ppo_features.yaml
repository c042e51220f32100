# PPO in the slew variant: a MaskedCategorical over moves x sample (18 actions) (algos/ppo.py, docs/slew.md).
method: ppo_features
description: >-
  As configs/methods/ppo_features.yaml on the slew world's features (33 at rate 1) with an 18-way
  masked categorical actor and the base PPO's recipe: value-of-charge shaping (the potential is the
  training days' slew DP value of cell and charge), gamma 0.99, 128 rows, entropy 0.01; the initial
  policy holds and rarely samples (init_sample_prob).
params:
  hidden: [64, 64]
  features: default
  num_envs: 128
  steps_per_batch: 64
  horizon: 2000
  start_soc: random
  gamma: 0.99
  lmbda: 0.95
  lr: 0.001
  reward_scale: 0.01
  clip_epsilon: 0.2
  entropy_coeff: 0.01
  critic_coeff: 0.5
  epochs: 4
  minibatch_size: 1024
  normalize_advantage: true
  init_sample_prob: 0.1
  max_grad_norm: 10.0
  shaping: value_of_charge
  threads: 1
trainer:
  max_frames: 1500000
  max_seconds: 300
  eval_every: null
  eval_every_frames: 375000
  log_every: 5
  select: best_val
quick:
  trainer: {max_frames: 32768, eval_every_frames: 32768, max_seconds: 60}
