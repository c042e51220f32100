# dtlab reproduce, slew-cost variant: every method as percent of the slew DP optimum, and the price of
# agility (slew optimum / base optimum over a grid of slew rates and costs). docs/slew.md.
# The days, battery, geometry and heuristic thresholds are those of reproduce.yaml.
extends: reproduce.yaml
variant: {name: slew, cell: 9, rate: 1, slew_cost: 1}
tuned: true                      # also the *_tuned heuristics: thresholds and slew price fitted on training days
methods: [random, greedy_nadir, greedy_lateral, greedy_radar, greedy_window, bc, qlearning, mpc, dqn_features, ppo_features, dp]
learned:
  qlearning: methods/slew/qlearning_direction.yaml   # the direction state (methods/slew/qlearning.yaml: the cell state)
  mpc: methods/slew/mpc.yaml
  bc: methods/slew/bc.yaml
  dqn_features: methods/slew/dqn_features.yaml
  ppo_features: methods/slew/ppo_features.yaml
ablations: {}
price:                           # the price of agility: slew optimum / base optimum (dtlab/price.py)
  title: Price of agility (cell 9 px)
  grid:
    slew_cost: [0, 1, 2, 4]      # percent SOC per cell (the table's rows)
    rate: [1, 2, 3, 6]           # cells per step (6 = the grid's span: anywhere in one step)
  days: 3                        # test days per scenario
  quick_days: 1
