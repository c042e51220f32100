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
- dqn_image
- ppo_image
- bc_image
- dp
learned:
  dqn_image:
    method: dqn_image
    description: 'As dqn_features, but the network reads the env''s lookahead class
      image (101 x 201) pooled on 8 x 31 blocks (3 x 13 x 7 per-class counts), fed
      as class fraction AND class presence (count > 0: one class-2 pixel decides a
      sample''s reward but is 1/248 of a block''s fraction), 6 x 13 x 7, flattened
      through one linear layer into a 64-unit embedding (encoder: linear; the 8 x
      8 conv encoder stayed at always-sample), plus SOC/100 in the split head (MLP
      32-32). The planner embeds each step''s image once and evaluates the head on
      all 101 SOC levels.'
    params:
      hidden:
      - 32
      - 32
      channels:
      - 16
      - 32
      embed: 64
      block:
      - 8
      - 31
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
      max_frames: 300000
      max_seconds: 900
      eval_every: null
      eval_every_frames: 50000
      log_every: 1
      select: best_val
    quick:
      params:
        learning_starts: 1024
        updates_per_batch: 4
        n_steps: 4
      trainer:
        max_frames: 2048
        eval_every_frames: 2048
        max_seconds: 60
  ppo_image:
    method: ppo_image
    description: As ppo_features, with the image network of dqn_image for the actor
      and for the critic.
    params:
      hidden:
      - 32
      - 32
      channels:
      - 16
      - 32
      embed: 64
      block:
      - 8
      - 8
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
      max_frames: 100000
      max_seconds: 900
      eval_every: null
      eval_every_frames: 50000
      log_every: 5
      select: best_val
    quick:
      params:
        epochs: 1
      trainer:
        max_frames: 2048
        eval_every_frames: 2048
        max_seconds: 60
  bc_image:
    method: bc_image
    description: The BC demonstrations (DP labels, soft ties, balanced across classes,
      1 % of the (t, SOC) states) with each step's lookahead class image pooled on
      8x8 blocks (class fraction and presence per block, 6 x 13 x 26) through the
      CNN of ppo_image (16-32 channels, embedding 64) and a 32-32 head with two logits.
      Its model file starts ppo_image with init_model (fine-tuning).
    params:
      fraction: 0.01
      balance: true
      ties: soft
      hidden:
      - 32
      - 32
      channels:
      - 16
      - 32
      embed: 64
      encoder: conv
      pixels: both
      block:
      - 8
      - 8
      lr: 0.001
      batch_size: 1024
      epochs: 10
      threads: 1
    trainer:
      max_iterations: 4000
      max_seconds: 900
      eval_every: 1000
      log_every: 100
      select: best_val
      tensorboard: false
    quick:
      trainer:
        max_iterations: 300
        eval_every: 150
ablations: {}
config_file: /work/main/configs/reproduce_image.yaml
