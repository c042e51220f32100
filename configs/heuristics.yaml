# Heuristic thresholds: SOC (percent) needed to sample class 0 / 1 / 2.
# 'thresholds' are the defaults, fitted on TRAINING days so each heuristic's percent of the DP
# optimum approaches the paper's Table 3 row; 'tuned_thresholds' maximise reward on the same
# training days (the *_tuned rows). Written by `dtlab calibrate`; edit by hand if you like.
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
