# Double DQN on the 13-dim BC feature vector (beyond the paper: its future work). algos/deep.py.
method: dqn_features
description: >-
  torchrl DQNLoss (double DQN, TD(0), smooth L1) with a SoftUpdate target network, a uniform
  TensorDictReplayBuffer, epsilon-greedy exploration (EGreedyModule, linear annealing) and the
  env's action mask (masked Q argmax). Data: a torchrl Collector over 64 rows of the training
  days (2000-step windows, random start SOC). MLP 13-32-32-2 with the first layer split so a
  full day's (T x 101) action table takes about a second.
params:
  hidden: [32, 32]
  num_envs: 64
  steps_per_batch: 32          # 2048 frames per collected batch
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
  threads: 1
trainer:
  max_frames: 400000           # about 2.5 min on this 2-core CPU (shared)
  max_seconds: 170             # safety cap (the frame budget is what makes runs reproducible)
  eval_every: null
  eval_every_frames: 100000
  log_every: 1
  select: best_val
quick:
  trainer: {max_frames: 24576, eval_every_frames: 12288, max_seconds: 10}
