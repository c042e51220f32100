# Slew rate and cost (the slew variant, docs/slew.md): the pointing cell moves at most `rate` cells
# per step, each cell moved costs `slew_cost` percent of charge. Q-learning over (SOC, pointing cell) and
# the tuned slew heuristic; percent of the slew variant's DP optimum. Quick days;
# docs/results/sweeps/slew.
description: percent of the slew DP optimum vs slew rate and cost (quick days)
base: {config: reproduce_slew, scenario: [cloud, storm], quick: true, method_config: slew/qlearning}  # the cell state (its results predate the direction state)
grid:
  variant.rate: [1, 2, 3]
  variant.slew_cost: [0, 1, 2]
  method: [greedy_window_tuned, qlearning]
