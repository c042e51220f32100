"""Model-predictive control in the constellation: each satellite's window DP on what the others left.

Every satellite runs the base problem's MPC (:mod:`dtlab.algos.mpc`: the exact DP of the rows its
lookahead sees whole, a terminal value of charge fitted on single-satellite training days, the
first action taken) on the values its crosslink tells it remain: at each of its next ``H`` rows,
the best value still in its disk given the pixels the satellites sampled before this step (a
pixel another satellite sampled is worth ``rho`` of its reward; rows no satellite has reached yet
are whole). The satellites decide on the state before the step and act in index order, as in the
world (each sample takes the best remaining pixel at its turn). Without the crosslink a satellite
knows nothing of the others and this is the single-satellite MPC flown by every satellite.
docs/constellation.md.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from dtlab.algos.base import DayInput
from dtlab.algos.mpc import MPCPlanner, _window_action
from dtlab.algos.variants.constellation.planners import ConstellationPlanner, formation_of, satellite_day
from dtlab.envs.rules import base_step
from dtlab.envs.variants.constellation import _clear_row, disk_half_widths, sampled_by_others, take_sample


@nb.njit(cache=True, inline="always")
def _taken(mem, i, WN, col0, r, c, frontier):
    """Whether another satellite sampled pixel ``(r, c)`` (rows beyond ``frontier`` no satellite
    has reached: their ring slots still hold an old row's marks)."""
    return r <= frontier and sampled_by_others(mem, i, r + 2 * WN, c - col0, WN)


@nb.njit(cache=True)
def remaining_value(mem, i, WN, col0, classes, T, W, trow, col, offsets, halfw, rec_i, rewards, rho, frontier):
    """The best value left for satellite ``i`` in its disk over row ``trow`` (``-1.0``: nothing in
    reach): the top class's reward while one of its pixels is not taken by another satellite,
    else the best of what remains over the disk (taken pixels at ``rho`` of their reward)."""
    first = rec_i[8]
    if first < 0:
        return -1.0
    top = rec_i[9]
    n_cand = 0
    for k in range(8):
        j = rec_i[10 + k]
        if j < 0:
            break
        n_cand += 1
        if not _taken(mem, i, WN, col0, trow + offsets[j, 0], col + offsets[j, 1], frontier):
            return float(rewards[top])
    n = offsets.shape[0]
    if n_cand == 8:
        for j in range(rec_i[17] + 1, n):
            r = trow + offsets[j, 0]
            c = col + offsets[j, 1]
            if r < 0 or r >= T or c < 0 or c >= W:
                continue
            if classes[r, c] == top and not _taken(mem, i, WN, col0, r, c, frontier):
                return float(rewards[top])
    R = (halfw.shape[0] - 1) // 2
    best = -1.0
    for dt in range(-R, R + 1):
        r = trow + dt
        if r < 0 or r >= T:
            continue
        h = halfw[dt + R]
        for c in range(max(col - h, 0), min(col + h, W - 1) + 1):
            k = classes[r, c]
            if k >= 3:
                continue
            v = float(rewards[k])
            if v > best:
                if _taken(mem, i, WN, col0, r, c, frontier):
                    v *= rho
                if v > best:
                    best = v
    return best


@nb.njit(cache=True)
def _team_mpc_play(rec, classes, Tg, context, H, block, g_term, WN, min_lag, R_P, cols, lags, offsets, halfw, rewards, rho,
                   crosslink, start_soc, cap, cost, min_soc):  # fmt: skip
    """Play one day with every satellite's MPC on what the others left (module docstring).

    ``rec`` ``(Tg, N, 19)`` the formation's records (:class:`~dtlab.envs.variants.constellation.ConstellationTables`),
    ``context`` ``(N, Tg)`` each satellite's timeline context per global step, ``g_term``
    ``(n_context, cap + 1)`` the terminal value. Returns ``(totals (N,), mix (N, 4))``."""
    N = cols.shape[0]
    T, W = classes.shape
    col0 = cols.min() - R_P
    mem = np.zeros((WN, N, (cols.max() - cols.min() + 2 * R_P + 64) // 64), dtype=np.uint64)
    soc = np.full(N, start_soc, dtype=np.int64)
    totals = np.zeros(N, dtype=np.float64)
    mix = np.zeros((N, 4), dtype=np.int64)
    S = cap + 1
    V = np.empty(S)
    Wk = np.empty(S)
    rw = np.empty(H + 1)
    rc = np.zeros(H + 1, dtype=np.int64)
    cx = np.zeros(H + 1, dtype=np.int64)
    act = np.zeros(N, dtype=np.int64)
    bat = (cap, cost, min_soc)
    for g in range(Tg):
        _clear_row(mem, g - min_lag + R_P + 2 * WN, WN)
        frontier = g - min_lag + R_P  # the newest row any satellite reaches
        for i in range(N):  # decisions on the state before the step
            act[i] = 0
            if rec[g, i, 0] < 0 or soc[i] < min_soc:
                continue
            trow = g - lags[i]
            # the window of its own row trow (as the single-satellite MPC's): local arrays from the
            # start of its block, base_row = trow - j; entry H holds the row of the terminal value
            j = trow % block
            base_row = trow - j
            n = min(H + 1, T - base_row)
            for k in range(j, n):
                gk = base_row + k + lags[i]
                ri = rec[gk, i]
                if ri[0] < 0:
                    rw[k] = -1.0
                elif crosslink:
                    v = remaining_value(mem, i, WN, col0, classes, T, W, base_row + k, cols[i], offsets, halfw, ri, rewards,
                                        rho, frontier)
                    rw[k] = v if v > 0.0 else -1.0
                else:
                    rw[k] = float(ri[0]) if ri[0] > 0 else -1.0
                rc[k] = ri[18]
                cx[k] = context[i, gk]
            act[i] = _window_action((rw, rc, cx), j, n, H, block, soc[i], g_term, V, Wk, bat)
        for i in range(N):
            ri = rec[g, i]
            s2, _got, on = base_step(soc[i], act[i], ri[0], cap, cost, ri[18], min_soc)
            soc[i] = s2
            if on:
                totals[i] += take_sample(mem, i, WN, col0, classes, T, W, g - lags[i], cols[i], offsets, halfw, ri, rewards,
                                         rho, crosslink)
                mix[i, 1 + ri[9]] += 1
            else:
                mix[i, 0] += 1
    return totals, mix


class TeamMPCPlanner(ConstellationPlanner):
    """Every satellite's MPC on what the others left (module docstring), from a fitted
    single-satellite :class:`~dtlab.algos.mpc.MPCPlanner` (its terminal value, horizon and block).

    It plays a day through its exact path only: its window reads the crosslink's marks on the rows
    ahead, which no world observation carries, so it has no :meth:`act` over observations.
    """

    name = "mpc"

    def __init__(self, base: MPCPlanner):
        self.base = base
        self.needs_scene = True
        self.meta = base.meta

    def save(self, path) -> None:
        self.base.save(path)

    def _contexts(self, day: DayInput, df) -> np.ndarray:
        out = np.zeros((df.constellation.n_satellites, df.Tg), dtype=np.int64)
        for i, lag in enumerate(df.lags):
            tl = satellite_day(day, i).timeline()  # its options carry its lag
            if tl.n_context != len(self.base.g):
                raise ValueError(f"this MPC model has a terminal value for {len(self.base.g)} timeline contexts; satellite "
                                 f"{i}'s timeline has {tl.n_context} (was it fitted for another variant?)")
            out[i, lag: lag + len(tl.context)] = tl.context
        return out

    def play(self, day: DayInput):
        b = day.battery
        self.base._check(b)
        df = formation_of(day)
        c = df.constellation
        H, block = self.base.horizon, self.base.block
        totals, mix = _team_mpc_play(df.rec, df.classes, df.Tg, self._contexts(day, df), H, block, self.base.g, df.WN, min(c.lags),
                                     df.R_P, df.cols, df.lags, df.offsets, disk_half_widths(df.geometry), df.rewards,
                                     c.revisit_value, c.crosslink, b.start_soc, b.capacity, b.sample_cost, b.min_soc)
        return float(totals.sum()), mix.sum(axis=0), 0

    def bind(self, days) -> None:
        raise TypeError("constellation MPC plays days through its exact path only (its window reads the crosslink's marks "
                        "on the rows ahead, which no world observation carries); evaluate it with path='play'")
