# Model-predictive control in the slew variant: a receding-horizon slew DP over (t, SOC, cell) on
# what the lookahead sensor sees whole, with a terminal value of cell and SOC learned from the
# training days' slew DP value tables (beyond the paper). algos/variants/slew/mpc.py, docs/slew.md.
method: mpc
description: >-
  At every step the exact slew DP of the window the lookahead sees whole (at most 73 steps ahead)
  from the current SOC and cell, with the terminal value g(cell, SOC) = scale * mean over training
  days and steps of V(t, cell, SOC) - V(t, centre, 0); the first move and sample are taken. The
  window's end moves in blocks of 16 steps (it plans 58 to 73 steps ahead), so one backward pass
  serves 16 decisions. The scale is chosen on the validation days.
params:
  horizon: null            # null: R_L - R_P = 73
  block: 16
  scale_grid: [0.0, 0.05, 0.1, 0.25]
  every: 16
trainer:
  eval_every: 1            # every scale is a candidate
  select: best_val
  max_seconds: 1200        # safety cap only
  tensorboard: false
quick:
  params: {scale_grid: [0.05, 0.1]}
