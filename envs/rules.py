"""The one step rule of every variant: battery, sample, reward and pointing (docs/world.md).

Each function here is a small numba kernel inlined into its callers: the batched world kernels
(:mod:`dtlab.envs.world`, :mod:`dtlab.envs.variants.slew`, :mod:`dtlab.envs.variants.constellation`), the table rollouts that
evaluate planners, the heuristics' simulation and the Q-learning sweeps all step through them, so
the rule exists once. The plain-Python form of each (``fn.py_func``) is what the per-row baseline
of ``benchmarks/bench_env.py`` runs.

Units: SOC and every cost in integer percent of a full charge; rewards in class-reward units
(1 / 10 / 100 by default); a "reward" argument of ``-1`` means nothing can be sampled there.
"""

from __future__ import annotations

import numba as nb


@nb.njit(cache=True, inline="always")
def charge(soc, spend, capacity, recharge):
    """SOC after spending ``spend`` and recharging ``recharge`` in one step, capped at ``capacity``."""
    s = soc - spend + recharge
    return capacity if s > capacity else s


@nb.njit(cache=True, inline="always")
def base_step(soc, a, reward, capacity, cost, recharge, min_soc):
    """One step of the base problem for one satellite.

    Args:
        soc: SOC before the step.
        a: action, non-zero = sample.
        reward: what a sample earns at this step (``-1``: nothing reachable).
    Returns:
        ``(soc', earned, sampled)``: a sample is taken iff ``a != 0``, ``soc >= min_soc`` and
        something is reachable; otherwise the step is *off* (earns 0, costs nothing).
    """
    on = a != 0 and soc >= min_soc and reward >= 0
    if on:
        return charge(soc, cost, capacity, recharge), reward, True
    return charge(soc, 0, capacity, recharge), 0, False


@nb.njit(cache=True, inline="always")
def slew_feasible(soc, d, a, slew_cost, cost, min_soc):
    """Whether a move of ``d`` cells (Chebyshev) with sample flag ``a`` is allowed at ``soc``.

    ``soc - slew_cost * d - cost * a >= 0`` and, for a sample, ``soc >= min_soc``.
    """
    if a != 0 and soc < min_soc:
        return False
    return soc - slew_cost * d - (cost if a != 0 else 0) >= 0


@nb.njit(cache=True, inline="always")
def resolve_move(p, m, target, mdist):
    """``(cell, d)``: the cell that move ``m`` leads to from cell ``p`` (``target`` ``(P, M)``, ``-1``
    off the grid) and its Chebyshev length (``mdist`` ``(M,)``); a move off the grid holds (``(p, 0)``)."""
    q = target[p, m]
    if q < 0:
        return p, 0
    return q, mdist[m]


@nb.njit(cache=True, inline="always")
def slew_step(soc, d, a, reward, capacity, cost, recharge, min_soc, slew_cost):
    """One step of the slew variant for one satellite, the boresight moving ``d`` cells.

    An infeasible request is reduced, never refused: first the sample is dropped, then the move
    (the boresight holds). A sample at a cell whose footprint holds only no data (``reward < 0``)
    is not taken (no sample cost); the move still costs.

    Returns:
        ``(soc', earned, sampled, d_taken)``.
    """
    if a != 0 and not slew_feasible(soc, d, a, slew_cost, cost, min_soc):
        a = 0
    if not slew_feasible(soc, d, 0, slew_cost, cost, min_soc):
        d = 0
    on = a != 0 and reward >= 0
    spend = slew_cost * d + (cost if on else 0)
    return charge(soc, spend, capacity, recharge), (reward if on else 0), on, d
