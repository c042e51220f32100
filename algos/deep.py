"""DQN and PPO on the batched torchrl env (the paper's future work), feature or image input.

Four methods, all trained by the one trainer loop (:mod:`algos.trainer`) and evaluated by the
shared replay (:mod:`algos.evaluate`):

==================  ======================================================================
method              what it is
==================  ======================================================================
``dqn_features``    double DQN, input = the 13-dim BC feature vector (env key ``features``)
``dqn_image``       double DQN, input = SOC + the lookahead class image through a small CNN
``ppo_features``    PPO (clipped objective, GAE), feature input
``ppo_image``       PPO, SOC + lookahead image
==================  ======================================================================

Data source (both)
------------------
A ``torchrl.collectors.Collector`` over the batched env of the training days
(:func:`envs.make_env` with ``days=`` the training days, ``mode="train"``): ``num_envs`` rows,
windows of ``horizon`` steps from random days and random start steps, start SOC uniform in
``0..capacity`` (``start_soc: random``, so every battery level is visited) or full. A window that
ends before its day is *truncated* (the value bootstraps from the next state); the end of a day is
*terminated*. One trainer batch = one collector batch of ``num_envs * steps_per_batch`` frames,
shape ``[num_envs, steps_per_batch]``. Rewards (1 / 10 / 100 per sample) are multiplied by
``reward_scale`` (default 0.01) before the losses; logged rewards are unscaled.

Action mask
-----------
The env's ``action_mask`` ``(B, 2) bool`` is ``[True, SOC >= min_soc]``. DQN: the
``QValueModule`` sets the Q-value of masked actions to the dtype's minimum before the argmax, and
``EGreedyModule`` draws its random actions from the mask, so a masked action is never taken; the
double-DQN target picks its next action with the same masked argmax (online network) and values it
with the target network. PPO: the actor is a ``ProbabilisticActor`` with a ``MaskedCategorical``
distribution (``mask = action_mask``), so masked actions have probability 0. Every batch logs
``masked_taken`` (count of ``action == 1`` where ``action_mask[1]`` is False); it is always 0.

DQN (torchrl ``DQNLoss(double_dqn=True, delay_value=True)``)
------------------------------------------------------------
``n_steps``-step targets ``sum_i γ^i r_{t+i} + γ^k Q_target(s_{t+k}, argmax_a' Q(s_{t+k}, a'))``
(:func:`n_step_returns` on each collector batch, then ``make_value_estimator(TD0, gamma)``, which
reads ``steps_to_next_obs``; ``n_steps: 1`` is TD(0)),
uniform ``TensorDictReplayBuffer`` on a ``LazyTensorStorage`` of ``buffer_size`` transitions
(prioritised replay is unavailable here, DESIGN 7), ``updates_per_batch`` Adam steps of
``batch_size`` transitions per collected batch (after ``learning_starts`` frames), target network
by ``SoftUpdate(tau)`` after every step or ``HardUpdate`` every ``hard_update_every`` steps.
Exploration: ``EGreedyModule`` with ε annealed linearly from ``eps_init`` to ``eps_end`` over
``eps_frames`` frames. Loss: smooth L1 (Huber) or L2.

PPO (torchrl ``ClipPPOLoss`` + ``GAE``)
---------------------------------------
Per batch: GAE(``gamma``, ``lmbda``) advantages with the critic, then ``epochs`` passes over the
batch in shuffled minibatches of ``minibatch_size``: clipped surrogate (``clip_epsilon``), critic
loss (smooth L1, ``critic_coeff``), entropy bonus (``entropy_coeff``), gradient norm clipped to
``max_grad_norm``. Actor and critic are separate networks of the same architecture.

Networks (:mod:`algos.deep_nets`)
---------------------------------
``features``: MLP on ``[SOC / capacity, 12 scene features]`` (``features: default``) or on those
plus the 5 rich look-ahead columns of :mod:`algos.deep_features` (``features: rich``, appended by
the ``RichFeatures`` env transform from ``(day, t)``) with widths ``hidden``.
``image``: the lookahead image ``(101, 201) uint8`` is pooled into per-class pixel counts on blocks
of ``block`` pixels (:func:`algos.deep_nets.pool_lookahead`, computed from ``(day, t)`` by the
torchrl transform ``PooledLookahead`` with :func:`algos.deep_features.pool_steps`, so the env never
builds the 20 kB image and the replay buffer stores ``(3, 13, 26) uint8``), a CNN (``channels``, stride 2) embeds it into ``embed`` units, and an MLP of
widths ``hidden`` reads ``[SOC / capacity, embedding]``.

Planners (evaluation)
---------------------
:class:`DeepPlanner` is the greedy policy of the Q-network (DQN) or of the actor's logits (PPO):
``action_table[t, s] = 1`` iff ``s >= min_soc`` and ``out(t, s)[1] > out(t, s)[0]`` (ties: off).
It evaluates the network on all ``T * n_soc`` states of a day: the step part (features, or the CNN
embedding of the image of step ``t``, computed once per step in chunks) is combined with all 101
SOC levels in the split first layer (:class:`algos.deep_nets.SplitHead`), so no state is
evaluated twice. Image planners rebuild the exact env image of every step from the scene
(``needs_scene = True``).

Seeds
-----
``seed`` (the trainer's) seeds the network initialisation (``torch.manual_seed`` inside a forked
RNG), the env generator (``seed * 7919 + pos`` at each start of :meth:`batches`) and the torch RNG
of exploration / minibatch shuffling. On CPU the same config and seed give the same model.
Resume restores networks, optimiser, target network, replay buffer, ε schedule and position; the
collector restarts with envs seeded from the position (so a resumed run is deterministic too, but
its env draws differ from those of an uninterrupted run).
"""

from __future__ import annotations

import copy
import math
import time
from abc import abstractmethod
from pathlib import Path

import numpy as np
import torch
from torch import nn

from algos.base import DayInput, Planner
from algos.deep_features import FEATURE_SETS, N_RICH, n_features, pool_rich_table, pool_steps, step_features
from algos.deep_nets import build_net, pooled_shape
from algos.model_file import read_model, write_model
from algos.registry import register_learned
from algos.trainer import Field, Learner, TrainContext, day_input, register_learner
from envs.battery import Battery

METHODS = ("dqn_features", "dqn_image", "ppo_features", "ppo_image")
INPUTS = ("features", "image")
IMAGE_SHAPE = (101, 201)  # (R_L + 1, 2 R_L + 1) with the default geometry
POOLED_KEY = "lookahead_pooled"


# ----------------------------------------------------------------------------------------------
# observation plumbing
# ----------------------------------------------------------------------------------------------
def _gather_transforms(pool, inp: str, feature_set: str, block):
    """torchrl transforms that add the per-day observation tables gathered by ``(day, t)``.

    ``image``: ``PooledLookahead`` writes ``lookahead_pooled (B, 3, gh, gw) uint8`` (exactly
    ``pool_lookahead`` of the env's ``lookahead`` image, computed from the pool's class rows by
    :func:`algos.deep_features.pool_steps`, so the env never builds the 20 kB image).
    ``features: rich``: ``RichFeatures`` appends the 5 rich columns to ``features`` (13 -> 18).
    """
    from torchrl.data import Bounded, Unbounded
    from torchrl.envs.transforms import Transform

    class PooledLookahead(Transform):
        """``(day, t) -> lookahead_pooled``: the pooled lookahead image of the step."""

        def __init__(self):
            super().__init__(in_keys=["day", "t"], out_keys=[POOLED_KEY])
            self.rows = pool.image_rows()
            self.stride = int(pool.image_stride)
            self.radius = int(pool.geometry.lookahead_radius)
            self.block = tuple(int(b) for b in block)

        def _call(self, td):
            base = (td["day"] * self.stride + td["t"]).reshape(-1).numpy()
            out = pool_steps(self.rows, base, self.radius, self.block)
            td.set(POOLED_KEY, torch.from_numpy(out).view(*td["t"].shape, *out.shape[1:]))
            return td

        def _reset(self, tensordict, tensordict_reset):
            return self._call(tensordict_reset)

        def transform_observation_spec(self, observation_spec):
            spec = observation_spec["t"]
            shp = pooled_shape(pool.image_shape, self.block)
            observation_spec[POOLED_KEY] = Bounded(0, self.block[0] * self.block[1], shape=(*spec.shape, *shp),
                                                   dtype=torch.uint8, device=spec.device)
            return observation_spec

    class RichFeatures(Transform):
        """``(features, day, t) -> features``: the 13 BC features + the 5 rich columns of the step."""

        def __init__(self):
            super().__init__(in_keys=["features", "day", "t"], out_keys=["features"])
            self.table = torch.from_numpy(pool_rich_table(pool))
            self.stride = int(pool.stride)

        def _call(self, td):
            f = td["features"]
            if f.shape[-1] == 13:
                idx = (td["day"] * self.stride + td["t"]).reshape(-1)
                extra = self.table.index_select(0, idx).view(*f.shape[:-1], N_RICH)
                td.set("features", torch.cat([f, extra], dim=-1))
            return td

        def _reset(self, tensordict, tensordict_reset):
            return self._call(tensordict_reset)

        def transform_observation_spec(self, observation_spec):
            spec = observation_spec["features"]
            observation_spec["features"] = Unbounded(shape=(*spec.shape[:-1], 13 + N_RICH), dtype=spec.dtype,
                                                     device=spec.device)
            return observation_spec

    out = []
    if inp == "image":
        out.append(PooledLookahead())
    elif feature_set == "rich":
        out.append(RichFeatures())
    return out


def _scenario_of(days) -> str:
    from envs.scene import Scene

    for d in days:
        sc = d if isinstance(d, Scene) else d[0] if isinstance(d, tuple) else getattr(d, "scene", None) if isinstance(d, DayInput) else None
        if isinstance(sc, Scene):
            return sc.scenario
        name = str(getattr(d, "name", ""))
        if name.startswith("storm"):
            return "storm"
    return "cloud"


def _env_days(days, need_scene: bool) -> list:
    """Days in a form :func:`envs.make_env` accepts: benchmark ``Day`` / ``Scene`` / ``SceneTables`` /
    ``(Scene, SceneTables)`` pass unchanged; a :class:`DayInput` becomes ``(scene, tables)`` (or its
    tables when it has no scene and the input needs none)."""
    out = []
    for d in days:
        if isinstance(d, DayInput):
            if d.scene is None and need_scene:
                raise ValueError(f"day {d.name!r}: image input needs the scene pixels (DayInput.scene is None)")
            out.append((d.scene, d.tables) if d.scene is not None else d.tables)
        else:
            out.append(d)
    return out


def make_train_env(days, inp: str, num_envs: int, horizon, start_soc, battery: Battery, seed: int, block=(8, 8),
                   feature_set: str = "default"):
    """The batched training env of ``days`` for input ``inp`` (``features`` | ``image``).

    Observations: ``features`` (13, or 18 with ``feature_set="rich"``) + ``action_mask`` (feature
    input) or ``soc`` + ``lookahead_pooled`` + ``action_mask`` (image input), plus the env's
    ``day`` and ``t`` (the transforms of :func:`_gather_transforms` read them). ``horizon``
    longer than the shortest day is cut to it.
    """
    from envs import make_env

    obs = ("features", "action_mask", "day", "t") if inp == "features" else ("soc", "action_mask", "day", "t")
    shortest = min(day_input(d, battery, i).tables.T for i, d in enumerate(days))
    h = None if horizon is None else min(int(horizon), shortest)
    env = make_env(_scenario_of(days), batch_size=num_envs, days=_env_days(days, inp == "image"), mode="train", horizon=h,
                   start_soc=start_soc, observations=obs, battery=battery, seed=int(seed), check_actions=False)
    tfs = _gather_transforms(env.pool, inp, feature_set, block)
    if tfs:
        from torchrl.envs import Compose, TransformedEnv

        env = TransformedEnv(env, Compose(*tfs))
    return env


def in_keys_of(inp: str) -> list[str]:
    """Tensordict keys the network reads."""
    return ["features"] if inp == "features" else ["soc", POOLED_KEY]


def day_pooled_images(day: DayInput, block, chunk: int = 4096) -> torch.Tensor:
    """``(T, 3, gh, gw) uint8``: the pooled lookahead image of every step of a day.

    Each image is exactly ``pool_lookahead`` of the env's ``lookahead`` observation at that step
    (rebuilt from the scene's class rows, :meth:`envs.make.ScenePool.image_rows`, disk mask
    applied) computed without building the image (:func:`algos.deep_features.pool_steps`).
    """
    from envs.make import build_pool

    if day.scene is None:
        raise ValueError(f"day {day.name!r}: image-input planners need the scene pixels (DayInput.scene)")
    pool = build_pool([(day.scene, day.tables)], "disk")
    rows = pool.image_rows()
    return torch.from_numpy(pool_steps(rows, np.arange(day.tables.T), pool.geometry.lookahead_radius, block))


# ----------------------------------------------------------------------------------------------
# planner
# ----------------------------------------------------------------------------------------------
class DeepPlanner(Planner):
    """Greedy masked policy of a DQN Q-network or a PPO actor (see the module docstring).

    Args:
        arch: the network description (:func:`algos.deep_nets.build_net`), with ``block`` for images.
        state_dict: the network's parameters.
        name: method name (one of :data:`METHODS`).
        capacity, min_soc: the battery it was trained for.
        meta: training facts stored in the model file.
    """

    capability = "disk"

    def __init__(self, arch: dict, state_dict: dict, name: str, capacity: int = 100, min_soc: int = 5,
                 meta: dict | None = None, chunk: int = 64):
        self.arch = dict(arch)
        self.net = build_net(self.arch)
        self.net.load_state_dict(state_dict)
        self.net.eval()
        self.name = name
        self.capacity, self.min_soc = int(capacity), int(min_soc)
        self.meta = dict(meta or {})
        self.chunk = int(chunk)
        self.needs_scene = self.arch["input"] == "image"

    @torch.no_grad()
    def step_embeddings(self, day: DayInput) -> torch.Tensor:
        """``(T, E) float32``: the SOC-free part of the input of every step."""
        if self.arch["input"] == "features":
            return torch.from_numpy(step_features(day.tables, self.arch.get("features", "default")))
        pooled = day_pooled_images(day, self.arch["block"])
        return torch.cat([self.net.embed(pooled[i : i + 1024]) for i in range(0, pooled.shape[0], 1024)])

    @torch.no_grad()
    def outputs(self, day: DayInput) -> torch.Tensor:
        """``(T, n_soc, 2) float32``: Q-values (DQN) or logits (PPO) at every ``(t, SOC)``."""
        soc = torch.arange(day.battery.n_soc, dtype=torch.float32) / self.capacity
        return self.net.head.table(self.step_embeddings(day), soc, self.chunk)

    def action_table(self, day: DayInput) -> np.ndarray:
        b = day.battery
        if b.capacity != self.capacity or b.min_soc != self.min_soc:
            raise ValueError(f"this {self.name} model was trained for capacity {self.capacity} / min_soc {self.min_soc}; "
                             f"the day's battery has {b.capacity} / {b.min_soc}")
        out = self.outputs(day)
        act = out[..., 1] > out[..., 0]
        act[:, : b.min_soc] = False  # the mask: sampling needs SOC >= min_soc
        return act.numpy().astype(np.int8)

    def save(self, path: str | Path) -> None:
        """Write a torch file: method, architecture, weights, battery, training metadata."""
        blob = {"method": self.name, "arch": self.arch, "state_dict": self.net.state_dict(), "capacity": self.capacity,
                "min_soc": self.min_soc, "meta": self.meta}
        write_model(blob, path)

    @classmethod
    def load(cls, path: str | Path, expect: str | None = None) -> "DeepPlanner":
        """Read a file written by :meth:`save`; ``ValueError`` (one line) for anything else."""
        planner = read_model(
            path, METHODS, "DQN/PPO",
            lambda b: cls(b["arch"], b["state_dict"], b["method"], b["capacity"], b["min_soc"], b["meta"]),
        )
        if expect is not None and planner.name != expect:
            raise ValueError(f"{path}: model file is for method {planner.name!r}, not {expect!r}")
        return planner


def _loader(method: str):
    def load(path: Path) -> Planner:
        return DeepPlanner.load(path, expect=method)

    return load


for _m in METHODS:
    register_learned(_m)(_loader(_m))


# ----------------------------------------------------------------------------------------------
# learners
# ----------------------------------------------------------------------------------------------
COMMON_PARAMS: dict[str, Field] = {
    "hidden": Field(list, [32, 32], doc="hidden widths of the MLP head"),
    "features": Field(str, "default", choices=FEATURE_SETS,
                      doc="feature input: 'default' (13 BC features) or 'rich' (+5, algos.deep_features)"),
    "channels": Field(list, [16, 32], doc="image input: CNN channels (3x3, stride 2)"),
    "embed": Field(int, 64, min=1, doc="image input: CNN embedding width"),
    "encoder": Field(str, "conv", choices=("conv", "linear"),
                     doc="image input: 'conv' (channels, stride 2) or 'linear' (flattened fractions -> embed)"),
    "pixels": Field(str, "fraction", choices=("fraction", "presence", "both"),
                    doc="image input per block: class fraction, class presence (count > 0) or both"),
    "block": Field(list, [8, 8], doc="image input: pooling block (rows, columns) in pixels"),
    "num_envs": Field(int, 32, min=1, doc="env rows B stepped together"),
    "steps_per_batch": Field(int, 64, min=1, doc="env steps per collected batch (B * this frames)"),
    "horizon": Field(int, 2000, nullable=True, min=1, doc="window length of a training episode (null: whole days)"),
    "start_soc": Field(str, "random", choices=("random", "full"), doc="start SOC of a training episode"),
    "gamma": Field(float, 0.995, min=0.0, max=1.0, doc="discount per step"),
    "lr": Field(float, 1e-3, min=0.0, doc="Adam learning rate"),
    "reward_scale": Field(float, 0.01, min=0.0, doc="rewards are multiplied by this before the loss"),
    "max_grad_norm": Field(float, 10.0, min=0.0, doc="gradient norm clip"),
    "threads": Field(int, 1, nullable=True, min=1, doc="torch CPU threads while training (null: leave torch's setting)"),
}

DQN_PARAMS: dict[str, Field] = {
    **COMMON_PARAMS,
    "batch_size": Field(int, 256, min=1, doc="replay minibatch size"),
    "updates_per_batch": Field(int, 8, min=1, doc="gradient steps per collected batch"),
    "buffer_size": Field(int, 100_000, min=1, doc="replay capacity in transitions"),
    "learning_starts": Field(int, 4096, min=0, doc="frames collected before the first update"),
    "eps_init": Field(float, 1.0, min=0.0, max=1.0, doc="ε at the start"),
    "eps_end": Field(float, 0.05, min=0.0, max=1.0, doc="ε after eps_frames"),
    "eps_frames": Field(int, 100_000, min=1, doc="frames of the linear ε annealing"),
    "target_update": Field(str, "soft", choices=("soft", "hard"), doc="SoftUpdate (tau) or HardUpdate"),
    "tau": Field(float, 0.005, min=0.0, max=1.0, doc="soft update rate (1 - torchrl's eps)"),
    "hard_update_every": Field(int, 500, min=1, doc="gradient steps between hard target updates"),
    "loss": Field(str, "smooth_l1", choices=("smooth_l1", "l2"), doc="TD loss"),
    "n_steps": Field(int, 1, min=1, doc="n-step returns (1 = TD(0)); windows stop at done and at the batch end"),
}

PPO_PARAMS: dict[str, Field] = {
    **COMMON_PARAMS,
    "lmbda": Field(float, 0.95, min=0.0, max=1.0, doc="GAE λ"),
    "clip_epsilon": Field(float, 0.2, min=0.0, doc="PPO clip range"),
    "entropy_coeff": Field(float, 0.01, min=0.0, doc="entropy bonus weight"),
    "critic_coeff": Field(float, 0.5, min=0.0, doc="critic loss weight"),
    "epochs": Field(int, 4, min=1, doc="passes over each collected batch"),
    "minibatch_size": Field(int, 1024, min=1, doc="PPO minibatch size"),
    "normalize_advantage": Field(bool, True, doc="normalise advantages per minibatch"),
    "init_sample_prob": Field(float, None, nullable=True, min=1e-4, max=1 - 1e-4,
                              doc="initial policy: P(sample) everywhere (small last layer); null: default init"),
}


def _int_list(p: dict, key: str, method: str, n: int | None = None) -> list[int]:
    v = p[key]
    if not isinstance(v, list) or not v or not all(isinstance(x, int) and not isinstance(x, bool) and x > 0 for x in v) \
            or (n is not None and len(v) != n):
        want = f"{n} " if n else "a non-empty list of "
        raise ValueError(f"{method}.params.{key}: expected {want}positive ints, got {v!r}")
    return [int(x) for x in v]


class _DeepLearner(Learner):
    """Shared plumbing: architecture, collector data source, seeds, planner snapshots."""

    model_suffix = ".pt"
    algo = ""

    def __init__(self, name: str, params: dict, ctx: TrainContext):
        self.name = name
        self.inp = name.split("_", 1)[1]
        self.p = p = dict(params)
        self.ctx, self.battery = ctx, ctx.battery
        if not ctx.train_days:
            raise ValueError(f"{name}: no training days")
        hidden = _int_list(p, "hidden", name)
        self.arch: dict = {"input": self.inp, "hidden": hidden, "n_out": 2}
        if self.inp == "image":
            block = _int_list(p, "block", name, 2)
            self.arch.update(block=block, block_area=block[0] * block[1], pooled=list(pooled_shape(IMAGE_SHAPE, block)),
                             channels=_int_list(p, "channels", name), embed=int(p["embed"]), encoder=p["encoder"],
                             pixels=p["pixels"])
        else:
            self.arch.update(features=p["features"], n_features=n_features(p["features"]))
        self.pos = 0  # collector batches consumed
        self.frames_seen = 0
        self._collector = None
        self._threads_before: int | None = None
        self._build()

    # -- implemented by DQNLearner / PPOLearner --
    @abstractmethod
    def _build(self) -> None:
        """Create the networks, loss, optimiser (and replay buffer) from ``self.p`` / ``self.arch``."""

    @abstractmethod
    def _policy(self):
        """The exploration policy the collector runs (a TensorDictModule writing ``action``)."""

    @abstractmethod
    def _greedy_net(self) -> nn.Module:
        """The network whose two outputs rank off / sample for the greedy planner."""

    # -- data source --
    def batches(self):
        from torchrl.collectors import Collector

        self.close()
        if self.p["threads"] is not None:
            self._threads_before = torch.get_num_threads()
            torch.set_num_threads(self.p["threads"])
        seed = int(self.ctx.seed) * 7919 + self.pos
        torch.manual_seed(seed)
        env = make_train_env(self.ctx.train_days, self.inp, self.p["num_envs"], self.p["horizon"],
                             "random" if self.p["start_soc"] == "random" else None, self.battery, seed,
                             self.arch.get("block", (8, 8)), self.p["features"])
        fpb = self.p["num_envs"] * self.p["steps_per_batch"]
        self._collector = Collector(env, self._policy(), frames_per_batch=fpb, total_frames=-1, device="cpu",
                                    auto_register_policy_transforms=False)
        for batch in self._collector:
            yield batch

    def close(self) -> None:
        if self._collector is not None:
            try:
                self._collector.shutdown()
            finally:
                self._collector = None
        if self._threads_before is not None:
            torch.set_num_threads(self._threads_before)
            self._threads_before = None

    def frames(self, batch) -> int:
        return int(batch.numel())

    def _batch_stats(self, batch) -> dict:
        a = batch["action"].reshape(-1)
        mask = batch["action_mask"].reshape(-1, 2)
        r = batch["next", "reward"].reshape(-1)
        return {"reward_per_step": float(r.mean()), "sample_share": float(a.float().mean()),
                "masked_taken": int(((a == 1) & ~mask[:, 1]).sum())}

    # -- planner / persistence --
    def planner(self) -> DeepPlanner:
        sd = copy.deepcopy(self._greedy_net().state_dict())
        meta = {**self.p, "seed": int(self.ctx.seed), "batches": self.pos, "frames": self.frames_seen}
        return DeepPlanner(self.arch, sd, self.name, self.battery.capacity, self.battery.min_soc, meta)

    def summary(self) -> dict:
        return {"frames_collected": self.frames_seen, "batches": self.pos, "algo": self.algo, "input": self.inp}

    def _net(self, n_out: int) -> nn.Module:
        return build_net({**self.arch, "n_out": n_out})

    def _module(self, n_out: int, out_key: str):
        from tensordict.nn import TensorDictModule

        return TensorDictModule(self._net(n_out), in_keys=in_keys_of(self.inp), out_keys=[out_key])


def n_step_returns(batch, gamma: float, n: int):
    """``n``-step transitions of a collector batch ``[B, T]`` (in place of torchrl's ``MultiStep``
    postproc, which does not carry a *terminated* flag back to the earlier steps of a window).

    For each ``(b, t)``: ``k`` = the steps ``t .. t + k - 1`` up to ``n``, the first done or the
    end of the batch; ``("next", "reward")`` becomes ``sum_i gamma**i r_{t+i}``, ``("next", ...)``
    the next observation (and done / terminated flags) of step ``t + k - 1`` and
    ``steps_to_next_obs = k`` (torchrl's TD(0) estimator then discounts the bootstrap by
    ``gamma**k``). ``n = 1`` returns the batch unchanged.
    """
    if n <= 1:
        return batch
    B, T = batch.shape
    r = batch["next", "reward"].reshape(B, T)
    done = batch["next", "done"].reshape(B, T)
    ret = torch.zeros(B, T)
    last = torch.zeros(B, T, dtype=torch.int64)  # offset of the transition whose next obs we bootstrap from
    alive = torch.ones(B, T, dtype=torch.bool)
    ar = torch.arange(T)
    for k in range(n):
        idx = ar + k
        ok = alive & (idx < T)[None, :]
        idc = idx.clamp(max=T - 1)
        ret += torch.where(ok, (gamma ** k) * r[:, idc], torch.zeros(()))
        last = torch.where(ok, torch.full_like(last, k), last)
        alive = ok & ~done[:, idc]
    src = (torch.arange(B)[:, None] * T + ar[None, :] + last).reshape(-1)
    nxt = batch["next"].reshape(-1)[src].reshape(B, T)
    nxt["reward"] = ret.view(B, T, 1)
    batch["next"] = nxt
    batch["steps_to_next_obs"] = (last + 1).view(B, T, 1)
    return batch


class DQNLearner(_DeepLearner):
    """Double DQN (see the module docstring)."""

    algo = "dqn"

    def _build(self) -> None:
        from torchrl.data import Categorical, LazyTensorStorage, TensorDictReplayBuffer
        from torchrl.data.replay_buffers import RandomSampler
        from torchrl.modules import EGreedyModule, QValueActor
        from torchrl.objectives import DQNLoss, HardUpdate, SoftUpdate, ValueEstimators
        from tensordict.nn import TensorDictSequential

        p = self.p
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(self.ctx.seed)
            net = self._net(2)
        self.qnet = net
        self.actor = QValueActor(net, in_keys=in_keys_of(self.inp), spec=Categorical(2), action_space="categorical",
                                 action_mask_key="action_mask")
        self.egreedy = EGreedyModule(Categorical(2), eps_init=p["eps_init"], eps_end=p["eps_end"],
                                     annealing_num_steps=p["eps_frames"], action_mask_key="action_mask")
        self.explore = TensorDictSequential(self.actor, self.egreedy)
        self.loss = DQNLoss(self.actor, loss_function=p["loss"], delay_value=True, double_dqn=True,
                            action_space=Categorical(2))
        self.loss.make_value_estimator(ValueEstimators.TD0, gamma=p["gamma"])
        if p["target_update"] == "soft":
            self.target = SoftUpdate(self.loss, eps=1.0 - p["tau"])
        else:
            self.target = HardUpdate(self.loss, value_network_update_interval=p["hard_update_every"])
        self.opt = torch.optim.Adam(self.loss.parameters(), lr=p["lr"])
        self.rb = TensorDictReplayBuffer(storage=LazyTensorStorage(p["buffer_size"]), sampler=RandomSampler(),
                                         batch_size=p["batch_size"])
        self.grad_steps = 0

    def _policy(self):
        return self.explore

    def _greedy_net(self) -> nn.Module:
        return self.qnet

    def update(self, batch) -> dict:
        t0 = time.perf_counter()
        p = self.p
        stats = self._batch_stats(batch)
        batch = batch.exclude("collector")
        batch["next", "reward"] = batch["next", "reward"] * p["reward_scale"]
        batch = n_step_returns(batch, p["gamma"], p["n_steps"]).reshape(-1)
        self.rb.extend(batch)
        n = batch.numel()
        self.frames_seen += n
        # linear ε schedule in closed form (EGreedyModule.step(n) loops n times in Python: ~60 ms a batch)
        p_eps = min(1.0, self.frames_seen / max(1, p["eps_frames"]))
        self.egreedy.eps.data.fill_(p["eps_init"] + (p["eps_end"] - p["eps_init"]) * p_eps)
        losses, qs = [], []
        if self.frames_seen >= p["learning_starts"]:
            for _ in range(p["updates_per_batch"]):
                sample = self.rb.sample()
                loss = self.loss(sample)["loss"]
                self.opt.zero_grad(set_to_none=True)
                loss.backward()
                nn.utils.clip_grad_norm_(self.loss.parameters(), p["max_grad_norm"])
                self.opt.step()
                self.target.step()
                self.grad_steps += 1
                losses.append(float(loss.detach()))
            with torch.no_grad():
                qs.append(float(self.actor(sample.clone(False))["chosen_action_value"].abs().mean()))
        self.pos += 1
        out = {**stats, "epsilon": float(self.egreedy.eps), "grad_steps": self.grad_steps,
               "update_s": time.perf_counter() - t0}
        if losses:
            out["loss"] = float(np.mean(losses))
            out["q_abs_mean"] = qs[-1]
            # RMS TD error relative to the Q scale (smooth L1 = 0.5 d^2 for |d| < 1)
            out["td_rel"] = math.sqrt(2.0 * out["loss"]) / max(qs[-1], 1e-8)
        return out

    def state_dict(self) -> dict:
        return {"loss": copy.deepcopy(self.loss.state_dict()), "opt": copy.deepcopy(self.opt.state_dict()),
                "egreedy": copy.deepcopy(self.egreedy.state_dict()), "rb": self.rb.state_dict(),
                "pos": self.pos, "frames": self.frames_seen, "grad_steps": self.grad_steps,
                "target_counter": getattr(self.target, "counter", 0)}

    def load_state_dict(self, state: dict) -> None:
        self.loss.load_state_dict(state["loss"])
        self.opt.load_state_dict(state["opt"])
        self.egreedy.load_state_dict(state["egreedy"])
        self.rb.load_state_dict(state["rb"])
        self.pos, self.frames_seen, self.grad_steps = int(state["pos"]), int(state["frames"]), int(state["grad_steps"])
        if hasattr(self.target, "counter"):
            self.target.counter = int(state.get("target_counter", 0))


class PPOLearner(_DeepLearner):
    """PPO with the clipped objective and GAE (see the module docstring)."""

    algo = "ppo"

    def _build(self) -> None:
        from tensordict.nn import TensorDictModule
        from torchrl.modules import MaskedCategorical, ProbabilisticActor, ValueOperator
        from torchrl.objectives import ClipPPOLoss
        from torchrl.objectives.value import GAE

        p = self.p
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(self.ctx.seed)
            self.actor_net = self._net(2)
            self.critic_net = self._net(1)
        if p["init_sample_prob"] is not None:
            # start from a policy that samples with probability init_sample_prob everywhere (small last
            # layer): a 50/50 policy keeps the battery empty, so the value of charge is never seen
            last = self.actor_net.head.rest[-1]
            with torch.no_grad():
                last.weight.mul_(0.01)
                last.bias.copy_(torch.tensor([0.0, math.log(p["init_sample_prob"] / (1.0 - p["init_sample_prob"]))]))
        self.actor = ProbabilisticActor(
            TensorDictModule(self.actor_net, in_keys=in_keys_of(self.inp), out_keys=["logits"]),
            in_keys={"logits": "logits", "mask": "action_mask"}, out_keys=["action"],
            distribution_class=MaskedCategorical, return_log_prob=True)
        self.critic = ValueOperator(self.critic_net, in_keys=in_keys_of(self.inp))
        self.gae = GAE(gamma=p["gamma"], lmbda=p["lmbda"], value_network=self.critic, average_gae=False)
        self.loss = ClipPPOLoss(self.actor, self.critic, clip_epsilon=p["clip_epsilon"], entropy_bonus=True,
                                entropy_coeff=p["entropy_coeff"], critic_coeff=p["critic_coeff"],
                                loss_critic_type="smooth_l1", normalize_advantage=p["normalize_advantage"])
        self.opt = torch.optim.Adam(self.loss.parameters(), lr=p["lr"])

    def _policy(self):
        return self.actor

    def _greedy_net(self) -> nn.Module:
        return self.actor_net

    def update(self, batch) -> dict:
        t0 = time.perf_counter()
        p = self.p
        stats = self._batch_stats(batch)
        batch = batch.exclude("collector")
        batch["next", "reward"] = batch["next", "reward"] * p["reward_scale"]
        with torch.no_grad():
            self.gae(batch)
        flat = batch.reshape(-1)
        n = flat.numel()
        self.frames_seen += n
        mb = min(p["minibatch_size"], n)
        acc = {"loss_objective": [], "loss_critic": [], "loss_entropy": [], "entropy": []}
        for _ in range(p["epochs"]):
            perm = torch.randperm(n)
            for i in range(0, n - mb + 1, mb):
                sub = flat[perm[i : i + mb]]
                ltd = self.loss(sub)
                loss = ltd["loss_objective"] + ltd["loss_critic"] + ltd["loss_entropy"]
                self.opt.zero_grad(set_to_none=True)
                loss.backward()
                nn.utils.clip_grad_norm_(self.loss.parameters(), p["max_grad_norm"])
                self.opt.step()
                for k in acc:
                    if k in ltd.keys():
                        acc[k].append(float(ltd[k].detach()))
        self.pos += 1
        out = {**stats, "update_s": time.perf_counter() - t0,
               "advantage_abs": float(batch["advantage"].abs().mean())}
        out.update({k: float(np.mean(v)) for k, v in acc.items() if v})
        out["loss"] = out.get("loss_objective", 0.0) + out.get("loss_critic", 0.0) + out.get("loss_entropy", 0.0)
        return out

    def state_dict(self) -> dict:
        return {"loss": copy.deepcopy(self.loss.state_dict()), "opt": copy.deepcopy(self.opt.state_dict()),
                "pos": self.pos, "frames": self.frames_seen}

    def load_state_dict(self, state: dict) -> None:
        self.loss.load_state_dict(state["loss"])
        self.opt.load_state_dict(state["opt"])
        self.pos, self.frames_seen = int(state["pos"]), int(state["frames"])


def _factory(method: str, cls):
    def make(params: dict, ctx: TrainContext) -> Learner:
        return cls(method, params, ctx)

    return make


for _m in METHODS:
    register_learner(_m, params=DQN_PARAMS if _m.startswith("dqn") else PPO_PARAMS)(
        _factory(_m, DQNLearner if _m.startswith("dqn") else PPOLearner))


# ----------------------------------------------------------------------------------------------
# training curves
# ----------------------------------------------------------------------------------------------
def plot_curves(run_dir: str | Path, out: str | Path | None = None) -> Path:
    """Training curves of a run folder (its ``metrics.csv``) as a PNG; returns the PNG path.

    Panels: validation percent of the DP optimum vs frames; training loss vs frames; reward per
    step of the collected data (and ε for DQN). Default output: ``run_dir/curves.png``.
    """
    import csv

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    run_dir = Path(run_dir)
    with (run_dir / "metrics.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))

    def series(kind: str, key: str):
        xs, ys = [], []
        for r in rows:
            if r.get("kind") == kind and r.get(key) not in (None, ""):
                xs.append(float(r["frames"]))
                ys.append(float(r[key]))
        return xs, ys

    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
    x, y = series("val", "val_percent")
    axes[0].plot(x, y, "o-")
    axes[0].set(title="validation", xlabel="frames", ylabel="% of DP optimum")
    x, y = series("train", "loss")
    axes[1].plot(x, y)
    axes[1].set(title="training loss", xlabel="frames", yscale="log" if y and min(y) > 0 else "linear")
    x, y = series("train", "reward_per_step")
    axes[2].plot(x, y, label="reward / step")
    xe, ye = series("train", "epsilon")
    if ye:
        ax2 = axes[2].twinx()
        ax2.plot(xe, ye, "r--", label="ε")
        ax2.set_ylabel("ε")
    axes[2].set(title="collected data", xlabel="frames")
    fig.suptitle(run_dir.name)
    fig.tight_layout()
    out = Path(out) if out is not None else run_dir / "curves.png"
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out
