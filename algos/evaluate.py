"""The one evaluation path of every planner: days in, per-day results against the DP optimum out.

:func:`evaluate_days` plays a planner on days in one of two ways, which give identical numbers
where both exist (docs/learners.md):

* ``play``: the planner's exact fast path (:meth:`~dtlab.algos.base.Planner.play`; for a planner with
  an action table, its replay through the step rule: :func:`dtlab.envs.world.play_table`, or
  :func:`dtlab.envs.slew.play_slew_table` in the slew variant);
* ``rollout``: a world in eval mode over the days (one row per day) stepped with the planner's
  :meth:`~dtlab.algos.base.Planner.act` on the world's observations.

The DP optimum of a day (:func:`day_optimum`) is computed once and cached on its tables.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from dtlab.algos.base import DayInput, Planner, variant_name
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

    The scene (large) is attached only when ``with_scene`` or a variant needs it (slew).
    """
    need_scene = with_scene or variant is not None
    if isinstance(day, DayInput):
        if day.battery == battery and day.variant == variant and (day.scene is not None or not need_scene):
            return day
        return DayInput(day.tables, battery, day.day_seed, day.scene, day.name, variant)
    if isinstance(day, tuple) and len(day) == 2:
        scene, tables = day
        return DayInput(tables, battery, int(index), scene if need_scene else None, getattr(scene, "name", f"day{index}"),
                        variant)
    tables = getattr(day, "tables", day)
    scene = getattr(day, "scene", None) if need_scene else None
    name = getattr(day, "name", f"day{index}")
    return DayInput(tables, battery, day_seed_of(day, index), scene, name, variant)


def day_optimum(day: DayInput) -> int:
    """The DP optimum of a day from the battery's start SOC (and cell (0, 0)); cached on its tables."""
    b, v = day.battery, day.variant
    key = ("dp_optimum", b, v)
    cache = day.tables._cache
    if key not in cache:
        if v is None:
            from dtlab.algos.dp import dp_optimum

            cache[key] = int(dp_optimum(day.tables.best_reward("disk"), b)[b.start_soc])
        elif variant_name(v) == "slew":
            from dtlab.algos.dp import slew_dp_optimum

            cache[key] = slew_dp_optimum(day.cell_rewards(), day.slew_geometry(), b).optimum()
        else:  # the constellation: the upper bound (the joint optimum is not computed)
            from dtlab.algos.constellation import day_bounds

            cache[key] = day_bounds(day).upper
    return cache[key]


def day_lower_bound(day: DayInput) -> float | None:
    """The constellation's lower bound of a day (``None`` in the other variants, whose DP is exact)."""
    if variant_name(day.variant) != "constellation":
        return None
    from dtlab.algos.constellation import day_bounds

    return day_bounds(day).lower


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
    b = day.battery
    if day.variant is None:
        from dtlab.envs.world import play_table

        if table.shape != (day.T, b.n_soc):
            raise ValueError(f"action table must have shape (T, {b.n_soc}) = {(day.T, b.n_soc)}, got {table.shape}")
        cls = np.ascontiguousarray(day.tables.best_class[capability], dtype=np.int8)
        total, mix = play_table(np.ascontiguousarray(table, dtype=np.int8), cls, np.asarray(day.tables.rewards, np.int64),
                                b.start_soc, b.capacity, b.sample_cost, b.recharge, b.min_soc)
        return int(total), mix, 0
    from dtlab.envs.slew import play_slew_table

    sg = day.slew_geometry()
    if table.shape != (day.T, b.n_soc, sg.n_cells):
        raise ValueError(f"slew action table must have shape {(day.T, b.n_soc, sg.n_cells)}, got {table.shape}")
    total, mix, moved = play_slew_table(np.ascontiguousarray(table, dtype=np.int8), day.cell_classes(),
                                        np.asarray(day.tables.rewards, np.int64), sg.move_target, sg.move_dist,
                                        b.start_soc, sg.center, b.capacity, b.sample_cost, b.recharge, b.min_soc,
                                        int(sg.slew.cost))
    return int(total), mix, int(moved)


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
    from dtlab.envs.pool import build_pool

    first = days[0]
    entries = [(d.scene, d.tables) if d.scene is not None else d.tables for d in days]
    pool = build_pool(entries, capability)
    kw = dict(mode="eval", battery=first.battery, observations=tuple(observations), check_actions=True)
    if first.variant is None:
        from dtlab.envs.world import BaseWorld

        return BaseWorld(pool, len(days), **kw)
    if variant_name(first.variant) == "constellation":
        from dtlab.envs.constellation import ConstellationWorld

        return ConstellationWorld(pool, len(days), constellation=first.variant, **kw)
    from dtlab.envs.slew import SlewWorld

    return SlewWorld(pool, len(days), slew=first.variant, **kw)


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
        cell_before = getattr(world, "cell", None)
        cell_before = None if cell_before is None else cell_before.copy()
        obs = world.step(a)
        r = obs["reward"].reshape(D, -1)
        if trace is None:
            trace = np.zeros((world.max_steps, *r.shape), dtype=r.dtype)
        trace[step] = r
        if cell_before is not None:
            sg = world.sg
            moved += np.abs(sg.cells[world.cell] - sg.cells[cell_before]).max(axis=1)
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
        variant: ``None`` (base) or the variant's options (:class:`dtlab.envs.slew.Slew`).
        path: ``auto`` (the exact fast path where the planner has one, else a rollout), ``play``
            or ``rollout`` (module docstring).
    """
    if path not in PATHS:
        raise ValueError(f"unknown evaluation path {path!r}; expected one of {PATHS}")
    if planner.variant != variant_name(variant):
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
