"""The Lagrangian upper bound of a constellation without crosslink: one price per pixel (docs/constellation.md).

Without crosslink a satellite's sample takes its base choice, a pixel fixed by its step. At most
one satellite takes fresh samples of a pixel (:mod:`.lagrangian`), so with owners ``c[i, p]``,
``sum_i c[i, p] <= 1``; pricing that with ``mu[p] >= 0``::

    L(mu) = sum_p mu[p] + sum_i max over plans of (reward - sum_p mu[p] c[i, p])

where a satellite pays ``mu[p]`` once for *any* number of fresh samples of ``p``. The base choice
of a satellite is one pixel over runs of consecutive steps, so its subproblem is a DP over
``(t, SOC, paid)``: ``paid`` says whether this run's price is paid; a fresh sample earns the
reward, less the price when not paid yet; another sample earns ``rho`` of it. A pixel that is the
base choice over ``n`` runs costs ``mu[p] / n`` per run claimed (never more than ``mu[p]`` in all,
so the bound stays valid). Unlike the per-step prices of :mod:`.lagrangian`, a satellite cannot
spread one pixel's samples over steps to pay a fraction of its price each.

The same DP with one price for every run gives joint plans for the lower bound, with or without
crosslink (:func:`spared_run_plans`): a satellite that pays per run it samples samples fewer
pixels more often, and leaves whole runs to the satellites behind it.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from dtlab.envs.battery import Battery


@nb.njit(cache=True)
def _claim_dp(rew, cost_run, run_start, rho, recharge, bat, start_soc, A):
    """The subproblem of one satellite: the DP over ``(t, SOC, paid)`` (module docstring) on
    rewards ``rew`` ``(Tg,)`` (``-1``: nothing in reach), the price of claiming each step's run
    ``cost_run`` and ``run_start`` (the step starts a run of its pixel); actions into ``A``
    ``(Tg, S, 2) int8`` (0 off, 1 a sample that is not fresh, 2 a fresh one). Returns its value."""
    capacity, cost, min_soc = bat
    Tg = rew.shape[0]
    S = capacity + 1
    n0 = np.zeros(S)
    n1 = np.zeros(S)
    c0 = np.zeros(S)
    c1 = np.zeros(S)
    for t in range(Tg - 1, -1, -1):
        nx1 = n0 if (t == Tg - 1 or run_start[t + 1]) else n1  # a new run starts unpaid
        r, rc = rew[t], recharge[t]
        for s in range(S):
            s_off = s + rc if s + rc < capacity else capacity
            b0, a0 = n0[s_off], 0
            b1, a1 = nx1[s_off], 0
            if r >= 0 and s >= min_soc:
                s_on = s - cost + rc
                s_on = s_on if s_on < capacity else capacity
                y = rho * r
                if y + n0[s_on] > b0:
                    b0, a0 = y + n0[s_on], 1
                if y + nx1[s_on] > b1:
                    b1, a1 = y + nx1[s_on], 1
                if r - cost_run[t] + nx1[s_on] > b0:
                    b0, a0 = r - cost_run[t] + nx1[s_on], 2
                if r + nx1[s_on] > b1:
                    b1, a1 = r + nx1[s_on], 2
            c0[s], c1[s] = b0, b1
            A[t, s, 0], A[t, s, 1] = a0, a1
        n0, c0 = c0, n0
        n1, c1 = c1, n1
    return n0[start_soc]


@nb.njit(cache=True)
def _claim_forward(A, rew, run_start, pid, weight, rho, recharge, bat, start_soc, claimed, fresh_value):
    """Follow a subproblem's plan from ``start_soc``: add each run it claims (its weight) to
    ``claimed[pixel]`` and what its fresh samples earn to ``fresh_value[pixel]``; returns what the
    plan earns before prices (a check of the DP)."""
    capacity, cost, _min_soc = bat
    s, paid, got = start_soc, 0, 0.0
    for t in range(rew.shape[0]):
        if run_start[t]:
            paid = 0
        a = A[t, s, paid]
        if a == 0:
            s = min(capacity, s + recharge[t])
            continue
        s = min(capacity, s - cost + recharge[t])
        if a == 1:
            got += rho * rew[t]
        else:
            got += rew[t]
            fresh_value[pid[t]] += rew[t]
            if paid == 0:
                claimed[pid[t]] += weight[t]
                paid = 1
    return got


@nb.njit(cache=True)
def _plan_table(A, run_start, recharge, bat, start_soc, out):
    """The subproblem's plan as an action table over ``(t, SOC)`` (``out`` ``(Tg, S) int8``, 1 =
    sample): at each step the actions of the ``paid`` state its own trajectory is in, so that
    replayed from ``start_soc`` it samples at the same steps."""
    capacity, cost, _min_soc = bat
    s, paid = start_soc, 0
    for t in range(A.shape[0]):
        if run_start[t]:
            paid = 0
        for q in range(A.shape[1]):
            out[t, q] = 1 if A[t, q, paid] != 0 else 0
        a = A[t, s, paid]
        if a == 0:
            s = min(capacity, s + recharge[t])
        else:
            s = min(capacity, s - cost + recharge[t])
            if a == 2:
                paid = 1


class PixelDual:
    """The base choices' runs of one day and ``L(mu)`` (module docstring): :meth:`__call__`, an
    upper bound only without crosslink (:func:`pixel_bound` checks); :meth:`priced_plan` for any."""

    def __init__(self, df, battery: Battery):
        c = df.constellation
        self.N, self.Tg, self.battery, self.rho = c.n_satellites, df.Tg, battery, float(c.revisit_value)
        W = df.classes.shape[1]
        g = np.arange(df.Tg)
        pix, self.rew, self.recharge = [], [], []
        for i in range(self.N):
            k = df.rec[:, i, 8].astype(np.int64)
            on = k >= 0
            kk = np.maximum(k, 0)
            pix.append(np.where(on, (g - df.lags[i] + df.offsets[kk, 0]) * W + df.cols[i] + df.offsets[kk, 1], -1))
            self.rew.append(np.where(on, df.rec[:, i, 0], -1).astype(np.float64))
            self.recharge.append(np.ascontiguousarray(df.recharge(i), dtype=np.int64))
        pix = np.stack(pix)
        uniq, inv = np.unique(pix[pix >= 0], return_inverse=True)
        self.pid = np.full(pix.shape, -1, dtype=np.int64)
        self.pid[pix >= 0] = inv
        self.n_pix = int(uniq.size)
        prev = np.concatenate([np.full((self.N, 1), -2), self.pid[:, :-1]], axis=1)
        self.run_start = np.ascontiguousarray(self.pid != prev)
        self.weight = np.zeros(pix.shape)
        for i in range(self.N):  # a pixel's price is shared over its runs
            starts = self.run_start[i] & (self.pid[i] >= 0)
            n_runs = np.bincount(self.pid[i][starts], minlength=self.n_pix).astype(np.float64)
            on = self.pid[i] >= 0
            self.weight[i, on] = 1.0 / n_runs[self.pid[i, on]]
        self.A = None  # the subproblems' actions (N, Tg, S, 2) int8, allocated by the first __call__

    def __call__(self, mu: np.ndarray) -> float:
        """``L(mu)``; per satellite its subproblem's value ``self.sub`` ``(N,)``, what its plan earns
        before prices ``self.value`` and the share of each pixel's runs it claims ``self.claims``
        ``(N, n_pix)`` (the subgradient of ``L`` is ``1 - self.claims.sum(0)``)."""
        b = self.battery
        if self.A is None:
            self.A = np.zeros((self.N, self.Tg, b.n_soc, 2), dtype=np.int8)
        self.sub, self.value = np.zeros(self.N), np.zeros(self.N)
        self.claims = np.zeros((self.N, self.n_pix))
        self.fresh = np.zeros((self.N, self.n_pix))
        for i in range(self.N):
            on = self.pid[i] >= 0
            cost_run = np.where(on, mu[np.maximum(self.pid[i], 0)] * self.weight[i], 0.0)
            self.sub[i] = _claim_dp(self.rew[i], cost_run, self.run_start[i], self.rho, self.recharge[i], b.rule,
                                    int(b.start_soc), self.A[i])
            self.value[i] = _claim_forward(self.A[i], self.rew[i], self.run_start[i], self.pid[i], self.weight[i], self.rho,
                                           self.recharge[i], b.rule, int(b.start_soc), self.claims[i], self.fresh[i])
        return float(np.sum(mu) + self.sub.sum())

    def priced_plan(self, i: int, values: np.ndarray, price: float) -> np.ndarray:
        """``(Tg, S) int8``: satellite ``i``'s best plan on per-step ``values`` (what a sample would
        earn, ``< 0``: nothing in reach) paying ``price`` for each run of its base choice it samples
        fresh (a step whose value is the base choice's full reward): a plan that spares runs,
        sampling fewer pixels more often, for the satellites after it."""
        b = self.battery
        on = self.pid[i] >= 0
        vals = np.where(on & (values >= 0), values, -1.0).astype(np.float64)
        cost_run = np.where(on & (vals >= self.rew[i]), price * self.weight[i], 0.0)
        A = np.zeros((self.Tg, b.n_soc, 2), dtype=np.int8)
        _claim_dp(vals, cost_run, self.run_start[i], 0.0, self.recharge[i], b.rule, int(b.start_soc), A)  # every sample "fresh"
        out = np.zeros((self.Tg, b.n_soc), dtype=np.int8)
        _plan_table(A, self.run_start[i], self.recharge[i], b.rule, int(b.start_soc), out)
        return out


def pixel_bound(df, battery: Battery, target: float, iterations: int = 150, tol: float = 1e-4, theta: float = 1.0,
                patience: int = 20, dual: PixelDual | None = None) -> tuple[float, np.ndarray, int, np.ndarray]:
    """Minimise ``L(mu)`` by projected subgradient steps (:class:`.lagrangian.PolyakSchedule`, as
    :func:`.lagrangian.lagrangian_bound`), each pixel's step scaled by what its fresh samples earn
    without prices (a pixel sampled five times needs five times the price of one sampled once).
    Returns ``(the least L, the mu it was evaluated at, iterations, L per iteration)``; ``dual``:
    the day's :class:`PixelDual`, when the caller has built it."""
    from dtlab.algos.variants.constellation.lagrangian import PolyakSchedule

    if df.constellation.crosslink:
        raise ValueError("the per-pixel dual bounds a formation without crosslink (with it, dtlab.algos.variants."
                         "constellation.lagrangian prices the pick)")
    d = dual or PixelDual(df, battery)
    mu = np.zeros(d.n_pix)
    best_mu, scale = mu.copy(), None
    sched = PolyakSchedule(target, theta, patience, tol)
    it = 0
    for it in range(1, iterations + 1):
        L = d(mu)
        G = 1.0 - d.claims.sum(axis=0)
        if scale is None:
            scale = np.maximum(d.fresh.max(axis=0), 1.0)
        if sched.seen(L):
            best_mu = mu.copy()
        moving = ~((mu <= 0.0) & (G > 0.0))  # the components the projection lets move
        g2 = float(np.sum(scale[moving] * G[moving] ** 2))
        if sched.done(g2):
            break
        mu = np.maximum(mu - sched.step(L, g2) * scale * G, 0.0)
    return float(sched.best), best_mu, it, np.asarray(sched.history)


def spared_run_plans(df, battery: Battery, prices=(3.0, 10.0, 30.0, 100.0),
                     dual: PixelDual | None = None) -> list[np.ndarray]:
    """Joint plans ``(N, Tg, S) int8``, one per price: the satellites in index order, each planned
    on what the earlier ones leave it (the later ones idle), every one but the last paying the
    price per run of its base choice it samples fresh (:meth:`PixelDual.priced_plan`). A satellite
    alone samples one pixel now and then over many runs; sparing runs costs it little (its own
    revisits earn in full) and leaves whole runs to the satellites after it."""
    from dtlab.algos.variants.constellation.bounds import plan_on, probe_values

    d = dual or PixelDual(df, battery)
    N = df.constellation.n_satellites
    out = []
    for price in prices:
        plans = np.zeros((N, df.Tg, battery.n_soc), dtype=np.int8)
        for i in range(N):
            left = probe_values(df, plans, i, battery) if i else df.single_rewards(i).astype(np.float64)
            left = np.where(df.rec[:, i, 0] >= 0, left, -1.0)
            plans[i] = (d.priced_plan(i, left, price) if i < N - 1 else plan_on(left, battery, df.recharge(i)))
        out.append(plans)
    return out

