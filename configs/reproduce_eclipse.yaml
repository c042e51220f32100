# dtlab reproduce, eclipse variant: every method as percent of the eclipse DP optimum (the battery does
# not charge in Earth's shadow, 36 % of each 5,928-step orbit), and the price of eclipse (the eclipse
# optimum as percent of the base optimum for eclipse fractions 0 .. 0.4). docs/eclipse.md.
# The days, battery, geometry and heuristic thresholds are those of reproduce.yaml; the methods are the
# base problem's (every base method plays the eclipse variant through its timeline), with the base configs
# but BC's: methods/eclipse/bc.yaml (the rich features, chosen on validation days).
extends: reproduce.yaml
variant: {name: eclipse, eclipse_fraction: 0.36, orbit_steps: 5928, eclipse_phase: 0, eclipse_recharge: 0}
tuned: true                      # the *_tuned heuristics take the base problem's tuned thresholds
methods: [random, greedy_nadir, greedy_lateral, greedy_radar, greedy_window, bc, qlearning, mpc, dqn_features,
          ppo_features, dp]
learned:
  qlearning: methods/qlearning.yaml
  bc: methods/eclipse/bc.yaml
  mpc: methods/mpc.yaml
  dqn_features: methods/dqn_features.yaml
  ppo_features: methods/ppo_features.yaml
ablations: {}
price:                           # the price of eclipse: eclipse optimum / base optimum (dtlab/price.py)
  title: Price of eclipse (5,928-step orbit)
  grid:
    eclipse_fraction: [0.0, 0.1, 0.2, 0.3, 0.36, 0.4]
  days: 3                        # test days per scenario
  quick_days: 1
