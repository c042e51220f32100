# Spatial scale of the synthetic fields (the correlation length of the cloud / storm field, pixels;
# the benchmark uses 160 for cloud and 80 for storm), 40 - 320 px along and across track, against
# the heuristic and learned rows. Quick days; docs/results/sweeps/field_scale.
description: percent of the DP optimum vs the synthetic field's spatial scale (quick days)
base: {config: reproduce, scenario: [cloud, storm], quick: true}
grid:
  method: [greedy_window, greedy_window_tuned, qlearning, bc, mpc]
cells:
  - {field.scale_along: 40.0, field.scale_cross: 40.0}
  - {field.scale_along: 80.0, field.scale_cross: 80.0}
  - {field.scale_along: 160.0, field.scale_cross: 160.0}
  - {field.scale_along: 320.0, field.scale_cross: 320.0}
