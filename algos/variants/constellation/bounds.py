"""Oracle bounds of the constellation variant (docs/constellation.md).

The joint DP is exponential in the number of satellites, so the oracle gives two bounds:

* ``upper_bound`` = the least of the sum of each satellite's single-satellite DP optimum on its
  own track (remaining values never exceed the base ones, and each battery is the same), the pair
  bound over satellites on shared tracks with, on tracks of three or more, the priced run
  ownership (:mod:`.pair_bound`) and, without crosslink, the per-pixel Lagrangian bound
  (:mod:`.pixel_dual`);
* ``lower_bound`` = the best team total, *replayed through the step rule*
  (:func:`play_plans`), of the joint plans found: each satellite's optimal plan with the others
  idle; the sequential DP (satellite 0 optimal alone, then each next one optimal on the values the
  earlier ones leave it), also with every satellite but the last sparing runs of its base choice
  for the later ones (:func:`.pixel_dual.spared_run_plans`); and the best of these refined by
  coordinate ascent (each satellite re-planned on what all the others leave it, kept when the
  replayed team total improves).

A plan is an action table over ``(global step, SOC)`` per satellite. The values a satellite is
left (:func:`probe_values`) come from a replay of the others' plans with it idle: at each step,
after the satellites before it acted, the best remaining value in its reach (with crosslink; the
remaining value of its base choice without). Replay matters: a follower can reach a pixel before
the leader's planned sample of it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numba as nb
import numpy as np

from dtlab.algos.dp import _dp_action_kernel, dp_optimum
from dtlab.envs.battery import Battery
from dtlab.envs.variants.constellation import (
    ConstellationOptions,
    ConstellationTables,
    _clear_row,
    best_remaining,
    disk_half_widths,
    sampled_by_others,
    take_sample,
)
from dtlab.envs.rules import base_step


@nb.njit(cache=True)
def _play_kernel(rec, classes, Tg, plans, idle, probe, WN, min_lag, R_P, cols, lags, offsets, halfw, rewards, rho, crosslink,
                 start_soc, cap, cost, min_soc):  # fmt: skip
    """Replay per-satellite plans ``plans[i, g, soc]`` of one day through the step rule.

    Returns ``(per-satellite totals (N,), per-satellite mix (N, 4), probe values (Tg,))``; the probe
    values are those of satellite ``probe`` (``-1``: none) at each step, taken when it would act.
    """
    N = cols.shape[0]
    T, W = classes.shape
    col0 = cols.min() - R_P
    mem = np.zeros((WN, N, (cols.max() - cols.min() + 2 * R_P + 64) // 64), dtype=np.uint64)
    soc = np.full(N, start_soc, dtype=np.int64)
    totals = np.zeros(N, dtype=np.float64)
    mix = np.zeros((N, 4), dtype=np.int64)
    pv = np.full(Tg, -1.0, dtype=np.float64)
    for g in range(Tg):
        _clear_row(mem, g - min_lag + R_P + 2 * WN, WN)
        for i in range(N):
            ri = rec[g, i]
            trow = g - lags[i]
            if i == probe and ri[0] >= 0:
                if crosslink:
                    _j, v = best_remaining(mem, i, WN, col0, classes, T, W, trow, cols[i], offsets, halfw, ri, rewards, rho, False)
                else:
                    r0 = trow + offsets[ri[8], 0]
                    c0 = cols[i] + offsets[ri[8], 1]
                    v = float(rewards[ri[9]])
                    if sampled_by_others(mem, i, r0 + 2 * WN, c0 - col0, WN):
                        v *= rho
                pv[g] = v
            a = 0 if idle[i] else plans[i, g, soc[i]]
            s2, _got, on = base_step(soc[i], a, ri[0], cap, cost, ri[18], min_soc)
            soc[i] = s2
            if on:
                v = take_sample(mem, i, WN, col0, classes, T, W, trow, cols[i], offsets, halfw, ri, rewards, rho, crosslink)
                totals[i] += v
                mix[i, 1 + ri[9]] += 1
            else:
                mix[i, 0] += 1
    return totals, mix, pv


@dataclass
class DayFormation:
    """One day seen by a formation: the per-satellite records on the global step axis."""

    rec: np.ndarray  # (Tg, N, 19) int16 (dtlab.envs.variants.constellation.ConstellationTables)
    classes: np.ndarray  # (T, W) uint8
    Tg: int
    cols: np.ndarray
    lags: np.ndarray
    tables: list  # per-satellite SceneTables
    constellation: ConstellationOptions
    R_P: int
    offsets: np.ndarray
    rewards: np.ndarray
    geometry: object = None

    @classmethod
    def of(cls, scene, tables, c: ConstellationOptions, geometry=None, battery: Battery | None = None,
           recharge_of=None) -> "DayFormation":
        """The formation's records of one day (``recharge_of(i) -> (T,)``: satellite ``i``'s recharge
        per step of its pass; default the battery's)."""
        from dtlab.envs.pool import build_pool

        pool = build_pool([(scene, tables)], "disk", geometry)
        ct = ConstellationTables.of_pool(pool, c, battery, None if recharge_of is None else (lambda d, i: recharge_of(i)))
        Tg = int(tables.T + c.max_lag)
        return cls(ct.rec[:Tg].copy(), ct.classes[0], Tg, ct.cols, ct.lags, ct.tables[0], c, pool.geometry.primary_radius,
                   pool.geometry.offsets("disk"), np.asarray(tables.rewards, np.int64), pool.geometry)

    @property
    def WN(self) -> int:
        c = self.constellation
        return c.max_lag - min(c.lags) + 2 * self.R_P + 2

    def single_rewards(self, i: int) -> np.ndarray:
        """``(Tg,)``: satellite ``i``'s base best reward at each global step (0 where nothing is in reach)."""
        return np.maximum(self.rec[:, i, 0].astype(np.int64), 0)

    def recharge(self, i: int) -> np.ndarray:
        """``(Tg,) int64``: satellite ``i``'s recharge at each global step (0 while it is not over the scene)."""
        return self.rec[:, i, 18].astype(np.int64)


def play_plans(df: DayFormation, plans: np.ndarray, battery: Battery, idle=None, probe: int = -1):
    """Replay plans ``(N, Tg, n_soc) int8`` on one day: ``(totals (N,), mix (N, 4), probe values (Tg,))``."""
    c, b = df.constellation, battery
    N = c.n_satellites
    idle = np.zeros(N, dtype=np.bool_) if idle is None else np.asarray(idle, dtype=np.bool_)
    return _play_kernel(df.rec, df.classes, df.Tg, np.ascontiguousarray(plans, dtype=np.int8), idle, int(probe), df.WN,
                        min(c.lags), df.R_P, df.cols, df.lags, df.offsets, disk_half_widths(df.geometry), df.rewards,
                        c.revisit_value, c.crosslink,
                        b.start_soc, b.capacity, b.sample_cost, b.min_soc)


def plan_on(values: np.ndarray, battery: Battery, recharge: np.ndarray) -> np.ndarray:
    """The single-satellite DP plan ``(Tg, n_soc) int8`` on per-step values (``< 0``: nothing in
    reach) with the satellite's recharge per step."""
    best = np.ascontiguousarray(np.maximum(values, 0.0), dtype=np.float64)
    A = np.empty((best.shape[0], battery.n_soc), dtype=np.int8)
    _dp_action_kernel(best, np.ascontiguousarray(recharge, dtype=np.int64), battery.rule, A, np.zeros((0, battery.n_soc)),
                      False)
    return A


def probe_values(df: DayFormation, plans: np.ndarray, i: int, battery: Battery) -> np.ndarray:
    """What satellite ``i`` is left at each step when the others follow ``plans`` and it idles."""
    idle = np.zeros(df.constellation.n_satellites, dtype=np.bool_)
    idle[i] = True
    return play_plans(df, plans, battery, idle, probe=i)[2]


@dataclass
class Bounds:
    """The bounds of one day (module docstring) and the plans that reach the lower one."""

    upper: float
    lower: float
    plans: np.ndarray  # (N, Tg, n_soc) int8: the best joint plan found
    singles: list = field(default_factory=list)  # each satellite's optimum alone
    sequential: float = 0.0  # team total of the sequential DP (replayed)
    rounds: int = 0  # coordinate-ascent rounds run
    pixel_dual: float | None = None  # the per-pixel Lagrangian bound (without crosslink; pixel_dual.py)
    paired: float | None = None  # the pair bound over satellites on shared tracks (pair_bound.py)
    pairs: list = field(default_factory=list)  # the satellites it pairs
    owner: float | None = None  # the team bound with the owner bound on tracks of 3+ (pair_bound.py)

    @property
    def gap(self) -> float:
        """``(upper - lower) / upper`` in percent."""
        return 100.0 * (self.upper - self.lower) / self.upper if self.upper > 0 else 0.0


def single_optima(df: DayFormation, battery: Battery | None = None) -> list[float]:
    """Each satellite's single-satellite DP optimum on its own track (their sum is ``upper_bound``)."""
    b = battery or Battery()
    return [float(dp_optimum(df.single_rewards(i), b, df.recharge(i))[b.start_soc]) for i in range(df.constellation.n_satellites)]


def constellation_bounds(df: DayFormation, battery: Battery | None = None, rounds: int = 2,
                         dual_iterations: int = 150, paired: bool = True, owner_iterations: int | None = None) -> Bounds:
    """``upper_bound`` and ``lower_bound`` of one day (module docstring); ``dual_iterations=0``,
    ``paired=False`` and ``owner_iterations=0`` skip the per-pixel dual, the pair bound and the owner
    bound on tracks of three or more satellites (they change the upper bound only; ``None``: the
    owner bound's :data:`~.pair_bound.OWNER_ITERATIONS` where there is no per-pixel dual, that is
    with the crosslink, else none)."""
    from dtlab.algos.variants.constellation.pair_bound import OWNER_ITERATIONS, owner_team_bound
    from dtlab.algos.variants.constellation.pixel_dual import PixelDual, pixel_bound, spared_run_plans

    b = battery or Battery()
    N = df.constellation.n_satellites
    singles = single_optima(df, b)
    upper = float(sum(singles))
    zero = np.zeros((N, df.Tg, b.n_soc), dtype=np.int8)
    best_total, best_plans = -1.0, zero
    # each satellite optimal alone, the others idle
    for i in range(N):
        p = zero.copy()
        p[i] = plan_on(df.single_rewards(i).astype(np.float64), b, df.recharge(i))
        idle = np.ones(N, dtype=np.bool_)
        idle[i] = False
        tot = float(play_plans(df, p, b, idle)[0].sum())
        if tot > best_total:
            best_total, best_plans = tot, p
    # sequential DP: satellite i optimal on what satellites 0 .. i-1 leave it (the later ones idle)
    plans = zero.copy()
    for i in range(N):
        idle = np.zeros(N, dtype=np.bool_)
        idle[i:] = True
        vals = play_plans(df, plans, b, idle, probe=i)[2]
        plans[i] = plan_on(vals, b, df.recharge(i))
    seq = float(play_plans(df, plans, b)[0].sum())
    if seq > best_total:
        best_total, best_plans = seq, plans.copy()
    cur, cur_total = plans, seq
    # the sequential DP sparing runs: each satellite but the last pays a price per run it samples
    runs = PixelDual(df, b) if N > 1 else None  # the base choices' runs, for both uses below
    if N > 1:
        for cand in spared_run_plans(df, b, dual=runs):
            tot = float(play_plans(df, cand, b)[0].sum())
            if tot > cur_total:
                cur, cur_total = cand, tot
    # coordinate ascent from the best of them
    done = 0
    for _ in range(rounds):
        improved = False
        for i in range(N):
            cand = cur.copy()
            cand[i] = plan_on(probe_values(df, cur, i, b), b, df.recharge(i))
            tot = float(play_plans(df, cand, b)[0].sum())
            if tot > cur_total + 1e-9:
                cur, cur_total, improved = cand, tot, True
        done += 1
        if not improved:
            break
    if cur_total > best_total:
        best_total, best_plans = cur_total, cur
    dual = None
    if N > 1 and not df.constellation.crosslink and dual_iterations > 0:
        dual = pixel_bound(df, b, best_total, iterations=dual_iterations, dual=runs)[0]
        upper = min(upper, dual)
    pair_upper, pairs, owner_upper = None, [], None
    if N > 1 and paired:
        # without crosslink the per-pixel dual prices each pixel over the whole pass, and on every
        # test day of the benchmark's trios the owner bound came out above it (docs/constellation.md)
        its = (OWNER_ITERATIONS if dual is None else 0) if owner_iterations is None else owner_iterations
        team, owners, pair_upper, pairs = owner_team_bound(df, b, singles, best_total, its)
        owner_upper = team if owners else None
        upper = min(upper, team)
    return Bounds(upper, best_total, best_plans, singles, seq, done, dual, pair_upper, pairs, owner_upper)
