"""Backward-sweep Q-learning in the slew variant: the state gains the pointing cell (docs/slew.md).

State ``(qbits[t], SOC, cell)`` (the 6 presence bits of the base problem, ``P`` cells; the world's
``qstate`` observation is ``(qbits * n_soc + SOC) * P + cell``), actions the ``2 M`` codes
``move * 2 + sample`` of the slew world; the Q-table is ``(64, n_soc, P, 2 M) float64``, one
contiguous block per bit pattern. Transitions go through :func:`dtlab.envs.rules.slew_step`.

Sweep (Algorithm 3 in slew form, :func:`sweep_day_slew`): for ``t = T-1 .. 0``, for every SOC,
every cell and every feasible action (the move leads to a cell and the battery allows it), one
update of rule (2) towards ``r + gamma max_a' Q(s', a')`` over the actions feasible at ``s'``.
The next-state maxima of step ``t`` are taken once, before its updates (the base sweep reads
them as it goes; with ``2 M`` actions per state re-reading them would cost ``2 M`` times more).
A step is ``n_soc * P * (2 M)`` updates (82 k at ``g = 9``, rate 1), so the configs train on the
first ``first_n`` steps of each day. Every feasible state-action of a bit pattern is updated each
time the pattern is swept, so the visit count of rule (2)'s ``1/n`` step size is one count per
pattern (``counts``), and a state counts as visited once its pattern was swept.

The greedy policy takes the best feasible action (ties: hold, then shorter moves, then off); at a
bit pattern never seen in training it holds and samples iff the high class is in the disk.
"""

from __future__ import annotations

import io
import json
import time
from pathlib import Path

import numba as nb
import numpy as np

from dtlab.algos.variants.slew.days import cell_classes, cell_rewards, slew_geometry
from dtlab.algos.base import DayInput, Learner, Planner, TrainContext
from dtlab.algos.dp import slew_move_order
from dtlab.algos.evaluate import day_input
from dtlab.envs.battery import Battery
from dtlab.envs.files import FileProblem, atomic_write_bytes, read_npz
from dtlab.envs.rules import slew_feasible, slew_step
from dtlab.envs.variants.slew import SlewOptions, play_code

N_BITS = 64


@nb.njit(cache=True)
def battery_tables(mdist, capacity, cost, recharge, min_soc, slew_cost):
    """The battery side of every ``(SOC, move length, sample)`` once: ``(feasible, successor SOC)``,
    both ``(n_soc, max move length + 1, 2)`` (the successor when a sample is taken, ``a = 1``, or not)."""
    S = capacity + 1
    dmax = 0
    for m in range(mdist.shape[0]):
        dmax = max(dmax, mdist[m])
    feas = np.zeros((S, dmax + 1, 2), dtype=np.bool_)
    succ = np.zeros((S, dmax + 1, 2), dtype=np.int64)
    for s in range(S):
        for d in range(dmax + 1):
            for a in range(2):
                feas[s, d, a] = slew_feasible(s, d, a, slew_cost, cost, min_soc)
                succ[s, d, a] = slew_step(s, d, a, 0, capacity, cost, recharge, min_soc, slew_cost)[0]
    return feas, succ


@nb.njit(cache=True, inline="always")
def feasible_max(row, p, s, target, mdist, feas):
    """The largest of ``row`` ``(2 M,)`` over the action codes feasible at cell ``p`` and SOC ``s``
    (hold and off always are, so it is finite)."""
    best = -1e300
    for m in range(target.shape[1]):
        if target[p, m] < 0:
            continue
        d = mdist[m]
        if feas[s, d, 0] and row[2 * m] > best:
            best = row[2 * m]
        if feas[s, d, 1] and row[2 * m + 1] > best:
            best = row[2 * m + 1]
    return best


@nb.njit(cache=True, inline="always")
def sweep_target(s, d, a, k, q, rewards, succ, nmax, last, gamma):
    """Rule (2)'s target of a feasible ``(move of length d to cell q, sample a)`` at SOC ``s`` where
    the cell's best class is ``k``: the reward, plus ``gamma`` times the next state's max ``nmax``."""
    on = a == 1 and k >= 0
    r = rewards[k] if on else 0
    s2 = succ[s, d, 1 if on else 0]
    return float(r) if last else r + gamma * nmax[s2, q]


@nb.njit(cache=True, parallel=True)
def sweep_day_slew(Q, counts, qbits, ccls, rewards, T, target, mdist, capacity, cost, recharge, min_soc, slew_cost, alpha,
                   gamma, harmonic):  # fmt: skip
    """Algorithm 3 in slew form over steps ``T-1 .. 0`` of one day, in place on ``Q`` ``(64, S, P, 2 M)``
    and ``counts`` ``(64,)`` (sweeps of each bit pattern).

    ``ccls`` ``(>= T, P) int8``: best class per cell and step. Returns ``(updates, mean |TD error|)``.
    """
    P, M = target.shape
    S = capacity + 1
    feas, succ = battery_tables(mdist, capacity, cost, recharge, min_soc, slew_cost)
    nmax = np.zeros((S, P), dtype=np.float64)
    updates = 0
    td_sum = 0.0
    for t in range(T - 1, -1, -1):
        last = t == T - 1
        b = qbits[t]
        if not last:  # max over the feasible actions of every next state (bits of step t + 1)
            Qn = Q[qbits[t + 1]]
            for s in nb.prange(S):
                for p in range(P):
                    nmax[s, p] = feasible_max(Qn[s, p], p, s, target, mdist, feas)
        counts[b] += 1
        step = 1.0 / counts[b] if harmonic else alpha
        Qb = Q[b]
        for s in nb.prange(S):  # states of one step are independent: their targets read nmax only
            for p in range(P):
                row = Qb[s, p]
                for m in range(M):
                    q = target[p, m]
                    if q < 0:
                        continue
                    d = mdist[m]
                    k = ccls[t, q]
                    for a in range(2):
                        if not feas[s, d, a]:
                            continue
                        tv = sweep_target(s, d, a, k, q, rewards, succ, nmax, last, gamma)
                        dlt = tv - row[2 * m + a]
                        row[2 * m + a] += step * dlt
                        td_sum += abs(dlt)
                        updates += 1
    return updates, td_sum / max(updates, 1)


@nb.njit(cache=True)
def greedy_policy_slew(Q, counts, target, mdist, order, slew_cost, cost, min_soc):
    """Per-state action code ``(64 * n_soc * P,) int8`` (index = the ``qstate`` observation) and
    the visited mask (the state's bit pattern was swept)."""
    NB, S, P, A = Q.shape
    M = mdist.shape[0]
    hold = M // 2
    n = NB * S * P
    pol = np.full(n, hold * 2, dtype=np.int8)
    vis = np.zeros(n, dtype=np.bool_)
    for b in range(NB):
        for s in range(S):
            for p in range(P):
                i = (b * S + s) * P + p
                if counts[b] > 0:
                    vis[i] = True
                    best = -1e300
                    code = hold * 2
                    for k in range(M):
                        m = order[k]
                        if target[p, m] < 0:
                            continue
                        for a in range(2):
                            if slew_feasible(s, mdist[m], a, slew_cost, cost, min_soc) and Q[b, s, p, 2 * m + a] > best:
                                best = Q[b, s, p, 2 * m + a]
                                code = 2 * m + a
                    pol[i] = code
                elif (b & 4) and slew_feasible(s, 0, 1, slew_cost, cost, min_soc):
                    pol[i] = hold * 2 + 1  # unseen pattern: hold, sample iff the high class is in the disk
    return pol, vis


@nb.njit(cache=True)
def _play_policy(pol, qbits, ccls, rewards, T, P, target, mdist, start_soc, start_cell, capacity, cost, recharge, min_soc,
                 slew_cost):  # fmt: skip
    """Play ``pol[(qbits[t] * n_soc + SOC) * P + cell]`` on one day through :func:`dtlab.envs.rules.slew_step`."""
    S = capacity + 1
    s = start_soc
    p = start_cell
    total = 0
    moved = 0
    mix = np.zeros(4, dtype=np.int64)
    for t in range(T):
        s, p, got, dd = play_code(s, p, pol[(qbits[t] * S + s) * P + p], t, ccls, rewards, target, mdist, capacity, cost,
                                  recharge, min_soc, slew_cost, mix)
        total += got
        moved += dd
    return total, mix, moved


class SlewQTablePlanner(Planner):
    """Greedy policy of a slew Q-table: ``act = policy[qstate]`` (module docstring)."""

    capability = "disk"
    variant = "slew"
    observations = ("qstate",)

    def __init__(self, Q: np.ndarray, counts: np.ndarray, battery: Battery, slew: SlewOptions, name: str = "qlearning",
                 meta: dict | None = None):
        self.slew = slew
        self.sg = slew_geometry(slew)
        P, M = self.sg.n_cells, self.sg.n_moves
        shape = (N_BITS, battery.n_soc, P, 2 * M)
        if Q.shape != shape or counts.shape != (N_BITS,):
            raise ValueError(f"slew Q-table must have shape {shape} and counts ({N_BITS},), got {Q.shape} / {counts.shape}")
        self.Q = np.array(Q, dtype=np.float64)
        self.counts = np.array(counts, dtype=np.int64)
        self.battery, self.name, self.meta = battery, name, dict(meta or {})
        b = battery
        self.policy, self.visited = greedy_policy_slew(self.Q, self.counts, self.sg.move_target, self.sg.move_dist,
                                                       slew_move_order(self.sg), int(slew.slew_cost), b.sample_cost, b.min_soc)

    def _check(self, day: DayInput) -> None:
        b = day.battery
        if b.n_soc != self.battery.n_soc or b.min_soc != self.battery.min_soc or day.variant != self.slew:
            raise ValueError(f"this slew Q-table was trained for {self.battery.n_soc} SOC levels, min_soc "
                             f"{self.battery.min_soc} and {self.slew}; the day has {b.n_soc} / {b.min_soc} / {day.variant}")

    def play(self, day: DayInput):
        self._check(day)
        b, sg = day.battery, self.sg
        total, mix, moved = _play_policy(self.policy, day.tables.qbits(), cell_classes(day),
                                         np.asarray(day.tables.rewards, np.int64), day.T, sg.n_cells, sg.move_target,
                                         sg.move_dist, b.start_soc, sg.center, b.capacity, b.sample_cost, b.recharge,
                                         b.min_soc, int(self.slew.slew_cost))
        return int(total), mix, int(moved)

    def bind(self, days) -> None:
        self._check(days[0])

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        return self.policy[obs["qstate"]].astype(np.int64)

    def save(self, path: str | Path) -> None:
        """Write ``.npz``: Q, N, battery, slew options, training metadata."""
        b = self.battery
        buf = io.BytesIO()
        np.savez(buf, method=np.asarray(self.name), variant=np.asarray("slew"), Q=self.Q, N=self.counts,
                 slew=np.asarray([self.slew.cell, self.slew.rate, self.slew.slew_cost]),
                 battery=np.asarray([b.capacity, b.sample_cost, b.recharge, b.min_soc, b.start_soc]),
                 meta=np.asarray(json.dumps(self.meta, default=str)))
        atomic_write_bytes(path, buf.getvalue())

    @classmethod
    def load(cls, path: str | Path, expect: tuple[str, ...] = ("qlearning",)) -> Planner:
        """Read a file written by :meth:`save`; ``ValueError`` (one line) for anything else."""
        path = Path(path)
        try:
            z = read_npz(path, "slew Q-learning model", required=("method", "Q", "N", "battery", "meta"))
            name = str(z["method"])
            if name not in expect:
                raise ValueError(f"model file is for method {name!r}, expected one of {list(expect)}")
            variant = str(z["variant"]) if "variant" in z else "base"
            if variant != "slew" or "slew" not in z:
                raise ValueError(f"this model plays the {variant!r} variant, not 'slew'")
            if not np.isfinite(z["Q"]).all() or z["battery"].shape != (5,) or (z["N"] < 0).any():
                raise ValueError("the Q-table holds non-finite values, or bad battery / counts")
            state = str(z["state"]) if "state" in z else "presence"
            if state == "direction":
                from dtlab.algos.variants.slew.qdirection import SlewDirectionPlanner

                return SlewDirectionPlanner.from_npz(z, name)
            if state != "presence":
                raise ValueError(f"unknown table state {state!r}")
            return cls.from_npz(z, name)
        except FileProblem:
            raise
        except Exception as exc:  # noqa: BLE001 - any unreadable file gets one clear line
            raise ValueError(f"{path}: not a usable slew Q-learning model file ({type(exc).__name__}: {exc})") from None

    @classmethod
    def from_npz(cls, z, name: str) -> "SlewQTablePlanner":
        """Build from an open ``.npz`` written by :meth:`save` (validation by the caller's ``ValueError``)."""
        battery = Battery(*(int(x) for x in z["battery"]))
        slew = SlewOptions(*(int(x) for x in z["slew"]))
        return cls(z["Q"], z["N"], battery, slew, name, json.loads(str(z["meta"])))


class SlewSweepQLearner(Learner):
    """Algorithm 3 in slew form under the trainer loop: one batch = one training day swept once
    (per step size of ``alpha_grid``: the table is reset between candidates, best on validation)."""

    name = "qlearning"
    model_suffix = ".npz"

    def __init__(self, params: dict, ctx: TrainContext):
        self.p, self.ctx, self.battery, self.slew = dict(params), ctx, ctx.battery, ctx.variant
        if self.p["mode"] != "pooled" or self.p["step_size"] not in ("constant", "1/n"):
            raise ValueError("qlearning in the slew variant supports mode 'pooled' only")
        self.days = [day_input(d, ctx.battery, i, variant=ctx.variant) for i, d in enumerate(ctx.train_days)]
        if not self.days:
            raise ValueError("qlearning: no training days")
        self.sg = slew_geometry(self.slew)
        grid = self.p["alpha_grid"]
        self.alphas = [float(a) for a in grid] if grid else [float(self.p["alpha"])]
        self.harmonic = self.p["step_size"] == "1/n"
        if self.harmonic:
            self.alphas = [0.0]
        n = len(self.days)
        self.per_candidate = n * self.p["sweeps"]
        self.total_batches = self.per_candidate * len(self.alphas)
        self.direction = self.p["state"] == "direction"
        if self.direction:  # (n_soc * Z, 2 M) and per state-action counts (.qdirection)
            from dtlab.algos.variants.slew.qdirection import N_CLS, direction_tables

            M = self.sg.n_moves
            self.Q = np.zeros((self.battery.n_soc * M * N_CLS * M * N_CLS, self.sg.n_actions))
            self.N = np.zeros(self.Q.shape, dtype=np.int64)
            self._toward, self._dist = direction_tables(self.sg)
            self._order = slew_move_order(self.sg)
            self._ahead: dict[int, np.ndarray] = {}  # per training day: the best class each cell reaches ahead
        else:
            self.Q = np.zeros((N_BITS, self.battery.n_soc, self.sg.n_cells, self.sg.n_actions))
            self.N = np.zeros(N_BITS, dtype=np.int64)
        self.pos, self.alpha = 0, self.alphas[0]

    def batches(self):
        n = len(self.days)
        for k in range(self.pos, self.total_batches):
            c, j = divmod(k, self.per_candidate)
            yield {"unit": k, "candidate": c, "sweep": j // n, "day": j % n, "reset": j == 0}

    def update(self, batch) -> dict:
        t0 = time.perf_counter()
        self.alpha = self.alphas[batch["candidate"]]
        if batch["reset"]:
            self.Q[:] = 0.0
            self.N[:] = 0
        d = self.days[batch["day"]]
        T = d.T if self.p["first_n"] is None else min(d.T, self.p["first_n"])
        b, sg = self.battery, self.sg
        if self.direction:
            from dtlab.algos.variants.slew.qdirection import sweep_day_direction
            from dtlab.envs.variants.slew import cell_ahead

            cls = cell_classes(d)
            if batch["day"] not in self._ahead:  # every step-size candidate sweeps the same days
                self._ahead[batch["day"]] = cell_ahead(cls, sg.geometry.visible_steps)
            upd, td = sweep_day_direction(self.Q, self.N, cls, self._ahead[batch["day"]],
                                          np.asarray(d.tables.rewards, np.int64), T, sg.move_target, sg.move_dist,
                                          self._order, self._toward, self._dist, b.capacity, b.sample_cost, b.recharge,
                                          b.min_soc, int(self.slew.slew_cost), self.alpha, self.p["gamma"], self.harmonic)
        else:
            upd, td = sweep_day_slew(self.Q, self.N, d.tables.qbits(), cell_classes(d),
                                     np.asarray(d.tables.rewards, np.int64), T, sg.move_target, sg.move_dist, b.capacity,
                                     b.sample_cost, b.recharge, b.min_soc, int(self.slew.slew_cost), self.alpha,
                                     self.p["gamma"], self.harmonic)
        batch["frames"] = int(upd)
        self.pos = batch["unit"] + 1
        return {"day": batch["day"], "sweep": batch["sweep"], "alpha": self.alpha, "updates": upd, "mean_abs_td": td,
                "update_s": time.perf_counter() - t0}

    def frames(self, batch) -> int:
        return int(batch.get("frames", 0))

    def planner(self) -> Planner:
        meta = {**self.p, "alpha": self.alpha, "pos": self.pos}
        if self.direction:
            from dtlab.algos.variants.slew.qdirection import SlewDirectionPlanner

            return SlewDirectionPlanner(self.Q, self.N, self.battery, self.slew, self.name, meta=meta)
        return SlewQTablePlanner(self.Q, self.N, self.battery, self.slew, self.name, meta=meta)

    def state_dict(self) -> dict:
        # N: sweeps per bit pattern (the direction state: updates per state-action)
        return {"Q": self.Q.copy(), "N": self.N.copy(), "pos": self.pos, "alpha": self.alpha}

    def load_state_dict(self, state: dict) -> None:
        self.Q = np.array(state["Q"], dtype=np.float64)
        self.N = np.array(state["N"], dtype=np.int64)
        self.pos, self.alpha = int(state["pos"]), float(state["alpha"])

    def summary(self) -> dict:
        pl = self.planner()
        return {"visited_states": int(pl.visited.sum()), "states": int(pl.visited.size)}
