"""Backward-sweep Q-learning in the slew variant with the *direction* state (docs/slew.md).

``qlearning`` with ``state: direction``: the state names where the better targets are instead of
where the radar points, ``(SOC, m_now, k_now, m_ahead, k_ahead)``:

* ``k_now`` the best class in the cells one move reaches (``-1 .. 2``, ``-1``: only no data) and
  ``m_now`` the first move reaching it in the oracle's tie order (hold, then shorter moves);
* ``k_ahead`` the best class any cell of the grid will reach within the lookahead's whole rows
  (the world's ``cell_map[1]``) and ``m_ahead`` the first step towards the nearest cell holding it
  (hold when the radar points there already).

That is ``n_soc * M * 4 * M * 4`` states (131 k at rate 1) and the ``2 M`` action codes
``move * 2 + sample`` of the slew world. A state aggregates cells, so the sweep (Algorithm 3 over
every SOC, cell and feasible action of every step, as the cell-state sweep of
:mod:`.qlearning`) counts updates per state-action (``N``): the ``1/n`` step size is a running
mean over the cells and steps that fall in a state. The greedy policy takes the best action
feasible at the actual cell (ties in the oracle's order); a state never updated moves to
``m_now`` and samples iff ``k_now`` is the high class.
"""

from __future__ import annotations

import io
import json
from pathlib import Path

import numba as nb
import numpy as np

from dtlab.algos.base import DayInput, Planner
from dtlab.algos.dp import slew_move_order
from dtlab.algos.variants.slew.days import cell_classes, slew_geometry
from dtlab.algos.variants.slew.qlearning import battery_tables, feasible_max, sweep_target
from dtlab.envs.battery import Battery
from dtlab.envs.files import atomic_write_bytes
from dtlab.envs.rules import slew_feasible
from dtlab.envs.variants.slew import SlewOptions, cell_ahead, play_code

N_CLS = 4  # best class -1 .. 2 as 0 .. 3


def direction_tables(sg) -> tuple[np.ndarray, np.ndarray]:
    """``(toward (P, P), dist (P, P)) int64``: the move of the first step from cell ``p`` towards
    cell ``q`` (each coordinate clipped to the rate; hold if it would leave the grid) and the number
    of moves between them (Chebyshev distance in rate units, rounded up)."""
    cells, moves, rate = sg.cells, sg.moves, sg.rate
    index = {(int(u), int(v)): m for m, (u, v) in enumerate(moves)}
    P = len(cells)
    toward = np.full((P, P), sg.hold, dtype=np.int64)
    dist = np.zeros((P, P), dtype=np.int64)
    for p in range(P):
        d = cells - cells[p]
        step = np.clip(d, -rate, rate)
        for q in range(P):
            m = index[(int(step[q, 0]), int(step[q, 1]))]
            toward[p, q] = m if sg.move_target[p, m] >= 0 else sg.hold
            far = int(np.abs(d[q]).max())
            dist[p, q] = far if rate == 0 else -(-far // rate)  # (rate 0: the radar never moves)
    return toward, dist


@nb.njit(cache=True, inline="always")
def direction_state(now, ahead, p, target, order, toward, dist):
    """The state of cell ``p`` without the SOC, ``((m_now * 4 + k_now) * M + m_ahead) * 4 + k_ahead``,
    from the best class per cell now (``now`` ``(P,)``) and ahead (``ahead`` ``(P,)``)."""
    M = order.shape[0]
    k_now, m_now = -2, order[0]
    for j in range(M):
        m = order[j]
        q = target[p, m]
        if q >= 0 and now[q] > k_now:
            k_now, m_now = now[q], m
    k_ahead, best, bd = -1, p, 1 << 30
    for q in range(ahead.shape[0]):
        a = ahead[q]
        if a > k_ahead or (a == k_ahead and dist[p, q] < bd):
            k_ahead, best, bd = a, q, dist[p, q]
    return ((m_now * N_CLS + (k_now + 1)) * M + toward[p, best]) * N_CLS + (k_ahead + 1)


@nb.njit(cache=True, parallel=True)
def sweep_day_direction(Q, N, ccls, ahead, rewards, T, target, mdist, order, toward, dist, capacity, cost, recharge, min_soc,
                        slew_cost, alpha, gamma, harmonic):  # fmt: skip
    """Algorithm 3 over steps ``T-1 .. 0`` of one day in the direction state, in place on ``Q`` and
    ``N`` ``(n_soc * Z, 2 M)`` (``Z`` states per SOC). ``ccls`` / ``ahead`` ``(>= T, P) int8``.
    Returns ``(updates, mean |TD error|)``."""
    P, M = target.shape
    S = capacity + 1
    Z = Q.shape[0] // S
    feas, succ = battery_tables(mdist, capacity, cost, recharge, min_soc, slew_cost)
    nmax = np.zeros((S, P), dtype=np.float64)
    z_now = np.zeros(P, dtype=np.int64)
    z_next = np.zeros(P, dtype=np.int64)
    updates = np.zeros(S, dtype=np.int64)
    td_sum = np.zeros(S, dtype=np.float64)
    for t in range(T - 1, -1, -1):
        last = t == T - 1
        for p in range(P):
            z_now[p] = direction_state(ccls[t], ahead[t], p, target, order, toward, dist)
        if not last:  # max over the actions feasible at the next cell, in the next step's state
            for p in range(P):
                z_next[p] = direction_state(ccls[t + 1], ahead[t + 1], p, target, order, toward, dist)
            for s in nb.prange(S):
                for q in range(P):
                    nmax[s, q] = feasible_max(Q[s * Z + z_next[q]], q, s, target, mdist, feas)
        for s in nb.prange(S):  # a state holds one SOC: the rows of one s are this thread's alone
            for p in range(P):
                z = s * Z + z_now[p]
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
                        c = 2 * m + a
                        N[z, c] += 1
                        step = 1.0 / N[z, c] if harmonic else alpha
                        dlt = tv - Q[z, c]
                        Q[z, c] += step * dlt
                        td_sum[s] += abs(dlt)
                        updates[s] += 1
    n = updates.sum()
    return n, td_sum.sum() / max(n, 1)


@nb.njit(cache=True, parallel=True)
def greedy_policy_direction(Q, N, target, mdist, order, capacity, slew_cost, cost, min_soc):
    """``(n_soc * Z, P) int8``: the greedy action code of every state at every cell (module docstring)."""
    SZ, A = Q.shape
    P, M = target.shape
    S = capacity + 1
    Z = SZ // S
    hold = order[0]
    pol = np.empty((SZ, P), dtype=np.int8)
    for i in nb.prange(SZ):
        s = i // Z
        zc = i % Z
        m_now = zc // (N_CLS * M * N_CLS)
        k_now = (zc // (M * N_CLS)) % N_CLS - 1
        seen = False
        for c in range(A):
            if N[i, c] > 0:
                seen = True
                break
        for p in range(P):
            code = hold * 2
            if seen:
                best = -1e300
                for j in range(M):
                    m = order[j]
                    if target[p, m] < 0:
                        continue
                    for a in range(2):
                        if slew_feasible(s, mdist[m], a, slew_cost, cost, min_soc) and Q[i, 2 * m + a] > best:
                            best = Q[i, 2 * m + a]
                            code = 2 * m + a
            elif target[p, m_now] >= 0 and slew_feasible(s, mdist[m_now], 0, slew_cost, cost, min_soc):
                code = 2 * m_now
                if k_now == 2 and slew_feasible(s, mdist[m_now], 1, slew_cost, cost, min_soc):
                    code += 1
            pol[i, p] = code
    return pol


@nb.njit(cache=True)
def _play_direction(pol, ccls, ahead, rewards, T, target, mdist, order, toward, dist, start_soc, start_cell, capacity, cost,
                    recharge, min_soc, slew_cost):  # fmt: skip
    """Play ``pol`` on one day through the slew step rule: ``(total, mix (4,), cells moved)``."""
    Z = pol.shape[0] // (capacity + 1)
    s, p = start_soc, start_cell
    total, moved = 0, 0
    mix = np.zeros(4, dtype=np.int64)
    for t in range(T):
        z = s * Z + direction_state(ccls[t], ahead[t], p, target, order, toward, dist)
        s, p, got, dd = play_code(s, p, pol[z, p], t, ccls, rewards, target, mdist, capacity, cost, recharge, min_soc,
                                  slew_cost, mix)
        total += got
        moved += dd
    return total, mix, moved


@nb.njit(cache=True)
def _act_direction(pol, cell_map, cell, soc, target, order, toward, dist, Z, out):
    """``out[i]`` = the policy's code for row ``i`` of the world's ``cell_map`` / ``cell`` / ``soc_level``."""
    for i in range(cell.shape[0]):
        p = cell[i]
        out[i] = pol[soc[i] * Z + direction_state(cell_map[i, 0], cell_map[i, 1], p, target, order, toward, dist), p]


class SlewDirectionPlanner(Planner):
    """Greedy policy of a direction-state slew Q-table (module docstring)."""

    capability = "disk"
    variant = "slew"
    observations = ("soc_level", "cell", "cell_map")
    state = "direction"  # the table's state (params.state)

    def __init__(self, Q: np.ndarray, N: np.ndarray, battery: Battery, slew: SlewOptions, name: str = "qlearning",
                 meta: dict | None = None):
        self.slew, self.sg = slew, slew_geometry(slew)
        P, M = self.sg.n_cells, self.sg.n_moves
        self.Z = M * N_CLS * M * N_CLS
        shape = (battery.n_soc * self.Z, 2 * M)
        if Q.shape != shape or N.shape != shape:
            raise ValueError(f"direction-state slew Q-table and counts must have shape {shape}, got {Q.shape} / {N.shape}")
        self.Q = np.array(Q, dtype=np.float64)
        self.N = np.array(N, dtype=np.int64)
        self.battery, self.name, self.meta = battery, name, dict(meta or {})
        self.order = slew_move_order(self.sg)
        self.toward, self.dist = direction_tables(self.sg)
        b = battery
        self.policy = greedy_policy_direction(self.Q, self.N, self.sg.move_target, self.sg.move_dist, self.order, b.capacity,
                                              int(slew.slew_cost), b.sample_cost, b.min_soc)
        self.visited = (self.N > 0).any(axis=1)

    def _check(self, day: DayInput) -> None:
        b = day.battery
        if b.n_soc != self.battery.n_soc or b.min_soc != self.battery.min_soc or day.variant != self.slew:
            raise ValueError(f"this slew Q-table was trained for {self.battery.n_soc} SOC levels, min_soc "
                             f"{self.battery.min_soc} and {self.slew}; the day has {b.n_soc} / {b.min_soc} / {day.variant}")

    def play(self, day: DayInput):
        self._check(day)
        b, sg = day.battery, self.sg
        cls = cell_classes(day)
        total, mix, moved = _play_direction(self.policy, cls, cell_ahead(cls, sg.geometry.visible_steps),
                                            np.asarray(day.tables.rewards, np.int64), day.T, sg.move_target, sg.move_dist,
                                            self.order, self.toward, self.dist, b.start_soc, sg.center, b.capacity,
                                            b.sample_cost, b.recharge, b.min_soc, int(self.slew.slew_cost))
        return int(total), mix, int(moved)

    def bind(self, days) -> None:
        self._check(days[0])

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        cell = np.ascontiguousarray(obs["cell"], dtype=np.int64).reshape(-1)
        out = np.empty(cell.shape[0], dtype=np.int64)
        cm = np.ascontiguousarray(obs["cell_map"], dtype=np.int8).reshape(cell.shape[0], 2, -1)
        _act_direction(self.policy, cm, cell, np.ascontiguousarray(obs["soc_level"], dtype=np.int64).reshape(-1),
                       self.sg.move_target, self.order, self.toward, self.dist, self.Z, out)
        return out.reshape(np.shape(obs["cell"]))

    def save(self, path: str | Path) -> None:
        """Write ``.npz``: Q, N, the state kind, battery, slew options, training metadata."""
        b = self.battery
        buf = io.BytesIO()
        np.savez(buf, method=np.asarray(self.name), variant=np.asarray("slew"), state=np.asarray("direction"), Q=self.Q,
                 N=self.N, slew=np.asarray([self.slew.cell, self.slew.rate, self.slew.slew_cost]),
                 battery=np.asarray([b.capacity, b.sample_cost, b.recharge, b.min_soc, b.start_soc]),
                 meta=np.asarray(json.dumps(self.meta, default=str)))
        atomic_write_bytes(path, buf.getvalue())

    @classmethod
    def from_npz(cls, z, name: str) -> "SlewDirectionPlanner":
        """Build from an open ``.npz`` written by :meth:`save` (validation by the caller's ``ValueError``)."""
        battery = Battery(*(int(x) for x in z["battery"]))
        slew = SlewOptions(*(int(x) for x in z["slew"]))
        return cls(z["Q"], z["N"], battery, slew, name, json.loads(str(z["meta"])))
