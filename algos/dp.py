"""The DP oracles (paper Algorithm 1 and its slew-cost form): exact, integer, full knowledge.

Base problem: ``V[T, s] = 0`` and, backwards in time,
``V[t, s] = max(V[t+1, charge(s, 0)], best[t] + V[t+1, charge(s, c)] if s >= m)`` with ``best[t]``
the highest reward in the primary disk, ``charge`` the battery rule of :mod:`dtlab.envs.rules`
(``min(C, s - spend + r[t])``, ``r[t]`` the recharge of step ``t``: the battery's in the paper,
a timeline's in variants that change the battery profile, :mod:`dtlab.envs.timeline`), ``c`` the
sample cost and ``m`` the minimum SOC to sample. ``D(t, s, a)``
of the paper is the bracket for each action; the action table ``argmax_a D`` is the behavioural
cloning expert (ties go to *off*: the oracle never spends charge for nothing).

Slew variant (docs/slew.md): state ``(t, s, p)`` with ``p`` the pointing cell;
``V[t, s, p] = max over moves to q (d = |q - p|_inf <= rate, s - slew_cost d >= 0) and a of
R[t, q, a] + V[t+1, s', q]``. The kernels loop over arrival SOC ``e = s - slew_cost d`` so that the
inner loops are contiguous in SOC. Ties go to *hold*, then shorter moves, then *off*.

Both kernels keep two rolling value rows and store the action table as int8 only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np

from dtlab.envs.battery import Battery
from dtlab.envs.rules import charge


# ----------------------------------------------------------------------------------------------
# base problem
# ----------------------------------------------------------------------------------------------
@nb.njit(cache=True, inline="always")
def _interior(capacity, cost, recharge, min_soc):
    """``(lo, n, tail)``: states ``lo .. lo + n - 1`` have both successors of the battery rule
    uncapped (``s - c + r >= 0``, ``s + r <= C``); ``tail .. C`` are the capped ones."""
    S = capacity + 1
    lo = min(max(min_soc, cost - recharge), S)
    hi = min(capacity - recharge, capacity + cost - recharge, capacity)
    n = max(hi + 1 - lo, 0)
    return lo, n, lo + n


@nb.njit(cache=True, inline="always")
def _boundary(nxt, b, s, capacity, cost, recharge, min_soc):
    """``(value, action)`` of one boundary state by the plain rule (:func:`dtlab.envs.rules.charge`)."""
    v = nxt[charge(s, 0, capacity, recharge)]
    a = 0
    if s >= min_soc and s - cost + recharge >= 0:
        von = b + nxt[charge(s, cost, capacity, recharge)]
        if von > v:
            v = von
            a = 1
    return v, a


@nb.njit(cache=True, inline="always")
def _interior_max(nxt, cur, b, lo, n, r, cost):
    """``cur[lo + i] = max(nxt[lo + r + i], b + nxt[lo - cost + r + i])`` for ``i < n``: the interior
    states, both successors uncapped, as a branch-free loop the compiler vectorises."""
    src_off = nxt[lo + r : lo + r + n]
    src_on = nxt[lo - cost + r : lo - cost + r + n]
    dst = cur[lo : lo + n]
    for i in range(n):
        x = src_off[i]
        y = b + src_on[i]
        dst[i] = x if x >= y else y


@nb.njit(cache=True, inline="always")
def _run_start(recharge, t):
    """The first step of the run of constant recharge that ends at step ``t``."""
    t0 = t
    while t0 > 0 and recharge[t0 - 1] == recharge[t]:
        t0 -= 1
    return t0


@nb.njit(cache=True)
def _dp_optimum_kernel(best, recharge, bat):
    """Backward DP over ``(t, s)`` with two rolling value rows; returns ``V[0, :]`` in the dtype
    of ``best`` (int32 when every total fits: half the memory traffic, twice the SIMD lanes).
    ``recharge`` ``(T,)``: the timeline's recharge per step; ``bat`` = ``(capacity, cost, min_soc)``.

    The steps go by runs of constant recharge (one run in the base problem), and in a run the SOC
    range is split where the battery rule's successors change form (the head below ``min_soc``:
    off only; the capped tail), so that the inner loop over the interior is a branch-free max over
    two shifted rows that the compiler vectorises (:func:`_interior_max`, shared with MPC's window
    DP). (The step loop is written out here and in :func:`_dp_action_kernel`: as one shared
    inlined step with an actions switch it ran 1.5x slower.)
    """
    capacity, cost, min_soc = bat
    T = best.shape[0]
    S = capacity + 1
    nxt = np.zeros(S, dtype=best.dtype)
    cur = np.zeros(S, dtype=best.dtype)
    t1 = T - 1
    while t1 >= 0:
        r, t0 = recharge[t1], _run_start(recharge, t1)
        lo, n, tail = _interior(capacity, cost, r, min_soc)
        head_shift = lo - 1 + r <= capacity and lo <= min_soc  # head states: off only, uncapped
        for t in range(t1, t0 - 1, -1):
            b = best[t]
            if head_shift:
                src = nxt[r : r + lo]
                for s in range(lo):
                    cur[s] = src[s]
            else:
                for s in range(lo):
                    cur[s] = _boundary(nxt, b, s, capacity, cost, r, min_soc)[0]
            for s in range(tail, S):
                cur[s] = _boundary(nxt, b, s, capacity, cost, r, min_soc)[0]
            _interior_max(nxt, cur, b, lo, n, r, cost)
            nxt, cur = cur, nxt
        t1 = t0 - 1
    return nxt.copy()


@nb.njit(cache=True)
def _dp_action_kernel(best, recharge, bat, A, V_all, want_values):
    """:func:`_dp_optimum_kernel` that also writes the action table ``A`` ``(T, S) int8`` (ties:
    off) and, when ``want_values``, every value row into ``V_all`` ``(T + 1, S)``."""
    capacity, cost, min_soc = bat
    T = best.shape[0]
    S = capacity + 1
    nxt = np.zeros(S, dtype=best.dtype)
    cur = np.zeros(S, dtype=best.dtype)
    t1 = T - 1
    while t1 >= 0:
        r, t0 = recharge[t1], _run_start(recharge, t1)
        lo, n, tail = _interior(capacity, cost, r, min_soc)
        head_shift = lo - 1 + r <= capacity and lo <= min_soc
        for t in range(t1, t0 - 1, -1):
            b = best[t]
            At = A[t]
            if head_shift:
                src = nxt[r : r + lo]
                for s in range(lo):
                    cur[s] = src[s]
                    At[s] = 0
            else:
                for s in range(lo):
                    cur[s], At[s] = _boundary(nxt, b, s, capacity, cost, r, min_soc)
            for s in range(tail, S):
                cur[s], At[s] = _boundary(nxt, b, s, capacity, cost, r, min_soc)
            src_off = nxt[lo + r : lo + r + n]
            src_on = nxt[lo - cost + r : lo - cost + r + n]
            dst = cur[lo : lo + n]
            act = At[lo : lo + n]
            for i in range(n):
                x = src_off[i]
                y = b + src_on[i]
                dst[i] = x if x >= y else y
                act[i] = np.int8(1) if y > x else np.int8(0)
            if want_values:
                V_all[t, :] = cur
            nxt, cur = cur, nxt
        t1 = t0 - 1
    return nxt.copy()


@dataclass
class DPSolution:
    """Result of :func:`solve_dp`.

    Attributes:
        action: ``(T, capacity + 1) int8``; the optimal action (1 = sample) at ``(t, s)``.
        best_reward: ``(T,) int64`` the per-step reward a sample earns (primary disk).
        battery: the battery rule used.
        start_values: ``(capacity + 1,) int64`` optimal totals from every start SOC.
        value: ``(T + 1, capacity + 1)`` int32 (int64 if totals could overflow int32) value table;
            only with ``solve_dp(..., values=True)`` (else ``None``).
        recharge: ``(T,) int64`` the recharge of every step (the timeline's).
    """

    action: np.ndarray
    best_reward: np.ndarray
    battery: Battery
    start_values: np.ndarray
    value: np.ndarray | None = None
    recharge: np.ndarray | None = None

    def optimum(self, start_soc: int | None = None) -> int:
        """The optimal total reward from ``start_soc`` (default the battery's start SOC)."""
        s = self.battery.start_soc if start_soc is None else int(start_soc)
        return int(self.start_values[s])

    def replay(self, start_soc: int | None = None) -> tuple[int, np.ndarray, np.ndarray]:
        """Follow the action table through the step rule: ``(total, sampled (T,) int8, soc (T,) int16)``.

        Steps with ``best_reward == 0`` count as nothing reachable (the oracle never samples them).
        """
        from dtlab.envs.variants.base import play_rewards_trace

        b = self.battery
        s = b.start_soc if start_soc is None else int(start_soc)
        reward = np.where(self.best_reward > 0, self.best_reward, -1)
        total, acts, socs = play_rewards_trace(self.action, reward, self.recharge, s, b.rule)
        return int(total), acts, socs


def _check(best_reward: np.ndarray) -> np.ndarray:
    best = np.ascontiguousarray(best_reward, dtype=np.int64)
    if best.ndim != 1:
        raise ValueError(f"best_reward must be 1-D (T,), got shape {best.shape}")
    return best


def recharge_of(T: int, battery: Battery, recharge: np.ndarray | None) -> np.ndarray:
    """The per-step recharge ``(T,) int64``: ``recharge`` (a timeline's), or the battery's at every step."""
    if recharge is None:
        return np.full(T, battery.recharge, dtype=np.int64)
    r = np.ascontiguousarray(recharge, dtype=np.int64)
    if r.shape != (T,):
        raise ValueError(f"recharge must be ({T},) like the rewards, got shape {r.shape}")
    return r


def solve_dp(best_reward: np.ndarray, battery: Battery | None = None, values: bool = False,
             recharge: np.ndarray | None = None) -> DPSolution:
    """Exact DP over ``(t, SOC)``: the action table (and with ``values`` the value table).

    ``best_reward`` is ``(T,)`` integer rewards (0 where nothing can be sampled); ``recharge``
    ``(T,)`` the recharge of every step (default: the battery's; a timeline's in other variants).
    """
    battery = battery or Battery()
    best = _check(best_reward)
    T, S = best.shape[0], battery.n_soc
    r = recharge_of(T, battery, recharge)
    A = np.empty((T, S), dtype=np.int8)
    dt = _value_dtype(best)
    V = np.zeros((T + 1, S) if values else (0, S), dtype=dt)
    v0 = _dp_action_kernel(best.astype(dt), r, battery.rule, A, V, values)
    return DPSolution(A, best, battery, v0.astype(np.int64), V if values else None, r)


def _value_dtype(best: np.ndarray):
    """int32 value rows when every total fits (half the memory traffic), else int64."""
    bound = int(np.abs(best).sum()) if best.size else 0
    return np.int32 if bound < 2**31 - 1 else np.int64


def dp_optimum(best_reward: np.ndarray, battery: Battery | None = None, recharge: np.ndarray | None = None) -> np.ndarray:
    """Optimal totals from every start SOC, ``(capacity + 1,) int64``, without building the tables."""
    battery = battery or Battery()
    best = _check(best_reward)
    dt = _value_dtype(best)
    v0 = _dp_optimum_kernel(best.astype(dt), recharge_of(best.shape[0], battery, recharge), battery.rule)
    return v0.astype(np.int64)


def dp_numpy(best_reward: np.ndarray, battery: Battery | None = None, recharge: np.ndarray | None = None) -> np.ndarray:
    """Plain vectorised-numpy DP (a Python loop over ``t``, numpy over SOC): the benchmark baseline
    and the kernels' test oracle. Returns ``V[0, :]``, identical to :func:`dp_optimum`.
    """
    battery = battery or Battery()
    best = _check(best_reward)
    r = recharge_of(best.shape[0], battery, recharge)
    s = np.arange(battery.n_soc)
    allowed = s >= battery.min_soc
    V = np.zeros(battery.n_soc, dtype=np.int64)
    succ = {}  # the successor rows of each recharge value, built once
    for t in range(best.shape[0] - 1, -1, -1):
        if r[t] not in succ:
            succ[r[t]] = (np.minimum(battery.capacity, s + r[t]), np.clip(s - battery.sample_cost + r[t], 0, battery.capacity))
        s_off, s_on = succ[r[t]]
        V = np.maximum(V[s_off], np.where(allowed, best[t] + V[s_on], -1))
    return V


# ----------------------------------------------------------------------------------------------
# slew variant
# ----------------------------------------------------------------------------------------------
@nb.njit(cache=True)
def _slew_dp_kernel(R, gidx, G, W, PAD, deltas, codes, capacity, cost, recharge, min_soc, A, want_actions, keep_t,
                    V_keep):  # fmt: skip
    """Backward DP over ``(t, s, p)`` of the slew variant; returns ``V[0]`` ``(P, S)`` (dtype of ``R``).

    Layout: the values of every cell live in one flat row of a padded rectangular grid of ``G``
    cell positions, ``W = S + PAD`` entries each (``PAD`` leading entries of ``-1`` absorb the
    SOC shift of a move; grid positions without a cell stay ``-1``). A move ``m`` is then one
    constant offset ``deltas[k]`` in that row, so ``V[p, s] = max over moves of U[q, s - slew_cost d]``
    is ``len(deltas)`` long contiguous max passes that the compiler vectorises.

    Args:
        R: ``(T, P)`` reward of a sample at cell ``p`` and step ``t`` (``-1``: only no data);
            int32 when every total fits, else int64.
        gidx: ``(P,)`` grid position of each cell; ``deltas``/``codes``: per move in tie order
            (hold, then by length), its offset in the flat row and its action code ``m * 2``.
        A: ``(T, S, P) int8`` action codes ``move * 2 + a`` (written when ``want_actions``).
        keep_t: ``(T,) bool``; where true, ``V[t + 1]`` is copied into ``V_keep[j]`` (``j``-th kept
            step in decreasing ``t``, ``(n_keep, P, S)``): the values behavioural cloning needs.

    ``U[q, e]`` is the best value on arriving at cell ``q`` with SOC ``e`` after paying the move:
    off, or a sample when ``e >= cost`` (and ``s >= min_soc``) and the footprint holds data.
    """
    T, P = R.shape
    S = capacity + 1
    dt = R.dtype
    neg = dt.type(-1)
    n_all = G * W
    Vn = np.full(n_all, neg, dtype=dt)
    Vc = np.full(n_all, neg, dtype=dt)
    U = np.full(n_all, neg, dtype=dt)  # best value on arrival (after the move), per cell and SOC e
    Uoff = np.full(n_all, neg, dtype=dt)
    UA = np.zeros(n_all, dtype=dt)  # whether that best arrival samples (0 / 1)
    Ac = np.zeros(n_all, dtype=dt)
    for p in range(P):
        base = gidx[p] * W + PAD
        for s in range(S):
            Vn[base + s] = 0
    K = deltas.shape[0]
    lo = max(0, -int(deltas.min()))
    hi = n_all - max(0, int(deltas.max()))
    n = hi - lo
    general = min_soc > cost  # then a sample needs s >= min_soc beyond e >= cost
    j = 0
    for t in range(T - 1, -1, -1):
        if keep_t[t]:
            for p in range(P):
                base = gidx[p] * W + PAD
                for s in range(S):
                    V_keep[j, p, s] = Vn[base + s]
            j += 1
        for p in range(P):
            base = gidx[p] * W + PAD
            rr = R[t, p]
            for e in range(S):
                off = Vn[base + charge(e, 0, capacity, recharge)]
                von = rr + Vn[base + charge(e, cost, capacity, recharge)] if (rr >= 0 and e >= cost) else neg
                U[base + e] = von if von > off else off
                UA[base + e] = 1 if von > off else 0
                Uoff[base + e] = off
        for k in range(K):
            dl = deltas[k]
            code = codes[k]
            a = Vc[lo:hi]
            b = U[lo + dl : hi + dl]
            aa = Ac[lo:hi]
            ba = UA[lo + dl : hi + dl]
            if k == 0:  # the hold move: shift 0, initialises the max
                for i in range(n):
                    a[i] = b[i]
                    aa[i] = code + ba[i]
            elif want_actions:
                for i in range(n):
                    v = b[i]
                    w = a[i]
                    better = v > w
                    a[i] = v if better else w
                    aa[i] = (code + ba[i]) if better else aa[i]
            else:
                for i in range(n):
                    v = b[i]
                    w = a[i]
                    a[i] = v if v > w else w
        if general:  # below min_soc the sample branch is not allowed: redo those states exactly
            for p in range(P):
                base = gidx[p] * W + PAD
                for s in range(min(min_soc, S)):
                    best = neg
                    code_best = 0
                    for k in range(K):
                        v = Uoff[base + s + deltas[k]]
                        if v > best:
                            best = v
                            code_best = codes[k]
                    Vc[base + s] = best
                    Ac[base + s] = code_best
        if want_actions:
            At = A[t]
            for p in range(P):
                base = gidx[p] * W + PAD
                for s in range(S):
                    At[s, p] = Ac[base + s]
        Vn, Vc = Vc, Vn
    out = np.zeros((P, S), dtype=dt)
    for p in range(P):
        base = gidx[p] * W + PAD
        for s in range(S):
            out[p, s] = Vn[base + s]
    return out


@nb.njit(cache=True)
def _box1(src, dst, GU, GV, S):
    """``dst[g] = max over the 3 x 3 grid positions around g of src`` (rows of ``S``), separable."""
    tmp = np.empty_like(src)
    for u in range(GU):
        for v in range(GV):
            g = u * GV + v
            a = src[g]
            t_ = tmp[g]
            for s in range(S):
                t_[s] = a[s]
            if v > 0:
                b = src[g - 1]
                for s in range(S):
                    t_[s] = max(t_[s], b[s])
            if v < GV - 1:
                b = src[g + 1]
                for s in range(S):
                    t_[s] = max(t_[s], b[s])
    for u in range(GU):
        for v in range(GV):
            g = u * GV + v
            a = tmp[g]
            d_ = dst[g]
            for s in range(S):
                d_[s] = a[s]
            if u > 0:
                b = tmp[g - GV]
                for s in range(S):
                    d_[s] = max(d_[s], b[s])
            if u < GU - 1:
                b = tmp[g + GV]
                for s in range(S):
                    d_[s] = max(d_[s], b[s])


@nb.njit(cache=True)
def _slew_dp_values_kernel(R, gpos, GU, GV, rate, slew_cost, capacity, cost, recharge, min_soc):
    """Start values ``V[0]`` ``(P, S)`` of the slew DP by Chebyshev dilation (no action table).

    The value is nondecreasing in SOC, so the best move of length exactly ``d`` is also the best
    within the box of radius ``d`` at the SOC shift ``slew_cost * d``: ``V = max over d of
    box_d(U)[s - slew_cost d]``, and ``box_{d+1} = box_1(box_d)`` (separable). That costs about
    ``7 rate`` passes over the cells instead of one per move; large rates are capped at the
    grid's span (where every cell is within reach).
    """
    T, P = R.shape
    S = capacity + 1
    G = GU * GV
    dt = R.dtype
    neg = dt.type(-1)
    Vn = np.full((G, S), neg, dtype=dt)
    for p in range(P):
        for s in range(S):
            Vn[gpos[p], s] = 0
    Vc = np.full((G, S), neg, dtype=dt)
    U = np.full((G, S), neg, dtype=dt)
    Uo = np.full((G, S), neg, dtype=dt)
    B = np.full((G, S), neg, dtype=dt)
    Bo = np.full((G, S), neg, dtype=dt)
    B2 = np.full((G, S), neg, dtype=dt)
    general = min_soc > cost
    dmax = min(rate, max(GU, GV) - 1)
    for t in range(T - 1, -1, -1):
        for p in range(P):
            g = gpos[p]
            rr = R[t, p]
            vq = Vn[g]
            for e in range(S):
                off = vq[charge(e, 0, capacity, recharge)]
                von = rr + vq[charge(e, cost, capacity, recharge)] if (rr >= 0 and e >= cost) else neg
                U[g, e] = von if von > off else off
                Uo[g, e] = off
        for g in range(G):
            for s in range(S):
                Vc[g, s] = U[g, s]
                B[g, s] = U[g, s]
                Bo[g, s] = Uo[g, s]
            if general:
                for s in range(min(min_soc, S)):
                    Vc[g, s] = Uo[g, s]
        for d in range(1, dmax + 1):
            _box1(B, B2, GU, GV, S)
            B, B2 = B2, B
            if general:
                _box1(Bo, B2, GU, GV, S)
                Bo, B2 = B2, Bo
            sh = slew_cost * d
            if sh >= S:
                break
            for g in range(G):
                src = B[g]
                dst = Vc[g]
                lo = max(sh, min_soc) if general else sh
                for s in range(lo, S):
                    dst[s] = max(dst[s], src[s - sh])
                if general:
                    srco = Bo[g]
                    for s in range(sh, min(min_soc, S)):
                        dst[s] = max(dst[s], srco[s - sh])
        for g in range(G):  # grid positions without a cell are not states
            for s in range(S):
                Vn[g, s] = neg
        for p in range(P):
            g = gpos[p]
            for s in range(S):
                Vn[g, s] = Vc[g, s]
    out = np.zeros((P, S), dtype=dt)
    for p in range(P):
        for s in range(S):
            out[p, s] = Vn[gpos[p], s]
    return out


@dataclass
class SlewDPSolution:
    """Result of :func:`solve_slew_dp`.

    Attributes:
        action: ``(T, capacity + 1, P) int8`` action codes ``move * 2 + sample`` at ``(t, s, p)``
            (``None`` for :func:`slew_dp_optimum`).
        start_values: ``(P, capacity + 1) int64``: optimal totals from every start cell and SOC.
        battery, geometry: the rules used (:class:`dtlab.envs.variants.slew.SlewGeometry`).
    """

    action: np.ndarray | None
    start_values: np.ndarray
    battery: Battery
    geometry: object

    def optimum(self, start_soc: int | None = None, start_cell: int | None = None) -> int:
        """Optimal total from ``(start_soc, start_cell)`` (default: full battery, cell (0, 0))."""
        s = self.battery.start_soc if start_soc is None else int(start_soc)
        p = self.geometry.center if start_cell is None else int(start_cell)
        return int(self.start_values[p, s])


def slew_move_order(sg) -> np.ndarray:
    """Move indices in the oracle's tie order: hold first, then by length, then by index."""
    return np.lexsort((np.arange(sg.n_moves), sg.move_dist, np.arange(sg.n_moves) != sg.hold)).astype(np.int64)


def _slew_args(cell_reward: np.ndarray, sg, battery: Battery):
    """Kernel arguments: rewards in the value dtype and the padded-grid layout of :func:`_slew_dp_kernel`."""
    R = np.asarray(cell_reward)
    if R.ndim != 2 or R.shape[1] != sg.n_cells:
        raise ValueError(f"cell rewards must be (T, {sg.n_cells}), got shape {R.shape}")
    bound = int(np.maximum(R, 0).max(axis=1).sum()) if R.size else 0
    R = np.ascontiguousarray(R, dtype=np.int32 if bound < 2**31 - 1 else np.int64)
    b, slew_cost, w = battery, int(sg.slew.slew_cost), sg.rate
    lo = sg.cells.min(axis=0) - w
    hi = sg.cells.max(axis=0) + w
    GU, GV = (hi - lo + 1).tolist()
    gidx = ((sg.cells[:, 0] - lo[0]) * GV + (sg.cells[:, 1] - lo[1])).astype(np.int64)
    order = [m for m in slew_move_order(sg) if slew_cost * sg.move_dist[m] <= b.capacity]  # longer moves never fit
    PAD = max(slew_cost * int(sg.move_dist[m]) for m in order)
    W = b.n_soc + PAD
    deltas = np.array([(sg.moves[m, 0] * GV + sg.moves[m, 1]) * W - slew_cost * sg.move_dist[m] for m in order], dtype=np.int64)
    codes = np.array([2 * m for m in order], dtype=R.dtype)
    return (R, gidx, GU * GV, W, PAD, deltas, codes, b.capacity, b.sample_cost, b.recharge, b.min_soc)


def solve_slew_dp(cell_reward: np.ndarray, sg, battery: Battery | None = None, keep_t: np.ndarray | None = None,
                  actions: bool = True):
    """Exact slew DP: the action table ``(T, S, P) int8`` and the start values.

    ``cell_reward`` ``(T, P)``: the reward of a sample at each cell and step (``-1``: only no
    data); ``sg``: :class:`dtlab.envs.variants.slew.SlewGeometry`. With ``keep_t`` ``(T,) bool`` also returns
    ``V[t + 1]`` for those steps as a second value ``(n_keep, P, S)`` (in decreasing ``t``).
    ``actions=False``: no action table (``action`` is ``None``; about 4 times faster).
    """
    battery = battery or Battery()
    args = _slew_args(cell_reward, sg, battery)
    T = args[0].shape[0]
    A = np.zeros((T, battery.n_soc, sg.n_cells) if actions else (1, 1, 1), dtype=np.int8)
    keep = np.zeros(T, dtype=np.bool_) if keep_t is None else np.ascontiguousarray(keep_t, dtype=np.bool_)
    Vk = np.zeros((int(keep.sum()), sg.n_cells, battery.n_soc), dtype=args[0].dtype)
    v0 = _slew_dp_kernel(*args, A, actions, keep, Vk)
    sol = SlewDPSolution(A if actions else None, v0.astype(np.int64), battery, sg)
    return (sol, Vk) if keep_t is not None else sol


def slew_dp_optimum(cell_reward: np.ndarray, sg, battery: Battery | None = None) -> SlewDPSolution:
    """Start values of the slew DP without the action table (``action`` is ``None``).

    Computed by Chebyshev dilation (:func:`_slew_dp_values_kernel`): the same values as
    :func:`solve_slew_dp`, at a cost that grows with the rate, not with the number of moves.
    """
    battery = battery or Battery()
    R = _slew_args(cell_reward, sg, battery)[0]
    lo = sg.cells.min(axis=0)
    GU, GV = (sg.cells.max(axis=0) - lo + 1).tolist()
    gpos = ((sg.cells[:, 0] - lo[0]) * GV + (sg.cells[:, 1] - lo[1])).astype(np.int64)
    b = battery
    v0 = _slew_dp_values_kernel(R, gpos, GU, GV, sg.rate, int(sg.slew.slew_cost), b.capacity, b.sample_cost,
                                b.recharge, b.min_soc)
    return SlewDPSolution(None, v0.astype(np.int64), battery, sg)


def slew_dp_numpy(cell_reward: np.ndarray, sg, battery: Battery | None = None) -> np.ndarray:
    """Plain numpy slew DP (Python loop over ``t`` and moves, numpy over cells and SOC): the
    benchmark baseline. Returns ``V[0]`` ``(P, S)``, identical to :func:`slew_dp_optimum`."""
    b = battery or Battery()
    R = np.asarray(cell_reward, dtype=np.int64)
    S, P = b.n_soc, sg.n_cells
    e = np.arange(S)
    e_off = np.minimum(b.capacity, e + b.recharge)
    e_on = np.clip(e - b.sample_cost + b.recharge, 0, b.capacity)
    on_ok = (e >= b.sample_cost)[None, :]
    s_ok = (e >= b.min_soc)[None, :]
    slew_cost = int(sg.slew.slew_cost)
    moves = [(m, sg.move_target[:, m], slew_cost * int(sg.move_dist[m])) for m in range(sg.n_moves)]
    V = np.zeros((P, S), dtype=np.int64)
    NEG = np.int64(-(2**62))
    for t in range(R.shape[0] - 1, -1, -1):
        r = R[t][:, None]
        Uoff = V[:, e_off]
        Uon = np.where(on_ok & (r >= 0), r + V[:, e_on], NEG)
        out = np.full((P, S), NEG)
        for _m, q, sh in moves:
            ok = q >= 0
            if not ok.any():
                continue
            qq = np.where(ok, q, 0)
            val = np.full((P, S), NEG)
            val[:, sh:] = np.maximum(Uoff[qq, : S - sh], np.where(s_ok[:, sh:], Uon[qq, : S - sh], NEG))
            val[~ok] = NEG
            out = np.maximum(out, val)
        V = out
    return V
