sweep:
  description: percent of the DP optimum vs lookahead radius (quick days)
  base:
    config: /work/main/configs/reproduce.yaml
    quick: true
    seed: null
    method_config: null
    measure: []
    overrides: []
  cells:
  - scenario: cloud
    geometry.lookahead_radius: 40
    method: greedy_window
  - scenario: cloud
    geometry.lookahead_radius: 40
    method: greedy_window_tuned
  - scenario: cloud
    geometry.lookahead_radius: 40
    method: qlearning
  - scenario: cloud
    geometry.lookahead_radius: 40
    method: mpc
  - scenario: cloud
    geometry.lookahead_radius: 60
    method: greedy_window
  - scenario: cloud
    geometry.lookahead_radius: 60
    method: greedy_window_tuned
  - scenario: cloud
    geometry.lookahead_radius: 60
    method: qlearning
  - scenario: cloud
    geometry.lookahead_radius: 60
    method: mpc
  - scenario: cloud
    geometry.lookahead_radius: 80
    method: greedy_window
  - scenario: cloud
    geometry.lookahead_radius: 80
    method: greedy_window_tuned
  - scenario: cloud
    geometry.lookahead_radius: 80
    method: qlearning
  - scenario: cloud
    geometry.lookahead_radius: 80
    method: mpc
  - scenario: cloud
    geometry.lookahead_radius: 100
    method: greedy_window
  - scenario: cloud
    geometry.lookahead_radius: 100
    method: greedy_window_tuned
  - scenario: cloud
    geometry.lookahead_radius: 100
    method: qlearning
  - scenario: cloud
    geometry.lookahead_radius: 100
    method: mpc
  - scenario: cloud
    geometry.lookahead_radius: 127
    method: greedy_window
  - scenario: cloud
    geometry.lookahead_radius: 127
    method: greedy_window_tuned
  - scenario: cloud
    geometry.lookahead_radius: 127
    method: qlearning
  - scenario: cloud
    geometry.lookahead_radius: 127
    method: mpc
  - scenario: storm
    geometry.lookahead_radius: 40
    method: greedy_window
  - scenario: storm
    geometry.lookahead_radius: 40
    method: greedy_window_tuned
  - scenario: storm
    geometry.lookahead_radius: 40
    method: qlearning
  - scenario: storm
    geometry.lookahead_radius: 40
    method: mpc
  - scenario: storm
    geometry.lookahead_radius: 60
    method: greedy_window
  - scenario: storm
    geometry.lookahead_radius: 60
    method: greedy_window_tuned
  - scenario: storm
    geometry.lookahead_radius: 60
    method: qlearning
  - scenario: storm
    geometry.lookahead_radius: 60
    method: mpc
  - scenario: storm
    geometry.lookahead_radius: 80
    method: greedy_window
  - scenario: storm
    geometry.lookahead_radius: 80
    method: greedy_window_tuned
  - scenario: storm
    geometry.lookahead_radius: 80
    method: qlearning
  - scenario: storm
    geometry.lookahead_radius: 80
    method: mpc
  - scenario: storm
    geometry.lookahead_radius: 100
    method: greedy_window
  - scenario: storm
    geometry.lookahead_radius: 100
    method: greedy_window_tuned
  - scenario: storm
    geometry.lookahead_radius: 100
    method: qlearning
  - scenario: storm
    geometry.lookahead_radius: 100
    method: mpc
  - scenario: storm
    geometry.lookahead_radius: 127
    method: greedy_window
  - scenario: storm
    geometry.lookahead_radius: 127
    method: greedy_window_tuned
  - scenario: storm
    geometry.lookahead_radius: 127
    method: qlearning
  - scenario: storm
    geometry.lookahead_radius: 127
    method: mpc
