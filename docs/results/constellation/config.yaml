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
tuned: false
methods:
- random
- greedy_radar
- greedy_window
- greedy_radar_coord
- greedy_window_coord
- qlearning
- mpc
- ippo
- mappo
- bc_joint
- dp
learned:
  qlearning:
    method: qlearning
    description: Backward sweep over every step and every SOC of the training days,
      both actions, gamma 0.99. The paper chose its constant step size "based on a
      parameter search"; here the search runs over alpha_grid (0.4 = the paper's value)
      and the trainer keeps the table that is best on the validation days. configs/sweeps/qlearning_stepsize.yaml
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
  mpc:
    method: mpc
    description: 'Each satellite runs the base problem''s MPC (the exact DP of the
      73 rows its lookahead sees whole, terminal value g(SOC) = scale * the training
      days'' mean value of charge) on the best value left in its disk at each of those
      rows, given the pixels the satellites sampled before the step. Without the crosslink
      it knows nothing of the others: the single-satellite MPC on every satellite.
      The scale is chosen on the validation days it is trained with: the formation''s
      with `dtlab train --variant constellation`; the base problem''s in reproduce_constellation.yaml,
      which trains every learned single-satellite method once per scenario there.'
    params:
      horizon: null
      scale_grid:
      - 0.1
      - 0.2
      - 0.3
      every: 16
    trainer:
      eval_every: 1
      select: best_val
      max_seconds: 1200
      tensorboard: false
    quick:
      params:
        scale_grid:
        - 0.2
  ippo:
    method: ippo
    description: 'torchrl MultiAgentMLP actor (shared parameters) on each satellite''s
      16-float observation and the 5 rich look-ahead columns of its own track (features:
      rich; validation over 3 seeds, IPPO cloud / storm 95.73 / 89.84 against 94.64
      / 88.67 without, MAPPO 93.60 / 91.44 against 93.13 / 89.89) with a MaskedCategorical
      over off / sample, a per-agent MultiAgentMLP critic on its own observation,
      ClipPPOLoss with ("agents", ...) keys and GAE on the per-agent team reward,
      shaped with each agent''s value of charge (the base PPO''s recipe: gamma 0.99,
      128 rows, normalised advantages, entropy 0.01; docs/constellation.md has the
      ablation).'
    params:
      hidden: 64
      depth: 2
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
      features: rich
      init_sample_prob: 0.1
      shaping: value_of_charge
      threads: 1
    trainer:
      max_frames: 600000
      max_seconds: 1200
      eval_every: null
      eval_every_frames: 200000
      log_every: 5
      select: best_val
    quick:
      trainer:
        max_frames: 16384
        eval_every_frames: 16384
        max_seconds: 30
  mappo:
    method: mappo
    description: 'torchrl MultiAgentMLP actor (shared parameters) on each satellite''s
      16-float observation and the 5 rich look-ahead columns of its own track (features:
      rich; validation over 3 seeds, IPPO cloud / storm 95.73 / 89.84 against 94.64
      / 88.67 without, MAPPO 93.60 / 91.44 against 93.13 / 89.89) with a MaskedCategorical
      over off / sample, a centralised MultiAgentMLP critic on every agent''s observation,
      ClipPPOLoss with ("agents", ...) keys and GAE on the per-agent team reward,
      shaped with each agent''s value of charge (the base PPO''s recipe: gamma 0.99,
      normalised advantages, entropy 0.01) with twice its batch: 256 rows and 1.2
      M agent-steps (chosen on validation days over 3 seeds: storm 89.89 against 83.07
      with 128 rows and 0.6 M, cloud 93.13 against 92.81; docs/constellation.md has
      the ablation).'
    params:
      hidden: 64
      depth: 2
      num_envs: 256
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
      features: rich
      init_sample_prob: 0.1
      shaping: value_of_charge
      threads: 1
    trainer:
      max_frames: 1200000
      max_seconds: 1200
      eval_every: null
      eval_every_frames: 400000
      log_every: 5
      select: best_val
    quick:
      trainer:
        max_frames: 16384
        eval_every_frames: 16384
        max_seconds: 30
  bc_joint:
    method: bc_joint
    description: 'The oracle''s best joint plan of each training day (the lower bound''s)
      is replayed through the world; each satellite''s 16-dim observation, with the
      5 rich look-ahead columns of its own track after it (where the next target of
      each class lies in the view; chosen on validation days: docs/constellation.md),
      is recorded where it may sample, labelled with the plan''s action, and copied
      twice at a uniformly drawn SOC labelled by the plan''s table there. Balanced
      (as many off as sample labels), 20 % of the sample-labelled states. IPPO''s
      shared actor (MultiAgentMLP 21-64-64-2, tanh), cross-entropy, Adam 2e-3, minibatches
      of 2,048; greedy at evaluation. Checkpoints every 500 minibatches, the best
      on the validation days kept.'
    params:
      features: rich
      hidden: 64
      depth: 2
      fraction: 0.2
      soc_copies: 2
      lr: 0.002
      batch_size: 2048
      epochs: 200
      threads: 1
    trainer:
      max_iterations: 3000
      max_seconds: 1200
      eval_every: 500
      log_every: 100
      select: best_val
    quick:
      trainer:
        max_iterations: 400
        eval_every: 200
ablations: {}
formations:
  pair_lag40:
    n_satellites: 2
    lags:
    - 0
    - 40
    offsets:
    - 0
    - 0
    revisit_value: 0.0
    crosslink: true
  trio_lag40:
    n_satellites: 3
    lags:
    - 0
    - 40
    - 80
    offsets:
    - 0
    - 0
    - 0
    revisit_value: 0.0
    crosslink: true
  pair_parallel:
    n_satellites: 2
    lags:
    - 0
    - 0
    offsets:
    - -60
    - 60
    revisit_value: 0.0
    crosslink: true
crosslink:
- true
- false
config_file: configs/reproduce_constellation.yaml
