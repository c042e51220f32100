"""Heuristic planners of the paper (random, greedy nadir/lateral/radar/window), as SOC-threshold rules.

The paper does not publish its heuristics' rules; dtlab defines them so (docs/model.md):

* **random**: sees nadir only; at each step where nadir holds data and ``SOC >= min_soc`` it samples
  with probability ``p`` (a counter-based hash of ``(seed, day_seed, t)``, so the draw of a step
  does not depend on batch layout).
* **greedy nadir / lateral / radar**: sees the nadir pixel / the lateral row / the primary disk;
  samples the best visible class ``k`` when ``SOC >= thresholds[k]``.
* **greedy window**: as greedy radar, and it also looks at the next ``visible_steps`` steps (whose
  primary disks lie inside the lookahead view): if a *strictly better* class ``k'`` is reachable
  there, first at ``d`` steps ahead, it samples now only if it can afford both, i.e. if after
  sampling now and idling ``d - 1`` steps the SOC would still be ``>= thresholds[k']``.

Every rule is, per step, "sample iff ``SOC >= need[t]``" for a per-step table ``need`` that depends
only on the scene (and the seed), never on the agent's past. That is what makes the heuristics
exact env policies and lets many days run in one numba kernel.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numba as nb
import numpy as np

from dtlab.envs.battery import Battery
from dtlab.envs.rules import base_step
from dtlab.envs.tables import SceneTables
from dtlab.envs.timeline import cumulative_recharge

NEVER = np.int16(32_000)  # a need above any SOC: never sample
KINDS = ("random", "greedy", "window")
HEURISTIC_NAMES = ("random", "greedy_nadir", "greedy_lateral", "greedy_radar", "greedy_window")


@nb.njit(cache=True)
def _splitmix_uniform(seed, day_seed, T):
    """``(T,)`` float64 uniforms from a splitmix64 hash of ``(seed, day_seed, t)``."""
    out = np.empty(T, dtype=np.float64)
    base = np.uint64(seed) * np.uint64(0x9E3779B97F4A7C15) ^ np.uint64(day_seed) * np.uint64(0xBF58476D1CE4E5B9)
    for t in range(T):
        z = base + np.uint64(t + 1) * np.uint64(0x9E3779B97F4A7C15)
        z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        z = z ^ (z >> np.uint64(31))
        out[t] = (z >> np.uint64(11)) * (1.0 / 9007199254740992.0)
    return out


@nb.njit(cache=True)
def _next_better(best_class, horizon):
    """For each ``t``: distance ``d`` to the first step in ``(t, t + horizon]`` whose class beats ``best_class[t]``
    (``0`` if none) and that class. Returns ``(d int32 (T,), k int8 (T,))``."""
    T = best_class.shape[0]
    d = np.zeros(T, dtype=np.int32)
    k = np.full(T, -1, dtype=np.int8)
    for t in range(T):
        c = best_class[t]
        if c < 0 or c == 2:
            continue
        for u in range(t + 1, min(T, t + horizon + 1)):
            if best_class[u] > c:
                d[t] = u - t
                k[t] = best_class[u]
                break
    return d, k


@nb.njit(cache=True, parallel=True)
def simulate_need(need, cls, recharge, lengths, rewards, bat, start_soc):
    """Run "sample iff SOC >= need[d, t]" on ``D`` days at once.

    Every step goes through the step rule (:func:`dtlab.envs.rules.base_step`).

    Args:
        need: ``(D, Tmax) int16`` per-step SOC needed to sample (``NEVER`` = never).
        cls: ``(D, Tmax) int8`` class a sample takes at each step (``-1`` = nothing reachable).
        recharge: ``(D, Tmax) int64`` the days' timelines' recharge per step.
        lengths: ``(D,)`` steps of each day (padding beyond is ignored).
        rewards: ``(3,) int64`` class rewards.
        bat: ``(capacity, sample cost, min_soc)`` (:attr:`dtlab.envs.battery.Battery.rule`).
    Returns:
        ``(totals (D,) int64, mix (D, 4) int64)`` with ``mix`` = steps off, on class 0, 1, 2.
    """
    capacity, cost, min_soc = bat
    D = need.shape[0]
    totals = np.zeros(D, dtype=np.int64)
    mix = np.zeros((D, 4), dtype=np.int64)
    for d in nb.prange(D):
        soc = start_soc
        total = 0
        for t in range(lengths[d]):
            k = cls[d, t]
            a = 1 if soc >= need[d, t] else 0
            soc, got, on = base_step(soc, a, rewards[k] if k >= 0 else -1, capacity, cost, recharge[d, t], min_soc)
            if on:
                total += got
                mix[d, 1 + k] += 1
            else:
                mix[d, 0] += 1
        totals[d] = total
    return totals, mix


@dataclass(frozen=True)
class HeuristicRule:
    """A heuristic planner (see module docstring).

    Attributes:
        name: report name (``greedy_radar`` ...).
        kind: ``random`` | ``greedy`` | ``window``.
        capability: what it can reach and see: ``nadir`` | ``lateral`` | ``disk``.
        thresholds: SOC needed to sample class 0, 1, 2 (each clipped up to the battery's ``min_soc``).
        p: sampling probability of ``random``.
        seed: seed of ``random``.
        visible_steps: look-ahead steps of ``window``; ``None`` (default): the tables' geometry's
            ``R_L - R_P`` (73 with the paper's radii).
        price: slew variant only: reward units one percent of SOC is worth when the rule weighs
            a target against the charge it costs to point there (docs/slew.md).
    """

    name: str
    kind: str
    capability: str = "disk"
    thresholds: tuple[int, int, int] = (100, 5, 5)
    p: float = 0.2
    seed: int = 0
    visible_steps: int | None = None
    price: float = 2.0
    notes: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"heuristic {self.name!r}: unknown kind {self.kind!r}; expected one of {KINDS}")
        if len(self.thresholds) != 3:
            raise ValueError(f"heuristic {self.name!r}: thresholds must have 3 entries (classes 0, 1, 2)")
        if not 0.0 <= self.p <= 1.0:
            raise ValueError(f"heuristic {self.name!r}: p must be in [0, 1], got {self.p}")
        if self.visible_steps is not None and self.visible_steps < 0:
            raise ValueError(f"heuristic {self.name!r}: visible_steps must be >= 0")
        if not (np.isfinite(self.price) and self.price >= 0):
            raise ValueError(f"heuristic {self.name!r}: price must be a finite number >= 0, got {self.price}")

    def with_thresholds(self, thresholds) -> "HeuristicRule":
        """A copy with other thresholds (used by tuning)."""
        return replace(self, thresholds=tuple(int(x) for x in thresholds))

    def sample_class(self, tables: SceneTables) -> np.ndarray:
        """``(T,) int8``: the class a sample would take at each step (``-1`` = nothing reachable)."""
        cap = "nadir" if self.kind == "random" else self.capability
        return tables.best_class[cap]

    def need(self, tables: SceneTables, battery: Battery, day_seed: int = 0, recharge: np.ndarray | None = None) -> np.ndarray:
        """``(T,) int16``: the SOC this rule needs to sample at each step of ``tables``' scene.

        ``recharge`` ``(T,)``: the recharge of every step (a timeline's; default the battery's).
        """
        cls = self.sample_class(tables)
        T = cls.shape[0]
        if self.kind == "random":
            u = _splitmix_uniform(self.seed, day_seed, T)
            need = np.where((u < self.p) & (cls >= 0), battery.min_soc, NEVER)
            return need.astype(np.int16)
        thr = np.maximum(np.asarray(self.thresholds, dtype=np.int64), battery.min_soc)
        need = np.where(cls >= 0, thr[np.maximum(cls, 0)], NEVER).astype(np.int64)
        if self.kind == "window":
            vs = tables.visible_steps if self.visible_steps is None else self.visible_steps
            key = ("next_better", self.capability, vs)
            if key not in tables._cache:
                tables._cache[key] = _next_better(cls, vs)
            d, k2 = tables._cache[key]
            ahead = d > 0
            # can afford both: sampling now and idling d - 1 steps still leaves thr[k'], i.e.
            # s - cost + (r[t] + ... + r[t + d - 1]) >= thr[k'] (with a constant r: s >= thr[k'] - d r + cost)
            if recharge is None:
                gained = d * battery.recharge
            else:
                cum = cumulative_recharge(recharge)
                t = np.arange(T)
                gained = cum[np.minimum(t + d, T)] - cum[t]
            afford = thr[np.maximum(k2, 0)] - gained + battery.sample_cost
            need = np.where(ahead, np.maximum(need, afford), need)
        return np.minimum(need, NEVER).astype(np.int16)


def default_rules() -> dict[str, HeuristicRule]:
    """The five heuristics with code defaults (configs override thresholds; see configs/)."""
    return {
        "random": HeuristicRule("random", "random", "nadir", p=0.2),
        "greedy_nadir": HeuristicRule("greedy_nadir", "greedy", "nadir"),
        "greedy_lateral": HeuristicRule("greedy_lateral", "greedy", "lateral"),
        "greedy_radar": HeuristicRule("greedy_radar", "greedy", "disk"),
        "greedy_window": HeuristicRule("greedy_window", "window", "disk"),
    }


def pack_days(arrays: list[np.ndarray], fill, dtype) -> tuple[np.ndarray, np.ndarray]:
    """Stack ragged ``(T_d,)`` arrays into ``(D, Tmax)`` padded with ``fill``; returns (packed, lengths)."""
    lengths = np.array([a.shape[0] for a in arrays], dtype=np.int64)
    out = np.full((len(arrays), int(lengths.max(initial=0))), fill, dtype=dtype)
    for i, a in enumerate(arrays):
        out[i, : a.shape[0]] = a
    return out, lengths


def run_rule(
    rule: HeuristicRule, tables: list[SceneTables], battery: Battery, day_seeds: list[int] | None = None,
    recharges: list[np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Evaluate ``rule`` on several days at once: ``(totals (D,), mix (D, 4))`` (mix: off, class 0, 1, 2).

    ``recharges``: each day's recharge per step (its timeline's; default the battery's).
    """
    day_seeds = list(range(len(tables))) if day_seeds is None else day_seeds
    rch = [None] * len(tables) if recharges is None else recharges
    need, lengths = pack_days([rule.need(tb, battery, s, r) for tb, s, r in zip(tables, day_seeds, rch)], NEVER, np.int16)
    cls, _ = pack_days([rule.sample_class(tb) for tb in tables], -1, np.int8)
    recharge, _ = pack_days([np.full(tb.T, battery.recharge, np.int64) if r is None else np.asarray(r, np.int64)
                             for tb, r in zip(tables, rch)], battery.recharge, np.int64)
    rewards = tables[0].rewards
    return simulate_need(need, cls, recharge, lengths, rewards, battery.rule, battery.start_soc)


def tune_thresholds(
    rule: HeuristicRule,
    tables: list[SceneTables],
    battery: Battery,
    grid: tuple[int, ...] = tuple(range(5, 101, 5)),
    objective=None,
    recharges: list[np.ndarray] | None = None,
) -> tuple[HeuristicRule, float]:
    """Fit ``thresholds`` of a greedy/window rule on ``tables`` (training days) by grid search.

    ``objective(totals) -> float`` is maximised; it defaults to the mean total reward (the
    ``tuned`` variants). The high class keeps the minimum threshold ``battery.min_soc``; classes 0
    and 1 are searched jointly on ``grid`` with ``thresholds[0] >= thresholds[1]`` (a rule that
    samples the low class more eagerly than the medium one is never sensible). Returns
    ``(rule, best score)``; ties keep the first candidate in grid order.
    """
    if rule.kind == "random":
        raise ValueError("random has no thresholds to tune")
    objective = objective or (lambda totals: float(np.mean(totals)))
    best, best_score = rule, -np.inf
    for t1 in grid:
        for t0 in grid:
            if t0 < t1:
                continue
            cand = rule.with_thresholds((t0, t1, battery.min_soc))
            totals, _ = run_rule(cand, tables, battery, recharges=recharges)
            score = objective(totals)
            if score > best_score:
                best, best_score = cand, score
    return best, best_score
