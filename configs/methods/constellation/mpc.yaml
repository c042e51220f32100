# Model-predictive control in the constellation: every satellite's 73-step window DP on what the
# others left (the remaining values the crosslink gives on its next rows), with the base problem's
# terminal value of charge fitted on single-satellite training days (beyond the paper).
# algos/variants/constellation/mpc.py, docs/constellation.md.
method: mpc
description: >-
  Each satellite runs the base problem's MPC (the exact DP of the 73 rows its lookahead sees
  whole, terminal value g(SOC) = scale * the training days' mean value of charge) on the best
  value left in its disk at each of those rows, given the pixels the satellites sampled before
  the step. Without the crosslink it knows nothing of the others: the single-satellite MPC on
  every satellite. The scale is chosen on the validation days it is trained with: the formation's
  with `dtlab train --variant constellation`; the base problem's in reproduce_constellation.yaml,
  which trains every learned single-satellite method once per scenario there.
params:
  horizon: null            # null: R_L - R_P = 73
  scale_grid: [0.1, 0.2, 0.3]
  every: 16
trainer:
  eval_every: 1            # every scale is a candidate
  select: best_val
  max_seconds: 1200        # safety cap only
  tensorboard: false
quick:
  params: {scale_grid: [0.2]}
