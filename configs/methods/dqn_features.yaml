# Double DQN with 16-step returns on the rich 18-dim feature vector (beyond the paper: its future work). algos/dqn.py.
method: dqn_features
description: >-
  torchrl DQNLoss (double DQN, 16-step returns, smooth L1) with a SoftUpdate target network, a uniform
  TensorDictReplayBuffer, epsilon-greedy exploration (EGreedyModule, linear annealing) and the
  env's action mask (masked Q argmax). Data: a torchrl Collector over 64 rows of the training
  days (2000-step windows, random start SOC). MLP 13-32-32-2 with the first layer split so a
  full day's (T x 101) action table takes about a second.
params:
  hidden: [32, 32]
  features: rich               # 13 BC features + 5 look-ahead distances/shares (envs/features.py)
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
  n_steps: 16                  # TD(0) learns the cost of a sample far too slowly
  threads: 1
  shaping: value_of_charge     # r + gamma g(SOC') - g(SOC) (docs/deep.md): storm validation 95.6 / 95.2 / 93.0 for
                               # seeds 0-2 (unshaped seeds 1-2: 94.5 / 92.8)
trainer:
  max_frames: 400000           # about 70-100 s on this 2-core CPU (shared)
  max_seconds: 900              # safety cap only: the frame budget ends the run, so it is reproducible
  eval_every: null
  eval_every_frames: 50000
  log_every: 1
  select: best_val
quick:
  params: {learning_starts: 2048, updates_per_batch: 16, n_steps: 4}
  trainer: {max_frames: 8192, eval_every_frames: 8192, max_seconds: 60}
