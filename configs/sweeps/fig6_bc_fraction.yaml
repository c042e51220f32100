# Figure 6: behavioural cloning reward vs the fraction of (t, SOC) states kept as demonstrations
# (the paper's range is 0.34 % - 2.41 %). Each fraction: one BC fit (validation selection), then
# test-day percent of the DP optimum with deterministic and with the paper's stochastic acting.
# `dtlab sweep fig6_bc_fraction`; run by `dtlab reproduce`.
ablation: fig6_bc_fraction
description: BC percent of the DP optimum vs share of demonstrations (paper Figure 6)
base:
  config: reproduce
  method: bc
  scenario: [cloud, storm]
  method_config: {}        # the BC code defaults, with the keys below
  measure: [bc_acting]
fixed:                     # per fraction: a fixed number of minibatches, validation at 1000 and 2000
  params.balance: true
  params.ties: soft
  params.lr: 0.002
  params.batch_size: 2048
  params.epochs: 30
  params.stochastic: false
  trainer.max_iterations: 2000
  trainer.eval_every: 1000
  trainer.log_every: 100
quick_fixed:
  trainer.max_iterations: 600
  trainer.eval_every: null
grid:
  params.fraction: [0.0034, 0.01, 0.0175, 0.0241]
quick_grid:
  params.fraction: [0.0034, 0.01, 0.0241]
