"""The DP oracles and the base heuristics as :class:`~dtlab.algos.base.Planner` objects."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from dtlab.algos.base import DayInput, Planner
from dtlab.algos.dp import solve_dp, solve_slew_dp
from dtlab.algos.heuristics import NEVER, HeuristicRule


class DPPlanner(Planner):
    """The oracle: solves Algorithm 1 on the day it is given (full knowledge of the scene)."""

    name = "dp"
    capability = "disk"

    def action_table(self, day: DayInput) -> np.ndarray:
        return solve_dp(day.tables.best_reward("disk"), day.battery).action


class SlewDPPlanner(Planner):
    """The slew oracle: the exact DP over ``(t, SOC, cell)`` on the day it is given (docs/slew.md)."""

    name = "dp"
    variant = "slew"

    def action_table(self, day: DayInput) -> np.ndarray:
        return solve_slew_dp(day.cell_rewards(), day.slew_geometry(), day.battery).action


class HeuristicPlanner(Planner):
    """A :class:`~dtlab.algos.heuristics.HeuristicRule` as a planner: sample iff ``SOC >= need[t]``."""

    observations = ("soc_level",)

    def __init__(self, rule: HeuristicRule):
        self.rule = rule
        self.name = rule.name
        self.capability = "nadir" if rule.kind == "random" else rule.capability

    def action_table(self, day: DayInput) -> np.ndarray:
        need = self.rule.need(day.tables, day.battery, day.day_seed)
        soc = np.arange(day.battery.n_soc, dtype=np.int16)
        return (soc[None, :] >= need[:, None]).astype(np.int8)

    def bind(self, days: Sequence[DayInput]) -> None:
        needs = [self.rule.need(d.tables, d.battery, d.day_seed) for d in days]
        self._need = np.full((len(days), max(n.shape[0] for n in needs) + 1), NEVER, dtype=np.int16)
        for i, n in enumerate(needs):
            self._need[i, : n.shape[0]] = n

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        return (obs["soc_level"] >= self._need[obs["day"], obs["t"]]).astype(np.int64)
