# Q-learning step size (docs/learners.md): the paper's setting (constant alpha 0.4, gamma 0.99, one
# sweep) beside alternatives. Each setting is trained through the trainer (the snapshot after every
# training day swept is a candidate, best on validation); test-day percent of the DP optimum.
# `dtlab sweep qlearning_stepsize`; run by `dtlab reproduce`.
ablation: qlearning_stepsize
description: Q-learning step-size schedule, discount and sweeps, paper setting vs alternatives
base:
  config: reproduce
  method: qlearning
  scenario: [cloud, storm]
  method_config: {}
cells:
  - {label: "constant 0.4 (paper)", params.step_size: constant, params.alpha: 0.4, params.gamma: 0.99, params.sweeps: 1}
  - {label: "constant 0.4, last table", params.step_size: constant, params.alpha: 0.4, params.gamma: 0.99,
     params.sweeps: 1, trainer.select: last}
  - {label: "1/n", params.step_size: "1/n", params.gamma: 0.99, params.sweeps: 1}
  - {label: "1/n, 3 sweeps", params.step_size: "1/n", params.gamma: 0.99, params.sweeps: 3}
  - {label: "constant 0.4, gamma 0.999", params.step_size: constant, params.alpha: 0.4, params.gamma: 0.999, params.sweeps: 1}
  - {label: "alpha searched on val", params.step_size: constant,
     params.alpha_grid: [0.4, 0.2, 0.1, 0.05, 0.02, 0.01, 0.005], params.gamma: 0.99, params.sweeps: 1}
