# The 40-cell sweep of the speed target (benchmarks/bench_sweep.py --sweep benchmarks/sweep40.yaml):
# behavioural cloning on the quick days of both scenarios, 20 seeds each (a few seconds a cell).
description: BC x 20 seeds x 2 scenarios on the quick days (sweep backend benchmark)
base: {config: reproduce, method: bc, scenario: [cloud, storm], quick: true}
grid:
  seed: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19]
