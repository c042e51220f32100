"""The constellation's Lagrangian upper bound: the shared-target rule priced (docs/constellation.md).

A sample is *fresh* when no other satellite sampled its pixel before: it earns the full reward,
any other ``rho`` of it. Two facts of every joint plan are relaxed with multipliers:

* *ownership*: at most one satellite takes fresh samples of a pixel (a second one comes after the
  first one's fresh sample), so with owners ``c[i, p]``, ``sum_i c[i, p] <= 1``, each fresh sample
  ``f[i, g, p] <= c[i, p]``, priced by ``pi[i, g, p] >= 0``;
* *the pick* (with crosslink): a satellite takes the first pixel of its ranked list (reward, then
  tie order) that no other satellite sampled before, so taking slot ``k`` *claims* every earlier
  slot ``q`` taken, and a claim is at most the others' earlier samples of that pixel, priced by
  ``mu[i, g, q] >= 0``; the claimed samples earn those multipliers.

The relaxed problem splits into one single-satellite DP per satellite on per-step values
``max over slots k of (fresh: r_k - pi_k, else: rho r_k) - sum_{q<k} mu_q + income_k``, plus the
owners' side ``sum_p max(0, max_i sum_g pi[i, g, p])``: ``L(pi, mu)`` bounds the joint optimum
from above for all multipliers, and ``L(0, 0)`` is the sum of the single optima. A ranked list
holds ``M`` pixels per step and a last slot, *beyond*, worth the next pixel's reward: a pick beyond
claims the whole list and may have been any pixel in reach, so it earns the claims of every pixel
in reach. :func:`lagrangian_bound` minimises ``L`` by projected subgradient steps and reports the
least ``L`` it evaluated, at the multipliers it evaluated it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np

from dtlab.algos.dp import _dp_action_kernel
from dtlab.envs.battery import Battery
from dtlab.envs.rules import charge

#: priced pixels per satellite and step (the ranked list holds one more, free)
RANKED = 12


@nb.njit(cache=True)
def _ranked_kernel(classes, rec, offsets, lags, cols, rewards, order, crosslink, pix, rew):
    """Fill ``pix`` ``(N, Tg, M + 1)`` (global pixel ids ``row * W + col``, ``-1``: none) and ``rew``
    (their rewards) with each satellite's ranked list per step (module docstring); without crosslink
    the list is the base choice alone."""
    T, W = classes.shape
    N, Tg, M1 = pix.shape
    K = offsets.shape[0]
    buf = np.empty((3, M1), dtype=np.int64)
    cnt = np.zeros(3, dtype=np.int64)
    for i in range(N):
        for g in range(Tg):
            t = g - lags[i]
            if t < 0 or t >= T or rec[g, i, 8] < 0:
                continue
            if not crosslink:
                j = rec[g, i, 8]
                pix[i, g, 0] = (t + offsets[j, 0]) * W + cols[i] + offsets[j, 1]
                rew[i, g, 0] = rewards[rec[g, i, 9]]
                continue
            cnt[:] = 0
            top = order[0]
            for j in range(K):
                r = t + offsets[j, 0]
                c = cols[i] + offsets[j, 1]
                if r < 0 or r >= T or c < 0 or c >= W:
                    continue
                k = classes[r, c]
                if k >= 3 or cnt[k] == M1:
                    continue
                buf[k, cnt[k]] = r * W + c
                cnt[k] += 1
                if cnt[top] == M1:
                    break
            n = 0
            for q in range(3):
                k = order[q]
                for m in range(cnt[k]):
                    if n < M1:
                        pix[i, g, n] = buf[k, m]
                        rew[i, g, n] = rewards[k]
                        n += 1


@nb.njit(cache=True, inline="always")
def _reach_before(u, i, j, g, row, col, lags, cols, ext, active_T):
    """``(a, b)``: the global steps at which satellite ``i`` reaches compact pixel ``u`` and that come
    before satellite ``j``'s step ``g`` (an earlier step, or the same step and ``i < j``); empty
    when ``a > b``."""
    dc = abs(col[u] - cols[i])
    if dc >= ext.shape[0]:
        return 1, 0
    e = ext[dc]
    a = max(row[u] - e, 0) + lags[i]
    b = min(row[u] + e, active_T - 1) + lags[i]
    return a, min(b, g if i < j else g - 1)


@nb.njit(cache=True)
def _incomes(occ, ptr, cid, mu, row, col, lags, cols, ext, active_T, W, inc, inc_beyond):
    """What each sample would earn from the others' claims it justifies (module docstring).

    ``inc[i, g, k]``: the multipliers of the claims on the pixel of slot ``k`` made after
    ``(i, g)`` by the other satellites; ``inc_beyond[i, g]``: of every claim on a pixel in reach
    of ``(i, g)`` made after it by another satellite (a pick beyond the list may be any of them)."""
    N, Tg, M = mu.shape
    inc[:] = 0.0
    suf = np.zeros(N, dtype=np.float64)
    for u in range(ptr.shape[0] - 1):
        suf[:] = 0.0
        tot = 0.0
        for e in range(ptr[u + 1] - 1, ptr[u] - 1, -1):  # latest first
            i, g, k = occ[e, 0], occ[e, 1], occ[e, 2]
            inc[i, g, k] = tot - suf[i]
            m = mu[i, g, k]
            suf[i] += m
            tot += m
    diff = np.zeros((N, Tg + 1), dtype=np.float64)
    for j in range(N):
        for g in range(Tg):
            for q in range(M):
                u = cid[j, g, q]
                if u < 0:
                    break
                m = mu[j, g, q]
                if m == 0.0:
                    continue
                for i in range(N):
                    if i == j:
                        continue
                    a, b = _reach_before(u, i, j, g, row, col, lags, cols, ext, active_T)
                    if a <= b:
                        diff[i, a] += m
                        diff[i, b + 1] -= m
    for i in range(N):
        acc = 0.0
        for g in range(Tg):
            acc += diff[i, g]
            inc_beyond[i, g] = acc


@nb.njit(cache=True)
def _dual_kernel(cid, rew, nlist, pi, mu, cap, rho, occ, ptr, row, col, lags, cols, ext, active_T, W, recharge, bat,
                 start_soc, n_pix, A, Gpi, Gmu):  # fmt: skip
    """Evaluate ``L(pi, mu)`` (module docstring); write each satellite's subproblem plan into ``A``
    ``(N, Tg, S) int8`` and the subgradients into ``Gpi``, ``Gmu`` ``(N, Tg, M)``.
    Returns ``(L, owners' side, |G|^2)``."""
    capacity, cost, min_soc = bat
    N, Tg, M = pi.shape
    inc = np.zeros((N, Tg, M), dtype=np.float64)
    inc_beyond = np.zeros((N, Tg), dtype=np.float64)
    _incomes(occ, ptr, cid, mu, row, col, lags, cols, ext, active_T, W, inc, inc_beyond)
    vals = np.zeros(Tg, dtype=np.float64)
    pick = np.full((N, Tg), -1, dtype=np.int64)  # the slot of each satellite's sample (M: beyond), -1: off
    fresh = np.zeros((N, Tg), dtype=np.bool_)
    choice = np.zeros(Tg, dtype=np.int64)
    cfresh = np.zeros(Tg, dtype=np.bool_)
    V_none = np.zeros((0, capacity + 1), dtype=np.float64)
    total = 0.0
    for i in range(N):
        for g in range(Tg):
            n = nlist[i, g]
            best, kb, fb = 0.0, -1, False
            claims = 0.0
            for k in range(min(n, M)):
                r = rew[i, g, k]
                vf = r - pi[i, g, k]
                vr = rho * r
                v = (vf if vf > vr else vr) - claims + inc[i, g, k]
                if v > best:
                    best, kb, fb = v, k, vf > vr
                claims += mu[i, g, k]
            if n > M:  # beyond the list: worth at most the next pixel's reward, fresh and unpriced
                v = rew[i, g, M] - claims + inc_beyond[i, g]
                if v > best:
                    best, kb, fb = v, M, True
            vals[g] = best
            choice[g] = kb
            cfresh[g] = fb
        V0 = _dp_action_kernel(vals, recharge[i], bat, A[i], V_none, False)
        total += V0[start_soc]
        soc = start_soc
        for g in range(Tg):
            on = A[i, g, soc] != 0 and soc >= min_soc and choice[g] >= 0
            if on:
                pick[i, g] = choice[g]
                fresh[i, g] = cfresh[g]
                soc = charge(soc, cost, capacity, recharge[i, g])
            else:
                soc = charge(soc, 0, capacity, recharge[i, g])
    # the owners' side: per pixel, the satellite whose prices sum highest
    S = np.zeros((N, n_pix), dtype=np.float64)
    for i in range(N):
        for g in range(Tg):
            for k in range(M):
                u = cid[i, g, k]
                if u < 0:
                    break
                S[i, u] += pi[i, g, k]
    owner = np.full(n_pix, -1, dtype=np.int64)
    side = 0.0
    for u in range(n_pix):
        best = 0.0
        for i in range(N):
            if S[i, u] > best:
                best = S[i, u]
                owner[u] = i
        side += best
    # the claims' right-hand sides: the others' samples of the pixel before, listed ...
    rhs = np.zeros((N, Tg, M), dtype=np.float64)
    cnt = np.zeros(N, dtype=np.float64)
    for u in range(ptr.shape[0] - 1):
        cnt[:] = 0.0
        tot = 0.0
        for e in range(ptr[u], ptr[u + 1]):  # earliest first
            i, g, k = occ[e, 0], occ[e, 1], occ[e, 2]
            rhs[i, g, k] = tot - cnt[i]
            if pick[i, g] == k:
                cnt[i] += 1.0
                tot += 1.0
    # ... and beyond the list (any pixel in reach)
    bcum = np.zeros((N, Tg + 1), dtype=np.float64)
    for i in range(N):
        for g in range(Tg):
            bcum[i, g + 1] = bcum[i, g] + (1.0 if pick[i, g] == M else 0.0)
    g2 = 0.0
    for j in range(N):
        for g in range(Tg):
            for q in range(M):
                u = cid[j, g, q]
                Gpi[j, g, q] = 0.0
                Gmu[j, g, q] = 0.0
                if u < 0:
                    break
                d = (1.0 if owner[u] == j else 0.0) - (1.0 if (pick[j, g] == q and fresh[j, g]) else 0.0)
                Gpi[j, g, q] = d
                h = rhs[j, g, q]
                for i in range(N):
                    if i == j:
                        continue
                    a, b = _reach_before(u, i, j, g, row, col, lags, cols, ext, active_T)
                    if a <= b:
                        h += bcum[i, b + 1] - bcum[i, a]
                dm = h - (1.0 if pick[j, g] > q else 0.0)
                Gmu[j, g, q] = dm
                # the step's length counts only the components the projection lets move
                if not ((pi[j, g, q] <= 0.0 and d > 0.0) or (pi[j, g, q] >= cap[j, g, q] and d < 0.0)):
                    g2 += d * d
                if not (mu[j, g, q] <= 0.0 and dm > 0.0):
                    g2 += dm * dm
    return total + side, side, g2


@nb.njit(cache=True)
def _step_kernel(pi, mu, Gpi, Gmu, cap, s):
    """``pi <- clip(pi - s Gpi, 0, cap)``, ``mu <- max(mu - s Gmu, 0)`` (above ``cap`` a price changes
    no subproblem and only raises the owners' side, so the projection keeps an optimum)."""
    N, Tg, M = pi.shape
    for i in range(N):
        for g in range(Tg):
            for k in range(M):
                if Gpi[i, g, k] != 0.0:
                    x = pi[i, g, k] - s * Gpi[i, g, k]
                    pi[i, g, k] = 0.0 if x < 0.0 else (cap[i, g, k] if x > cap[i, g, k] else x)
                if Gmu[i, g, k] != 0.0:
                    x = mu[i, g, k] - s * Gmu[i, g, k]
                    mu[i, g, k] = 0.0 if x < 0.0 else x


@dataclass
class RankedLists:
    """Each satellite's ranked list per global step, and the pixels' occurrences (module docstring).

    ``rew`` ``(N, Tg, M + 1)``: the rewards of the list (slot ``M``: the best beyond the priced
    slots; without crosslink one slot, the base choice); ``cid`` ``(N, Tg, M) int64``: compact
    pixel ids of the priced slots (``-1``: none); ``nlist`` ``(N, Tg)``: valid slots (``> M``: the
    reach holds more); ``occ`` ``(n, 3)`` every priced slot ``(satellite, step, slot)`` sorted by
    pixel, then step, then satellite, ``ptr`` each pixel's first occurrence; ``row``, ``col`` each
    compact pixel's scene position; ``ext[dc]`` the rows a disk reaches at column distance ``dc``.
    """

    rew: np.ndarray
    cid: np.ndarray
    nlist: np.ndarray
    occ: np.ndarray
    ptr: np.ndarray
    row: np.ndarray
    col: np.ndarray
    ext: np.ndarray

    @property
    def n_pix(self) -> int:
        return int(self.row.shape[0])

    @classmethod
    def of(cls, df, M: int = RANKED) -> "RankedLists":
        from dtlab.envs.variants.constellation import disk_half_widths

        c = df.constellation
        N, Tg = c.n_satellites, df.Tg
        T, W = df.classes.shape
        M, M1 = (M, M + 1) if c.crosslink else (1, 1)
        pix = np.full((N, Tg, M1), -1, dtype=np.int64)
        rew = np.zeros((N, Tg, M1), dtype=np.float64)
        rewards = np.asarray(df.rewards, dtype=np.int64)
        order = np.argsort(-rewards, kind="stable").astype(np.int64)
        _ranked_kernel(df.classes, df.rec, df.offsets, np.asarray(df.lags, np.int64), np.asarray(df.cols, np.int64),
                       rewards, order, bool(c.crosslink), pix, rew)
        nlist = (pix >= 0).sum(axis=2).astype(np.int64)
        pix = np.ascontiguousarray(pix[:, :, :M])
        valid = pix >= 0
        cid = np.full(pix.shape, -1, dtype=np.int64)
        uniq, inv = np.unique(pix[valid], return_inverse=True)
        cid[valid] = inv
        i, g, k = np.nonzero(valid)
        u = cid[i, g, k]
        o = np.lexsort((i, g, u))
        occ = np.ascontiguousarray(np.stack([i[o], g[o], k[o]], axis=1), dtype=np.int64)
        ptr = np.searchsorted(u[o], np.arange(uniq.size + 1)).astype(np.int64)
        h = disk_half_widths(df.geometry)
        R = (h.shape[0] - 1) // 2
        ext = np.array([max(dt for dt in range(R + 1) if h[dt + R] >= dc) for dc in range(R + 1)], dtype=np.int64)
        return cls(rew, cid, nlist, occ, ptr, (uniq // W).astype(np.int64), (uniq % W).astype(np.int64), ext)


@dataclass
class LagrangianResult:
    """What :func:`lagrangian_bound` found.

    ``bound``: the least ``L`` evaluated (a valid upper bound), at the multipliers ``prices``
    (``pi``) and ``claims`` (``mu``); ``iterations`` run; ``history`` ``L`` per iteration.
    """

    bound: float
    prices: np.ndarray
    claims: np.ndarray
    iterations: int
    history: np.ndarray


class _Dual:
    """The dual function of one day: :meth:`__call__` evaluates ``L(pi, mu)``."""

    def __init__(self, df, battery: Battery, ranked: RankedLists | None = None):
        c = df.constellation
        self.N, self.Tg, self.battery = c.n_satellites, df.Tg, battery
        self.r = ranked or RankedLists.of(df)
        self.rho = float(c.revisit_value)
        self.lags = np.asarray(df.lags, np.int64)
        self.cols = np.asarray(df.cols, np.int64)
        self.T, self.W = df.classes.shape
        self.recharge = np.ascontiguousarray(np.stack([df.recharge(i) for i in range(self.N)]), dtype=np.int64)
        M = self.r.cid.shape[2]
        self.cap = np.ascontiguousarray((1.0 - self.rho) * self.r.rew[:, :, :M])
        self.A = np.zeros((self.N, self.Tg, battery.n_soc), dtype=np.int8)
        self.Gpi = np.zeros(self.cap.shape)
        self.Gmu = np.zeros(self.cap.shape)

    def zeros(self) -> np.ndarray:
        return np.zeros(self.cap.shape)

    def __call__(self, pi: np.ndarray, mu: np.ndarray) -> tuple[float, float]:
        """``(L, |G|^2)``; the plans in ``self.A``, the subgradients in ``self.Gpi``, ``self.Gmu``."""
        r, b = self.r, self.battery
        L, _side, g2 = _dual_kernel(r.cid, r.rew, r.nlist, pi, mu, self.cap, self.rho, r.occ, r.ptr, r.row, r.col, self.lags,
                                    self.cols, r.ext, self.T, self.W, self.recharge, b.rule, int(b.start_soc), r.n_pix,
                                    self.A, self.Gpi, self.Gmu)
        return float(L), float(g2)


def evaluate_dual(df, battery: Battery, prices: np.ndarray, claims: np.ndarray, ranked: RankedLists | None = None) -> float:
    """``L`` at any multipliers ``>= 0`` on the ranked lists (prices capped at ``(1 - rho) r``):
    every value is a valid upper bound (module docstring)."""
    d = _Dual(df, battery, ranked)
    pi = np.ascontiguousarray(np.clip(prices, 0.0, d.cap))
    mu = np.ascontiguousarray(np.maximum(claims, 0.0), dtype=np.float64)
    return d(pi, mu)[0]


class PolyakSchedule:
    """The step lengths of a projected subgradient descent on a dual (both bounds of this package).

    Polyak's step ``theta (L - level) / |G|^2`` towards ``level = max(target, least L - 5 % of
    the first gap to target)`` (``target``: a lower bound); ``theta`` halves after ``patience``
    steps without a new least ``L``. :meth:`seen` records an ``L`` (``True``: the least so far).
    """

    def __init__(self, target: float, theta: float = 1.0, patience: int = 20, tol: float = 1e-4):
        self.target, self.theta, self.patience, self.tol = target, theta, patience, tol
        self.best, self.stale, self.delta, self.history = np.inf, 0, None, []

    def seen(self, L: float) -> bool:
        self.history.append(L)
        new = L < self.best - 1e-9
        if new:
            self.best, self.stale = L, 0
        else:
            self.stale += 1
            if self.stale >= self.patience:
                self.theta, self.stale = self.theta / 2, 0
        if self.delta is None:
            self.delta = 0.05 * max(self.best - self.target, 1e-6 * max(self.best, 1.0))
        return new

    def done(self, g2: float) -> bool:
        """The multipliers are optimal (``G = 0``), the least ``L`` is within ``tol`` of the target,
        or the steps have become too short to matter."""
        return g2 == 0.0 or self.best - self.target <= self.tol * max(self.best, 1.0) or self.theta < 1e-3

    def step(self, L: float, g2: float) -> float:
        level = max(self.target, self.best - self.delta)
        return self.theta * max(L - level, 1e-9 * max(L, 1.0)) / g2


def lagrangian_bound(df, battery: Battery, target: float, iterations: int = 200, ranked: RankedLists | None = None,
                     tol: float = 1e-4, theta: float = 1.0, patience: int = 20) -> LagrangianResult:
    """Minimise ``L(pi, mu)`` (module docstring) by projected subgradient steps
    (:class:`PolyakSchedule`; ``|G|`` over the components the projection lets move), towards
    ``target``, a lower bound (the best replayed plan); at most ``iterations`` steps.
    """
    d = _Dual(df, battery, ranked)
    pi, mu = d.zeros(), d.zeros()
    best_pi, best_mu = pi.copy(), mu.copy()
    sched = PolyakSchedule(target, theta, patience, tol)
    it = 0
    for it in range(1, iterations + 1):
        L, g2 = d(pi, mu)
        if sched.seen(L):
            best_pi, best_mu = pi.copy(), mu.copy()
        if sched.done(g2):
            break
        _step_kernel(pi, mu, d.Gpi, d.Gmu, d.cap, sched.step(L, g2))
    return LagrangianResult(float(sched.best), best_pi, best_mu, it, np.asarray(sched.history))
