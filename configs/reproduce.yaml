# dtlab reproduce: the paper's Tables 2 and 3 (and Figures 5 and 6) on the embedded synthetic benchmark.
# Every number of the model lives here; `dtlab reproduce --config FILE` takes another file of this form.
seed: 0
seeds: 3          # training runs of every learned method whose training depends on its seed (seeds 0, 1, 2)
scenarios: [cloud, storm]

battery: {capacity: 100, sample_cost: 5, recharge: 1, min_soc: 5, start_soc: 100}
geometry: {primary_radius: 27, lookahead_radius: 100}

# Synthetic days (docs/model.md, docs/calibration.md). split = [train, val, test] days; the paper's half-for-test is kept
# and validation is carved out of the training half. Field statistics were calibrated on training
# days so that the heuristic rows approach the paper's Table 3 (docs/calibration.md).
benchmark:
  cloud:
    split: [15, 5, 19]
    steps: 86400
    seed: 1000
    field: {scale_along: 160.0, scale_cross: 160.0, spectrum: powerlaw, beta: 3.0}
  storm:
    split: [3, 2, 5]
    steps: 86400
    seed: 2000
    field: {scale_along: 80.0, scale_cross: 80.0, spectrum: powerlaw, beta: 3.0}

# --quick: a few short days of the same statistics (about a minute end to end).
quick:
  steps: 12000
  split: {cloud: [2, 1, 3], storm: [2, 1, 3]}

heuristics: heuristics.yaml      # thresholds (relative to this file)
tuned: true                      # also report *_tuned heuristics (thresholds fitted on training days)

# Methods in report order. Learned methods are trained on the training days, selected on the
# validation days and evaluated on the test days; each reads its hyperparameters from its file.
# dqn_* and ppo_* are beyond the paper (its future work), marked with a dagger in the tables. The
# image learners (dqn_image, ppo_image, bc_image) have their own config: reproduce_image.yaml.
methods: [random, greedy_nadir, greedy_lateral, greedy_radar, greedy_window, bc, qlearning, qlearning_egreedy,
          mpc, dqn_features, ppo_features, dp]
learned:
  qlearning: methods/qlearning.yaml
  qlearning_egreedy: methods/qlearning_egreedy.yaml
  mpc: methods/mpc.yaml
  bc: methods/bc.yaml
  dqn_features: methods/dqn_features.yaml
  ppo_features: methods/ppo_features.yaml

# Figures 5 and 6 of the paper, and the Q-learning step-size ablation (docs/learners.md): sweep
# files (docs/sweeps.md), run with this config's battery, geometry and days.
ablations:
  fig5: sweeps/fig5_qlearning_n.yaml
  fig6: sweeps/fig6_bc_fraction.yaml
  stepsize: sweeps/qlearning_stepsize.yaml
