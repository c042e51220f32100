# Battery rule, one change at a time from the paper's (capacity 100, sample cost 5, recharge 1):
# sample cost 3 / 5 / 8 (cost 8 with min SOC 8, the paper's rule min SOC = cost), recharge 1 / 2,
# capacity 50 / 100 / 200 (start full). Heuristic
# thresholds stay those calibrated for the paper's battery, so the tuned rows show how much a rule
# fitted to one battery loses on another. Quick days; docs/results/sweeps/battery.
description: percent of the DP optimum vs the battery rule (quick days)
base: {config: reproduce, scenario: [cloud, storm], quick: true}
grid:
  method: [greedy_window_tuned, qlearning, mpc, bc]
cells:
  - {label: "paper (100, cost 5, recharge 1)"}
  - {label: "cost 3", battery.sample_cost: 3}
  - {label: "cost 8", battery.sample_cost: 8, battery.min_soc: 8}
  - {label: "recharge 2", battery.recharge: 2}
  - {label: "capacity 50", battery.capacity: 50, battery.start_soc: 50}
  - {label: "capacity 200", battery.capacity: 200, battery.start_soc: 200}
