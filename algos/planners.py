"""The DP oracle and the heuristics as :class:`~algos.base.Planner` objects."""

from __future__ import annotations

import numpy as np

from algos.base import DayInput, Planner
from algos.dp import solve_dp
from algos.heuristics import HeuristicRule


class DPPlanner(Planner):
    """The oracle: solves Algorithm 1 on the day it is given (full knowledge of the scene)."""

    name = "dp"
    capability = "disk"

    def action_table(self, day: DayInput) -> np.ndarray:
        return solve_dp(day.tables.best_reward("disk"), day.battery).action


class HeuristicPlanner(Planner):
    """A :class:`~algos.heuristics.HeuristicRule` as a planner: sample iff ``SOC >= need[t]``."""

    def __init__(self, rule: HeuristicRule):
        self.rule = rule
        self.name = rule.name
        self.capability = "nadir" if rule.kind == "random" else rule.capability

    def action_table(self, day: DayInput) -> np.ndarray:
        need = self.rule.need(day.tables, day.battery, day.day_seed)
        soc = np.arange(day.battery.n_soc, dtype=np.int16)
        return (soc[None, :] >= need[:, None]).astype(np.int8)
