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
    starts = np.r_[True, pix[1:] != pix[:-1]]
    run_start = np.maximum.accumulate(np.where(starts, np.arange(T), 0)).astype(np.int64)
    return top, np.minimum(red, top), run_start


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


def paired_bound(df, battery: Battery, singles: list[float], ranked=None) -> tuple[float, list[tuple[int, int]]]:
    """The least team bound over matchings of satellites on shared tracks: each matched pair counts
    its :func:`pair_bound`, each unmatched satellite its single optimum (a maximum-weight matching
    of the pairs' savings). ``(bound, pairs)``.

    Pairs that see the same rows with the same recharge per row (one track, the same battery
    profile: every pair of a same-track formation without eclipse) are solved once."""
    from dtlab.algos.variants.constellation.lagrangian import RankedLists

    N = len(singles)
    gain, solved = {}, {}
    for a, b in itertools.combinations(range(N), 2):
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
    return float(sum(singles)) - float(sum(gain[p] for p in pairs)), pairs
