"""The constellation's pair bound: two satellites on one track, relaxed to one owner per run of a
top pixel (docs/constellation.md, "The pair bound").

Two satellites on one ground track see the same reach at the same scene row. Cut the rows into
*runs*, maximal stretches whose top pixel ``p`` (the base choice: highest class, then tie order)
is the same. Of the two, the one that samples ``p`` first owns it; a sample of the other one at a
row of the run comes after that (before it, it would have taken ``p``), so it earns at most
``max(rho r(p), r(second))`` (with crosslink the second pixel of the row's ranked list; without,
``rho r(p)``). The relaxed problem, an owner chosen per run, is an exact DP over
``(row, SOC a, SOC b)``; its optimum bounds the pair's total from above in any formation, with
any other satellites about, and equals the sum of the two single optima where ``r(second) =
r(p)`` or ``rho = 1``. A team bound pairs satellites on shared tracks (:func:`paired_bound`).
"""

from __future__ import annotations

import itertools

import networkx as nx
import numba as nb
import numpy as np

from dtlab.envs.battery import Battery
from dtlab.envs.rules import charge


@nb.njit(cache=True, inline="always")
def _row(old, new, ra, rb, reca, recb, capacity, cost, min_soc):
    """``new[sa, sb]``: the best of the four joint actions at one row, ``old`` the next row's values."""
    S = capacity + 1
    for sa in range(S):
        a0 = charge(sa, 0, capacity, reca)
        a1 = charge(sa, cost, capacity, reca)
        can_a = sa >= min_soc and sa - cost + reca >= 0
        for sb in range(S):
            b0 = charge(sb, 0, capacity, recb)
            v = old[a0, b0]
            if sb >= min_soc and sb - cost + recb >= 0:
                b1 = charge(sb, cost, capacity, recb)
                x = rb + old[a0, b1]
                if x > v:
                    v = x
                if can_a:
                    x = ra + rb + old[a1, b1]
                    if x > v:
                        v = x
            if can_a:
                x = ra + old[a1, b0]
                if x > v:
                    v = x
            new[sa, sb] = v


@nb.njit(cache=True)
def _pair_kernel(top, red, run_start, rec_a, rec_b, capacity, cost, min_soc, start_soc):
    """The relaxed pair optimum (module docstring). ``top``, ``red`` ``(T,)``: a row's full and
    reduced sample values; ``run_start[t]``: the first row of ``t``'s run; ``rec_a``, ``rec_b``
    ``(T,)``: each satellite's recharge at the row."""
    T = top.shape[0]
    S = capacity + 1
    V = np.zeros((S, S))
    VA, VB = np.empty((S, S)), np.empty((S, S))
    WA, WB = np.empty((S, S)), np.empty((S, S))
    t1 = T - 1
    while t1 >= 0:
        t0 = run_start[t1]
        VA[:, :] = V
        VB[:, :] = V
        for t in range(t1, t0 - 1, -1):
            _row(VA, WA, top[t], red[t], rec_a[t], rec_b[t], capacity, cost, min_soc)  # a owns the run's pixel
            _row(VB, WB, red[t], top[t], rec_a[t], rec_b[t], capacity, cost, min_soc)  # b owns it
            VA, WA = WA, VA
            VB, WB = WB, VB
        for sa in range(S):
            for sb in range(S):
                V[sa, sb] = VA[sa, sb] if VA[sa, sb] >= VB[sa, sb] else VB[sa, sb]
        t1 = t0 - 1
    return V[start_soc, start_soc]


def pair_rows(df, a: int, b: int, ranked=None):
    """``(top, red, run_start)`` of satellites ``a`` and ``b`` on one track (module docstring)."""
    from dtlab.algos.variants.constellation.lagrangian import RankedLists

    if int(df.cols[a]) != int(df.cols[b]):
        raise ValueError(f"pair bound: satellites {a} and {b} are on different tracks")
    r = ranked or RankedLists.of(df)
    T = df.classes.shape[0]
    ga = np.arange(T) + int(df.lags[a])
    top = df.single_rewards(a)[ga].astype(np.float64)
    pix = r.cid[a, ga, 0]
    rho = float(df.constellation.revisit_value)
    red = rho * top
    if r.cid.shape[2] > 1:  # crosslink: the row's second pixel, if the reach holds one
        second = np.where(r.nlist[a, ga] >= 2, r.rew[a, ga, 1], 0.0)
        red = np.maximum(red, second)
    run_start = _stretches(np.r_[True, pix[1:] != pix[:-1]])[0]
    return top, red, run_start  # red <= top: the list is ranked and rho <= 1


def _row_recharge(df, i: int) -> np.ndarray:
    T = df.classes.shape[0]
    return np.ascontiguousarray(df.recharge(i)[np.arange(T) + int(df.lags[i])])


def pair_bound(df, battery: Battery, a: int, b: int, ranked=None) -> float:
    """The relaxed optimum of satellites ``a`` and ``b`` (same track): at least their total in every
    joint plan of the formation, at most the sum of their single optima."""
    top, red, run_start = pair_rows(df, a, b, ranked)
    capacity, cost, min_soc = battery.rule
    return float(_pair_kernel(top, red, run_start, _row_recharge(df, a), _row_recharge(df, b), int(capacity), int(cost),
                              int(min_soc), int(battery.start_soc)))


def paired_bound(df, battery: Battery, singles: list[float], ranked=None,
                 sats: list[int] | None = None) -> tuple[float, list[tuple[int, int]]]:
    """The least team bound over matchings of satellites on shared tracks: each matched pair counts
    its :func:`pair_bound`, each unmatched satellite its single optimum (a maximum-weight matching
    of the pairs' savings). ``(bound, pairs)``; ``sats``: of these satellites only (default all).

    Pairs that see the same rows with the same recharge per row (one track, the same battery
    profile: every pair of a same-track formation without eclipse) are solved once."""
    from dtlab.algos.variants.constellation.lagrangian import RankedLists

    sats = list(range(len(singles))) if sats is None else list(sats)
    gain, solved = {}, {}
    for a, b in itertools.combinations(sats, 2):
        if int(df.cols[a]) == int(df.cols[b]):
            if ranked is None:
                ranked = RankedLists.of(df)
            key = (int(df.cols[a]), _row_recharge(df, a).tobytes(), _row_recharge(df, b).tobytes())
            if key not in solved:
                solved[key] = pair_bound(df, battery, a, b, ranked)
            gain[(a, b)] = singles[a] + singles[b] - solved[key]

    graph = nx.Graph()
    graph.add_weighted_edges_from((a, b, g) for (a, b), g in gain.items() if g > 0)
    pairs = sorted(tuple(sorted(e)) for e in nx.max_weight_matching(graph))
    return float(sum(singles[i] for i in sats)) - float(sum(gain[p] for p in pairs)), pairs


@nb.njit(cache=True, inline="always")
def _pass(old, W, A, t, r, rec, capacity, cost, min_soc):
    """One row of a single satellite's DP earning ``r`` per sample: ``old`` becomes the row's values
    (``W`` scratch), ``A[t]`` its actions."""
    S = capacity + 1
    for s in range(S):
        v = old[charge(s, 0, capacity, rec[t])]
        a = 0
        if s >= min_soc and s - cost + rec[t] >= 0:
            x = r + old[charge(s, cost, capacity, rec[t])]
            if x > v:
                v, a = x, 1
        W[s] = v
        A[t, s] = a
    old[:] = W


@nb.njit(cache=True)
def _owner_dp(top, red, red2, run_start, run_id, sub_start, sub_id, lam, mu, rec, capacity, cost, min_soc, start_soc,
              A_own, A_sec, A_oth, own_at, sec_at):
    """One satellite's DP with a role per run and sub-run: own the run's pixel (earn ``top``, pay
    ``lam[run]``), else per sub-run be the runner-up of its second pixel (earn ``red``, pay
    ``mu[sub]``) or neither (earn ``red2``). Writes the rows' actions of the three passes and, per
    run / sub-run and SOC, whether owning / the runner-up role is better; returns the optimum from
    ``start_soc``."""
    T = top.shape[0]
    S = capacity + 1
    V = np.zeros(S)
    VA, VN, VS, VO, W = np.empty(S), np.empty(S), np.empty(S), np.empty(S), np.empty(S)
    t1 = T - 1
    while t1 >= 0:
        t0 = run_start[t1]
        VA[:] = V
        for t in range(t1, t0 - 1, -1):
            _pass(VA, W, A_own, t, top[t], rec, capacity, cost, min_soc)
        VN[:] = V
        u1 = t1
        while u1 >= t0:
            u0 = max(sub_start[u1], t0)
            VS[:] = VN
            VO[:] = VN
            for t in range(u1, u0 - 1, -1):
                _pass(VS, W, A_sec, t, red[t], rec, capacity, cost, min_soc)
                _pass(VO, W, A_oth, t, red2[t], rec, capacity, cost, min_soc)
            k = sub_id[u0]
            for s in range(S):
                x = VS[s] - (mu[k] if k < mu.shape[0] else 0.0)
                sec_at[k, s] = x > VO[s]
                VN[s] = x if x > VO[s] else VO[s]
            u1 = u0 - 1
        k = run_id[t0]
        for s in range(S):
            x = VA[s] - lam[k]
            own_at[k, s] = x > VN[s]
            V[s] = x if x > VN[s] else VN[s]
        t1 = t0 - 1
    return V[start_soc]


@nb.njit(cache=True)
def _roles(run_start, run_id, sub_start, sub_id, rec, capacity, cost, min_soc, start_soc, A_own, A_sec, A_oth, own_at,
           sec_at, owned, second):
    """Follow the plan of :func:`_owner_dp` from ``start_soc``: ``owned[run]``, ``second[sub]`` 1 where
    it takes that role."""
    T = run_start.shape[0]
    s = start_soc
    own, sec = False, False
    for t in range(T):
        if run_start[t] == t:
            own = own_at[run_id[t], s]
            owned[run_id[t]] = 1.0 if own else 0.0
        if sub_start[t] == t:  # every run's first row starts a sub-run
            sec = (not own) and sec_at[sub_id[t], s]
            second[sub_id[t]] = 1.0 if sec else 0.0
        a = A_own[t, s] if own else (A_sec[t, s] if sec else A_oth[t, s])
        s = charge(s, cost if a else 0, capacity, rec[t])


def _stretches(first: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """``(start row of each row's stretch, stretch id of each row, stretches)`` for a boolean
    ``first`` (``first[t]``: row ``t`` starts a stretch; ``first[0]`` true)."""
    T = first.shape[0]
    start = np.maximum.accumulate(np.where(first, np.arange(T), 0)).astype(np.int64)
    ids = (np.cumsum(first) - 1).astype(np.int64)
    return start, ids, int(first.sum())


class _OwnerDual:
    """``L(lam, mu)`` of :func:`owner_bound` and its subgradient, for satellites ``sats`` on one
    track (prices: one per run, then one per sub-run); satellites with the same recharge per row
    share one DP (they have the same plan for any prices)."""

    def __init__(self, df, battery: Battery, sats: list[int], ranked=None):
        from dtlab.algos.variants.constellation.lagrangian import RankedLists

        if len(sats) < 2:
            raise ValueError("owner bound: needs at least two satellites")
        for j in sats[1:]:
            if int(df.cols[j]) != int(df.cols[sats[0]]):
                raise ValueError(f"owner bound: satellite {j} is on another track than satellite {sats[0]}")
        r = ranked or RankedLists.of(df)
        self.top, self.red, self.run_start = pair_rows(df, sats[0], sats[1], r)
        T = self.top.shape[0]
        run_first = self.run_start == np.arange(T)
        self.red2 = self.red
        sub_first = run_first.copy()
        runner_up = r.cid.shape[2] > 1 and len(sats) >= 3
        if runner_up:  # crosslink: the runner-up of the row's second pixel, the others its third
            a = sats[0]
            ga = np.arange(T) + int(df.lags[a])
            rho = float(df.constellation.revisit_value)
            second = np.where(r.nlist[a, ga] >= 2, r.rew[a, ga, 1], 0.0)
            third = np.where(r.nlist[a, ga] >= 3, r.rew[a, ga, 2], 0.0)
            self.red2 = np.maximum(np.maximum(rho * self.top, rho * second), third)
            q = np.where(r.nlist[a, ga] >= 2, r.cid[a, ga, 1], -1)
            sub_first[1:] |= q[1:] != q[:-1]
        self.run_start, self.run_id, self.n_runs = _stretches(run_first)
        self.sub_start, self.sub_id, self.n_subs = _stretches(sub_first)
        if not runner_up:  # without crosslink, or two satellites: no sub-run prices
            self.n_subs = 0
        self.rule = tuple(int(x) for x in battery.rule)
        self.start = int(battery.start_soc)
        groups: dict[bytes, list] = {}
        for i in sats:
            rec = _row_recharge(df, i)
            groups.setdefault(rec.tobytes(), [rec, 0])[1] += 1
        self.groups = list(groups.values())
        S = self.rule[0] + 1
        self.A = [np.zeros((T, S), np.int8) for _ in range(3)]
        n_sub_rows = int(self.sub_id[-1]) + 1 if T else 0  # the DP's sub-runs, priced or not
        self.own_at, self.sec_at = np.zeros((self.n_runs, S), np.bool_), np.zeros((n_sub_rows, S), np.bool_)
        self.owned, self.second = np.zeros(self.n_runs), np.zeros(n_sub_rows)

    @property
    def n_prices(self) -> int:
        return self.n_runs + self.n_subs

    def __call__(self, prices: np.ndarray) -> tuple[float, np.ndarray]:
        capacity, cost, min_soc = self.rule
        lam, mu = prices[: self.n_runs], prices[self.n_runs:]
        L, G = float(prices.sum()), np.ones(self.n_prices)
        for rec, m in self.groups:
            L += m * _owner_dp(self.top, self.red, self.red2, self.run_start, self.run_id, self.sub_start, self.sub_id,
                               lam, mu, rec, capacity, cost, min_soc, self.start, *self.A, self.own_at, self.sec_at)
            self.owned[:] = 0.0
            self.second[:] = 0.0
            _roles(self.run_start, self.run_id, self.sub_start, self.sub_id, rec, capacity, cost, min_soc, self.start,
                   *self.A, self.own_at, self.sec_at, self.owned, self.second)
            G[: self.n_runs] -= m * self.owned
            G[self.n_runs:] -= m * self.second[: self.n_subs]
        return L, G


def evaluate_owner(df, battery: Battery, sats: list[int], lam: np.ndarray, ranked=None) -> float:
    """``L`` of :func:`owner_bound` at any prices ``lam >= 0`` (one per run, then one per sub-run):
    a valid upper bound."""
    return _OwnerDual(df, battery, sats, ranked)(np.maximum(np.asarray(lam, dtype=np.float64), 0.0))[0]


#: subgradient steps of the owner bound in the oracle (docs/constellation.md, "The pair bound")
OWNER_ITERATIONS = 600


def owner_bound(df, battery: Battery, sats: list[int], target: float, iterations: int = OWNER_ITERATIONS, ranked=None):
    """Per-run ownership priced instead of solved jointly, for satellites ``sats`` on one track: at
    most one of them owns a run's pixel and, with the crosslink, at most one other is the runner-up
    of each sub-run's second pixel, so ``L(lam, mu) = sum_runs lam + sum_subs mu + sum_i
    DP_i(lam, mu)`` (each satellite's DP choosing per run to own, earning ``top`` and paying
    ``lam``, else per sub-run to be the runner-up, earning ``red`` and paying ``mu``, or neither,
    earning ``red2``) bounds their total for all prices ``>= 0`` (docs/constellation.md, "The pair
    bound"). Minimised by projected subgradient steps towards ``target`` (a lower bound; the
    :class:`~dtlab.algos.variants.constellation.lagrangian.PolyakSchedule`). Returns ``(least L,
    the prices it was evaluated at: runs, then sub-runs)``."""
    from dtlab.algos.variants.constellation.lagrangian import PolyakSchedule

    dual = _OwnerDual(df, battery, sats, ranked)
    lam = np.zeros(dual.n_prices)
    best_lam = lam.copy()
    sched = PolyakSchedule(target)
    for _ in range(iterations):
        L, G = dual(lam)
        if sched.seen(L):
            best_lam = lam.copy()
        moving = ~((lam <= 0.0) & (G > 0.0))
        g2 = float((G[moving] ** 2).sum())
        if sched.done(g2):
            break
        lam = np.maximum(lam - sched.step(L, g2) * G, 0.0)
    return float(sched.best), best_lam


def owner_team_bound(df, battery: Battery, singles: list[float], target: float, iterations: int = OWNER_ITERATIONS,
                     ranked=None) -> tuple[float, dict, float, list[tuple[int, int]]]:
    """The team bound with :func:`owner_bound` on every track of three or more satellites: per track
    the least of its satellites' pair matching (:func:`paired_bound`) and its owner bound, summed
    over tracks. ``target``: a lower bound of the team (a track's share of it: the team's less the
    other tracks' single optima); ``iterations=0`` skips the owner bound.
    ``(bound, {track column: owner bound}, the pair matching's bound, its pairs)``."""
    from dtlab.algos.variants.constellation.lagrangian import RankedLists

    tracks: dict[int, list[int]] = {}
    for i in range(len(singles)):
        tracks.setdefault(int(df.cols[i]), []).append(i)
    ranked = ranked or (RankedLists.of(df) if any(len(v) >= 2 for v in tracks.values()) else None)
    total, paired, owners, pairs = 0.0, 0.0, {}, []
    for col, sats in tracks.items():
        best, matched = paired_bound(df, battery, singles, ranked, sats)
        paired, pairs = paired + best, pairs + matched
        if len(sats) >= 3 and iterations > 0:
            share = target - (sum(singles) - sum(singles[i] for i in sats))
            owners[col] = owner_bound(df, battery, sats, share, iterations, ranked)[0]
            best = min(best, owners[col])
        total += best
    return total, owners, paired, sorted(pairs)
