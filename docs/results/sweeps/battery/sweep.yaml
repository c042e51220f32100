sweep:
  description: percent of the DP optimum vs the battery rule (quick days)
  base:
    config: /work/main/configs/reproduce.yaml
    quick: true
    seed: null
    method_config: null
    measure: []
    overrides: []
  cells:
  - scenario: cloud
    method: greedy_window_tuned
    label: paper (100, cost 5, recharge 1)
  - scenario: cloud
    method: greedy_window_tuned
    label: cost 3
    battery.sample_cost: 3
  - scenario: cloud
    method: greedy_window_tuned
    label: cost 8
    battery.sample_cost: 8
    battery.min_soc: 8
  - scenario: cloud
    method: greedy_window_tuned
    label: recharge 2
    battery.recharge: 2
  - scenario: cloud
    method: greedy_window_tuned
    label: capacity 50
    battery.capacity: 50
    battery.start_soc: 50
  - scenario: cloud
    method: greedy_window_tuned
    label: capacity 200
    battery.capacity: 200
    battery.start_soc: 200
  - scenario: cloud
    method: qlearning
    label: paper (100, cost 5, recharge 1)
  - scenario: cloud
    method: qlearning
    label: cost 3
    battery.sample_cost: 3
  - scenario: cloud
    method: qlearning
    label: cost 8
    battery.sample_cost: 8
    battery.min_soc: 8
  - scenario: cloud
    method: qlearning
    label: recharge 2
    battery.recharge: 2
  - scenario: cloud
    method: qlearning
    label: capacity 50
    battery.capacity: 50
    battery.start_soc: 50
  - scenario: cloud
    method: qlearning
    label: capacity 200
    battery.capacity: 200
    battery.start_soc: 200
  - scenario: cloud
    method: mpc
    label: paper (100, cost 5, recharge 1)
  - scenario: cloud
    method: mpc
    label: cost 3
    battery.sample_cost: 3
  - scenario: cloud
    method: mpc
    label: cost 8
    battery.sample_cost: 8
    battery.min_soc: 8
  - scenario: cloud
    method: mpc
    label: recharge 2
    battery.recharge: 2
  - scenario: cloud
    method: mpc
    label: capacity 50
    battery.capacity: 50
    battery.start_soc: 50
  - scenario: cloud
    method: mpc
    label: capacity 200
    battery.capacity: 200
    battery.start_soc: 200
  - scenario: cloud
    method: bc
    label: paper (100, cost 5, recharge 1)
  - scenario: cloud
    method: bc
    label: cost 3
    battery.sample_cost: 3
  - scenario: cloud
    method: bc
    label: cost 8
    battery.sample_cost: 8
    battery.min_soc: 8
  - scenario: cloud
    method: bc
    label: recharge 2
    battery.recharge: 2
  - scenario: cloud
    method: bc
    label: capacity 50
    battery.capacity: 50
    battery.start_soc: 50
  - scenario: cloud
    method: bc
    label: capacity 200
    battery.capacity: 200
    battery.start_soc: 200
  - scenario: storm
    method: greedy_window_tuned
    label: paper (100, cost 5, recharge 1)
  - scenario: storm
    method: greedy_window_tuned
    label: cost 3
    battery.sample_cost: 3
  - scenario: storm
    method: greedy_window_tuned
    label: cost 8
    battery.sample_cost: 8
    battery.min_soc: 8
  - scenario: storm
    method: greedy_window_tuned
    label: recharge 2
    battery.recharge: 2
  - scenario: storm
    method: greedy_window_tuned
    label: capacity 50
    battery.capacity: 50
    battery.start_soc: 50
  - scenario: storm
    method: greedy_window_tuned
    label: capacity 200
    battery.capacity: 200
    battery.start_soc: 200
  - scenario: storm
    method: qlearning
    label: paper (100, cost 5, recharge 1)
  - scenario: storm
    method: qlearning
    label: cost 3
    battery.sample_cost: 3
  - scenario: storm
    method: qlearning
    label: cost 8
    battery.sample_cost: 8
    battery.min_soc: 8
  - scenario: storm
    method: qlearning
    label: recharge 2
    battery.recharge: 2
  - scenario: storm
    method: qlearning
    label: capacity 50
    battery.capacity: 50
    battery.start_soc: 50
  - scenario: storm
    method: qlearning
    label: capacity 200
    battery.capacity: 200
    battery.start_soc: 200
  - scenario: storm
    method: mpc
    label: paper (100, cost 5, recharge 1)
  - scenario: storm
    method: mpc
    label: cost 3
    battery.sample_cost: 3
  - scenario: storm
    method: mpc
    label: cost 8
    battery.sample_cost: 8
    battery.min_soc: 8
  - scenario: storm
    method: mpc
    label: recharge 2
    battery.recharge: 2
  - scenario: storm
    method: mpc
    label: capacity 50
    battery.capacity: 50
    battery.start_soc: 50
  - scenario: storm
    method: mpc
    label: capacity 200
    battery.capacity: 200
    battery.start_soc: 200
  - scenario: storm
    method: bc
    label: paper (100, cost 5, recharge 1)
  - scenario: storm
    method: bc
    label: cost 3
    battery.sample_cost: 3
  - scenario: storm
    method: bc
    label: cost 8
    battery.sample_cost: 8
    battery.min_soc: 8
  - scenario: storm
    method: bc
    label: recharge 2
    battery.recharge: 2
  - scenario: storm
    method: bc
    label: capacity 50
    battery.capacity: 50
    battery.start_soc: 50
  - scenario: storm
    method: bc
    label: capacity 200
    battery.capacity: 200
    battery.start_soc: 200
