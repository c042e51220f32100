sweep:
  description: percent of the slew DP optimum vs slew rate and cost (quick days)
  base:
    config: /work/main/configs/reproduce_slew.yaml
    quick: true
    seed: null
    method_config: null
    measure: []
    overrides: []
  cells:
  - scenario: cloud
    variant.rate: 1
    variant.cost: 0
    method: greedy_window_tuned
  - scenario: cloud
    variant.rate: 1
    variant.cost: 0
    method: qlearning
  - scenario: cloud
    variant.rate: 1
    variant.cost: 1
    method: greedy_window_tuned
  - scenario: cloud
    variant.rate: 1
    variant.cost: 1
    method: qlearning
  - scenario: cloud
    variant.rate: 1
    variant.cost: 2
    method: greedy_window_tuned
  - scenario: cloud
    variant.rate: 1
    variant.cost: 2
    method: qlearning
  - scenario: cloud
    variant.rate: 2
    variant.cost: 0
    method: greedy_window_tuned
  - scenario: cloud
    variant.rate: 2
    variant.cost: 0
    method: qlearning
  - scenario: cloud
    variant.rate: 2
    variant.cost: 1
    method: greedy_window_tuned
  - scenario: cloud
    variant.rate: 2
    variant.cost: 1
    method: qlearning
  - scenario: cloud
    variant.rate: 2
    variant.cost: 2
    method: greedy_window_tuned
  - scenario: cloud
    variant.rate: 2
    variant.cost: 2
    method: qlearning
  - scenario: cloud
    variant.rate: 3
    variant.cost: 0
    method: greedy_window_tuned
  - scenario: cloud
    variant.rate: 3
    variant.cost: 0
    method: qlearning
  - scenario: cloud
    variant.rate: 3
    variant.cost: 1
    method: greedy_window_tuned
  - scenario: cloud
    variant.rate: 3
    variant.cost: 1
    method: qlearning
  - scenario: cloud
    variant.rate: 3
    variant.cost: 2
    method: greedy_window_tuned
  - scenario: cloud
    variant.rate: 3
    variant.cost: 2
    method: qlearning
  - scenario: storm
    variant.rate: 1
    variant.cost: 0
    method: greedy_window_tuned
  - scenario: storm
    variant.rate: 1
    variant.cost: 0
    method: qlearning
  - scenario: storm
    variant.rate: 1
    variant.cost: 1
    method: greedy_window_tuned
  - scenario: storm
    variant.rate: 1
    variant.cost: 1
    method: qlearning
  - scenario: storm
    variant.rate: 1
    variant.cost: 2
    method: greedy_window_tuned
  - scenario: storm
    variant.rate: 1
    variant.cost: 2
    method: qlearning
  - scenario: storm
    variant.rate: 2
    variant.cost: 0
    method: greedy_window_tuned
  - scenario: storm
    variant.rate: 2
    variant.cost: 0
    method: qlearning
  - scenario: storm
    variant.rate: 2
    variant.cost: 1
    method: greedy_window_tuned
  - scenario: storm
    variant.rate: 2
    variant.cost: 1
    method: qlearning
  - scenario: storm
    variant.rate: 2
    variant.cost: 2
    method: greedy_window_tuned
  - scenario: storm
    variant.rate: 2
    variant.cost: 2
    method: qlearning
  - scenario: storm
    variant.rate: 3
    variant.cost: 0
    method: greedy_window_tuned
  - scenario: storm
    variant.rate: 3
    variant.cost: 0
    method: qlearning
  - scenario: storm
    variant.rate: 3
    variant.cost: 1
    method: greedy_window_tuned
  - scenario: storm
    variant.rate: 3
    variant.cost: 1
    method: qlearning
  - scenario: storm
    variant.rate: 3
    variant.cost: 2
    method: greedy_window_tuned
  - scenario: storm
    variant.rate: 3
    variant.cost: 2
    method: qlearning
