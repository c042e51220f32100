"""The DP oracle and the heuristics of the paper as :class:`~dtlab.algos.base.Planner` objects.

Both are written over a day's :class:`~dtlab.envs.timeline.Timeline` (the recharge of every
step), so they play the base problem and every variant that extends it (docs/variants.md).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from dtlab.algos.base import DayInput, Planner
from dtlab.algos.dp import solve_dp
from dtlab.algos.heuristics import NEVER, HeuristicRule


def day_recharge(day: DayInput) -> np.ndarray | None:
    """The day's recharge per step (its timeline's), or ``None`` when it is the battery's at every step."""
    tl = day.timeline()
    return None if tl.uniform else tl.recharge


class DPPlanner(Planner):
    """The oracle: solves Algorithm 1 on the day it is given (full knowledge of the scene)."""

    name = "dp"
    capability = "disk"

    def __init__(self, variant: str = "base"):
        self.variant = variant

    def action_table(self, day: DayInput) -> np.ndarray:
        return solve_dp(day.tables.best_reward("disk"), day.battery, recharge=day.timeline().recharge).action


class HeuristicPlanner(Planner):
    """A :class:`~dtlab.algos.heuristics.HeuristicRule` as a planner: sample iff ``SOC >= need[t]``."""

    observations = ("soc_level",)

    def __init__(self, rule: HeuristicRule, variant: str = "base"):
        self.rule = rule
        self.name = rule.name
        self.capability = "nadir" if rule.kind == "random" else rule.capability
        self.variant = variant

    def action_table(self, day: DayInput) -> np.ndarray:
        need = self.rule.need(day.tables, day.battery, day.day_seed, day_recharge(day))
        soc = np.arange(day.battery.n_soc, dtype=np.int16)
        return (soc[None, :] >= need[:, None]).astype(np.int8)

    def bind(self, days: Sequence[DayInput]) -> None:
        needs = [self.rule.need(d.tables, d.battery, d.day_seed, day_recharge(d)) for d in days]
        self._need = np.full((len(days), max(n.shape[0] for n in needs) + 1), NEVER, dtype=np.int16)
        for i, n in enumerate(needs):
            self._need[i, : n.shape[0]] = n

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        return (obs["soc_level"] >= self._need[obs["day"], obs["t"]]).astype(np.int64)
