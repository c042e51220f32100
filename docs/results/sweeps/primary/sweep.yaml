sweep:
  description: percent of the DP optimum vs primary radius (quick days)
  base:
    config: /work/main/configs/reproduce.yaml
    quick: true
    seed: null
    method_config: null
    measure: []
    overrides: []
  cells:
  - scenario: cloud
    geometry.primary_radius: 10
    method: greedy_window
  - scenario: cloud
    geometry.primary_radius: 10
    method: greedy_window_tuned
  - scenario: cloud
    geometry.primary_radius: 10
    method: qlearning
  - scenario: cloud
    geometry.primary_radius: 10
    method: mpc
  - scenario: cloud
    geometry.primary_radius: 15
    method: greedy_window
  - scenario: cloud
    geometry.primary_radius: 15
    method: greedy_window_tuned
  - scenario: cloud
    geometry.primary_radius: 15
    method: qlearning
  - scenario: cloud
    geometry.primary_radius: 15
    method: mpc
  - scenario: cloud
    geometry.primary_radius: 20
    method: greedy_window
  - scenario: cloud
    geometry.primary_radius: 20
    method: greedy_window_tuned
  - scenario: cloud
    geometry.primary_radius: 20
    method: qlearning
  - scenario: cloud
    geometry.primary_radius: 20
    method: mpc
  - scenario: cloud
    geometry.primary_radius: 27
    method: greedy_window
  - scenario: cloud
    geometry.primary_radius: 27
    method: greedy_window_tuned
  - scenario: cloud
    geometry.primary_radius: 27
    method: qlearning
  - scenario: cloud
    geometry.primary_radius: 27
    method: mpc
  - scenario: cloud
    geometry.primary_radius: 35
    method: greedy_window
  - scenario: cloud
    geometry.primary_radius: 35
    method: greedy_window_tuned
  - scenario: cloud
    geometry.primary_radius: 35
    method: qlearning
  - scenario: cloud
    geometry.primary_radius: 35
    method: mpc
  - scenario: storm
    geometry.primary_radius: 10
    method: greedy_window
  - scenario: storm
    geometry.primary_radius: 10
    method: greedy_window_tuned
  - scenario: storm
    geometry.primary_radius: 10
    method: qlearning
  - scenario: storm
    geometry.primary_radius: 10
    method: mpc
  - scenario: storm
    geometry.primary_radius: 15
    method: greedy_window
  - scenario: storm
    geometry.primary_radius: 15
    method: greedy_window_tuned
  - scenario: storm
    geometry.primary_radius: 15
    method: qlearning
  - scenario: storm
    geometry.primary_radius: 15
    method: mpc
  - scenario: storm
    geometry.primary_radius: 20
    method: greedy_window
  - scenario: storm
    geometry.primary_radius: 20
    method: greedy_window_tuned
  - scenario: storm
    geometry.primary_radius: 20
    method: qlearning
  - scenario: storm
    geometry.primary_radius: 20
    method: mpc
  - scenario: storm
    geometry.primary_radius: 27
    method: greedy_window
  - scenario: storm
    geometry.primary_radius: 27
    method: greedy_window_tuned
  - scenario: storm
    geometry.primary_radius: 27
    method: qlearning
  - scenario: storm
    geometry.primary_radius: 27
    method: mpc
  - scenario: storm
    geometry.primary_radius: 35
    method: greedy_window
  - scenario: storm
    geometry.primary_radius: 35
    method: greedy_window_tuned
  - scenario: storm
    geometry.primary_radius: 35
    method: qlearning
  - scenario: storm
    geometry.primary_radius: 35
    method: mpc
