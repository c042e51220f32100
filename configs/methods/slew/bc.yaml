# Behavioural cloning of the slew DP expert (algos/variants/slew/bc.py, docs/slew.md).
method: bc
description: >-
  Demonstrations: 2 % of the steps of each training day (balanced across the best class in the
  primary disk), 64 random (SOC, cell) states at each, labelled with every optimal action of the
  exact slew DP (soft target, uniform over ties). Input: the slew world's features (SOC, cell, the
  12 base scene features, each move's cell class now and ahead); MLP 33-256-256-18 on the masked
  logits, soft cross-entropy, Adam, 40 epochs (chosen on the validation days over 64-64 and 10
  epochs: docs/slew.md). Acting: the best feasible logit.
params:
  fraction: 0.02
  states_per_step: 64
  balance: true
  ties: soft
  slew_hidden: [256, 256]
  lr: 0.002
  weight_decay: 0.0
  batch_size: 2048
  epochs: 40
  stochastic: false
  eval_seed: 0
trainer:
  max_iterations: 40000       # minibatches; the 40 epochs stop it first (cloud: 32,400; storm: 6,480)
  max_seconds: 2400           # safety cap only
  eval_every: 8000
  log_every: 100
  select: best_val
quick:
  params: {fraction: 0.05, epochs: 10}
  trainer: {max_iterations: 600, eval_every: 300}
