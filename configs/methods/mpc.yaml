# Model-predictive control: a receding-horizon DP over the 73 steps the lookahead sensor sees
# whole, with a terminal value of SOC learned from the training days' DP value tables
# (beyond the paper: it has no MPC). algos/mpc.py.
method: mpc
description: >-
  At every step the exact DP of the next 73 steps (R_L - R_P: what greedy window knows) with the
  terminal value g(SOC) = scale * mean over training days and steps of V(t, SOC) - V(t, 0); the
  first action is taken and the window slides. The scale is chosen on the validation days.
params:
  horizon: null            # null: R_L - R_P = 73
  scale_grid: [0.1, 0.15, 0.2, 0.3, 0.4, 0.5, 0.75, 1.0]
  every: 16
trainer:
  eval_every: 1            # every scale is a candidate
  select: best_val
  max_seconds: 600         # safety cap only
  tensorboard: false
quick:
  params: {scale_grid: [0.1, 0.2, 0.3]}
