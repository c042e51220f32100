"""Behavioural cloning of the slew DP expert: the cell and per-cell features in, a move and a sample out.

Demonstrations (docs/slew.md). On every training day the exact slew DP
(:func:`dtlab.algos.dp.solve_slew_dp`) is solved once, keeping the values ``V[t + 1]`` of a random set of
steps (``fraction`` of the steps, or with ``slew_steps`` that many steps over all the days, balanced
across the best class in the primary disk as in :mod:`dtlab.algos.bc`); at each kept step
``states_per_step`` random states ``(SOC, cell)`` with ``SOC >= min_soc`` are demonstrations. For each,
``D(t, s, p, action)`` of every feasible action (``move * 2 + sample``) follows from the step rule
(:func:`dtlab.envs.rules.slew_step`) and ``V[t + 1]``;
the label is the set of optimal actions, as a soft target (``ties: soft``, the default: uniform over
the optimal actions) or the oracle's own choice (``ties: hard``: hold, then shorter moves, then off).

Input: the slew world's ``features`` of the state (:class:`dtlab.envs.variants.slew.SlewWorld`: SOC, the cell, the
12 base scene features, the class now and ahead of the cell each move leads to), computed by the
world's own observation kernel (:meth:`dtlab.envs.variants.slew.SlewWorld.observe_at`); with ``slew_window``
also a one-hot of the cell and the world's ``cell_window`` (the best class of every cell over blocks of
the steps the lookahead holds whole) as :func:`window_inputs`. Network: an MLP of widths
``hidden`` with ``2 M`` logits; loss: cross-entropy of the soft target against the softmax over the
feasible actions (the world's ``action_mask``). Acting (:meth:`SlewBCPlanner.act`): the best
feasible logit (``stochastic: false``, the default) or a draw from the masked softmax.
"""

from __future__ import annotations

import copy
import time
from pathlib import Path

import numba as nb
import numpy as np
import torch
from torch import nn

from dtlab.algos.variants.slew.days import cell_classes, cell_rewards, slew_geometry
from dtlab.algos.base import DayInput, Learner, Planner, TrainContext
from dtlab.algos.minibatches import DemonstrationMinibatches
from dtlab.algos.nets import linear_chain
from dtlab.algos.dp import slew_move_order, solve_slew_dp
from dtlab.algos.evaluate import day_input, eval_world
from dtlab.algos.model_file import read_model, write_model
from dtlab.algos.threads import torch_threads
from dtlab.envs.rules import slew_feasible, slew_step
from dtlab.envs.variants.slew import SlewOptions

NEG = -1e9


@nb.njit(cache=True)
def _action_values(V_next, R_t, s, p, target, mdist, capacity, cost, recharge, min_soc, slew_cost, out):
    """``out[c]`` = ``D(t, s, p, c)`` for every action code (``-inf``-like ``NEG`` where infeasible)."""
    M = mdist.shape[0]
    for m in range(M):
        q = target[p, m]
        for a in range(2):
            c = 2 * m + a
            if q < 0 or not slew_feasible(s, mdist[m], a, slew_cost, cost, min_soc):
                out[c] = NEG
                continue
            s2, r, _on, _d = slew_step(s, mdist[m], a, R_t[q], capacity, cost, recharge, min_soc, slew_cost)
            out[c] = r + V_next[q, s2]


@nb.njit(cache=True)
def _labels(V_keep, R, steps, kidx, socs, cells, target, mdist, order, capacity, cost, recharge, min_soc, slew_cost, soft):
    """Soft (uniform over optimal actions) or hard (oracle tie order) targets ``(N, 2 M) float32``."""
    N = steps.shape[0]
    A = 2 * mdist.shape[0]
    out = np.zeros((N, A), dtype=np.float32)
    vals = np.empty(A, dtype=np.float64)
    for n in range(N):
        _action_values(V_keep[kidx[n]], R[steps[n]], socs[n], cells[n], target, mdist, capacity, cost, recharge, min_soc,
                       slew_cost, vals)
        best = vals.max()
        if soft:
            k = 0
            for c in range(A):
                if vals[c] == best:
                    k += 1
            for c in range(A):
                if vals[c] == best:
                    out[n, c] = 1.0 / k
        else:
            for j in range(order.shape[0]):  # the oracle's tie order: hold, shorter moves, off first
                m = order[j]
                if vals[2 * m] == best:
                    out[n, 2 * m] = 1.0
                    break
                if vals[2 * m + 1] == best:
                    out[n, 2 * m + 1] = 1.0
                    break
    return out


def slew_demonstrations(day: DayInput, fraction: float, states_per_step: int, balance: bool, rng: np.random.Generator,
                        soft: bool = True):
    """``(t, soc, cell, target (N, 2 M))`` demonstrations of one day (module docstring)."""
    sg, b = slew_geometry(day.variant), day.battery
    T = day.T
    cls = day.tables.best_class["disk"]
    want = max(1, int(round(fraction * T)))
    groups = [np.flatnonzero(cls == k) for k in range(3)]
    if balance:
        per = [min(len(g), max(1, want // 3)) if len(g) else 0 for g in groups]
    else:
        every = np.flatnonzero(cls >= 0)
        groups, per = [every], [min(len(every), want)]
    steps = np.sort(np.concatenate([rng.choice(g, size=k, replace=False) for g, k in zip(groups, per) if k] or
                                   [np.zeros(0, np.int64)])).astype(np.int64)
    keep = np.zeros(T, dtype=np.bool_)
    keep[steps] = True
    R = cell_rewards(day)
    sol, V_keep = solve_slew_dp(R, sg, b, keep_t=keep)
    del sol  # the action table is not needed here
    # V_keep[j] holds V[t + 1] of the j-th kept step in decreasing t
    order_desc = steps[::-1]
    kpos = {int(t): j for j, t in enumerate(order_desc)}
    t = np.repeat(steps, states_per_step)
    kidx = np.array([kpos[int(x)] for x in t], dtype=np.int64)
    soc = rng.integers(b.min_soc, b.capacity + 1, size=t.shape[0]).astype(np.int64)
    cell = rng.integers(0, sg.n_cells, size=t.shape[0]).astype(np.int64)
    tgt = _labels(V_keep, R, t, kidx, soc, cell, sg.move_target, sg.move_dist, slew_move_order(sg), b.capacity,
                  b.sample_cost, b.recharge, b.min_soc, int(sg.slew.slew_cost), soft)
    return t, soc, cell, tgt


def window_inputs(win: np.ndarray) -> np.ndarray:
    """``(N, n_window, P) int8`` ``cell_window`` observations -> ``(N, 2 * n_window * P) float32``:
    per block, a 1 for every cell whose best class there is 1, then for every cell whose best is 2."""
    w = np.asarray(win)
    return np.concatenate([w == 1, w == 2], axis=-1).reshape(w.shape[0], -1).astype(np.float32)


def _window_inputs_torch(win: torch.Tensor) -> torch.Tensor:
    """:func:`window_inputs` of an int8 tensor (the learner's minibatches)."""
    return torch.cat([win == 1, win == 2], dim=-1).reshape(win.shape[0], -1).float()


def _mlp(n_in: int, hidden, n_out: int) -> nn.Sequential:
    layers: list[nn.Module] = []
    d = n_in
    for h in hidden:
        layers += [nn.Linear(d, int(h)), nn.ReLU()]
        d = int(h)
    layers.append(nn.Linear(d, n_out))
    return nn.Sequential(*layers)


class SlewBCPlanner(Planner):
    """The cloned slew policy: masked logits of the world's ``features`` (module docstring); with
    ``window``, of ``[features, one-hot cell, window_inputs(cell_window)]``."""

    name = "bc"
    variant = "slew"
    observations = ("features", "action_mask")

    def __init__(self, net: nn.Sequential, slew: SlewOptions, capacity: int, min_soc: int, stochastic: bool = False,
                 eval_seed: int = 0, meta: dict | None = None, threads: int | None = 1, window: bool = False):
        self.window = bool(window)
        if self.window:
            self.observations = ("features", "action_mask", "cell", "cell_window")
        self.net = net.eval()
        self.slew = slew
        self.capacity, self.min_soc = int(capacity), int(min_soc)
        self.stochastic, self.eval_seed = bool(stochastic), int(eval_seed)
        self.meta, self.threads = dict(meta or {}), threads
        self._forward = None  # act's forward pass, made on first use (the net is frozen)

    def __getstate__(self) -> dict:
        return {**self.__dict__, "_forward": None}  # a local function does not pickle; made again on use

    def bind(self, days) -> None:
        b = days[0].battery
        if b.capacity != self.capacity or b.min_soc != self.min_soc or days[0].variant != self.slew:
            raise ValueError(f"this slew BC model was trained for capacity {self.capacity}, min_soc {self.min_soc} and "
                             f"{self.slew}; the days have {b.capacity} / {b.min_soc} / {days[0].variant}")
        T = max(d.T for d in days) + 1
        self._u = np.zeros((len(days), T))
        for i, d in enumerate(days):
            self._u[i, : d.T] = np.random.default_rng([self.eval_seed, int(d.day_seed) & 0xFFFFFFFF, 0xBC5]).random(d.T)

    @torch.no_grad()
    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        if self._forward is None:
            self._forward = linear_chain([m for m in self.net if isinstance(m, nn.Linear)])
        x = np.ascontiguousarray(obs["features"])
        if self.window:
            x = self.inputs(x, obs["cell"], obs["cell_window"])
        with torch_threads(self.threads):
            z = self._forward(torch.from_numpy(x))
            z = z.masked_fill(~torch.from_numpy(np.ascontiguousarray(obs["action_mask"])), -torch.inf)
            if not self.stochastic:
                return z.argmax(dim=-1).numpy().astype(np.int64)
            cdf = torch.softmax(z.double(), dim=-1).cumsum(dim=-1)
            u = torch.from_numpy(self._u[obs["day"], obs["t"]])[:, None]
            return torch.clamp((cdf < u).sum(dim=-1), max=z.shape[-1] - 1).numpy().astype(np.int64)

    def inputs(self, features: np.ndarray, cell: np.ndarray, cell_window: np.ndarray) -> np.ndarray:
        """``(N, 15 + 2 M + P + 2 n_window P) float32``: the network input of a window model."""
        win = np.asarray(cell_window)
        P = win.shape[-1]
        onehot = np.zeros((win.shape[0], P), dtype=np.float32)
        onehot[np.arange(win.shape[0]), np.asarray(cell, dtype=np.int64).reshape(-1)] = 1.0
        return np.concatenate([np.asarray(features, dtype=np.float32), onehot, window_inputs(win)], axis=1)

    def save(self, path: str | Path) -> None:
        lin = [m for m in self.net if isinstance(m, nn.Linear)]
        blob = {"method": "bc", "variant": "slew", "slew": [self.slew.cell, self.slew.rate, self.slew.slew_cost],
                "state_dict": self.net.state_dict(), "n_in": lin[0].in_features,
                "hidden": [m.out_features for m in lin[:-1]], "n_out": lin[-1].out_features, "capacity": self.capacity,
                "min_soc": self.min_soc, "stochastic": self.stochastic, "eval_seed": self.eval_seed, "meta": self.meta,
                "window": self.window}
        write_model(blob, path)

    @classmethod
    def from_blob(cls, blob: dict) -> "SlewBCPlanner":
        if blob.get("variant") != "slew":
            raise ValueError(f"this model plays the {blob.get('variant', 'base')!r} variant, not 'slew'")
        net = _mlp(int(blob["n_in"]), blob["hidden"], int(blob["n_out"]))
        net.load_state_dict(blob["state_dict"])
        return cls(net, SlewOptions(*(int(x) for x in blob["slew"])), blob["capacity"], blob["min_soc"], blob["stochastic"],
                   blob["eval_seed"], blob.get("meta"), window=bool(blob.get("window", False)))


class SlewBCLearner(DemonstrationMinibatches, Learner):
    """Slew BC under the trainer loop: the data source is the demonstration set, in minibatches."""

    name = "bc"
    model_suffix = ".pt"

    def __init__(self, params: dict, ctx: TrainContext):
        p = self.p = dict(params)
        self.ctx, self.battery, self.slew = ctx, ctx.battery, ctx.variant
        self.sg = slew_geometry(self.slew)
        hidden = p["slew_hidden"]
        if not hidden or not all(isinstance(h, int) and not isinstance(h, bool) and h > 0 for h in hidden):
            raise ValueError(f"bc.params.slew_hidden: expected a non-empty list of positive ints, got {hidden!r}")
        if p["ties"] not in ("soft", "off"):
            raise ValueError("bc in the slew variant takes ties 'soft' (uniform over optimal actions) or 'off' (the oracle's choice)")
        self.window = bool(p.get("slew_window", False))
        t0 = time.perf_counter()
        self.X, self.Y, self.M, self.stats = self._dataset()
        self.dataset_s = time.perf_counter() - t0
        n_in = self.X.shape[1] + (self.sg.n_cells + 2 * self.W.shape[1] * self.W.shape[2] if self.window else 0)
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(ctx.seed)
            self.net = _mlp(n_in, hidden, self.sg.n_actions)
        self.opt = torch.optim.Adam(self.net.parameters(), lr=p["lr"], weight_decay=p["weight_decay"])
        self._plan_minibatches(self.X.shape[0])

    def _dataset(self):
        p, b = self.p, self.battery
        rng = np.random.default_rng([self.ctx.seed, 0x5B0C])
        days = [day_input(d, b, i, variant=self.slew) for i, d in enumerate(self.ctx.train_days)]
        world = eval_world(days, ("features", "action_mask"))
        Xs, Ys, Ms, Cs, Ss, Ws, states = [], [], [], [], [], [], []
        n_steps = 0
        fraction = p["fraction"]
        if p.get("slew_steps") is not None:  # a budget of kept steps over all the training days, not a share of each
            fraction = min(1.0, p["slew_steps"] / max(1, sum(d.T for d in days)))
        for i, d in enumerate(days):
            t, soc, cell, tgt = slew_demonstrations(d, fraction, p["states_per_step"], p["balance"], rng,
                                                    soft=p["ties"] == "soft")
            obs = world.observe_at(np.full_like(t, i), t, soc, cell)
            Xs.append(obs["features"])
            Ys.append(tgt)
            Ms.append(obs["action_mask"])
            states.append(np.stack([np.full_like(t, i), t, soc, cell], axis=1))
            if self.window:  # one window per kept step, shared by its demonstrations (index S)
                steps, inv = np.unique(t, return_inverse=True)
                Ws.append(world.cell_window_at(np.full_like(steps, i), steps))
                Ss.append(inv.reshape(-1) + n_steps)
                Cs.append(cell)
                n_steps += len(steps)
        X, Y, Mk = (torch.from_numpy(np.concatenate(a)) for a in (Xs, Ys, Ms))
        #: ``(N, 4) int64`` the demonstrations' states ``(day, t, soc, cell)`` (day: index into the training days)
        self.states = np.concatenate(states) if states else np.zeros((0, 4), np.int64)
        if self.window:
            self.W = torch.from_numpy(np.concatenate(Ws))
            self.S = torch.from_numpy(np.concatenate(Ss).astype(np.int64))
            self.C = torch.from_numpy(np.concatenate(Cs).astype(np.int64))
        if X.shape[0] == 0:
            raise ValueError("bc: the demonstration set is empty (fraction too small)")
        stats = {"demonstrations": int(X.shape[0]), "share_hold": float(Y[:, 2 * self.sg.hold : 2 * self.sg.hold + 2].sum() / len(Y)),
                 "share_sample": float(Y[:, 1::2].sum() / len(Y))}
        return X, Y, Mk, stats


    def update(self, batch) -> dict:
        idx = batch["idx"]
        self.net.train()
        with torch_threads(self.p["threads"]):
            z = self.net(self._inputs(idx)).masked_fill(~self.M[idx], NEG)
            loss = -(self.Y[idx] * torch.log_softmax(z, dim=-1)).sum(dim=-1).mean()
            self.opt.zero_grad(set_to_none=True)
            loss.backward()
            self.opt.step()
        self.pos = batch["unit"] + 1
        with torch.no_grad():
            acc = (self.Y[idx].gather(1, z.argmax(dim=-1, keepdim=True)) > 0).float().mean()
        return {"epoch": batch["epoch"], "loss": float(loss.detach()), "optimal_share": float(acc)}

    def _inputs(self, idx: torch.Tensor) -> torch.Tensor:
        """The network input of demonstrations ``idx`` (:meth:`SlewBCPlanner.inputs`, built per minibatch)."""
        if not self.window:
            return self.X[idx]
        onehot = torch.nn.functional.one_hot(self.C[idx], self.sg.n_cells).float()
        return torch.cat([self.X[idx], onehot, _window_inputs_torch(self.W[self.S[idx]])], dim=1)

    def planner(self) -> SlewBCPlanner:
        return SlewBCPlanner(copy.deepcopy(self.net).eval(), self.slew, self.battery.capacity, self.battery.min_soc,
                             self.p["stochastic"], self.p["eval_seed"], meta={**self.p, "pos": self.pos, **self.stats},
                             threads=self.p["threads"], window=self.window)

    def summary(self) -> dict:
        return {**self.stats, "dataset_s": round(self.dataset_s, 3), "minibatches_per_epoch": self.per_epoch}


