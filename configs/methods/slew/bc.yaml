# Behavioural cloning of the slew DP expert (algos/variants/slew/bc.py, docs/slew.md).
method: bc
description: >-
  Demonstrations: 25,920 steps over the training days (2 % of each of cloud's 15 days, 10 % of
  each of storm's 3; balanced across the best class in the primary disk), 64 random (SOC, cell)
  states at each, labelled with every optimal action of the exact slew DP (soft target, uniform
  over ties). Input: the slew world's features (SOC, cell, the 12 base scene features, each move's
  cell class now and ahead), a one-hot of the cell and the cells' class window (cell_window:
  classes 1 and 2 of every cell over 19 blocks of 4 steps the lookahead holds whole); MLP
  1788-256-256-18 on the masked logits, soft cross-entropy, Adam lr 0.001, 20 epochs (chosen on
  the validation days: docs/slew.md, "BC: capacity, the cells' class window, and data"); on storm
  the rate decays along a cosine (validation 94.39 against 93.93 at a constant rate). Acting: the
  best feasible logit.
params:
  fraction: 0.02              # (slew_steps replaces it)
  slew_steps: 25920
  states_per_step: 64
  balance: true
  ties: soft
  slew_hidden: [256, 256]
  slew_window: true
  lr: 0.001
  lr_schedule: constant
  weight_decay: 0.0
  batch_size: 2048
  epochs: 20
  stochastic: false
  eval_seed: 0
trainer:
  max_iterations: 40000       # minibatches; the 20 epochs stop it first (cloud: 16,200; storm: 15,840)
  max_seconds: 3600           # safety cap only
  eval_every: 4000
  log_every: 100
  select: best_val
scenarios:
  storm: {params: {lr_schedule: cosine}}   # validation picks the cosine on storm, the constant rate on cloud
quick:
  params: {slew_steps: null, fraction: 0.05, epochs: 10}
  trainer: {max_iterations: 600, eval_every: 300}
