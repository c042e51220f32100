"""Model-predictive control (``mpc``): a receding-horizon DP over what the lookahead sensor sees.

At every step the planner solves the exact DP of the next ``H`` steps (default ``R_L - R_P = 73``:
the steps whose whole primary disk lies inside the current lookahead view, so it knows exactly
what ``greedy_window`` knows), with a terminal value of state of charge at the window's end, and
takes the first action; the window then slides by one step (replanning every step). The
terminal value ``g(SOC)`` is learned from the training days' DP value tables: the mean over
days and steps of ``V(t, SOC) - V(t, 0)`` (the value of charge), times ``terminal_scale``, which
is chosen on the validation days from ``scale_grid``. At a day's end the window is cut and the
terminal value is 0 (nothing follows). docs/learners.md.

``play(day)`` is an exact numba kernel of the whole day (one window DP per step, the step rule of
:mod:`dtlab.envs.rules`); ``act`` plans each row of a world batch in parallel (``prange``).
"""

from __future__ import annotations

import io
import json
from pathlib import Path

import numba as nb
import numpy as np

from dtlab.algos.base import DayInput, Learner, Planner, TrainContext
from dtlab.algos.dp import _boundary, _interior, _interior_max, solve_dp
from dtlab.algos.evaluate import day_input
from dtlab.algos.registry import register_learned, register_learner
from dtlab.algos.schema import Field
from dtlab.envs import variants
from dtlab.envs.battery import Battery
from dtlab.envs.files import FileProblem, atomic_write_bytes, read_npz
from dtlab.envs.rules import base_step, charge

NEG = -1e18


@nb.njit(cache=True, inline="always")
def _window_action(day, t0, T, H, block, soc, g, V, W, bat):
    """The first action of the DP over steps ``t0 .. end - 1`` from ``soc``, ``end = min(T, t0 -
    t0 % block + H)`` (``block`` 1: the sliding window ``t0 + H``); ``V``/``W``
    are ``(n_soc,)`` scratch rows. ``day`` = ``(reward, recharge, context)``, each ``(T,)``: the
    rewards, the timeline's recharge and context per step. Terminal value ``g[context[end]]``
    (``g`` ``(n_context, n_soc)``; 0 at the day's end); ``bat`` = ``(capacity, cost, min_soc)``.

    Each backward step splits the SOC range as the oracle does (:mod:`dtlab.algos.dp`): boundary
    states by the plain rule, the interior as a branch-free max of two shifted rows."""
    capacity, cost, min_soc = bat
    reward, recharge, context = day
    S = capacity + 1
    end = t0 - t0 % block + H
    if end >= T:
        end = T
        for s in range(S):
            V[s] = 0.0
    else:
        c = context[end]
        for s in range(S):
            V[s] = g[c, s]
    for t in range(end - 1, t0, -1):  # back to t0 + 1
        b = reward[t]
        rc = recharge[t]
        if b < 0:  # nothing reachable: off only
            for s in range(S):
                W[s] = V[charge(s, 0, capacity, rc)]
        else:
            lo, n, tail = _interior(capacity, cost, rc, min_soc)
            for s in range(lo):
                W[s] = _boundary(V, b, s, capacity, cost, rc, min_soc)[0]
            for s in range(tail, S):
                W[s] = _boundary(V, b, s, capacity, cost, rc, min_soc)[0]
            _interior_max(V, W, b, lo, n, rc, cost)
        V, W = W, V
    r = reward[t0]
    if r < 0 or soc < min_soc:
        return 0
    rc = recharge[t0]
    return 1 if r + V[charge(soc, cost, capacity, rc)] > V[charge(soc, 0, capacity, rc)] else 0


@nb.njit(cache=True)
def _mpc_play(day, cls, H, block, start_soc, g, bat):
    """Play a day with MPC: ``(total, mix (4,))`` (steps off, on class 0, 1, 2); ``day`` as in
    :func:`_window_action`."""
    capacity, cost, min_soc = bat
    reward, recharge = day[0], day[1]
    T = reward.shape[0]
    V = np.empty(capacity + 1)
    W = np.empty(capacity + 1)
    soc = start_soc
    total = 0
    mix = np.zeros(4, dtype=np.int64)
    for t in range(T):
        a = _window_action(day, t, T, H, block, soc, g, V, W, bat)
        soc, got, on = base_step(soc, a, reward[t], capacity, cost, recharge[t], min_soc)
        if on:
            total += got
            mix[cls[t] + 1] += 1
        else:
            mix[0] += 1
    return total, mix


@nb.njit(cache=True, parallel=True)
def _mpc_act(flat, stride, lengths, day, t, soc, H, block, g, bat, out):
    """The MPC action of every row ``(day[i], t[i], soc[i])``; ``flat`` = ``(reward, recharge,
    context)`` of the bound days, flat with ``stride`` rows per day."""
    reward_flat, recharge_flat, context_flat = flat
    for i in nb.prange(day.shape[0]):
        d = day[i]
        V = np.empty(bat[0] + 1)
        W = np.empty(bat[0] + 1)
        base = d * stride
        n = lengths[d]
        rows = (reward_flat[base: base + n], recharge_flat[base: base + n], context_flat[base: base + n])
        out[i] = _window_action(rows, t[i], n, H, block, soc[i], g, V, W, bat) if t[i] < n else 0


def window_action_numpy(reward: np.ndarray, t0: int, H: int, soc: int, g: np.ndarray, battery: Battery,
                        recharge: np.ndarray | None = None, context: np.ndarray | None = None, block: int = 1) -> int:
    """The MPC decision at ``(t0, soc)`` written plainly in numpy (the kernel's test oracle and the
    benchmark's baseline): the DP of the window over all SOC levels at once. ``g``: ``(n_soc,)``,
    or ``(n_context, n_soc)`` with the per-step ``context``; ``block``: as :func:`_window_action`."""
    b, T = battery, reward.shape[0]
    rc = np.full(T, b.recharge) if recharge is None else np.asarray(recharge)
    s = np.arange(b.n_soc)
    end = min(t0 - t0 % block + H, T)
    g = np.asarray(g, dtype=np.float64)
    g_end = g if g.ndim == 1 else g[0 if context is None or end == T else int(context[end])]
    V = np.zeros(b.n_soc) if end == T else g_end.copy()
    succ = {}  # the successor rows of each recharge value, built once
    for t in range(end - 1, t0, -1):
        if rc[t] not in succ:
            succ[rc[t]] = np.minimum(b.capacity, s + rc[t]), np.minimum(b.capacity, s - b.sample_cost + rc[t])
        up, down = succ[rc[t]]
        on = np.where((s >= b.min_soc) & (reward[t] >= 0), reward[t] + V[np.maximum(down, 0)], NEG)
        V = np.maximum(V[up], on)
    if reward[t0] < 0 or soc < b.min_soc:
        return 0
    up, down = np.minimum(b.capacity, s + rc[t0]), np.minimum(b.capacity, s - b.sample_cost + rc[t0])
    return int(reward[t0] + V[down[soc]] > V[up[soc]])


def _rewards(day: DayInput) -> np.ndarray:
    best = day.tables.best_reward("disk")
    return np.where(best > 0, best, -1).astype(np.float64)  # -1: nothing reachable (the oracle's convention)


class MPCPlanner(Planner):
    """Receding-horizon DP with a terminal value of SOC (module docstring).

    Args:
        g: ``(n_context, capacity + 1) float64`` terminal value of SOC in each context of the
            timeline (:mod:`dtlab.envs.timeline`; one row in the base problem); a ``(capacity + 1,)``
            row is one context.
        horizon: steps planned ahead (``H``).
        battery: the battery it was fitted for (capacity and min SOC must match the days').
        meta: training facts stored in the model file.
    """

    name = "mpc"
    observations = ("soc_level",)

    def __init__(self, g: np.ndarray, horizon: int, battery: Battery, meta: dict | None = None, variant: str = "base",
                 block: int = 1):
        self.variant = variant
        self.block = int(block)
        g = np.asarray(g, dtype=np.float64)
        self.g = np.ascontiguousarray(g[None, :] if g.ndim == 1 else g)
        self.horizon = int(horizon)
        self.battery = battery
        self.meta = dict(meta or {})
        if self.g.ndim != 2 or self.g.shape[1] != battery.n_soc or not len(self.g) or not np.isfinite(self.g).all() \
                or self.horizon < 1:
            raise ValueError(f"mpc: the terminal value must be rows of {battery.n_soc} finite numbers and the horizon >= 1")
        if not 1 <= self.block <= self.horizon:
            raise ValueError(f"mpc: block must be in 1 .. horizon ({self.horizon}), got {self.block}")

    def _day(self, day: DayInput) -> tuple:
        """``(reward, recharge, context)`` of ``day`` for the kernels (contexts checked against ``g``)."""
        tl = day.timeline()
        if tl.n_context != len(self.g):
            raise ValueError(f"this MPC model has a terminal value for {len(self.g)} timeline contexts; the day's "
                             f"timeline has {tl.n_context} (was it fitted for another variant?)")
        return _rewards(day), tl.recharge, tl.context

    def _check(self, b: Battery) -> None:
        if b.n_soc != self.battery.n_soc or b.min_soc != self.battery.min_soc:
            raise ValueError(f"this MPC model was fitted for {self.battery.n_soc} SOC levels and min_soc "
                             f"{self.battery.min_soc}; the day's battery has {b.n_soc} / {b.min_soc}")

    def play(self, day: DayInput):
        b = day.battery
        self._check(b)
        total, mix = _mpc_play(self._day(day), day.tables.best_class["disk"].astype(np.int64), self.horizon,
                               self.block, b.start_soc, self.g, b.rule)
        return int(total), mix, 0

    def bind(self, days) -> None:
        self._check(days[0].battery)
        self._b = days[0].battery
        rows = [self._day(d) for d in days]
        self._lengths = np.array([len(r[0]) for r in rows], dtype=np.int64)
        self._stride = int(self._lengths.max()) + 1
        n = len(rows) * self._stride
        self._flat = (np.full(n, -1.0), np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64))
        for i, row in enumerate(rows):
            for flat, x in zip(self._flat, row):
                flat[i * self._stride: i * self._stride + len(x)] = x

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        b = self._b
        day = np.ascontiguousarray(obs["day"], dtype=np.int64)
        out = np.zeros(day.shape[0], dtype=np.int64)
        _mpc_act(self._flat, self._stride, self._lengths, day,
                 np.ascontiguousarray(obs["t"], dtype=np.int64), np.ascontiguousarray(obs["soc_level"], dtype=np.int64),
                 self.horizon, self.block, self.g, b.rule, out)
        return out

    def save(self, path: str | Path) -> None:
        b = self.battery
        buf = io.BytesIO()
        np.savez(buf, method=np.asarray("mpc"), g=self.g, horizon=np.asarray(self.horizon),
                 battery=np.asarray([b.capacity, b.sample_cost, b.recharge, b.min_soc, b.start_soc]),
                 meta=np.asarray(json.dumps(self.meta)), variant=np.asarray(self.variant), block=np.asarray(self.block))
        atomic_write_bytes(path, buf.getvalue())

    @classmethod
    def load(cls, path: str | Path) -> "MPCPlanner":
        """Read a file written by :meth:`save`; ``ValueError`` (one line) for anything else."""
        try:
            z = read_npz(path, "MPC model", required=("method", "g", "horizon", "battery", "meta"),
                         allowed=("method", "g", "horizon", "battery", "meta", "variant", "block"))
            if str(z["method"]) != "mpc" or z["battery"].shape != (5,):
                raise ValueError("not an MPC model (method / battery)")
            variant = str(z["variant"]) if "variant" in z else "base"
            if "base" not in variants.get(variant).lineage():
                raise ValueError(f"this model plays the {variant!r} variant")
            return cls(z["g"], int(z["horizon"]), Battery(*(int(x) for x in z["battery"])), json.loads(str(z["meta"])),
                       variant, int(z["block"]) if "block" in z else 1)
        except FileProblem:
            raise
        except Exception as exc:  # noqa: BLE001 - one clear line
            raise ValueError(f"{path}: not a usable MPC model file ({type(exc).__name__}: {exc})") from None


@register_learned("mpc")
def _load_mpc(path: Path) -> Planner:
    return MPCPlanner.load(path)


def value_of_charge(days, battery: Battery, every: int = 16, variant=None, by_context: bool = False) -> np.ndarray:
    """``(n_soc,)``: the mean over ``days`` and every ``every``-th step of ``V(t, SOC) - V(t, 0)``
    of each day's exact DP value table (with the recharge of the day's timeline in ``variant``).

    ``by_context``: ``(n_context, n_soc)`` instead, row ``c`` the mean over the steps whose timeline
    context is ``c`` (:mod:`dtlab.envs.timeline`; the base problem has one context, whose row is the
    plain mean); a context that none of those steps is in gets the plain mean."""
    acc, n, acc_c, n_c = np.zeros(battery.n_soc), 0, None, None
    for i, d in enumerate(days):
        di = day_input(d, battery, i, variant=variant)
        tl = di.timeline()
        V = solve_dp(di.tables.best_reward("disk"), battery, values=True, recharge=tl.recharge).value[:-1:every]
        D = V - V[:, :1]
        acc += D.sum(axis=0)
        n += V.shape[0]
        if by_context:
            if acc_c is None:
                acc_c, n_c = np.zeros((tl.n_context, battery.n_soc)), np.zeros(tl.n_context, dtype=np.int64)
            ctx = tl.context[::every]
            for c in range(tl.n_context):
                m = ctx == c
                acc_c[c] += D[m].sum(axis=0)
                n_c[c] += int(m.sum())
    mean = acc / max(n, 1)
    if not by_context:
        return mean
    if acc_c is None:
        return mean[None, :]
    return np.where(n_c[:, None] > 0, acc_c / np.maximum(n_c, 1)[:, None], mean[None, :])


MPC_PARAMS: dict[str, Field] = {
    "horizon": Field(int, None, nullable=True, min=1, doc="steps planned ahead (null: R_L - R_P = 73, what the lookahead sees)"),
    "scale_grid": Field(list, [0.1, 0.15, 0.2, 0.3, 0.4, 0.5, 0.75, 1.0], item=float, min=0.0, doc="terminal-value scales to try (best on validation)"),
    "every": Field(int, 16, min=1, doc="every k-th step of the training days' value tables enters the mean"),
    "block": Field(int, 1, min=1, doc="the window's end moves in blocks of this many steps (1: a sliding window of "
                   "horizon steps; k: between horizon - k + 1 and horizon steps ahead, one backward pass per block)"),
}


def check_scale_grid(grid) -> list:
    """``grid`` if it is a non-empty list of finite numbers >= 0, else ``ValueError`` (one line)."""
    if not grid or not all(isinstance(x, (int, float)) and not isinstance(x, bool) and np.isfinite(x) and x >= 0
                           for x in grid):
        raise ValueError(f"mpc.params.scale_grid: expected a non-empty list of finite numbers >= 0, got {grid!r}")
    return grid


def check_block(block: int, horizon: int) -> None:
    """``ValueError`` (one line) unless the window's block fits its horizon."""
    if block > horizon:
        raise ValueError(f"mpc.params.block: must be at most the horizon ({horizon}), got {block}")


class MPCLearner(Learner):
    """Fitting MPC under the trainer loop: the value of charge from the training days, then one
    batch per terminal-value scale (the trainer keeps the one best on validation)."""

    name = "mpc"
    model_suffix = ".npz"

    def __init__(self, params: dict, ctx: TrainContext):
        self.p, self.ctx, self.battery = dict(params), ctx, ctx.battery
        grid = check_scale_grid(self.p["scale_grid"])
        # null: what the lookahead view holds whole, R_L - R_P of the days' geometry (73 for the paper's)
        self.horizon = self.p["horizon"] or day_input(ctx.train_days[0], ctx.battery, 0).tables.visible_steps
        check_block(self.p["block"], self.horizon)
        self.base_g = self.terminal_value()
        self.total_batches = len(grid)
        self.pos, self.scale = 0, float(grid[0])

    def terminal_value(self) -> np.ndarray:
        """The unscaled terminal value from the training days (a variant's form overrides it)."""
        c = self.ctx
        return value_of_charge(c.train_days, c.battery, self.p["every"], c.variant, by_context=True)

    def batches(self):
        for k in range(self.pos, self.total_batches):
            yield k

    def update(self, batch) -> dict:
        self.scale = float(self.p["scale_grid"][batch])
        self.pos = batch + 1
        return {"terminal_scale": self.scale}

    def frames(self, batch) -> int:
        return 0

    def planner(self) -> MPCPlanner:
        return MPCPlanner(self.base_g * self.scale, self.horizon, self.battery,
                          {"terminal_scale": self.scale, "horizon": self.horizon, "every": self.p["every"],
                           "block": self.p["block"]}, self.ctx.variant.variant, self.p["block"])

    def state_dict(self) -> dict:
        return {"pos": self.pos, "scale": self.scale}

    def load_state_dict(self, state: dict) -> None:
        self.pos, self.scale = int(state["pos"]), float(state["scale"])


@register_learner("mpc", params=MPC_PARAMS, seeded=False, cost=5, display="MPC (73-step window DP)")
def _make_mpc(params: dict, ctx: TrainContext) -> Learner:
    return MPCLearner(params, ctx)
