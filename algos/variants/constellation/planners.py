"""Planners of the constellation variant: the sequential-DP oracle plan, independent and
coordinated heuristics, and any single-satellite planner flown by every satellite on its own
(docs/constellation.md).

A constellation planner acts on the world's per-agent observations (``[B, N, ...]``) and
returns actions ``[B, N]``; where every satellite has an action table over its own
``(step, SOC)`` the day is played exactly by :func:`dtlab.algos.variants.constellation.bounds.play_plans`.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence

import numpy as np

from dtlab.algos.base import DayInput, Planner
from dtlab.algos.variants.constellation.bounds import Bounds, DayFormation, constellation_bounds, play_plans
from dtlab.algos.heuristics import NEVER, HeuristicRule
from dtlab.envs import variants


def formation_of(day: DayInput) -> DayFormation:
    """The :class:`~dtlab.algos.variants.constellation.bounds.DayFormation` of a day (cached on its tables)."""
    key = ("formation", day.variant, day.battery)
    cache = day.tables._cache
    if key not in cache:
        if day.scene is None:
            raise ValueError(f"day {day.name!r}: the constellation needs the scene pixels")
        v = variants.of(day.variant)
        cache[key] = DayFormation.of(day.scene, day.tables, day.variant, battery=day.battery,
                                     recharge_of=lambda i: v.satellite_recharge(day.tables, day.battery, day.variant, i))
    return cache[key]


def day_bounds(day: DayInput) -> Bounds:
    """The oracle bounds of a day (cached on its tables)."""
    key = ("bounds", day.variant, day.battery)
    cache = day.tables._cache
    if key not in cache:
        cache[key] = constellation_bounds(formation_of(day), day.battery)
    return cache[key]


def day_plans(day: DayInput) -> np.ndarray:
    """The oracle's joint plan of a day (the lower bound's, ``(N, Tg, n_soc) int8``): the cached
    bounds' when there are some, else the bounds without the per-pixel dual and the pair bound (they
    change the upper bound only; cached apart, so :func:`day_bounds` still computes the full ones)."""
    cache = day.tables._cache
    key = ("bounds", day.variant, day.battery)
    if key in cache:
        return cache[key].plans
    key = ("plans", day.variant, day.battery)
    if key not in cache:
        cache[key] = constellation_bounds(formation_of(day), day.battery, dual_iterations=0, paired=False).plans
    return cache[key]


def satellite_day(day: DayInput, i: int) -> DayInput:
    """What satellite ``i`` flies of a day: the single-satellite problem on its own track (its
    tables and the scene; the base problem, or the profile of a composed variant with its lag)."""
    df = formation_of(day)
    opts = variants.of(day.variant).satellite_options(day.variant, i)
    return DayInput(df.tables[i], day.battery, day.day_seed, day.scene, f"{day.name}-sat{i}", opts)


def to_global(table: np.ndarray, lag: int, Tg: int) -> np.ndarray:
    """A satellite's action table over its rows ``(T, n_soc)`` on the global step axis ``(Tg, n_soc)``
    (global step ``g`` is row ``g - lag``; off while it is not over the scene)."""
    out = np.zeros((Tg, table.shape[1]), dtype=np.int8)
    T = min(table.shape[0], Tg - lag)
    out[lag: lag + T] = table[:T]
    return out


def _flat(x: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(x)


class ConstellationPlanner(Planner):
    """Base class: plays the constellation variant (``act`` takes and returns ``[B, N]``), and every
    variant that extends it (a constellation over an eclipse profile: the days say so)."""

    variant = "constellation"
    plays_extensions = True

    def plans(self, day: DayInput) -> np.ndarray | None:
        """Per-satellite action tables ``(N, Tg, n_soc) int8`` over the global step, or ``None``."""
        return None

    def play(self, day: DayInput):
        plans = self.plans(day)
        if plans is None:
            return None
        totals, mix, _ = play_plans(formation_of(day), plans, day.battery)
        return float(totals.sum()), mix.sum(axis=0), 0

    def bind(self, days: Sequence[DayInput]) -> None:
        tabs = [self.plans(d) for d in days]
        if any(t is None for t in tabs):
            raise TypeError(f"planner {self.name!r} has neither plans nor its own bind/act")
        Tg = max(t.shape[1] for t in tabs)
        out = np.zeros((len(tabs), tabs[0].shape[0], Tg + 1, tabs[0].shape[2]), dtype=np.int8)
        for k, t in enumerate(tabs):
            out[k, :, : t.shape[1]] = t
        self._bound_plans = out

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        P = self._bound_plans
        N = P.shape[1]
        d = obs["day"][:, None]
        g = obs["t"][:, None]
        return P[d, np.arange(N)[None, :], g, obs["soc_level"]].astype(np.int64)

    observations = ("soc_level",)

    def required_observations(self) -> tuple[str, ...]:
        return tuple(dict.fromkeys(("day", "t", *self.observations)))


class SequentialDPPlanner(ConstellationPlanner):
    """The oracle's plan: the best joint plan of the lower bound (sequential DP + coordinate ascent)."""

    name = "dp"

    def plans(self, day: DayInput) -> np.ndarray:
        return day_bounds(day).plans


class IndependentPlanner(ConstellationPlanner):
    """Every satellite flies a single-satellite planner on its own track, ignoring the others.

    With an action table (DP, heuristics, tabular and network planners in the base problem) each
    satellite's table is computed on its own tables and the day played exactly; otherwise each
    satellite acts on its own base observations (``features``, ``qstate``, ``soc_level``,
    ``action_mask`` and its own row ``local_t``).
    """

    def __init__(self, base: Planner, name: str | None = None):
        if "timeline" not in variants.get(base.variant).provides:
            raise ValueError(f"planner {base.name!r} plays the {base.variant!r} variant; an independent satellite flies a "
                             "single-satellite planner whose state is (t, SOC)")
        self.base = base
        self.name = name or base.name
        self.needs_scene = True
        self.observations = tuple(dict.fromkeys(("soc_level", "local_t", *[k for k in base.required_observations()
                                                                           if k not in ("day", "t")])))

    def plans(self, day: DayInput) -> np.ndarray | None:
        df = formation_of(day)
        out = []
        for i, lag in enumerate(df.lags):
            tab = self.base.action_table(satellite_day(day, i))
            if tab is None:
                return None
            out.append(to_global(tab, int(lag), df.Tg))
        return np.stack(out)

    def bind(self, days: Sequence[DayInput]) -> None:
        if self.plans(days[0]) is not None:
            return super().bind(days)
        N = formation_of(days[0]).constellation.n_satellites
        self._last_row = max(d.T for d in days)  # a satellite not over the scene reads a row its tables have
        self._per_agent = []
        for i in range(N):
            p = copy.copy(self.base)
            p.bind([satellite_day(d, i) for d in days])
            self._per_agent.append(p)
        self._bound_plans = None

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        if getattr(self, "_bound_plans", None) is not None:
            return super().act(obs)
        B = obs["day"].shape[0]
        out = np.zeros((B, len(self._per_agent)), dtype=np.int64)
        for i, p in enumerate(self._per_agent):
            o = {k: _flat(obs[k][:, i]) for k in self.observations}  # its own per-agent observations
            o["day"] = obs["day"]
            o["t"] = np.clip(obs["local_t"][:, i], 0, self._last_row)  # its own row (nothing is in reach off the scene)
            out[:, i] = p.act(o)
        return out


class CoordinatedHeuristicPlanner(ConstellationPlanner):
    """A base heuristic that skips what was taken: it reads the best *remaining* value in reach.

    Each satellite samples iff its SOC reaches the threshold of the highest class whose reward the
    best remaining value in its reach reaches (the world's ``observation[13]``, with crosslink) and, for the window
    rule, the reserve its independent rule keeps for a better class ahead (the part of its need
    table above the threshold of the class it would have taken); nothing remaining: no sample.
    """

    observations = ("soc_level", "local_t", "observation")

    def __init__(self, rule: HeuristicRule, name: str | None = None):
        self.rule = rule
        self.name = name or f"{rule.name}_coord"
        self.needs_scene = True

    def bind(self, days: Sequence[DayInput]) -> None:
        c = days[0].variant
        if not c.crosslink:
            raise ValueError(f"{self.name}: coordinated heuristics need the crosslink (crosslink: true)")
        N = c.n_satellites
        dfs = [formation_of(d) for d in days]
        Tg = max(df.Tg for df in dfs) + 1
        thr = np.maximum(np.asarray(self.rule.thresholds, dtype=np.int64), days[0].battery.min_soc)
        self._thr = thr
        # the window's reserve: how far its need exceeds the threshold of the base class, per step
        self._reserve = np.zeros((len(days), N, Tg), dtype=np.int64)
        for k, (d, df) in enumerate(zip(days, dfs)):
            for i in range(N):
                need = self.rule.need(df.tables[i], d.battery, d.day_seed).astype(np.int64)
                cls = df.tables[i].best_class[self.rule.capability]
                own = np.where(cls >= 0, thr[np.maximum(cls, 0)], need)
                res = np.where(need < NEVER, need - own, 0)
                lag = int(df.lags[i])
                self._reserve[k, i, lag: lag + res.shape[0]] = res
        rw = np.asarray(days[0].tables.rewards, dtype=np.float64)
        self._rewards, self._rmax = rw, float(max(rw.max(), 1))

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        N = self._reserve.shape[1]
        reserve = self._reserve[obs["day"][:, None], np.arange(N)[None, :], obs["t"][:, None]]
        remaining = obs["observation"][..., 13].astype(np.float64) * self._rmax
        # the class whose reward the best remaining value reaches (a revisit worth rho times class 2
        # may be worth class 1's threshold); -1: nothing left
        k = np.full(remaining.shape, -1)
        for c in range(3):
            k = np.where(remaining >= self._rewards[c] * (1 - 1e-6), c, k)
        need = np.where(k >= 0, self._thr[np.maximum(k, 0)] + reserve, NEVER)
        return ((obs["soc_level"] >= need) & (remaining > 0)).astype(np.int64)
