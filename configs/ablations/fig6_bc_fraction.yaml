# Figure 6: behavioural cloning reward vs the fraction of (t, SOC) states kept as demonstrations
# (the paper's range is 0.34 % - 2.41 %). Each fraction: one BC fit (validation selection), then
# test-day percent of the DP optimum with deterministic acting and the paper's stochastic acting.
ablation: fig6_bc_fraction
description: BC percent of the DP optimum vs share of demonstrations (paper Figure 6)
scenarios: null
fractions: [0.0034, 0.01, 0.0175, 0.0241]
quick_fractions: [0.0034, 0.01, 0.0241]
params:                    # on top of the BC code defaults (see configs/methods/bc.yaml)
  balance: true
  ties: soft
  lr: 0.002
  batch_size: 2048
  epochs: 30
  stochastic: false
trainer:                   # per fraction: a fixed number of minibatches, validation at 1000 and 2000
  max_iterations: 2000
  eval_every: 1000
  log_every: 100
quick_trainer:
  max_iterations: 600
  eval_every: null
  log_every: 100
