"""The base problem's algorithms side: the DP oracle and replay over a day's timeline.

:class:`TimelineProblem` is the problem of every variant whose agent is one satellite with state
``(t, SOC)`` and a per-step :class:`~dtlab.envs.timeline.Timeline` (the base problem; ``eclipse``
and any variant that extends ``base``): the oracle is the exact DP with the timeline's recharge
(:func:`dtlab.algos.dp.dp_optimum`), the replay of an action table is
:func:`dtlab.envs.variants.base.play_table`. The methods written over timelines (the heuristics,
Q-learning, BC, DQN / PPO on features or images, MPC) register for ``base`` and so play every
variant that extends it (:mod:`dtlab.algos.registry`).
"""

from __future__ import annotations

import numpy as np

from dtlab.algos.variants import Problem
from dtlab.envs import variants


class TimelineProblem(Problem):
    """The problem of a single satellite over a timeline (module docstring)."""

    tuning = "thresholds"

    def compute_optimum(self, day) -> int:
        from dtlab.algos.dp import dp_optimum

        b, tl = day.battery, day.timeline()
        return int(dp_optimum(day.tables.best_reward("disk"), b, None if tl.uniform else tl.recharge)[b.start_soc])

    def charge_potential(self, days, battery, options):
        """The value of charge g(SOC) of ``days``' DP (:func:`dtlab.algos.mpc.value_of_charge`)."""
        from dtlab.algos.mpc import value_of_charge

        return value_of_charge(days, battery, variant=options), ()

    def play_table(self, table, day, capability: str = "disk"):
        from dtlab.envs.variants.base import play_table

        b = day.battery
        if table.shape != (day.T, b.n_soc):
            raise ValueError(f"action table must have shape (T, {b.n_soc}) = {(day.T, b.n_soc)}, got {table.shape}")
        cls = np.ascontiguousarray(day.tables.best_class[capability], dtype=np.int8)
        total, mix = play_table(np.ascontiguousarray(table, dtype=np.int8), cls, np.asarray(day.tables.rewards, np.int64),
                                day.timeline().recharge, b.start_soc, b.rule)
        return int(total), mix, 0


PROBLEM = TimelineProblem(variants.get("base"))
