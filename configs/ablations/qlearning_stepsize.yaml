# Q-learning step size (docs/learners.md): the paper's setting (constant alpha 0.4, gamma 0.99, one
# sweep) beside alternatives. Each setting is trained through the trainer (snapshot after every
# training day swept is a candidate, best on validation); test-day percent of the DP optimum.
ablation: qlearning_stepsize
description: Q-learning step-size schedule, discount and sweeps, paper setting vs alternatives
scenarios: null
settings:
  - label: "constant 0.4 (paper)"
    params: {step_size: constant, alpha: 0.4, gamma: 0.99, sweeps: 1}
  - label: "constant 0.4, last table"
    params: {step_size: constant, alpha: 0.4, gamma: 0.99, sweeps: 1}
    trainer: {select: last}
  - label: "1/n"
    params: {step_size: "1/n", gamma: 0.99, sweeps: 1}
  - label: "1/n, 3 sweeps"
    params: {step_size: "1/n", gamma: 0.99, sweeps: 3}
  - label: "constant 0.4, gamma 0.999"
    params: {step_size: constant, alpha: 0.4, gamma: 0.999, sweeps: 1}
  - label: "alpha searched on val"
    params: {step_size: constant, alpha_grid: [0.4, 0.2, 0.1, 0.05, 0.02, 0.01, 0.005], gamma: 0.99, sweeps: 1}
