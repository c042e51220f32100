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
- mpc
- dqn_features
- ppo_features
- dp
learned:
  qlearning:
    method: qlearning
    description: State (SOC, direction and best class of the cells one move reaches,
      first step towards and best class of the nearest cell holding the best class
      ahead), 131 k states x 18 actions. Every SOC, cell and feasible action of each
      step is swept (the first 10,000 steps of each training day); the constant step
      size is searched on the validation days over alpha_grid.
    params:
      state: direction
      alpha: 0.1
      alpha_grid:
      - 0.1
      - 0.02
      gamma: 0.99
      step_size: constant
      sweeps: 1
      first_n: 10000
      mode: pooled
      unvisited: nearest
    trainer:
      eval_every: 1
      select: best_val
      max_seconds: 1800
    quick:
      params:
        first_n: 3000
        alpha_grid:
        - 0.1
  mpc:
    method: mpc
    description: At every step the exact slew DP of the window the lookahead sees
      whole (at most 73 steps ahead) from the current SOC and cell, with the terminal
      value g(cell, SOC) = scale * mean over training days and steps of V(t, cell,
      SOC) - V(t, centre, 0); the first move and sample are taken. The window's end
      moves in blocks of 16 steps (it plans 58 to 73 steps ahead), so one backward
      pass serves 16 decisions. The scale is chosen on the validation days.
    params:
      horizon: null
      block: 16
      scale_grid:
      - 0.0
      - 0.05
      - 0.1
      - 0.25
      every: 16
    trainer:
      eval_every: 1
      select: best_val
      max_seconds: 1200
      tensorboard: false
    quick:
      params:
        scale_grid:
        - 0.05
        - 0.1
  bc:
    method: bc
    description: 'Demonstrations: 25,920 steps over the training days (2 % of each
      of cloud''s 15 days, 10 % of each of storm''s 3; balanced across the best class
      in the primary disk), 64 random (SOC, cell) states at each, labelled with every
      optimal action of the exact slew DP (soft target, uniform over ties). Input:
      the slew world''s features (SOC, cell, the 12 base scene features, each move''s
      cell class now and ahead), a one-hot of the cell and the cells'' class window
      (cell_window: classes 1 and 2 of every cell over 19 blocks of 4 steps the lookahead
      holds whole); MLP 1788-256-256-18 on the masked logits, soft cross-entropy,
      Adam lr 0.001, 20 epochs (chosen on the validation days: docs/slew.md, "BC:
      capacity, the cells'' class window, and data"); on storm the rate decays along
      a cosine (validation 94.39 against 93.93 at a constant rate). Acting: the best
      feasible logit.'
    params:
      fraction: 0.02
      slew_steps: 25920
      states_per_step: 64
      balance: true
      ties: soft
      slew_hidden:
      - 256
      - 256
      slew_window: true
      lr: 0.001
      lr_schedule: constant
      weight_decay: 0.0
      batch_size: 2048
      epochs: 20
      stochastic: false
      eval_seed: 0
    trainer:
      max_iterations: 40000
      max_seconds: 3600
      eval_every: 4000
      log_every: 100
      select: best_val
    scenarios:
      storm:
        params:
          lr_schedule: cosine
    quick:
      params:
        slew_steps: null
        fraction: 0.05
        epochs: 10
      trainer:
        max_iterations: 600
        eval_every: 300
  dqn_features:
    method: dqn_features
    description: As configs/methods/dqn_features.yaml on the slew world's features
      (33 at rate 1) with 18 masked Q-values; n-step returns, soft target updates,
      linear epsilon annealing.
    params:
      hidden:
      - 64
      - 64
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
    description: 'As configs/methods/ppo_features.yaml on the slew world''s features
      (33 at rate 1) with an 18-way masked categorical actor and the base PPO''s recipe:
      value-of-charge shaping (the potential is the training days'' slew DP value
      of cell and charge), gamma 0.99, 128 rows, entropy 0.01; the initial policy
      holds and rarely samples (init_sample_prob).'
    params:
      hidden:
      - 64
      - 64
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
      trainer:
        max_frames: 32768
        eval_every_frames: 32768
        max_seconds: 60
ablations: {}
variant:
  name: slew
  cell: 9
  rate: 1
  slew_cost: 1
price:
  title: Price of agility (cell 9 px)
  grid:
    slew_cost:
    - 0
    - 1
    - 2
    - 4
    rate:
    - 1
    - 2
    - 3
    - 6
  days: 3
  quick_days: 1
config_file: /tmp/rs/slewcos/configs/reproduce_slew.yaml
