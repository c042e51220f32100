# PPO on the 13-dim BC feature vector (beyond the paper: its future work). algos/ppo.py.
method: ppo_features
description: >-
  torchrl ClipPPOLoss (clip 0.2, entropy bonus 0.01, smooth-L1 critic) with GAE (gamma 0.99,
  lambda 0.95), 4 epochs of 1024-frame minibatches per 8192-frame Collector batch over 128 rows of
  the training days (2000-step windows, random start SOC). The actor is a ProbabilisticActor with
  a MaskedCategorical (the env's action mask); greedy (argmax) at evaluation. Actor and critic:
  MLP 13-32-32. Rewards are shaped with the value of charge g(SOC) of the training days' DP
  (r + gamma g(SOC') - g(SOC), potential-based, so the optimal policy is unchanged). Without the
  shaping (gamma 0.995, 64 rows) storm seeds 0-2 settle on "sample whenever allowed" (validation
  54 / 67 / 69 %); with it, gamma 0.99 and 128 rows: 96.8 / 94.3 / 96.5 (docs/deep.md).
params:
  hidden: [32, 32]
  features: rich               # 13 BC features + 5 look-ahead distances/shares (envs/features.py)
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
  max_grad_norm: 10.0
  threads: 1
  shaping: value_of_charge
trainer:
  max_frames: 1500000          # about 2 min on this 2-core CPU (shared)
  max_seconds: 900              # safety cap only: the frame budget ends the run, so it is reproducible
  eval_every: null
  eval_every_frames: 375000
  log_every: 5
  select: best_val
quick:
  trainer: {max_frames: 32768, eval_every_frames: 32768, max_seconds: 60}
