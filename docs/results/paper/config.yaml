seed: 0
seeds: 3
scenarios:
- cloud
- storm
battery:
  capacity: 100
  sample_cost: 5
  recharge: 1
  min_soc: 5
  start_soc: 100
geometry:
  primary_radius: 27
  lookahead_radius: 100
benchmark:
  cloud:
    split:
    - 15
    - 5
    - 19
    steps: 86400
    seed: 1000
    field:
      scale_along: 160.0
      scale_cross: 160.0
      spectrum: powerlaw
      beta: 3.0
  storm:
    split:
    - 3
    - 2
    - 5
    steps: 86400
    seed: 2000
    field:
      scale_along: 80.0
      scale_cross: 80.0
      spectrum: powerlaw
      beta: 3.0
quick: false
heuristics:
  random_p: 0.2
  thresholds:
    cloud:
      greedy_nadir:
      - 45
      - 25
      - 5
      greedy_lateral:
      - 60
      - 10
      - 5
      greedy_radar:
      - 60
      - 10
      - 5
      greedy_window:
      - 70
      - 55
      - 5
    storm:
      greedy_nadir:
      - 100
      - 25
      - 5
      greedy_lateral:
      - 60
      - 25
      - 5
      greedy_radar:
      - 60
      - 10
      - 5
      greedy_window:
      - 100
      - 80
      - 5
  tuned_thresholds:
    cloud:
      greedy_nadir:
      - 100
      - 100
      - 5
      greedy_lateral:
      - 100
      - 100
      - 5
      greedy_radar:
      - 100
      - 100
      - 5
      greedy_window:
      - 100
      - 100
      - 5
    storm:
      greedy_nadir:
      - 100
      - 25
      - 5
      greedy_lateral:
      - 100
      - 60
      - 5
      greedy_radar:
      - 100
      - 100
      - 5
      greedy_window:
      - 100
      - 100
      - 5
  slew_price: 2.0
  slew_tuned:
    cloud:
      greedy_nadir:
        thresholds:
        - 100
        - 100
        - 5
        price: 0.0
      greedy_lateral:
        thresholds:
        - 100
        - 90
        - 5
        price: 0.0
      greedy_radar:
        thresholds:
        - 100
        - 90
        - 5
        price: 0.0
      greedy_window:
        thresholds:
        - 100
        - 100
        - 5
        price: 0.0
    storm:
      greedy_nadir:
        thresholds:
        - 100
        - 10
        - 5
        price: 0.0
      greedy_lateral:
        thresholds:
        - 100
        - 70
        - 5
        price: 0.0
      greedy_radar:
        thresholds:
        - 100
        - 90
        - 5
        price: 0.0
      greedy_window:
        thresholds:
        - 100
        - 90
        - 5
        price: 0.0
tuned: true
methods:
- random
- greedy_nadir
- greedy_lateral
- greedy_radar
- greedy_window
- bc
- qlearning
- qlearning_egreedy
- mpc
- dqn_features
- ppo_features
- dp
learned:
  qlearning:
    method: qlearning
    description: Backward sweep over every step and every SOC of the training days,
      both actions, gamma 0.99. The paper chose its constant step size "based on a
      parameter search"; here the search runs over alpha_grid (0.4 = the paper's value)
      and the trainer keeps the table that is best on the validation days. configs/ablations/qlearning_stepsize.yaml
      shows the paper's alpha alone and 1/n.
    params:
      alpha: 0.4
      alpha_grid:
      - 0.4
      - 0.2
      - 0.1
      - 0.05
      - 0.02
      - 0.01
      - 0.005
      gamma: 0.99
      step_size: constant
      sweeps: 1
      first_n: null
      mode: pooled
      day_order: given
      unvisited: nearest
    trainer:
      eval_every: 1
      select: best_val
      max_seconds: 300
  qlearning_egreedy:
    method: qlearning_egreedy
    description: 'A torchrl Collector runs an epsilon-greedy policy over the Q-table
      on num_envs rows of the env (windows of `horizon` steps of the training days,
      starting full); rule (2) with the paper''s alpha 0.4 and gamma 0.99 is applied
      to every transition. The budget is `episodes` passes worth of frames over the
      training days. driver: tables runs the same algorithm in numba over whole days.'
    params:
      alpha: 0.4
      gamma: 0.99
      step_size: constant
      epsilon: 0.1
      episodes: 1
      driver: env
      num_envs: 128
      steps_per_batch: 250
      horizon: 5000
      start_soc: full
      unvisited: nearest
    trainer:
      eval_every: 4
      select: best_val
      max_seconds: 300
    quick:
      params:
        episodes: 4
        num_envs: 16
  mpc:
    method: mpc
    description: 'At every step the exact DP of the next 73 steps (R_L - R_P: what
      greedy window knows) with the terminal value g(SOC) = scale * mean over training
      days and steps of V(t, SOC) - V(t, 0); the first action is taken and the window
      slides. The scale is chosen on the validation days.'
    params:
      horizon: null
      scale_grid:
      - 0.1
      - 0.15
      - 0.2
      - 0.3
      - 0.4
      - 0.5
      - 0.75
      - 1.0
      every: 16
    trainer:
      eval_every: 1
      select: best_val
      max_seconds: 600
      tensorboard: false
    quick:
      params:
        scale_grid:
        - 0.1
        - 0.2
        - 0.3
  bc:
    method: bc
    description: 'Demonstrations: each (t, SOC) of the training days kept with probability
      `fraction`, balanced across the three classes; labels = the DP expert''s action,
      0.5 where both actions are optimal (ties: soft). MLP 13-32-16-8-4-1 (ReLU, sigmoid),
      BCE loss, Adam. Acting: deterministic (p >= 0.5), chosen on the validation days
      over the paper''s stochastic a ~ Bernoulli(p), which is reported beside it in
      configs/ablations/fig6_bc_fraction.yaml.'
    params:
      fraction: 0.01
      balance: true
      ties: soft
      features: default
      hidden:
      - 32
      - 16
      - 8
      - 4
      lr: 0.002
      weight_decay: 0.0
      batch_size: 2048
      epochs: 30
      stochastic: false
      eval_seed: 0
    trainer:
      max_iterations: 4000
      max_seconds: 900
      eval_every: 1000
      log_every: 100
      select: best_val
    quick:
      params:
        fraction: 0.02
      trainer:
        max_iterations: 1500
        eval_every: 750
  dqn_features:
    method: dqn_features
    description: 'torchrl DQNLoss (double DQN, 16-step returns, smooth L1) with a
      SoftUpdate target network, a uniform TensorDictReplayBuffer, epsilon-greedy
      exploration (EGreedyModule, linear annealing) and the env''s action mask (masked
      Q argmax). Data: a torchrl Collector over 64 rows of the training days (2000-step
      windows, random start SOC). MLP 13-32-32-2 with the first layer split so a full
      day''s (T x 101) action table takes about a second.'
    params:
      hidden:
      - 32
      - 32
      features: rich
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
      shaping: value_of_charge
    trainer:
      max_frames: 400000
      max_seconds: 900
      eval_every: null
      eval_every_frames: 50000
      log_every: 1
      select: best_val
    quick:
      params:
        learning_starts: 2048
        updates_per_batch: 16
        n_steps: 4
      trainer:
        max_frames: 8192
        eval_every_frames: 8192
        max_seconds: 60
  ppo_features:
    method: ppo_features
    description: 'torchrl ClipPPOLoss (clip 0.2, entropy bonus 0.01, smooth-L1 critic)
      with GAE (gamma 0.99, lambda 0.95), 4 epochs of 1024-frame minibatches per 8192-frame
      Collector batch over 128 rows of the training days (2000-step windows, random
      start SOC). The actor is a ProbabilisticActor with a MaskedCategorical (the
      env''s action mask); greedy (argmax) at evaluation. Actor and critic: MLP 13-32-32.
      Rewards are shaped with the value of charge g(SOC) of the training days'' DP
      (r + gamma g(SOC'') - g(SOC), potential-based, so the optimal policy is unchanged).
      Without the shaping (gamma 0.995, 64 rows) storm seeds 0-2 settle on "sample
      whenever allowed" (validation 54 / 67 / 69 %); with it, gamma 0.99 and 128 rows:
      96.8 / 94.3 / 96.5 (docs/deep.md).'
    params:
      hidden:
      - 32
      - 32
      features: rich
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
      max_frames: 1500000
      max_seconds: 900
      eval_every: null
      eval_every_frames: 375000
      log_every: 5
      select: best_val
    quick:
      trainer:
        max_frames: 32768
        eval_every_frames: 32768
        max_seconds: 60
ablations:
  fig5: /tmp/repro/configs/sweeps/fig5_qlearning_n.yaml
  fig6: /tmp/repro/configs/sweeps/fig6_bc_fraction.yaml
  stepsize: /tmp/repro/configs/sweeps/qlearning_stepsize.yaml
config_file: /tmp/repro/configs/reproduce.yaml
