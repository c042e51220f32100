"""The DP oracle (paper Algorithm 1): exact, integer, full knowledge of the scene.

``V[T, s] = 0`` and, backwards in time,
``V[t, s] = max(V[t+1, min(C, s + r)], best[t] + V[t+1, min(C, s - c + r)] if s >= m)``
with ``best[t]`` the highest reward in the primary disk, ``C`` the capacity, ``c`` the sample cost,
``r`` the recharge and ``m`` the minimum SOC to sample. ``D(t, s, a)`` of the paper is the bracket
for each action; the action table ``argmax_a D`` is the behavioural-cloning expert (ties go to
*off*: the oracle never spends charge for nothing).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np

from envs.battery import Battery


@nb.njit(cache=True)
def _dp_tables(best, capacity, cost, recharge, min_soc, V):
    """Fill ``V`` (``(T + 1, S)``, zeros, int32 or int64) backwards; returns the action table."""
    T = best.shape[0]
    S = capacity + 1
    A = np.zeros((T, S), dtype=np.int8)
    for t in range(T - 1, -1, -1):
        b = best[t]
        nxt = V[t + 1]
        cur = V[t]
        act = A[t]
        for s in range(S):
            s_off = min(capacity, s + recharge)
            v = nxt[s_off]
            if s >= min_soc:
                s_on = min(capacity, s - cost + recharge)
                von = b + nxt[s_on]
                if von > v:
                    v = von
                    act[s] = 1
            cur[s] = v
    return A


@nb.njit(cache=True)
def _dp_values(best, capacity, cost, recharge, min_soc):
    """Value row ``V[0, :]`` only (two rolling rows, no tables)."""
    T = best.shape[0]
    S = capacity + 1
    nxt = np.zeros(S, dtype=np.int64)
    cur = np.zeros(S, dtype=np.int64)
    for t in range(T - 1, -1, -1):
        b = best[t]
        for s in range(S):
            v = nxt[min(capacity, s + recharge)]
            if s >= min_soc:
                von = b + nxt[min(capacity, s - cost + recharge)]
                if von > v:
                    v = von
            cur[s] = v
        nxt, cur = cur, nxt
    return nxt.copy()


@nb.njit(cache=True)
def _replay(A, best, start_soc, capacity, cost, recharge):
    """Follow action table ``A`` from ``start_soc``; returns (total reward, actions (T,) int8, soc (T,) int16)."""
    T = A.shape[0]
    soc = start_soc
    total = 0
    acts = np.zeros(T, dtype=np.int8)
    socs = np.zeros(T, dtype=np.int16)
    for t in range(T):
        socs[t] = soc
        a = A[t, soc]
        acts[t] = a
        if a:
            total += best[t]
        soc = min(capacity, soc - cost * a + recharge)
    return total, acts, socs


@dataclass
class DPSolution:
    """Result of :func:`solve_dp`.

    Attributes:
        value: ``(T + 1, capacity + 1)`` int32 (int64 if totals could overflow int32); ``value[t, s]`` is the best total reward from step ``t`` at SOC ``s``.
        action: ``(T, capacity + 1) int8``; the optimal action (1 = sample) at ``(t, s)``.
        best_reward: ``(T,) int64`` the per-step reward a sample earns (primary disk).
        battery: the battery rule used.
    """

    value: np.ndarray
    action: np.ndarray
    best_reward: np.ndarray
    battery: Battery

    def optimum(self, start_soc: int | None = None) -> int:
        """The optimal total reward from ``start_soc`` (default the battery's start SOC)."""
        s = self.battery.start_soc if start_soc is None else int(start_soc)
        return int(self.value[0, s])

    def replay(self, start_soc: int | None = None) -> tuple[int, np.ndarray, np.ndarray]:
        """Follow the action table: ``(total, actions (T,), soc (T,))``; ``total == optimum``."""
        b = self.battery
        s = b.start_soc if start_soc is None else int(start_soc)
        total, acts, socs = _replay(self.action, self.best_reward, s, b.capacity, b.sample_cost, b.recharge)
        return int(total), acts, socs


def _check(best_reward: np.ndarray) -> np.ndarray:
    best = np.ascontiguousarray(best_reward, dtype=np.int64)
    if best.ndim != 1:
        raise ValueError(f"best_reward must be 1-D (T,), got shape {best.shape}")
    return best


def solve_dp(best_reward: np.ndarray, battery: Battery | None = None) -> DPSolution:
    """Exact DP over ``(t, SOC)``: value and action tables. ``best_reward`` is ``(T,)`` integer rewards."""
    battery = battery or Battery()
    best = _check(best_reward)
    # int32 values halve the memory traffic; int64 when the total could overflow int32
    bound = int(np.abs(best).sum()) if best.size else 0
    V = np.zeros((best.shape[0] + 1, battery.n_soc), dtype=np.int32 if bound < 2**31 - 1 else np.int64)
    A = _dp_tables(best, battery.capacity, battery.sample_cost, battery.recharge, battery.min_soc, V)
    return DPSolution(V, A, best, battery)


def dp_optimum(best_reward: np.ndarray, battery: Battery | None = None) -> np.ndarray:
    """Optimal totals from every start SOC, ``(capacity + 1,) int64``, without building the tables."""
    battery = battery or Battery()
    best = _check(best_reward)
    return _dp_values(best, battery.capacity, battery.sample_cost, battery.recharge, battery.min_soc)


def dp_numpy(best_reward: np.ndarray, battery: Battery | None = None) -> np.ndarray:
    """Plain vectorised-numpy DP (a Python loop over ``t``, numpy over SOC): the benchmark baseline.

    Returns ``V[0, :]``, identical to :func:`dp_optimum`.
    """
    battery = battery or Battery()
    best = _check(best_reward)
    s = np.arange(battery.n_soc)
    s_off = np.minimum(battery.capacity, s + battery.recharge)
    s_on = np.clip(s - battery.sample_cost + battery.recharge, 0, battery.capacity)
    allowed = s >= battery.min_soc
    V = np.zeros(battery.n_soc, dtype=np.int64)
    for t in range(best.shape[0] - 1, -1, -1):
        V = np.maximum(V[s_off], np.where(allowed, best[t] + V[s_on], -1))
    return V
