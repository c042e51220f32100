"""The heuristics in the slew variant: where to point, and when to sample (docs/slew.md).

Each base heuristic (:class:`~dtlab.algos.heuristics.HeuristicRule`) has a slew form. At step ``t`` in
cell ``p`` with SOC ``s``, a rule scores each cell ``q`` it may point at this step (``d = |q - p|``
cells, ``d <= rate``) by the reward of the best class ``k_q`` it sees there *net of a slew price*:
``reward[k_q] - price * cost * d``; the best score wins (ties: hold, then shorter moves). It then
samples there iff the charge left after the move reaches its threshold, ``s - cost * d >= theta[k_q]``;
otherwise it holds and idles. By kind:

* **random**: holds cell ``(0, 0)``; samples with probability ``p`` where nadir holds data.
* **greedy nadir**: holds ``(0, 0)``; sees the nadir pixel (threshold of its class).
* **greedy lateral**: keeps to the cells of the track row (``u = 0``) and sees their classes.
* **greedy radar**: every cell within reach.
* **greedy window**: as radar, and it also looks ``visible_steps`` ahead: if a strictly better
  class ``k'`` appears first ``D`` steps ahead (at its best cell ``c``), it samples now only if it
  can afford both, i.e. if after this sample, ``D - 1`` idle steps and the slew to ``c`` the
  charge still reaches ``theta[k']``; when it does not sample and could not reach ``c`` in time
  by waiting, it slews one step towards ``c`` (pre-positioning).

The decision is one numba function, :func:`_decide`; the day rollout kernel (the exact fast path,
used for evaluation and threshold tuning) and :meth:`SlewHeuristicPlanner.act` (the policy over
world observations) both call it, and every step goes through :func:`dtlab.envs.rules.slew_step`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numba as nb
import numpy as np

from dtlab.algos.variants.slew.days import cell_classes, cell_rewards, slew_geometry
from dtlab.algos.base import DayInput, Planner
from dtlab.algos.heuristics import HEURISTIC_NAMES, HeuristicRule, _splitmix_uniform
from dtlab.envs.rules import resolve_move, slew_feasible, slew_step

KIND_CODES = {"random": 0, "greedy_nadir": 1, "greedy_lateral": 2, "greedy_radar": 3, "greedy_window": 4}


def kind_code(rule: HeuristicRule) -> int:
    """The decision kind of a rule (by its name's base, e.g. ``greedy_radar_tuned`` -> radar)."""
    if rule.kind == "random":
        return 0
    if rule.kind == "window":
        return 4
    return {"nadir": 1, "lateral": 2, "disk": 3}[rule.capability]


@nb.njit(cache=True)
def _next_better_all(best, horizon):
    """``(d (T, 3) int32, k (T, 3) int8)``: for level ``j`` (class ``j - 1``), the first step
    ``u in 1 .. horizon`` at which the best class over all cells exceeds ``j - 1``, and that class."""
    T = best.shape[0]
    d = np.zeros((T, 3), dtype=np.int32)
    k = np.full((T, 3), -1, dtype=np.int8)
    nxt = np.full(3, 1 << 40, dtype=np.int64)  # first u > t with best[u] >= c, for c = 0, 1, 2
    for t in range(T - 1, -1, -1):
        if t + 1 < T:
            c = best[t + 1]
            for cc in range(3):
                if c >= cc:
                    nxt[cc] = t + 1
        for j in range(3):  # better than class j - 1: class >= j
            u = nxt[j] - t
            if u <= horizon:
                d[t, j] = u
                k[t, j] = best[nxt[j]]
    return d, k


def _best_cells(ccls: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """``(T,) int64``: per step the cell holding the best class (ties: nearest to ``(0, 0)``, then index)."""
    ring = np.abs(cells).max(axis=1)
    order = np.lexsort((np.arange(len(cells)), ring))  # preference order of cells
    ranked = ccls[:, order]
    return order[np.argmax(ranked, axis=1)].astype(np.int64)


@nb.njit(cache=True, inline="always")
def _decide(kind, t, s, p, ccls, nadir, u_rand, nbd, nbk, bestcell, rewards, thr, price, p_rand, target, mdist, order,
            cells, rate, slew_cost, cost, recharge, capacity, min_soc):  # fmt: skip
    """The action code ``move * 2 + sample`` of a slew heuristic at ``(t, s, p)`` (module docstring).

    ``ccls`` ``(T, P)``: best class per cell; ``nadir`` ``(T,)``: the nadir pixel's class;
    ``u_rand`` ``(T,)``: uniforms of ``random``; ``nbd``/``nbk`` ``(T, 3)`` and ``bestcell`` ``(T,)``:
    the next strictly better class ahead (:func:`_next_better_all`) and where it is.
    """
    M = mdist.shape[0]
    hold = M // 2
    if kind == 0:  # random: hold, sample with probability p where nadir holds data
        a = 1 if (u_rand[t] < p_rand and nadir[t] >= 0 and s >= min_soc) else 0
        return hold * 2 + a
    if kind == 1:  # nadir: hold, threshold of the nadir class
        k = nadir[t]
        a = 1 if (k >= 0 and s >= thr[k] and ccls[t, p] >= 0) else 0
        return hold * 2 + a
    # radar / lateral / window: the best cell within reach, net of the slew price
    best_m = hold
    best_score = -1e300
    best_k = -1
    for j in range(M):
        m = order[j]
        q = target[p, m]
        if q < 0:
            continue
        if kind == 2 and cells[q, 0] != 0:  # lateral: the track row only
            continue
        k = ccls[t, q]
        if k < 0:
            continue
        d = mdist[m]
        if not slew_feasible(s, d, 0, slew_cost, cost, min_soc):
            continue
        score = rewards[k] - price * slew_cost * d
        if score > best_score:
            best_score = score
            best_m = m
            best_k = k
    if best_k >= 0:
        d = mdist[best_m]
        left = s - slew_cost * d
        ok = left >= thr[best_k] and slew_feasible(s, d, 1, slew_cost, cost, min_soc)
        if ok and kind == 4 and best_k < 2:
            D = nbd[t, best_k + 1]
            if D > 0:  # a strictly better class ahead: sample now only if both fit
                k2 = nbk[t, best_k + 1]
                c = bestcell[t + D]
                q = target[p, best_m]
                dist = max(abs(cells[c, 0] - cells[q, 0]), abs(cells[c, 1] - cells[q, 1]))
                after = min(capacity, left - cost + recharge) + (D - 1) * recharge - slew_cost * dist
                ok = after >= thr[k2]
        if ok:
            return best_m * 2 + 1
    if kind == 4:  # not sampling: pre-slew towards the next better target when waiting would be late
        level = best_k + 1 if best_k >= 0 else 0
        D = nbd[t, level] if level < 3 else 0
        if D > 0 and rate > 0:
            c = bestcell[t + D]
            du = cells[c, 0] - cells[p, 0]
            dv = cells[c, 1] - cells[p, 1]
            dist = max(abs(du), abs(dv))
            if dist > 0 and (dist + rate - 1) // rate >= D:
                su = min(max(du, -rate), rate)
                sv = min(max(dv, -rate), rate)
                m = (su + rate) * (2 * rate + 1) + (sv + rate)
                if target[p, m] >= 0 and slew_feasible(s, mdist[m], 0, slew_cost, cost, min_soc):
                    return m * 2
    return hold * 2


@nb.njit(cache=True, parallel=True)
def _rollout_kernel(kind, ccls, nadir, u_rand, nbd, nbk, bestcell, lengths, rewards, thr, price, p_rand, target, mdist,
                    order, cells, rate, slew_cost, cost, recharge, capacity, min_soc, start_soc, start_cell):  # fmt: skip
    """Play a slew heuristic on ``D`` days at once: ``(totals (D,), mix (D, 4), moved (D,))``."""
    D = ccls.shape[0]
    totals = np.zeros(D, dtype=np.int64)
    mix = np.zeros((D, 4), dtype=np.int64)
    moved = np.zeros(D, dtype=np.int64)
    for di in nb.prange(D):
        s = start_soc
        p = start_cell
        total = 0
        mv = 0
        for t in range(lengths[di]):
            code = _decide(kind, t, s, p, ccls[di], nadir[di], u_rand[di], nbd[di], nbk[di], bestcell[di], rewards, thr,
                           price, p_rand, target, mdist, order, cells, rate, slew_cost, cost, recharge, capacity, min_soc)
            q, d = resolve_move(p, code >> 1, target, mdist)
            k = ccls[di, t, q]
            s, got, on, dd = slew_step(s, d, code & 1, rewards[k] if k >= 0 else -1, capacity, cost, recharge, min_soc,
                                       slew_cost)
            if dd == d:
                p = q
                mv += dd
            if on:
                total += got
                mix[di, 1 + k] += 1
            else:
                mix[di, 0] += 1
        totals[di] = total
        moved[di] = mv
    return totals, mix, moved


@nb.njit(cache=True)
def _act_kernel(kind, day, t, soc, cell, ccls, nadir, u_rand, nbd, nbk, bestcell, rewards, thr, price, p_rand, target,
                mdist, order, cells, rate, slew_cost, cost, recharge, capacity, min_soc):  # fmt: skip
    out = np.empty(t.shape[0], dtype=np.int64)
    for i in range(t.shape[0]):
        d = day[i]
        out[i] = _decide(kind, t[i], soc[i], cell[i], ccls[d], nadir[d], u_rand[d], nbd[d], nbk[d], bestcell[d], rewards,
                         thr, price, p_rand, target, mdist, order, cells, rate, slew_cost, cost, recharge, capacity, min_soc)
    return out


class _DayData:
    """The per-day tables a slew heuristic reads, padded over days (``(D, T_max + 1, ...)``)."""

    def __init__(self, rule: HeuristicRule, days: Sequence[DayInput]):
        sg = slew_geometry(days[0].variant)
        vs = days[0].tables.visible_steps if rule.visible_steps is None else rule.visible_steps
        Tm = max(d.T for d in days) + 1
        D, P = len(days), sg.n_cells
        self.lengths = np.array([d.T for d in days], dtype=np.int64)
        self.ccls = np.full((D, Tm, P), -1, dtype=np.int8)
        self.nadir = np.full((D, Tm), -1, dtype=np.int8)
        self.u_rand = np.ones((D, Tm), dtype=np.float64)
        self.nbd = np.zeros((D, Tm, 3), dtype=np.int32)
        self.nbk = np.full((D, Tm, 3), -1, dtype=np.int8)
        self.bestcell = np.full((D, Tm + vs + 1), sg.center, dtype=np.int64)
        for i, d in enumerate(days):
            T = d.T
            cc = cell_classes(d)
            self.ccls[i, :T] = cc
            self.nadir[i, :T] = d.tables.best_class["nadir"]
            self.u_rand[i, :T] = _splitmix_uniform(rule.seed, d.day_seed, T)
            best = cc.max(axis=1).astype(np.int64)
            self.nbd[i, :T], self.nbk[i, :T] = _next_better_all(best, vs)
            self.bestcell[i, :T] = _best_cells(cc, sg.cells)
        self.sg = sg
        self.rewards = np.asarray(days[0].tables.rewards, dtype=np.int64)


class SlewHeuristicPlanner(Planner):
    """A :class:`~dtlab.algos.heuristics.HeuristicRule` in its slew form (module docstring)."""

    variant = "slew"
    observations = ("soc_level", "cell")

    def __init__(self, rule: HeuristicRule):
        if rule.name.removesuffix("_tuned") not in HEURISTIC_NAMES:
            raise ValueError(f"no slew form of heuristic {rule.name!r}")
        self.rule = rule
        self.name = rule.name
        self.kind = kind_code(rule)

    def _args(self, data: _DayData, battery):
        sg, r = data.sg, self.rule
        from dtlab.algos.dp import slew_move_order

        thr = np.maximum(np.asarray(r.thresholds, dtype=np.int64), battery.min_soc)
        return (data.rewards, thr, float(r.price), float(r.p), sg.move_target, sg.move_dist, slew_move_order(sg), sg.cells,
                sg.rate, int(sg.slew.slew_cost), battery.sample_cost, battery.recharge, battery.capacity,
                battery.min_soc)

    def play_days(self, days: Sequence[DayInput]):
        """Play every day at once (numba, parallel over days): ``(totals, mix (D, 4), moved)``."""
        data = _DayData(self.rule, days)
        b = days[0].battery
        return _rollout_kernel(self.kind, data.ccls, data.nadir, data.u_rand, data.nbd, data.nbk, data.bestcell,
                               data.lengths, *self._args(data, b), b.start_soc, data.sg.center)

    def play(self, day: DayInput):
        totals, mix, moved = self.play_days([day])
        return int(totals[0]), mix[0], int(moved[0])

    def bind(self, days: Sequence[DayInput]) -> None:
        self._data = _DayData(self.rule, days)
        self._battery = days[0].battery

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        d = self._data
        return _act_kernel(self.kind, obs["day"], obs["t"], obs["soc_level"], obs["cell"], d.ccls, d.nadir, d.u_rand, d.nbd,
                           d.nbk, d.bestcell, *self._args(d, self._battery))


def tune_slew_rule(rule: HeuristicRule, days: Sequence[DayInput], grid=tuple(range(10, 101, 10)),
                   prices=(0.0, 0.25, 0.5, 1.0, 2.0, 5.0), objective=None) -> tuple[HeuristicRule, float]:
    """Fit thresholds ``(theta_0, theta_1)`` (``theta_0 >= theta_1``, ``theta_2 = min_soc``) and the
    slew price of a slew rule on ``days`` (training days); ``objective(totals)`` is maximised
    (default: mean total). Ties keep the first candidate in grid order."""
    if rule.kind == "random":
        raise ValueError("random has no thresholds to tune")
    objective = objective or (lambda totals: float(np.mean(totals)))
    b = days[0].battery
    best, best_score = rule, -np.inf
    for price in prices:
        for t1 in grid:
            for t0 in grid:
                if t0 < t1:
                    continue
                cand = replace(rule, thresholds=(int(t0), int(t1), b.min_soc), price=float(price))
                totals, _, _ = SlewHeuristicPlanner(cand).play_days(days)
                score = objective(totals)
                if score > best_score:
                    best, best_score = cand, score
    return best, best_score
