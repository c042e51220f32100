"""Behavioural cloning of the DP expert (paper Algorithm 4, Table 1).

Demonstrations
--------------
For every training day the DP oracle (:func:`dtlab.algos.dp.solve_dp`) gives the expert action
``A*[t, SOC]``. Each ``(t, SOC)`` is kept with probability ε (``fraction``; the paper's Figure 6 spans
0.34 % - 2.41 % of the ``T * 101`` states), balanced across the three classes: states are grouped by
the best class in the primary disk, and each group ``k`` is kept with probability
``p_k = min(1, ε * T * n_soc / (3 * P_k))`` (``P_k`` states in group ``k``), so each class contributes
about a third of the ``ε * T * n_soc`` expected demonstrations (a rare class contributes all it has).
With ``balance: false`` every state is kept with the same probability (same expected size).
States where the decision cannot matter are not demonstrations: ``SOC < min_soc`` (sampling not
allowed) and steps where nothing is reachable. Keeping is a Bernoulli draw per state, drawn as a
binomial count per group and a uniform choice without replacement (the same distribution, fast).

Expert labels and ties. The label is ``argmax_a D(t, SOC, a)`` of Algorithm 1. With integer rewards
both actions are very often exactly optimal (on the synthetic days ~77 % of cloud and ~85 % of storm
states: the value of 5 % of charge equals the reward of the marginal sample it buys, and delaying a
sample within a run of equal targets costs nothing). :func:`dtlab.algos.dp.solve_dp` breaks ties to *off*,
which labels ~95 % of demonstrations *off* and leaves a reactive policy almost nothing to learn.
``ties`` chooses the label of a tied state: ``off`` (the DP table as it is), ``sample``, or ``soft``
(0.5: either action is expert; the default, chosen on validation days). All three are optimal
experts; they differ only in which optimal action is shown.

Features (``features``): ``default`` = ``[SOC / capacity, *SceneTables.scene_features()[t]]``
(13: SOC, presence of each class in the primary disk and in the lookahead view, fraction of each
class in both; docs/model.md); ``presence`` = ``SOC / capacity`` and the 6 presence bits (7). In a
variant that extends the base problem the extra features of the day's timeline follow
(docs/variants.md; ``eclipse``: illumination and the steps to the next transition). ``rich`` =
``default``, the timeline's extras, then the 5 look-ahead columns of :mod:`dtlab.envs.features`
(where the next targets of each class lie within the 73 steps the view holds whole; 18 + extras,
the input of DQN and PPO on features; docs/eclipse.md).

Network and training
--------------------
The MLP of Table 1: ``13-32-16-8-4-1``, ReLU hidden layers, sigmoid output ``p(s) = P(sample)``.
Loss: binary cross-entropy between ``p(s)`` and the expert action ``a* in {0, 1}``, computed on the
pre-sigmoid logit (``BCEWithLogitsLoss``, the numerically stable form of the same loss).
Optimiser: Adam (``lr`` 1e-3, ``weight_decay`` 0 by default), minibatches of ``batch_size``,
reshuffled every epoch from a seeded generator. One trainer batch = one minibatch.

Acting
------
``stochastic: true`` (the paper): ``a ~ Bernoulli(p)``. The draw of step ``t`` is a uniform ``u[t]``
from a generator keyed by ``(eval_seed, day_seed)``, shared by all SOC levels of that step (only one
SOC is visited per step), so ``action_table[t, s] = u[t] < p(t, s)``, reproducible per day.
``stochastic: false``: ``action_table[t, s] = p(t, s) >= 0.5``.
:meth:`BCPlanner.action_table` evaluates the net on all ``T * n_soc`` states in chunks; the first
layer is split into a per-step part and a per-SOC part, so a full day takes well under a second.
"""

from __future__ import annotations

import copy
import time
from pathlib import Path

import numpy as np
import torch
from torch import nn

from dtlab.algos.base import DayInput, Learner, Planner, TrainContext, as_day
from dtlab.algos.dp import solve_dp
from dtlab.algos.evaluate import day_input
from dtlab.algos.minibatches import LR_SCHEDULE, DemonstrationMinibatches
from dtlab.algos.model_file import read_model, write_model
from dtlab.algos.registry import register_learned, register_learner
from dtlab.algos.schema import Field
from dtlab.algos.threads import torch_threads
from dtlab.envs import variants
from dtlab.envs.battery import Battery
from dtlab.envs.features import N_RICH, rich_features, stacked_rich

FEATURE_SETS = {"default": 13, "presence": 7, "rich": 13 + N_RICH}
TABLE1_HIDDEN = (32, 16, 8, 4)


def make_mlp(n_in: int, hidden=TABLE1_HIDDEN, init: str = "torch") -> nn.Sequential:
    """Table 1: Linear-ReLU blocks of widths ``hidden`` and a 1-unit output (logit; sigmoid applied by callers).

    ``init``: ``torch`` (PyTorch's default, uniform with variance 1 / (3 fan_in)) or ``he`` (normal
    with variance 2 / fan_in, zero biases: the ReLU initialisation of He et al. 2015, under which
    the signal keeps its scale through the narrow 8- and 4-unit layers instead of shrinking until
    every unit of a layer is dead, as it does for some seeds under ``torch``; docs/learners.md)."""
    layers: list[nn.Module] = []
    d = n_in
    for h in hidden:
        layers += [nn.Linear(d, int(h)), nn.ReLU()]
        d = int(h)
    layers.append(nn.Linear(d, 1))
    if init == "he":
        for m in layers:
            if isinstance(m, nn.Linear):
                nn.init.kaiming_normal_(m.weight, nonlinearity="relu")
                nn.init.zeros_(m.bias)
    elif init != "torch":
        raise ValueError(f"unknown init {init!r}; expected torch or he")
    return nn.Sequential(*layers)


INIT_DRAWS = 10


@torch.no_grad()
def dead_layer(net: nn.Sequential, X: torch.Tensor, chunk: int = 65536) -> int | None:
    """The index (0-based, among the ReLUs) of the first hidden layer of ``net`` none of whose units is
    positive on any row of ``X`` ``(N, n_in)``, or ``None``. Such a net has a constant output and
    zero gradient below that layer: it cannot learn (docs/learners.md)."""
    alive = None
    for i in range(0, max(len(X), 1), chunk):
        x, rows = X[i:i + chunk], []
        for m in net:
            x = m(x)
            if isinstance(m, nn.ReLU):
                rows.append((x > 0).any(0))
        alive = rows if alive is None else [a | r for a, r in zip(alive, rows)]
    for k, a in enumerate(alive or []):
        if not bool(a.any()):
            return k
    return None


def step_features(day: DayInput, features: str) -> np.ndarray:
    """``(T, F - 1) float32``: the SOC-free part of the feature vector at every step of ``day``
    (the feature set, then the extra features of the day's timeline: none in the base problem)."""
    day = as_day(day, Battery())
    tables = day.tables
    if features == "default" or features == "rich":
        f = tables.scene_features()
    elif features == "presence":
        f = np.concatenate([tables.primary_presence, tables.lookahead_presence], axis=1).astype(np.float32)
    else:
        raise ValueError(f"unknown feature set {features!r}; expected one of {sorted(FEATURE_SETS)}")
    tl = day.timeline()
    out = np.concatenate([f, tl.extras], axis=1) if tl.n_extras else f
    if features == "rich":  # the world's order: scene features, the timeline's extras, the rich columns
        out = np.concatenate([out, rich_features(tables)], axis=1)
    return np.ascontiguousarray(out, dtype=np.float32)


def demonstrations(day: DayInput, battery: Battery, fraction: float, balance: bool, rng: np.random.Generator,
                   ties: str = "soft", return_regret: bool = False):
    """Algorithm 4's dataset for one day: ``(t (M,) int64, soc (M,) int64, label (M,) float32)``.

    See the module docstring for the keep rule. ``label`` is the DP expert's action
    ``argmax_a D(t, SOC, a)``; where both actions are optimal (``D`` tied) it is 0 (``ties: off``,
    the tie rule of :func:`dtlab.algos.dp.solve_dp`), 1 (``sample``) or 0.5 (``soft``). The
    battery recharges by the day's timeline (``day``: a ``DayInput``, or bare tables of the base problem).
    """
    day = as_day(day, battery)
    tables = day.tables
    r = day.timeline().recharge
    sol = solve_dp(tables.best_reward("disk"), battery, values=True, recharge=r)
    cls = tables.best_class["disk"]
    T, n_soc = sol.action.shape
    n_allowed = n_soc - battery.min_soc
    groups = [np.flatnonzero(cls == k) for k in range(3)]
    sizes = np.array([len(g) * n_allowed for g in groups], dtype=np.int64)
    want = fraction * T * n_soc
    if balance:
        p = np.where(sizes > 0, np.minimum(1.0, want / 3.0 / np.maximum(sizes, 1)), 0.0)
    else:
        p = np.full(3, min(1.0, want / max(sizes.sum(), 1)))
    ts, ss = [], []
    for k in range(3):
        if sizes[k] == 0 or p[k] <= 0:
            continue
        m = int(rng.binomial(sizes[k], p[k]))
        idx = rng.choice(sizes[k], size=m, replace=False)
        ts.append(groups[k][idx // n_allowed])
        ss.append(battery.min_soc + idx % n_allowed)
    t = (np.concatenate(ts) if ts else np.zeros(0, np.int64)).astype(np.int64)
    s = (np.concatenate(ss) if ss else np.zeros(0, np.int64)).astype(np.int64)
    V, b = sol.value, battery
    d_off = V[t + 1, np.minimum(b.capacity, s + r[t])]
    d_on = sol.best_reward[t] + V[t + 1, np.minimum(b.capacity, s - b.sample_cost + r[t])]
    if ties == "drop":
        keep = d_on != d_off
        t, s, d_on, d_off = t[keep], s[keep], d_on[keep], d_off[keep]
        tie_value = 0.0
    else:
        tie_value = {"off": 0.0, "sample": 1.0, "soft": 0.5}[ties]
    label = np.where(d_on > d_off, 1.0, np.where(d_on == d_off, tie_value, 0.0)).astype(np.float32)
    if return_regret:
        return t, s, label, np.abs(d_on - d_off).astype(np.float32)
    return t, s, label


def _uniforms(eval_seed: int, day_seed: int, T: int) -> np.ndarray:
    return np.random.default_rng([int(eval_seed) & 0xFFFFFFFF, int(day_seed) & 0xFFFFFFFF, 0xBC]).random(T)


class BCPlanner(Planner):
    """The cloned policy: MLP logits on every ``(t, SOC)``, acting stochastically or by ``p >= 0.5``."""

    capability = "disk"
    name = "bc"
    observations = ("features",)

    def __init__(self, net: nn.Sequential, features: str = "default", stochastic: bool = True, eval_seed: int = 0,
                 capacity: int = 100, chunk: int = 256, meta: dict | None = None, threads: int | None = 1,
                 variant: str = "base"):
        self.net = net.eval()
        self.variant = variant
        self.features = features
        self.stochastic = bool(stochastic)
        self.eval_seed = int(eval_seed)
        self.capacity = int(capacity)
        self.chunk = int(chunk)
        self.meta = dict(meta or {})
        self.threads = threads
        self._lin = [m for m in net if isinstance(m, nn.Linear)]
        self._rich = None  # bind: the rich columns of the bound days (features: rich)

    @torch.no_grad()
    def logits(self, day, n_soc: int) -> np.ndarray:
        """``(T, n_soc) float32``: the net's logit at every ``(t, SOC)`` of ``day`` (a ``DayInput``, or
        bare tables of the base problem)."""
        with torch_threads(self.threads):
            return self._logits(day, n_soc)

    def _logits(self, day: DayInput, n_soc: int) -> np.ndarray:
        f = torch.from_numpy(np.ascontiguousarray(step_features(day, self.features)))
        lin = [(m.weight.detach().float().T.contiguous(), m.bias.detach().float()) for m in self._lin]
        W1, b1 = lin[0]
        A = torch.addmm(b1, f, W1[1:])  # (T, H1): per-step part of layer 1
        soc = torch.arange(n_soc, dtype=torch.float32) / self.capacity
        S = soc[:, None] * W1[0]  # (n_soc, H1): per-SOC part of layer 1
        T, H1 = A.shape
        out = torch.empty(T, n_soc)
        for i in range(0, T, self.chunk):
            h = (A[i : i + self.chunk, None, :] + S).clamp_(min=0).view(-1, H1)
            for W, b in lin[1:-1]:
                h = torch.addmm(b, h, W).clamp_(min=0)
            W, b = lin[-1]
            out[i : i + self.chunk] = torch.addmm(b, h, W).view(-1, n_soc)
        return out.numpy()

    @torch.no_grad()
    def logits_of(self, features: np.ndarray) -> np.ndarray:
        """``(N,) float32`` logits of observed feature rows (the world's ``features``: SOC, the 12
        scene features, the timeline's extras; ``rich``: then the 5 rich columns), computed exactly
        as :meth:`logits` computes each table entry (a per-step part, a per-SOC part, then the
        rest of the net)."""
        with torch_threads(self.threads):
            f = torch.from_numpy(np.ascontiguousarray(features, dtype=np.float32))
            steps = torch.cat([f[:, 1:7], f[:, 13:]], dim=1) if self.features == "presence" else f[:, 1:]
            lin = [(m.weight.detach().float().T.contiguous(), m.bias.detach().float()) for m in self._lin]
            W1, b1 = lin[0]
            h = (torch.addmm(b1, steps, W1[1:]) + f[:, :1] * W1[0]).clamp_(min=0)
            for W, b in lin[1:-1]:
                h = torch.addmm(b, h, W).clamp_(min=0)
            W, b = lin[-1]
            return torch.addmm(b, h, W)[:, 0].numpy()

    def bind(self, days) -> None:
        if days[0].battery.capacity != self.capacity:
            raise ValueError(f"this BC model was trained for capacity {self.capacity}, the day's battery has {days[0].battery.capacity}")
        T = max(d.T for d in days) + 1
        self._thr = np.full((len(days), T), np.inf, dtype=np.float32)
        # the rich columns of every (day, t), gathered by act (past the end: none within H)
        self._rich = stacked_rich([d.tables for d in days], T) if self.features == "rich" else None
        for i, d in enumerate(days):
            if self.stochastic:
                u = _uniforms(self.eval_seed, d.day_seed, d.T)
                with np.errstate(divide="ignore"):
                    self._thr[i, : d.T] = (np.log(u) - np.log1p(-u)).astype(np.float32)

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        f = obs["features"]
        if self._rich is not None:
            f = np.concatenate([f, self._rich[obs["day"], obs["t"]]], axis=1)
        z = self.logits_of(f)
        if not self.stochastic:
            return (z >= 0).astype(np.int64)
        return (z > self._thr[obs["day"], obs["t"]]).astype(np.int64)

    def probabilities(self, day: DayInput, n_soc: int) -> np.ndarray:
        """``(T, n_soc) float32``: ``p(sample)`` at every state."""
        z = self.logits(day, n_soc)
        return (1.0 / (1.0 + np.exp(-z))).astype(np.float32)

    def action_table(self, day: DayInput) -> np.ndarray:
        if day.battery.capacity != self.capacity:
            raise ValueError(f"this BC model was trained for capacity {self.capacity}, the day's battery has {day.battery.capacity}")
        return self.table_from_logits(self.logits(day, day.battery.n_soc), day.day_seed, self.stochastic)

    def table_from_logits(self, z: np.ndarray, day_seed: int, stochastic: bool) -> np.ndarray:
        """Action table ``(T, n_soc) int8`` from logits ``z``: ``u[t] < p`` or ``p >= 0.5``."""
        if not stochastic:
            return (z >= 0).astype(np.int8)
        u = _uniforms(self.eval_seed, day_seed, z.shape[0])
        with np.errstate(divide="ignore"):
            thr = (np.log(u) - np.log1p(-u)).astype(np.float32)  # u < sigmoid(z)  <=>  logit(u) < z
        return (z > thr[:, None]).astype(np.int8)

    def save(self, path: str | Path) -> None:
        """Write a torch file: weights, widths, features, acting mode, seed."""
        hidden = [m.out_features for m in self._lin[:-1]]
        blob = {"method": "bc", "state_dict": self.net.state_dict(), "n_in": self._lin[0].in_features, "hidden": hidden,
                "features": self.features, "stochastic": self.stochastic, "eval_seed": self.eval_seed,
                "capacity": self.capacity, "meta": self.meta, "variant": self.variant}
        write_model(blob, path)

    @classmethod
    def load(cls, path: str | Path, stochastic: bool | None = None) -> "BCPlanner":
        """Read a file written by :meth:`save`; ``ValueError`` (one line) for anything else."""

        def build(blob: dict) -> "BCPlanner":
            variant = str(blob.get("variant", "base"))
            if "base" not in variants.get(variant).lineage():
                raise ValueError(f"this model plays the {variant!r} variant (a network of another input)")
            net = make_mlp(int(blob["n_in"]), blob["hidden"])
            net.load_state_dict(blob["state_dict"])
            st = blob["stochastic"] if stochastic is None else stochastic
            return cls(net, blob["features"], st, blob["eval_seed"], blob["capacity"], meta=blob.get("meta"), variant=variant)

        return read_model(path, ("bc",), "BC", build)


@register_learned("bc")
def _load_bc(path: Path) -> Planner:
    return BCPlanner.load(path)


BC_PARAMS: dict[str, Field] = {
    "fraction": Field(float, 0.01, min=0.0, max=1.0, doc="ε: probability of keeping a (t, SOC) state"),
    "balance": Field(bool, True, doc="balance demonstrations across the three classes"),
    "ties": Field(str, "soft", choices=("off", "sample", "soft", "drop"), doc="expert label where both actions are optimal"),
    "weighting": Field(str, "none", choices=("none", "regret"), doc="loss weight per demonstration: 1, or |D(t,s,1) - D(t,s,0)|"),
    "features": Field(str, "default", choices=tuple(FEATURE_SETS), doc="feature set: default (13), presence (7), rich (18)"),
    "hidden": Field(list, list(TABLE1_HIDDEN), item=int, min=1, doc="hidden widths (Table 1: 32, 16, 8, 4)"),
    "lr": Field(float, 1e-3, min=0.0, doc="Adam learning rate"),
    "lr_schedule": LR_SCHEDULE,
    "weight_decay": Field(float, 0.0, min=0.0, doc="Adam weight decay"),
    "init": Field(str, "he", choices=("he", "torch"), doc="weight initialisation (he: ReLU init; torch: PyTorch default)"),
    "batch_size": Field(int, 512, min=1, doc="minibatch size"),
    "epochs": Field(int, 10, min=1, doc="passes over the demonstrations"),
    "stochastic": Field(bool, True, doc="act a ~ Bernoulli(p) (paper) or p >= 0.5"),
    "eval_seed": Field(int, 0, doc="key of the per-step uniforms of stochastic acting"),
    "threads": Field(int, 1, nullable=True, min=1, doc="torch threads for training and inference (null: torch's default)"),
    "states_per_step": Field(int, 64, min=1, doc="slew variant: demonstration states (SOC, cell) per kept step"),
    "slew_hidden": Field(list, [64, 64], item=int, min=1, doc="slew variant: hidden widths of the MLP (2 M logits out)"),
    "slew_steps": Field(int, None, nullable=True, min=1,
                        doc="slew variant: kept steps over all the training days (each day's share the same; "
                            "replaces fraction; null: fraction)"),
    "slew_window": Field(bool, False, doc="slew variant: also read a one-hot of the cell and the cells' class window "
                                          "(the world's cell_window observation)"),
}


class BCLearner(DemonstrationMinibatches, Learner):
    """Algorithm 4 under the trainer loop: the data source is the demonstration set, in minibatches."""

    name = "bc"
    model_suffix = ".pt"

    def __init__(self, params: dict, ctx: TrainContext):
        p = self.p = dict(params)
        hidden = p["hidden"]
        if not hidden or not all(isinstance(h, int) and not isinstance(h, bool) and h > 0 for h in hidden):
            raise ValueError(f"bc.params.hidden: expected a non-empty list of positive ints, got {hidden!r}")
        if p["features"] == "rich" and "timeline" not in variants.of(ctx.variant).provides:
            raise ValueError(f"bc: the rich look-ahead columns need a variant whose agent state is (t, SOC), not "
                             f"{ctx.variant.variant} (take features: default)")
        self.battery = ctx.battery
        self.ctx = ctx
        t0 = time.perf_counter()
        self.X, self.y, self.stats = self._dataset(ctx)
        self.dataset_s = time.perf_counter() - t0
        if self.X.shape[0] == 0:
            raise ValueError("bc: the demonstration set is empty (fraction too small or no reachable targets)")
        with torch.random.fork_rng(devices=[]):  # a net born dead on the demonstrations is drawn again
            torch.manual_seed(ctx.seed)
            for draw in range(1, INIT_DRAWS + 1):
                self.net = make_mlp(self.X.shape[1], hidden, p["init"])
                if dead_layer(self.net, self.X) is None:
                    break
            else:
                raise ValueError(f"bc: each of {INIT_DRAWS} initial nets has a hidden layer with no unit active on "
                                 f"the demonstrations; widen params.hidden (now {hidden})")
        self.stats["init_draws"] = draw
        self.opt = torch.optim.Adam(self.net.parameters(), lr=p["lr"], weight_decay=p["weight_decay"])
        self.loss_fn = nn.BCEWithLogitsLoss()
        self._plan_minibatches(self.X.shape[0])

    def _dataset(self, ctx: TrainContext):
        p, b = self.p, ctx.battery
        rng = np.random.default_rng([ctx.seed, 0xB0C])
        Xs, ys, ws = [], [], []
        counts = np.zeros(3, dtype=np.int64)
        total_states = 0
        for i, d in enumerate(ctx.train_days):
            di = day_input(d, b, i, variant=ctx.variant)
            tb = di.tables
            t, s, a, reg = demonstrations(di, b, p["fraction"], p["balance"], rng, p["ties"], return_regret=True)
            f = step_features(di, p["features"])[t]
            Xs.append(np.concatenate([(s / b.capacity).astype(np.float32)[:, None], f], axis=1))
            ys.append(a.astype(np.float32))
            ws.append(reg)
            counts += np.bincount(tb.best_class["disk"][t], minlength=3)[:3]
            total_states += tb.T * b.n_soc
        X = torch.from_numpy(np.concatenate(Xs))
        y = torch.from_numpy(np.concatenate(ys))
        w = np.concatenate(ws)
        self.w = torch.from_numpy(w / max(float(w.mean()), 1e-12)) if p["weighting"] == "regret" else None
        stats = {"demonstrations": int(X.shape[0]), "share_of_states": float(X.shape[0] / max(total_states, 1)),
                 "per_class": counts.tolist(), "share_sample": float(y.mean()) if len(y) else 0.0}
        return X, y, stats

    def update(self, batch) -> dict:
        idx = batch["idx"]
        self.net.train()
        with torch_threads(self.p["threads"]):
            logit = self.net(self.X[idx]).squeeze(-1)
            if self.w is None:
                loss = self.loss_fn(logit, self.y[idx])
            else:
                loss = nn.functional.binary_cross_entropy_with_logits(logit, self.y[idx], weight=self.w[idx])
            self.opt.zero_grad(set_to_none=True)
            loss.backward()
            self.opt.step()
        self.pos = batch["unit"] + 1
        with torch.no_grad():
            acc = ((logit >= 0).float() == (self.y[idx] >= 0.5).float()).float().mean()
        return {"epoch": batch["epoch"], "loss": float(loss.detach()), "accuracy": float(acc)}

    def planner(self) -> BCPlanner:
        net = copy.deepcopy(self.net).eval()
        return BCPlanner(net, self.p["features"], self.p["stochastic"], self.p["eval_seed"], self.battery.capacity,
                         meta={**self.p, "pos": self.pos, **self.stats}, threads=self.p["threads"],
                         variant=self.ctx.variant.variant)

    def summary(self) -> dict:
        return {**self.stats, "dataset_s": round(self.dataset_s, 3), "epochs": self.p["epochs"],
                "minibatches_per_epoch": self.per_epoch}


@register_learner("bc", params=BC_PARAMS, cost=4, curves=True, display="Behavioural Cloning")
def _make_bc(params: dict, ctx: TrainContext) -> Learner:
    return BCLearner(params, ctx)
