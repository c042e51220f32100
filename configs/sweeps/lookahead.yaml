# Lookahead range: how far ahead the lookahead sensor sees (R_L, pixels of 7 km), 40 - 127 px (the
# largest the per-step tables count: dtlab.envs.geometry.MAX_LOOKAHEAD),
# against the methods that use it (greedy window, MPC: it plans over the R_L - R_P steps the view
# holds whole) and those that do not need it to be long (Q-learning's state, the DP oracle's
# optimum moves with the tables). Quick days; docs/results/sweeps/lookahead.
description: percent of the DP optimum vs lookahead radius (quick days)
base: {config: reproduce, scenario: [cloud, storm], quick: true}
grid:
  geometry.lookahead_radius: [40, 60, 80, 100, 127]
  method: [greedy_window, greedy_window_tuned, qlearning, mpc]
