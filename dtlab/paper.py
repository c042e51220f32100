"""The paper's published numbers (Breitfeld et al., Tables 2 and 3), for side-by-side reports."""

from __future__ import annotations

#: Table 3: percent of total possible reward (DP optimum), per method and scenario.
TABLE3 = {
    "random": {"cloud": 25.91, "storm": 14.12},
    "greedy_nadir": {"cloud": 34.57, "storm": 23.29},
    "greedy_lateral": {"cloud": 55.58, "storm": 42.45},
    "greedy_radar": {"cloud": 74.86, "storm": 65.18},
    "greedy_window": {"cloud": 87.50, "storm": 82.57},
    "bc": {"cloud": 95.84, "storm": 91.27},
    "qlearning": {"cloud": 98.67, "storm": 94.66},
    "dp": {"cloud": 100.00, "storm": 100.00},
}

#: Table 2: percent of time spent off / on class 0 / 1 / 2, per method and scenario.
TABLE2 = {
    "cloud": {
        "random": (80.37, 13.31, 4.33, 1.99),
        "greedy_nadir": (79.98, 10.07, 7.37, 2.57),
        "greedy_lateral": (79.98, 6.43, 9.09, 4.50),
        "greedy_radar": (79.98, 4.28, 9.35, 6.39),
        "greedy_window": (80.00, 4.29, 7.93, 7.78),
        "bc": (79.98, 4.16, 7.34, 8.52),
        "qlearning": (84.42, 0.00, 6.52, 9.06),
        "dp": (80.00, 3.67, 7.24, 9.08),
    },
    "storm": {
        "random": (80.37, 18.82, 0.78, 0.03),
        "greedy_nadir": (79.99, 18.01, 1.88, 0.12),
        "greedy_lateral": (79.99, 15.47, 4.23, 0.31),
        "greedy_radar": (79.99, 13.17, 6.23, 0.60),
        "greedy_window": (80.02, 13.17, 5.79, 1.01),
        "bc": (79.99, 13.14, 5.71, 1.16),
        "qlearning": (80.17, 13.12, 5.41, 1.30),
        "dp": (80.00, 12.28, 6.40, 1.32),
    },
}

#: Display names of methods, in the paper's column order; extra methods follow.
DISPLAY = {
    "random": "Random",
    "greedy_nadir": "Greedy Nadir",
    "greedy_lateral": "Greedy Lateral",
    "greedy_radar": "Greedy Radar",
    "greedy_window": "Greedy Window",
    "bc": "Behavioural Cloning",
    "qlearning": "Q-Learning (sweep)",
    "dp": "Oracle (DP)",
}
