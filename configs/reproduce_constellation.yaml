# dtlab reproduce, constellation variant: formations x crosslink x scenario; every method as percent of the
# oracle's upper bound, the lower bound beside it, and the value of coordination and of crosslink
# (docs/constellation.md). The days, battery, geometry and heuristic thresholds are those of reproduce.yaml.
extends: reproduce.yaml
formations:
  pair_lag40: {n_satellites: 2, lags: [0, 40], offsets: [0, 0]}          # one track, 40 s apart
  trio_lag40: {n_satellites: 3, lags: [0, 40, 80], offsets: [0, 0, 0]}   # one track, 40 s apart
  pair_parallel: {n_satellites: 2, lags: [0, 0], offsets: [-60, 60]}     # side by side, 120 px apart (disjoint reach)
crosslink: [true, false]
tuned: false
methods: [random, greedy_radar, greedy_window, greedy_radar_coord, greedy_window_coord, qlearning, mpc, ippo, mappo,
          bc_joint, dp]
learned:
  qlearning: methods/qlearning.yaml          # trained once per scenario in the base problem, flown by every satellite
  mpc: methods/constellation/mpc.yaml           # fitted in the base problem, flown on what the others left
  ippo: methods/constellation/ippo.yaml
  mappo: methods/constellation/mappo.yaml
  bc_joint: methods/constellation/bc_joint.yaml
ablations: {}
