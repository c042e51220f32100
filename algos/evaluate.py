"""Evaluation shared by every planner: replay a per-day action table through the battery rule.

Every planner in dtlab (DP, heuristics, Q-learning, BC, DQN, PPO) can state its decision at every
``(t, SOC)`` of a day as an action table ``(T, capacity + 1) int8`` (1 = sample). Because the
battery rule is deterministic and what a sample earns at step ``t`` depends only on the scene, one
numba kernel replays any planner on a day exactly; the torchrl env must agree with it to the unit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np

from envs.battery import Battery


@nb.njit(cache=True)
def replay_table(action, cls, rewards, start_soc, capacity, cost, recharge, min_soc):
    """Follow ``action[t, soc]`` from ``start_soc``.

    A sample is taken only where it is allowed (``soc >= min_soc``) and something is reachable
    (``cls[t] >= 0``); otherwise the step counts as off. Returns ``(total int64, mix (4,) int64)``
    with ``mix`` = steps off, on class 0, on class 1, on class 2.
    """
    T = action.shape[0]
    soc = start_soc
    total = 0
    mix = np.zeros(4, dtype=np.int64)
    for t in range(T):
        k = cls[t]
        a = 1 if (action[t, soc] != 0 and soc >= min_soc and k >= 0) else 0
        if a:
            total += rewards[k]
            mix[1 + k] += 1
        else:
            mix[0] += 1
        soc = min(capacity, soc - cost * a + recharge)
    return total, mix


@dataclass
class DayResult:
    """Outcome of one planner on one day."""

    method: str
    day: str
    split: str
    total_reward: int
    dp_optimum: int
    mix: np.ndarray  # (4,) steps off / class 0 / class 1 / class 2

    @property
    def percent_of_optimum(self) -> float:
        """Total reward over the DP optimum, in percent (100 when the optimum is 0)."""
        return 100.0 * self.total_reward / self.dp_optimum if self.dp_optimum > 0 else 100.0

    @property
    def steps(self) -> int:
        """Steps in the day."""
        return int(self.mix.sum())

    def mix_shares(self) -> np.ndarray:
        """``(4,)`` shares of steps off / on each class."""
        return self.mix / max(1, self.steps)

    def as_row(self) -> dict:
        """Flat dict for CSV/JSON."""
        sh = self.mix_shares()
        return {
            "method": self.method,
            "day": self.day,
            "split": self.split,
            "total_reward": int(self.total_reward),
            "dp_optimum": int(self.dp_optimum),
            "percent_of_optimum": round(self.percent_of_optimum, 4),
            "share_off": float(sh[0]),
            "share_class0": float(sh[1]),
            "share_class1": float(sh[2]),
            "share_class2": float(sh[3]),
        }


def replay(action: np.ndarray, cls: np.ndarray, rewards: np.ndarray, battery: Battery, start_soc: int | None = None):
    """Python wrapper of :func:`replay_table`; returns ``(total, mix)``."""
    s = battery.start_soc if start_soc is None else int(start_soc)
    if action.shape != (cls.shape[0], battery.n_soc):
        raise ValueError(f"action table must have shape (T, {battery.n_soc}) = {(cls.shape[0], battery.n_soc)}, got {action.shape}")
    total, mix = replay_table(
        np.ascontiguousarray(action, dtype=np.int8), np.ascontiguousarray(cls, dtype=np.int8),
        np.asarray(rewards, dtype=np.int64), s, battery.capacity, battery.sample_cost, battery.recharge, battery.min_soc,
    )
    return int(total), mix
