# Primary reach: the radius of the disk the radar can point into (R_P, pixels), 10 - 35 px, with
# the lookahead radius kept at 100. Quick days; docs/results/sweeps/primary.
description: percent of the DP optimum vs primary radius (quick days)
base: {config: reproduce, scenario: [cloud, storm], quick: true}
grid:
  geometry.primary_radius: [10, 15, 20, 27, 35]
  method: [greedy_window, greedy_window_tuned, qlearning, mpc]
