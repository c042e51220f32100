# The smoke sweep: Q-learning's constant step size x two seeds on the quick cloud days (a 2 x 2
# grid, under a minute). `dtlab sweep smoke [--backend ray]`; docs/sweeps.md.
description: Q-learning step size x seed on the quick cloud days (smoke test of dtlab sweep)
base:
  config: reproduce
  method: qlearning
  scenario: cloud
  quick: true
fixed:                     # every cell: one step size (no search), days in a seeded random order
  params.alpha_grid: null
  params.day_order: shuffled
grid:
  params.alpha: [0.4, 0.1]
  seed: [0, 1]
