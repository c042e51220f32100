"""Model-predictive control in the slew variant: a receding-horizon DP over ``(t, SOC, cell)``.

At every step the planner solves the exact slew DP (:func:`dtlab.algos.dp.solve_slew_dp`) of the
next ``H`` steps from its state (default ``R_L - R_P = 73``: the steps whose whole primary disk
lies in the current lookahead view, what ``greedy_window`` knows), with a terminal value
``g(cell, SOC)`` at the window's end, and takes the first move and sample; the window then slides
by one step. ``g`` is the mean over the training days' slew DP value tables of
``V(t, cell, SOC) - V(t, centre, 0)``, times a scale chosen on the validation days. At the day's
end the window is cut and the terminal value is 0, so a window as long as the day plays the
oracle exactly. docs/slew.md.
"""

from __future__ import annotations

import io
import json
from pathlib import Path

import numba as nb
import numpy as np

from dtlab.algos.base import DayInput, Planner
from dtlab.algos.dp import slew_move_order, solve_slew_dp
from dtlab.algos.mpc import MPCLearner
from dtlab.algos.evaluate import day_input
from dtlab.algos.variants.slew.days import cell_rewards, slew_geometry
from dtlab.envs.battery import Battery
from dtlab.envs.files import FileProblem, atomic_write_bytes, read_npz
from dtlab.envs.rules import charge, slew_feasible
from dtlab.envs.variants.slew import SlewOptions, play_code

NEG = -(2**30)  # the value of no state, below every value of the fixed point (:meth:`SlewMPCPlanner.fixed_point`)
QUANT = 1024  # fixed-point units per reward unit (at most): the terminal value is rounded to 1 / QUANT


class WindowLayout:
    """The padded-grid layout of the window kernel for a slew geometry and battery.

    Every cell's values live in one flat row: ``W = n_soc + PAD`` entries per position of the
    grid of cells widened by the rate, ``PAD`` leading entries that stay ``NEG`` absorb the SOC
    shift of a move, positions without a cell stay ``NEG``. A move is then one constant offset
    (``deltas``) in that row. Moves are kept in the oracle's tie order (hold, then by length) and
    only those whose slew cost fits the battery.
    """

    def __init__(self, sg, battery: Battery):
        slew_cost, w = int(sg.slew.slew_cost), sg.rate
        lo = sg.cells.min(axis=0) - w
        GU, GV = (sg.cells.max(axis=0) + w - lo + 1).tolist()
        order = [m for m in slew_move_order(sg) if slew_cost * sg.move_dist[m] <= battery.capacity]
        self.pad = max(slew_cost * int(sg.move_dist[m]) for m in order)
        self.width = battery.n_soc + self.pad
        self.size = GU * GV * self.width
        gidx = (sg.cells[:, 0] - lo[0]) * GV + (sg.cells[:, 1] - lo[1])
        self.base = (gidx * self.width + self.pad).astype(np.int64)  # (P,) where each cell's SOC 0 sits
        self.deltas = np.array([(sg.moves[m, 0] * GV + sg.moves[m, 1]) * self.width - slew_cost * sg.move_dist[m]
                                for m in order], dtype=np.int64)
        self.order = np.array(order, dtype=np.int64)


@nb.njit(cache=True, fastmath=True)
def _window_values(R, t0, end, T, g, base, deltas, capacity, cost, recharge, min_soc, Vn, Vc, U, Uo, keep_lo, Vkeep):
    """``V(t0 + 1, ., .)`` of the slew DP over steps ``t0 + 1 .. end - 1`` with terminal value
    ``g`` ``(P, S)`` at ``end`` (0 when ``end == T``), in the flat layout of :class:`WindowLayout`;
    returns the array holding it (``Vn`` or ``Vc``). Integer values (``R``, ``g`` and the scratch
    rows ``Vn``, ``Vc``, ``U``, ``Uo`` of one dtype, ``NEG`` outside cells): the inner loops are
    branch-free passes over contiguous SOC ranges, which the compiler vectorises.

    ``Vkeep`` ``(k, size)``: the values of steps ``keep_lo .. keep_lo + k - 1`` on the way are
    copied into its rows (``k = 0``: none)."""
    P = base.shape[0]
    S = capacity + 1
    K = deltas.shape[0]
    nk = Vkeep.shape[0]
    general = min_soc > cost
    for p in range(P):
        b = base[p]
        for s in range(S):
            Vn[b + s] = g[p, s] if end < T else 0
    if keep_lo <= end < keep_lo + nk:
        Vkeep[end - keep_lo, :] = Vn
    hi = capacity - recharge  # e <= hi: the off successor e + recharge is uncapped
    top = capacity + cost - recharge  # e <= top: the sample successor e - cost + recharge is uncapped
    for t in range(end - 1, t0, -1):
        for p in range(P):
            b = base[p]
            r = R[t, p]
            u = U[b: b + S]
            v = Vn[b: b + S]
            for e in range(0, hi + 1):
                u[e] = v[e + recharge]
            for e in range(hi + 1, S):
                u[e] = v[capacity]
            if general:
                uo = Uo[b: b + S]
                for e in range(S):
                    uo[e] = u[e]
            if r >= 0:
                for e in range(cost, min(top, capacity) + 1):
                    u[e] = max(u[e], r + v[e - cost + recharge])
                for e in range(max(cost, top + 1), S):
                    u[e] = max(u[e], r + v[capacity])
        for p in range(P):
            b = base[p]
            out = Vc[b: b + S]
            src = U[b: b + S]
            for s in range(S):
                out[s] = src[s]
            for k in range(1, K):
                src = U[b + deltas[k]: b + deltas[k] + S]
                for s in range(S):
                    out[s] = max(out[s], src[s])
            if general:  # below min_soc the sample branch is not allowed
                for s in range(min(min_soc, S)):
                    best = Uo[b + s]
                    for k in range(1, K):
                        best = max(best, Uo[b + deltas[k] + s])
                    out[s] = best
        Vn, Vc = Vc, Vn
        if keep_lo <= t < keep_lo + nk:
            Vkeep[t - keep_lo, :] = Vn
    return Vn


@nb.njit(cache=True)
def _first_action(R, t0, soc, p, V, base, order, target, mdist, capacity, cost, recharge, min_soc, slew_cost):
    """The code ``move * 2 + sample`` of the best first action from ``(t0, soc, cell p)`` given the
    values ``V`` of step ``t0 + 1``, in the oracle's tie order (hold, then shorter moves; off on ties)."""
    best = np.int64(0)
    found = False
    code = 2 * order[0]
    for k in range(order.shape[0]):
        m = order[k]
        q = target[p, m]
        if q < 0:
            continue
        d = mdist[m]
        if not slew_feasible(soc, d, 0, slew_cost, cost, min_soc):
            continue
        e = soc - slew_cost * d
        b = base[q]
        off = V[b + charge(e, 0, capacity, recharge)]
        v, a = off, 0
        r = R[t0, q]
        if r >= 0 and slew_feasible(soc, d, 1, slew_cost, cost, min_soc):
            on = r + V[b + charge(e, cost, capacity, recharge)]
            if on > off:
                v, a = on, 1
        if not found or v > best:
            best, found = v, True
            code = 2 * m + a
    return code


@nb.njit(cache=True)
def _mpc_slew_play(R, ccls, rewards, H, block, g, base, deltas, order, target, mdist, size, start_soc, start_cell,
                   capacity, cost, recharge, min_soc, slew_cost):  # fmt: skip
    """Play a day with slew MPC through :func:`dtlab.envs.rules.slew_step`: ``(total, mix (4,), cells moved)``.

    The window of step ``t`` ends at ``min(T, t_b + H)`` with ``t_b = t - t % block`` (:func:`window_end`),
    so one backward pass per block gives the values of all its decisions."""
    T = R.shape[0]
    Vkeep = np.empty((block, size), dtype=R.dtype)
    Vn = np.full(size, NEG, dtype=R.dtype)
    Vc = np.full(size, NEG, dtype=R.dtype)
    U = np.full(size, NEG, dtype=R.dtype)
    Uo = np.full(size, NEG, dtype=R.dtype)
    s, p = start_soc, start_cell
    total = 0
    moved = 0
    mix = np.zeros(4, dtype=np.int64)
    for t in range(T):
        j = t % block
        if j == 0:  # values V(t + 1) .. V(t + block) of this block's window, in one backward pass
            _window_values(R, t, min(T, t + H), T, g, base, deltas, capacity, cost, recharge, min_soc, Vn, Vc, U, Uo,
                           t + 1, Vkeep)
        code = _first_action(R, t, s, p, Vkeep[j], base, order, target, mdist, capacity, cost, recharge, min_soc,
                             slew_cost)
        s, p, got, dd = play_code(s, p, code, t, ccls, rewards, target, mdist, capacity, cost, recharge, min_soc,
                                  slew_cost, mix)
        total += got
        moved += dd
    return total, mix, moved


@nb.njit(cache=True, parallel=True)
def _mpc_slew_act(Rflat, stride, lengths, day, t, soc, cell, H, block, g, base, deltas, order, target, mdist, size,
                  capacity, cost, recharge, min_soc, slew_cost, out):  # fmt: skip
    """The slew MPC action of every row ``(day[i], t[i], soc[i], cell[i])`` (``Rflat``: the bound
    days' cell rewards, ``stride`` rows per day)."""
    for i in nb.prange(day.shape[0]):
        n = lengths[day[i]]
        if t[i] >= n:
            out[i] = 2 * order[0]
            continue
        R = Rflat[day[i] * stride: day[i] * stride + n]
        Vn = np.full(size, NEG, dtype=Rflat.dtype)
        Vc = np.full(size, NEG, dtype=Rflat.dtype)
        U = np.full(size, NEG, dtype=Rflat.dtype)
        Uo = np.full(size, NEG, dtype=Rflat.dtype)
        V = _window_values(R, t[i], min(t[i] - t[i] % block + H, n), n, g, base, deltas, capacity, cost, recharge,
                           min_soc, Vn, Vc, U, Uo, 0, np.empty((0, size), dtype=Rflat.dtype))
        out[i] = _first_action(R, t[i], soc[i], cell[i], V, base, order, target, mdist, capacity, cost, recharge,
                               min_soc, slew_cost)


def window_end(t: int, T: int, H: int, block: int) -> int:
    """Where the window of step ``t`` ends: ``min(T, t_b + H)``, ``t_b = t - t % block`` the start of
    its block (``block = 1``: the sliding window ``t + H``; else between ``H - block + 1`` and ``H``
    steps ahead, never beyond what a sliding window of ``H`` sees)."""
    return min(T, t - t % block + H)


def window_action_numpy(R: np.ndarray, t0: int, H: int, soc: int, cell: int, g: np.ndarray, sg, battery: Battery,
                        block: int = 1) -> int:
    """The slew MPC decision at ``(t0, soc, cell)`` written plainly (the kernel's test oracle): a
    backward pass over the window in numpy over cells and SOC, then the first action in tie order.
    ``R`` ``(T, P)`` and ``g`` ``(P, S)`` are integers (the planner's :meth:`SlewMPCPlanner.fixed_point`)."""
    b, T = battery, R.shape[0]
    S, P = b.n_soc, sg.n_cells
    e = np.arange(S)
    e_off = np.minimum(b.capacity, e + b.recharge)
    e_on = np.clip(e - b.sample_cost + b.recharge, 0, b.capacity)
    slew_cost = int(sg.slew.slew_cost)
    end = window_end(t0, T, H, block)
    V = np.zeros((P, S), dtype=np.int64) if end == T else np.asarray(g, dtype=np.int64).copy()
    for t in range(end - 1, t0, -1):
        r = R[t].astype(np.int64)[:, None]
        Uoff = V[:, e_off]
        Uon = np.where((e >= b.sample_cost)[None, :] & (r >= 0), r + V[:, e_on], NEG)
        out = np.full((P, S), NEG)
        for m in range(sg.n_moves):
            sh = slew_cost * int(sg.move_dist[m])
            q = sg.move_target[:, m]
            if sh > b.capacity or not (q >= 0).any():
                continue
            qq = np.where(q >= 0, q, 0)
            val = np.full((P, S), NEG)
            val[:, sh:] = np.maximum(Uoff[qq, : S - sh], np.where((e >= b.min_soc)[None, sh:], Uon[qq, : S - sh], NEG))
            val[q < 0] = NEG
            out = np.maximum(out, val)
        V = out
    best, code = -np.inf, 2 * sg.hold
    for m in slew_move_order(sg):
        q, d = int(sg.move_target[cell, m]), int(sg.move_dist[m])
        if q < 0 or soc - slew_cost * d < 0:
            continue
        ee = soc - slew_cost * d
        v, a = V[q, min(b.capacity, ee + b.recharge)], 0
        if R[t0, q] >= 0 and soc >= b.min_soc and ee >= b.sample_cost:
            on = R[t0, q] + V[q, min(b.capacity, ee - b.sample_cost + b.recharge)]
            if on > v:
                v, a = on, 1
        if v > best:
            best, code = v, 2 * int(m) + a
    return code


class SlewMPCPlanner(Planner):
    """Receding-horizon slew DP with a terminal value of cell and SOC (module docstring).

    Args:
        g: ``(P, capacity + 1) float64`` terminal value of each cell and SOC.
        horizon: steps planned ahead (``H``).
        battery, slew: the battery and slew options it was fitted for.
        meta: training facts stored in the model file.
    """

    name = "mpc"
    variant = "slew"
    observations = ("soc_level", "cell")

    def __init__(self, g: np.ndarray, horizon: int, battery: Battery, slew: SlewOptions, meta: dict | None = None,
                 block: int = 1):
        self.slew, self.sg = slew, slew_geometry(slew)
        self.g = np.ascontiguousarray(g, dtype=np.float64)
        self.horizon, self.block, self.battery, self.meta = int(horizon), int(block), battery, dict(meta or {})
        if self.g.shape != (self.sg.n_cells, battery.n_soc) or not np.isfinite(self.g).all() or self.horizon < 1:
            raise ValueError(f"slew mpc: the terminal value must be {(self.sg.n_cells, battery.n_soc)} finite numbers "
                             "and the horizon >= 1")
        if not 1 <= self.block <= self.horizon:
            raise ValueError(f"slew mpc: block must be in 1 .. horizon ({self.horizon}), got {self.block}")
        self.layout = WindowLayout(self.sg, battery)

    def _check(self, day: DayInput) -> None:
        b = day.battery
        if b != self.battery or day.variant != self.slew:
            raise ValueError(f"this slew MPC model was fitted for {self.battery} and {self.slew}; the day has "
                             f"{b} / {day.variant}")

    def fixed_point(self, R: np.ndarray):
        """``(R, g)`` in the kernels' fixed point, ``int32``: cell rewards ``(T, P)`` times ``q``
        (``-1`` stays: only no data) and the terminal value rounded to ``1 / q``, ``q`` the largest
        power of two up to :data:`QUANT` for which every window total stays below ``2**29``."""
        R = np.asarray(R)
        top = self.horizon * max(float(np.max(R, initial=0)), 0.0) + float(np.abs(self.g).max(initial=0))
        q = QUANT
        while q > 1 and (top + 1) * q >= 2**29:
            q //= 2
        if (top + 1) * q >= 2**29:
            raise ValueError(f"slew mpc: rewards over a window ({top:.0f}) too large for its int32 values")
        return (np.ascontiguousarray(np.where(R >= 0, R * q, -1), dtype=np.int32),
                np.ascontiguousarray(np.rint(self.g * q), dtype=np.int32))

    def _geometry(self):
        L, sg = self.layout, self.sg
        return (L.base, L.deltas, L.order, sg.move_target, sg.move_dist, L.size)

    def _rules(self):
        b = self.battery
        return (b.capacity, b.sample_cost, b.recharge, b.min_soc, int(self.slew.slew_cost))

    def play(self, day: DayInput):
        from dtlab.algos.variants.slew.days import cell_classes

        self._check(day)
        R, g = self.fixed_point(cell_rewards(day))
        total, mix, moved = _mpc_slew_play(R, cell_classes(day), np.asarray(day.tables.rewards, np.int64), self.horizon,
                                           self.block, g, *self._geometry(), day.battery.start_soc, self.sg.center, *self._rules())
        return int(total), mix, int(moved)

    def bind(self, days) -> None:
        self._check(days[0])
        rows = [cell_rewards(d) for d in days]
        self._lengths = np.array([len(r) for r in rows], dtype=np.int64)
        self._stride = int(self._lengths.max()) + 1
        R = np.full((len(rows) * self._stride, self.sg.n_cells), -1, dtype=np.int64)
        for i, r in enumerate(rows):
            R[i * self._stride: i * self._stride + len(r)] = r
        self._R, self._g = self.fixed_point(R)

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        day = np.ascontiguousarray(obs["day"], dtype=np.int64)
        out = np.zeros(day.shape[0], dtype=np.int64)
        col = lambda k: np.ascontiguousarray(obs[k], dtype=np.int64)  # noqa: E731
        _mpc_slew_act(self._R, self._stride, self._lengths, day, col("t"), col("soc_level"), col("cell"), self.horizon,
                      self.block, self._g, *self._geometry(), *self._rules(), out)
        return out

    def save(self, path: str | Path) -> None:
        b = self.battery
        buf = io.BytesIO()
        np.savez(buf, method=np.asarray("mpc"), variant=np.asarray("slew"), g=self.g, horizon=np.asarray(self.horizon),
                 block=np.asarray(self.block),
                 slew=np.asarray([self.slew.cell, self.slew.rate, self.slew.slew_cost]),
                 battery=np.asarray([b.capacity, b.sample_cost, b.recharge, b.min_soc, b.start_soc]),
                 meta=np.asarray(json.dumps(self.meta)))
        atomic_write_bytes(path, buf.getvalue())

    @classmethod
    def load(cls, path: str | Path) -> "SlewMPCPlanner":
        """Read a file written by :meth:`save`; ``ValueError`` (one line) for anything else."""
        try:
            z = read_npz(path, "slew MPC model",
                         required=("method", "variant", "g", "horizon", "block", "slew", "battery", "meta"))
            if str(z["method"]) != "mpc" or str(z["variant"]) != "slew":
                raise ValueError(f"this model is {str(z['method'])!r} in the {str(z['variant'])!r} variant, not slew MPC")
            if z["battery"].shape != (5,) or z["slew"].shape != (3,):
                raise ValueError("bad battery / slew options")
            return cls(z["g"], int(z["horizon"]), Battery(*(int(x) for x in z["battery"])),
                       SlewOptions(*(int(x) for x in z["slew"])), json.loads(str(z["meta"])), int(z["block"]))
        except FileProblem:
            raise
        except Exception as exc:  # noqa: BLE001 - one clear line
            raise ValueError(f"{path}: not a usable slew MPC model file ({type(exc).__name__}: {exc})") from None


def slew_value_of_charge(days, battery: Battery, slew: SlewOptions, every: int = 16) -> np.ndarray:
    """``(P, n_soc)``: the mean over ``days`` and every ``every``-th step of each day's exact slew
    DP values ``V(t, cell, SOC) - V(t, centre, 0)``."""
    sg = slew_geometry(slew)
    acc, n = np.zeros((sg.n_cells, battery.n_soc)), 0
    for i, d in enumerate(days):
        di = day_input(d, battery, i, variant=slew)
        R = cell_rewards(di)
        keep = np.zeros(len(R), dtype=bool)
        keep[::every] = True
        _, Vk = solve_slew_dp(R, sg, battery, keep_t=keep, actions=False)
        acc += (Vk - Vk[:, sg.center, :1][:, :, None]).sum(axis=0, dtype=np.int64)  # exact, no float copy
        n += len(Vk)
    return acc / max(n, 1)


class SlewMPCLearner(MPCLearner):
    """Fitting slew MPC under the trainer loop (:class:`~dtlab.algos.mpc.MPCLearner`'s: one batch
    per terminal-value scale, the best on validation kept) with the value of cell and charge."""

    def terminal_value(self) -> np.ndarray:
        c = self.ctx
        return slew_value_of_charge(c.train_days, c.battery, c.variant, self.p["every"])

    def planner(self) -> SlewMPCPlanner:
        return SlewMPCPlanner(self.base_g * self.scale, self.horizon, self.battery, self.ctx.variant,
                              {"terminal_scale": self.scale, "horizon": self.horizon, "every": self.p["every"],
                               "block": self.p["block"]}, self.p["block"])
