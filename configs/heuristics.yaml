# Heuristic thresholds: SOC (percent) needed to sample class 0 / 1 / 2.
# 'thresholds' are the defaults, fitted on TRAINING days so each heuristic's percent of the DP
# optimum approaches the paper's Table 3 row; 'tuned_thresholds' maximise reward on the same
# training days (the *_tuned rows). 'slew_price' is the price (reward per percent SOC) the slew
# forms put on slewing; 'slew_tuned' holds their thresholds and price fitted on the training days
# of the slew variant. Written by `dtlab calibrate [--variant slew]`; edit by hand if you like.
random_p: 0.2
thresholds:
  cloud:
    greedy_nadir: [45, 25, 5]
    greedy_lateral: [60, 10, 5]
    greedy_radar: [60, 10, 5]
    greedy_window: [70, 55, 5]
  storm:
    greedy_nadir: [100, 25, 5]
    greedy_lateral: [60, 25, 5]
    greedy_radar: [60, 10, 5]
    greedy_window: [100, 80, 5]
tuned_thresholds:
  cloud:
    greedy_nadir: [100, 100, 5]
    greedy_lateral: [100, 100, 5]
    greedy_radar: [100, 100, 5]
    greedy_window: [100, 100, 5]
  storm:
    greedy_nadir: [100, 25, 5]
    greedy_lateral: [100, 60, 5]
    greedy_radar: [100, 100, 5]
    greedy_window: [100, 100, 5]
slew_price: 2.0
slew_tuned:
  cloud:
    greedy_nadir:
      thresholds: [100, 100, 5]
      price: 0.0
    greedy_lateral:
      thresholds: [100, 90, 5]
      price: 0.0
    greedy_radar:
      thresholds: [100, 90, 5]
      price: 0.0
    greedy_window:
      thresholds: [100, 100, 5]
      price: 0.0
  storm:
    greedy_nadir:
      thresholds: [100, 10, 5]
      price: 0.0
    greedy_lateral:
      thresholds: [100, 70, 5]
      price: 0.0
    greedy_radar:
      thresholds: [100, 90, 5]
      price: 0.0
    greedy_window:
      thresholds: [100, 90, 5]
      price: 0.0
