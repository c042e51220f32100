# Figure 5: Q-learning (backward sweep) reward vs N, the number of training states. For each N and
# setting: one Q-table per training day trained on that day's first N steps (mode per_day: the
# paper's "set of models"; every one is measured on the test days), the one the validation days
# pick, and one table on the first N steps of every training day (mode pooled). Values: test-day
# percent of the DP optimum. `dtlab sweep fig5_qlearning_n`; run by `dtlab reproduce`.
ablation: fig5_qlearning_n
description: Q-learning percent of the DP optimum vs number of training states (paper Figure 5)
base:
  config: reproduce
  method: qlearning
  scenario: [cloud, storm]
  method_config: {}        # the Q-learning code defaults (docs/learners.md), not configs/methods/qlearning.yaml
  measure: [candidates]
fixed:
  trainer.eval_every: 1
grid:
  params.first_n: [1000, 3000, 5000, 10000, 20000, 40000, 86400]
  params.mode: [per_day, pooled]
quick_grid:
  params.first_n: [500, 1000, 3000, 6000, 12000]
cells:
  - {label: "alpha 0.4 (paper)", params.alpha: 0.4, params.gamma: 0.99, params.step_size: constant}
  - {label: "alpha 0.02", params.alpha: 0.02, params.gamma: 0.99, params.step_size: constant}
