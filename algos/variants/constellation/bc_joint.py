"""Behavioural cloning of the oracle's joint plan: the formation's shared actor (docs/constellation.md).

The demonstrations come from the constellation oracle: its best joint plan of each training day
(the lower bound's plan, an action table over ``(global step, SOC)`` per satellite) is replayed
through the world, and each satellite's ``("agents", "observation")`` is recorded where it may
sample, labelled with the plan's action. Each recorded step is also copied at other SOC values
(the observation's first column), labelled by the plan's table at that SOC, as the base problem's
BC reads the DP table at every SOC. ``features: rich`` appends the 5 rich look-ahead columns of
the satellite's own track (:class:`~dtlab.algos.variants.constellation.mappo.RichColumns`) to each
observation. The network is IPPO's shared actor (torchrl ``MultiAgentMLP``, ``nn.Tanh``), so the
planner, the model file and the export are IPPO's.
"""

from __future__ import annotations

import copy
import time

import numpy as np
import torch
from torch import nn

from dtlab.algos.base import Learner, TrainContext
from dtlab.algos.minibatches import LR_SCHEDULE, DemonstrationMinibatches
from dtlab.algos.registry import register_learned, register_learner
from dtlab.algos.schema import Field
from dtlab.algos.threads import torch_threads
from dtlab.algos.variants.constellation.mappo import MAPPOPlanner, RichColumns, _policy_net, actor_arch
from dtlab.algos.variants.constellation.planners import SequentialDPPlanner, day_plans

NAME = "bc_joint"
#: off-labelled states are recorded at this share of the sampled ones' rate (then balanced to their count)
OFF_RECORD_RATE = 0.5

PARAMS: dict[str, Field] = {
    "features": Field(str, "default", choices=("default", "rich"),
                      doc="actor input: the world's 16-float observation, or it and the 5 rich look-ahead columns"),
    "hidden": Field(int, 64, min=1, doc="width of the hidden layers (IPPO's actor)"),
    "depth": Field(int, 2, min=1, doc="hidden layers"),
    "fraction": Field(float, 0.2, above=0.0, max=1.0,
                      doc="share of the sample-labelled states kept; as many off-labelled ones are drawn (balanced)"),
    "soc_copies": Field(int, 2, min=0, doc="copies of each recorded step at a uniformly drawn SOC, labelled by the "
                                           "plan's table at that SOC"),
    "lr": Field(float, 2e-3, above=0.0),
    "lr_schedule": LR_SCHEDULE,
    "batch_size": Field(int, 2048, min=1),
    "epochs": Field(int, 200, min=1, doc="upper bound; trainer.max_iterations stops a run first"),
    "threads": Field(int, 1, nullable=True, min=1),
}


class _Recorder(SequentialDPPlanner):
    """The oracle's plan, played through the world, keeping a random share of the states it acts in."""

    observations = ("soc_level", "observation", "action_mask")

    def __init__(self, fraction: float, copies: int, min_soc: int, capacity: int, rng: np.random.Generator,
                 rich: bool = False):
        self.fraction, self.copies, self.min_soc, self.capacity, self.rng = fraction, copies, min_soc, capacity, rng
        self.rich = rich
        if rich:
            self.observations = (*self.observations, "local_t")
        self._rich: RichColumns | None = None
        self.X: list[np.ndarray] = []
        self.y: list[np.ndarray] = []

    def bind(self, days) -> None:
        super().bind(days)
        self._rich = RichColumns(days) if self.rich else None

    def plans(self, day):
        return day_plans(day)  # a training day's upper bound is never read

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        a = super().act(obs)
        o, allowed, P = obs["observation"], obs["action_mask"][..., 1], self._bound_plans
        if self._rich is not None:
            o = self._rich.append(o, obs["day"], obs["local_t"])
        B, N = a.shape
        self._keep(o, a, allowed)
        for _ in range(self.copies):  # the same step at another SOC, labelled by the plan's table there
            s = self.rng.integers(0, self.capacity + 1, size=(B, N))
            o2 = o.copy()
            o2[..., 0] = s / self.capacity
            lab = P[obs["day"][:, None], np.arange(N)[None, :], obs["t"][:, None], s]
            self._keep(o2, lab, s >= self.min_soc)
        return a

    def _keep(self, o: np.ndarray, label: np.ndarray, allowed: np.ndarray) -> None:
        u = self.rng.random(label.shape)
        keep = allowed & (u < np.where(label > 0, self.fraction, self.fraction * OFF_RECORD_RATE))
        if keep.any():
            self.X.append(o[keep].astype(np.float32))
            self.y.append((label[keep] > 0).astype(np.int64))


def joint_demonstrations(ctx: TrainContext, fraction: float, copies: int, seed: int, rich: bool = False):
    """``(X (M, n_obs) float32, y (M,) int64, stats)``: balanced demonstrations of the oracle's joint
    plan on the training days (module docstring; ``rich``: with the rich columns, ``n_obs`` 21)."""
    from dtlab.algos.evaluate import day_input, rollout
    from dtlab.envs.features import N_RICH
    from dtlab.envs.variants.constellation import N_OBS

    b = ctx.battery
    rng = np.random.default_rng([seed, 0xB0C, 2])
    days = [day_input(d, b, i, with_scene=True, variant=ctx.variant) for i, d in enumerate(ctx.train_days)]
    rec = _Recorder(fraction, copies, b.min_soc, b.capacity, rng, rich)
    before = [set(d.tables._cache) for d in days]
    try:
        oracle = rollout(rec, days)
    finally:  # the training days' formations and plans are not needed again (GBs over a benchmark's days)
        for d, keys in zip(days, before):
            for k in set(d.tables._cache) - keys:
                del d.tables._cache[k]
    X = np.concatenate(rec.X) if rec.X else np.zeros((0, N_OBS + (N_RICH if rich else 0)), np.float32)
    y = np.concatenate(rec.y) if rec.y else np.zeros(0, np.int64)
    on, off = np.flatnonzero(y == 1), np.flatnonzero(y == 0)
    if len(off) > len(on):  # balanced: as many off-labelled states as sampled ones
        off = rng.choice(off, len(on), replace=False)
    sel = np.sort(np.concatenate([on, off]))
    stats = {"demonstrations": int(len(sel)), "share_sample": float(y[sel].mean()) if len(sel) else 0.0,
             "oracle_train_total": float(sum(t for t, _m, _c in oracle))}
    return X[sel], y[sel], stats


def clone_loss(net: nn.Module, X: torch.Tensor, y: torch.Tensor, n_agents: int) -> tuple[torch.Tensor, torch.Tensor]:
    """``(cross-entropy, logits (M, 2))`` of the shared actor on demonstrations ``X (M, n_obs)``:
    each one in the first agent's slot of the ``(M, n_agents, n_obs)`` input it reads."""
    logits = net(X.unsqueeze(1).expand(-1, n_agents, -1))[:, 0]
    return nn.functional.cross_entropy(logits, y), logits


def pretrain_actor(net: nn.Module, ctx: TrainContext, n_agents: int, steps: int, fraction: float, lr: float,
                   batch_size: int = 2048, rich: bool = False) -> dict:
    """Clone the oracle's joint plan into IPPO / MAPPO's actor ``net`` before PPO (``bc_pretrain``):
    ``steps`` Adam minibatches on :func:`joint_demonstrations` of the training days, seeded by the run."""
    X, y, stats = joint_demonstrations(ctx, fraction, 2, int(ctx.seed), rich=rich)
    if len(y) == 0:
        raise ValueError("bc_pretrain: the demonstration set is empty (bc_fraction too small, or the oracle never samples)")
    X, y = torch.from_numpy(X), torch.from_numpy(y)
    opt = torch.optim.Adam(net.parameters(), lr=lr)
    g = torch.Generator().manual_seed(int(ctx.seed) * 1_000_003 + 7)
    for _ in range(steps):
        idx = torch.randint(0, len(y), (min(batch_size, len(y)),), generator=g)
        loss, _ = clone_loss(net, X[idx], y[idx], n_agents)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
    return {**stats, "bc_final_loss": float(loss.detach())}


class JointBCLearner(DemonstrationMinibatches, Learner):
    """BC of the oracle's joint plan under the trainer loop: minibatches over the demonstrations."""

    name = NAME
    model_suffix = ".pt"

    def __init__(self, params: dict, ctx: TrainContext):
        self.p, self.ctx, self.battery = dict(params), ctx, ctx.battery
        if not ctx.train_days:
            raise ValueError(f"{NAME}: no training days")
        self.arch = actor_arch(ctx, self.p)
        n = self.arch["n_agents"]
        t0 = time.perf_counter()
        X, y, self.stats = joint_demonstrations(ctx, self.p["fraction"], self.p["soc_copies"], int(ctx.seed),
                                                rich=self.p["features"] == "rich")
        self.dataset_s = time.perf_counter() - t0
        if len(y) == 0:
            raise ValueError(f"{NAME}: the demonstration set is empty (fraction too small, or the oracle never samples)")
        self.X, self.y = torch.from_numpy(X), torch.from_numpy(y)
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(ctx.seed)
            self.net = _policy_net(self.arch["n_obs"], n, self.p["hidden"], self.p["depth"])
        self.opt = torch.optim.Adam(self.net.parameters(), lr=self.p["lr"])
        self._plan_minibatches(len(y))

    def update(self, batch) -> dict:
        idx = batch["idx"]
        n = self.arch["n_agents"]
        with torch_threads(self.p["threads"]):
            loss, logits = clone_loss(self.net, self.X[idx], self.y[idx], n)
            self.opt.zero_grad(set_to_none=True)
            loss.backward()
            self.opt.step()
        self.pos = batch["unit"] + 1
        with torch.no_grad():
            acc = (logits.argmax(-1) == self.y[idx]).float().mean()
        return {"epoch": batch["epoch"], "loss": float(loss.detach()), "accuracy": float(acc)}

    def planner(self) -> MAPPOPlanner:
        return MAPPOPlanner(self.arch, copy.deepcopy(self.net.state_dict()), NAME,
                            meta={**self.p, "seed": int(self.ctx.seed), "pos": self.pos, **self.stats})

    def summary(self) -> dict:
        return {**self.stats, "dataset_s": round(self.dataset_s, 3)}


register_learner(NAME, params=PARAMS, variant="constellation", multi_agent=True, cost=3, curves=True,
                 display="BC (joint plan)")(lambda params, ctx: JointBCLearner(params, ctx))
register_learned(NAME, variant="constellation")(lambda path: MAPPOPlanner.load(path, NAME))
