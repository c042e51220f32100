# Figure 5: Q-learning (backward sweep) reward vs N, the number of training states.
# For each N and setting: one Q-table per training day, trained on that day's first N steps (the
# paper's "set of models"), the one the validation days pick, and one table on the first N steps
# of every training day. Values are test-day percent of the DP optimum (dtlab/ablations.py).
ablation: fig5_qlearning_n
description: Q-learning percent of the DP optimum vs number of training states (paper Figure 5)
scenarios: null            # null = every scenario of the reproduce config
n_values: [1000, 3000, 5000, 10000, 20000, 40000, 86400]
quick_n_values: [500, 1000, 3000, 6000, 12000]
pooled: true
settings:
  - label: "alpha 0.4 (paper)"
    params: {alpha: 0.4, gamma: 0.99, step_size: constant}
  - label: "alpha 0.02"
    params: {alpha: 0.02, gamma: 0.99, step_size: constant}
