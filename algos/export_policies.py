"""The table policies of an export, in plain numpy (this file is copied into every export folder as
``policy_numpy.py`` and imports nothing but numpy; docs/export.md).

* :func:`qtable_action`: the Q-learning sweep's greedy policy, one table lookup
  (:func:`qtable_cell_action`: the slew direction state's, per state and cell).
* :func:`mpc_action`: the receding-horizon DP of ``mpc`` over the rewards the lookahead sensor
  sees, with the exported terminal value of charge.
* :func:`bc_thresholds`: the per-step thresholds of a stochastic BC policy (it samples iff its
  logit exceeds the threshold of the step).
* :func:`masked_argmax`, :func:`sample_masked`, :func:`bc_uniforms`: the action code of a policy
  over many actions (the slew variant's ``move * 2 + sample``) from its scores and action mask.

Battery rule: integer SOC in ``0 .. capacity``; a sample needs ``SOC >= min_soc`` and costs
``sample_cost``; every step recharges ``recharge`` (in the base problem a constant; a timeline's
per-step value in a variant with one, ``features.py`` ``PassTimeline``); SOC is capped at ``capacity``.
"""

from __future__ import annotations

import numpy as np


def qtable_action(policy: np.ndarray, qstate: int) -> int:
    """``policy[qstate]``: 1 = sample, 0 = off (``policy`` ``(n_states,) int8`` from ``policy.npz``)."""
    return policy.item(int(qstate))


def qtable_cell_action(policy: np.ndarray, state: int, cell: int) -> int:
    """``policy[state, cell]``: the action code ``move * 2 + sample`` of a slew Q-table with the
    direction state (``policy`` ``(n_states, n_cells) int8``: the state aggregates cells, so the
    best action feasible at the actual cell is kept per cell)."""
    return policy.item(int(state), int(cell))


def mpc_action(rewards: np.ndarray, soc: int, steps_left: int, g: np.ndarray, capacity: int, sample_cost: int,
               recharge, min_soc: int, end_context: int = 0) -> int:
    """The first action of the exact DP over the next ``H = len(rewards)`` steps.

    Args:
        rewards: ``(H,)`` what a sample would earn at steps ``t .. t + H - 1`` (``-1``: only no
            data in reach), e.g. ``FeatureExtractor.rewards_ahead(H)``; ``H`` is the export's horizon.
        soc: the SOC now (percent, integer).
        steps_left: steps of the pass from ``t`` on (``t`` included); when the pass ends within
            the horizon the DP stops there with terminal value 0, else at ``t + H`` with ``g``.
        g: ``(capacity + 1,) float64`` terminal value of SOC (``policy.npz`` ``g``), or
            ``(n_context, capacity + 1)``: one row per timeline context, row ``end_context`` (the
            context of step ``t + H``, ``PassTimeline.context``) is used.
        recharge: the recharge per step (an int), or ``(H,)`` the recharge of each step of the
            window (``PassTimeline.recharge_ahead(t, H)``: a timeline's battery profile).
    Returns:
        1 (sample) or 0 (off); ties go to off.
    """
    H = len(rewards)
    S = capacity + 1
    s = np.arange(S)
    rc = np.broadcast_to(np.asarray(recharge, dtype=np.int64), (H,))
    succ = {}  # (off, on) successor rows of each recharge value

    def successors(r):
        if r not in succ:
            succ[r] = np.minimum(s + r, capacity), np.clip(s - sample_cost + r, 0, capacity)
        return succ[r]

    can = s >= min_soc
    g = np.asarray(g, dtype=np.float64)
    if H >= steps_left:  # the pass ends inside the window: nothing follows it
        end, V = int(steps_left), np.zeros(S)
    else:
        end, V = H, (g if g.ndim == 1 else g[int(end_context)]).copy()
    for k in range(end - 1, 0, -1):  # back to t + 1
        b = float(rewards[k])
        off_next, on_next = successors(int(rc[k]))
        off = V[off_next]
        if b < 0:
            V = off
        else:
            V = np.where(can, np.maximum(off, b + V[on_next]), off)
    r = float(rewards[0])
    if r < 0 or soc < min_soc:
        return 0
    off_next, on_next = successors(int(rc[0]))
    return 1 if r + V[on_next[soc]] > V[off_next[soc]] else 0


def bc_thresholds(eval_seed: int, pass_seed: int, T: int) -> np.ndarray:
    """``(T,) float32`` logit thresholds of a stochastic BC policy over a pass of ``T`` steps: it
    samples at step ``t`` iff ``logit > thresholds[t]`` (``logit(u_t)`` of a uniform ``u_t`` from
    numpy's PCG64 seeded with ``[eval_seed, pass_seed, 0xBC]``; in dtlab ``pass_seed`` is the
    day's seed)."""
    u = np.random.default_rng([int(eval_seed) & 0xFFFFFFFF, int(pass_seed) & 0xFFFFFFFF, 0xBC]).random(T)
    with np.errstate(divide="ignore"):
        return (np.log(u) - np.log1p(-u)).astype(np.float32)


def masked_argmax(scores: np.ndarray, mask: np.ndarray) -> int:
    """The allowed action of the highest score (``scores`` ``(A,)``, ``mask`` ``(A,) bool``; ties:
    the lowest index). The greedy rule of DQN, PPO and BC over many actions."""
    return int(np.argmax(np.where(mask, scores, -np.inf)))


def sample_masked(logits: np.ndarray, mask: np.ndarray, u: float) -> int:
    """The action a stochastic policy draws with the uniform ``u`` in ``[0, 1)``: the first
    action whose cumulative softmax probability (float64, over the allowed actions) reaches ``u``."""
    z = np.where(mask, np.asarray(logits, dtype=np.float64), -np.inf)
    e = np.exp(z - z.max())
    cdf = np.cumsum(e / e.sum())
    return int(min(int((cdf < u).sum()), len(cdf) - 1))


def bc_uniforms(eval_seed: int, pass_seed: int, T: int) -> np.ndarray:
    """``(T,) float64`` the uniforms a stochastic BC policy over many actions draws its action of
    step ``t`` with (:func:`sample_masked`; numpy's PCG64 seeded with ``[eval_seed, pass_seed,
    0xBC5]``; in dtlab ``pass_seed`` is the day's seed)."""
    return np.random.default_rng([int(eval_seed) & 0xFFFFFFFF, int(pass_seed) & 0xFFFFFFFF, 0xBC5]).random(T)
