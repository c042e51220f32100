sweep:
  description: percent of the DP optimum vs the synthetic field's spatial scale (quick
    days)
  base:
    config: /work/main/configs/reproduce.yaml
    quick: true
    seed: null
    method_config: null
    measure: []
    overrides: []
  cells:
  - scenario: cloud
    method: greedy_window
    field.scale_along: 40.0
    field.scale_cross: 40.0
  - scenario: cloud
    method: greedy_window
    field.scale_along: 80.0
    field.scale_cross: 80.0
  - scenario: cloud
    method: greedy_window
    field.scale_along: 160.0
    field.scale_cross: 160.0
  - scenario: cloud
    method: greedy_window
    field.scale_along: 320.0
    field.scale_cross: 320.0
  - scenario: cloud
    method: greedy_window_tuned
    field.scale_along: 40.0
    field.scale_cross: 40.0
  - scenario: cloud
    method: greedy_window_tuned
    field.scale_along: 80.0
    field.scale_cross: 80.0
  - scenario: cloud
    method: greedy_window_tuned
    field.scale_along: 160.0
    field.scale_cross: 160.0
  - scenario: cloud
    method: greedy_window_tuned
    field.scale_along: 320.0
    field.scale_cross: 320.0
  - scenario: cloud
    method: qlearning
    field.scale_along: 40.0
    field.scale_cross: 40.0
  - scenario: cloud
    method: qlearning
    field.scale_along: 80.0
    field.scale_cross: 80.0
  - scenario: cloud
    method: qlearning
    field.scale_along: 160.0
    field.scale_cross: 160.0
  - scenario: cloud
    method: qlearning
    field.scale_along: 320.0
    field.scale_cross: 320.0
  - scenario: cloud
    method: bc
    field.scale_along: 40.0
    field.scale_cross: 40.0
  - scenario: cloud
    method: bc
    field.scale_along: 80.0
    field.scale_cross: 80.0
  - scenario: cloud
    method: bc
    field.scale_along: 160.0
    field.scale_cross: 160.0
  - scenario: cloud
    method: bc
    field.scale_along: 320.0
    field.scale_cross: 320.0
  - scenario: cloud
    method: mpc
    field.scale_along: 40.0
    field.scale_cross: 40.0
  - scenario: cloud
    method: mpc
    field.scale_along: 80.0
    field.scale_cross: 80.0
  - scenario: cloud
    method: mpc
    field.scale_along: 160.0
    field.scale_cross: 160.0
  - scenario: cloud
    method: mpc
    field.scale_along: 320.0
    field.scale_cross: 320.0
  - scenario: storm
    method: greedy_window
    field.scale_along: 40.0
    field.scale_cross: 40.0
  - scenario: storm
    method: greedy_window
    field.scale_along: 80.0
    field.scale_cross: 80.0
  - scenario: storm
    method: greedy_window
    field.scale_along: 160.0
    field.scale_cross: 160.0
  - scenario: storm
    method: greedy_window
    field.scale_along: 320.0
    field.scale_cross: 320.0
  - scenario: storm
    method: greedy_window_tuned
    field.scale_along: 40.0
    field.scale_cross: 40.0
  - scenario: storm
    method: greedy_window_tuned
    field.scale_along: 80.0
    field.scale_cross: 80.0
  - scenario: storm
    method: greedy_window_tuned
    field.scale_along: 160.0
    field.scale_cross: 160.0
  - scenario: storm
    method: greedy_window_tuned
    field.scale_along: 320.0
    field.scale_cross: 320.0
  - scenario: storm
    method: qlearning
    field.scale_along: 40.0
    field.scale_cross: 40.0
  - scenario: storm
    method: qlearning
    field.scale_along: 80.0
    field.scale_cross: 80.0
  - scenario: storm
    method: qlearning
    field.scale_along: 160.0
    field.scale_cross: 160.0
  - scenario: storm
    method: qlearning
    field.scale_along: 320.0
    field.scale_cross: 320.0
  - scenario: storm
    method: bc
    field.scale_along: 40.0
    field.scale_cross: 40.0
  - scenario: storm
    method: bc
    field.scale_along: 80.0
    field.scale_cross: 80.0
  - scenario: storm
    method: bc
    field.scale_along: 160.0
    field.scale_cross: 160.0
  - scenario: storm
    method: bc
    field.scale_along: 320.0
    field.scale_cross: 320.0
  - scenario: storm
    method: mpc
    field.scale_along: 40.0
    field.scale_cross: 40.0
  - scenario: storm
    method: mpc
    field.scale_along: 80.0
    field.scale_cross: 80.0
  - scenario: storm
    method: mpc
    field.scale_along: 160.0
    field.scale_cross: 160.0
  - scenario: storm
    method: mpc
    field.scale_along: 320.0
    field.scale_cross: 320.0
