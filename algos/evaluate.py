"""The one evaluation path of every planner: days in, per-day results against the DP optimum out.

:func:`evaluate_days` plays a planner on days in one of two ways, which give identical numbers
where both exist (docs/learners.md):

* ``play``: the planner's exact fast path (:meth:`~dtlab.algos.base.Planner.play`; for a planner with
  an action table, its replay through the step rule by the variant's problem,
  :meth:`dtlab.algos.variants.Problem.play_table`);
* ``rollout``: a world in eval mode over the days (one row per day) stepped with the planner's
  :meth:`~dtlab.algos.base.Planner.act` on the world's observations.

The oracle of a day (:func:`day_optimum`, the variant's :meth:`~dtlab.algos.variants.Problem.optimum`)
is computed once and cached on its tables.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from dtlab.algos.base import DayInput, Planner, variant_name
from dtlab.algos.variants import problem_of
from dtlab.envs import variants
from dtlab.envs.battery import Battery

PATHS = ("auto", "play", "rollout")


# ----------------------------------------------------------------------------------------------
# days
# ----------------------------------------------------------------------------------------------
def day_seed_of(day: Any, index: int = 0) -> int:
    """The evaluation seed of a day: ``DayInput.day_seed``, a benchmark ``Day.index``, else ``index``."""
    for attr in ("day_seed", "index"):
        v = getattr(day, attr, None)
        if isinstance(v, (int, np.integer)):
            return int(v)
    return int(index)


def day_input(day: Any, battery: Battery, index: int = 0, with_scene: bool = False, variant=None) -> DayInput:
    """A :class:`DayInput` from a benchmark ``Day``, a ``DayInput``, a ``(Scene, SceneTables)``
    pair or bare ``SceneTables``.

    The scene (large) is attached only when ``with_scene`` or the variant needs it.
    """
    variant = variants.coerce(variant)
    need_scene = with_scene or variants.of(variant).needs_scene
    if isinstance(day, DayInput):  # rebound (cheap: its caches live on the tables)
        return DayInput(day.tables, battery, day.day_seed, day.scene, day.name, variant)
    if isinstance(day, tuple) and len(day) == 2:
        scene, tables = day
        return DayInput(tables, battery, int(index), scene if need_scene else None, getattr(scene, "name", f"day{index}"),
                        variant)
    tables = getattr(day, "tables", day)
    scene = getattr(day, "scene", None) if need_scene else None
    name = getattr(day, "name", f"day{index}")
    return DayInput(tables, battery, day_seed_of(day, index), scene, name, variant)


def day_optimum(day: DayInput):
    """The oracle's value of a day from the battery's start state (its variant's
    :meth:`~dtlab.algos.variants.Problem.optimum`: the DP optimum, or the upper bound)."""
    return problem_of(day.variant).optimum(day)


def day_lower_bound(day: DayInput) -> float | None:
    """The oracle's lower bound of a day where the oracle gives bounds (else ``None``)."""
    return problem_of(day.variant).lower_bound(day)


# ----------------------------------------------------------------------------------------------
# results
# ----------------------------------------------------------------------------------------------
@dataclass
class DayResult:
    """Outcome of one planner on one day."""

    method: str
    day: str
    split: str
    total_reward: int
    dp_optimum: int
    mix: np.ndarray  # (4,) steps off / class 0 / class 1 / class 2 (summed over satellites)
    moved: int = 0  # cells slewed (slew variant)
    lower_bound: float | None = None  # constellation: the oracle's lower bound (dp_optimum is the upper)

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
            "total_reward": _num(self.total_reward),
            "dp_optimum": _num(self.dp_optimum),
            "percent_of_optimum": round(self.percent_of_optimum, 4),
            "share_off": float(sh[0]),
            "share_class0": float(sh[1]),
            "share_class1": float(sh[2]),
            "share_class2": float(sh[3]),
            "cells_moved": int(self.moved),
            **({} if self.lower_bound is None else {"lower_bound": float(self.lower_bound),
                                                     "percent_of_lower": round(100.0 * self.total_reward / self.lower_bound
                                                                               if self.lower_bound > 0 else 100.0, 4)}),
        }


def _num(x):
    """An int where the value is integral (base and slew totals), else the float (constellation with rho > 0)."""
    return int(x) if float(x).is_integer() else float(x)


def mean_percent(results: Sequence[DayResult]) -> float:
    """Mean percent of the DP optimum over days (NaN for no days)."""
    return float(np.mean([r.percent_of_optimum for r in results])) if results else float("nan")


# ----------------------------------------------------------------------------------------------
# the exact path
# ----------------------------------------------------------------------------------------------
def play_action_table(table: np.ndarray, day: DayInput, capability: str = "disk"):
    """Replay an action table through the step rule: ``(total, mix (4,), cells moved)``."""
    return problem_of(day.variant).play_table(table, day, capability)


def exact_play(planner: Planner, day: DayInput):
    """The planner's exact fast path on one day: its own :meth:`~dtlab.algos.base.Planner.play`, else the
    replay of its action table; ``None`` when it has neither."""
    out = planner.play(day)
    if out is not None:
        return out
    table = planner.action_table(day)
    return None if table is None else play_action_table(table, day, planner.capability)


# ----------------------------------------------------------------------------------------------
# the rollout path
# ----------------------------------------------------------------------------------------------
def eval_world(days: Sequence[DayInput], observations: Sequence[str], capability: str = "disk"):
    """A world in eval mode over ``days`` (row ``i`` plays day ``i``) producing ``observations``."""
    return problem_of(days[0].variant).eval_world(days, observations, capability)


def rollout(planner: Planner, days: Sequence[DayInput]) -> list[tuple[int, np.ndarray, int]]:
    """Play ``planner.act`` on every day at once through a world: per day ``(total, mix (4,), cells moved)``."""
    days = list(days)
    planner.bind(days)
    world = eval_world(days, planner.required_observations(), planner.capability)
    rewards = np.asarray(days[0].tables.rewards, dtype=np.float64)
    D = len(days)
    moved = np.zeros(D, dtype=np.int64)
    lengths = world.pool.lengths
    obs = world.reset()
    trace = None  # (steps, D, satellites) rewards, booked after the loop
    for step in range(world.max_steps):
        a = planner.act(obs)
        before = world.pointing()
        obs = world.step(a)
        r = obs["reward"].reshape(D, -1)
        if trace is None:
            trace = np.zeros((world.max_steps, *r.shape), dtype=r.dtype)
        trace[step] = r
        if before is not None:  # a pointing state: cells moved (Chebyshev)
            moved += np.abs(world.pointing() - before).max(axis=1)
    if trace is None:
        trace = np.zeros((0, D, 1), dtype=np.float32)
    totals = trace.sum(axis=(0, 2), dtype=np.float64)
    live = (np.arange(trace.shape[0])[:, None] < lengths[None, :D])[:, :, None]  # (steps, D, 1)
    mix = np.zeros((D, 4), dtype=np.int64)
    left = live & (trace > 0)
    for c in range(3):  # which class a sample took (class rewards are distinct)
        hit = left & (trace == rewards[c])
        mix[:, 1 + c] = hit.sum(axis=(0, 2))
        left &= ~hit
    mix[:, 0] = live.sum(axis=(0, 2)) * trace.shape[2] - mix[:, 1:].sum(axis=1)
    return [(_num(round(totals[i], 6)), mix[i], int(moved[i])) for i in range(D)]


# ----------------------------------------------------------------------------------------------
# the entry
# ----------------------------------------------------------------------------------------------
def evaluate_days(planner: Planner, days: Sequence[Any], battery: Battery, split: str = "val", variant=None,
                  path: str = "auto") -> list[DayResult]:
    """Play ``planner`` on each day; per-day :class:`DayResult` against the day's DP optimum.

    Args:
        planner: any :class:`~dtlab.algos.base.Planner` (its ``variant`` must match ``variant``).
        days: benchmark ``Day`` objects, ``DayInput``, ``(Scene, SceneTables)`` pairs or tables.
        battery: the battery rule.
        split: label of the days in the results.
        variant: the variant's options (:mod:`dtlab.envs.variants`; ``None``: the base problem).
        path: ``auto`` (the exact fast path where the planner has one, else a rollout), ``play``
            or ``rollout`` (module docstring).
    """
    if path not in PATHS:
        raise ValueError(f"unknown evaluation path {path!r}; expected one of {PATHS}")
    variant = variants.coerce(variant)
    if not planner.plays(variant):
        raise ValueError(f"planner {planner.name!r} plays the {planner.variant!r} variant, not {variant_name(variant)!r}")
    dis = [day_input(d, battery, i, with_scene=planner.needs_scene, variant=variant) for i, d in enumerate(days)]
    if not dis:
        return []
    played = None
    if path in ("auto", "play"):
        first = exact_play(planner, dis[0])
        if first is not None:
            played = [first] + [exact_play(planner, d) for d in dis[1:]]
        elif path == "play":
            raise ValueError(f"planner {planner.name!r} has no exact fast path (action table or play)")
    if played is None:
        played = rollout(planner, dis)
    out = []
    for d, di, (total, mix, moved) in zip(days, dis, played):
        out.append(DayResult(planner.name, di.name, getattr(d, "split", split), _num(total), day_optimum(di),
                             np.asarray(mix), int(moved), day_lower_bound(di)))
    return out
