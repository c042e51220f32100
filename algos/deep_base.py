"""What DQN and PPO share: the training env, the greedy planner of a network, the learner base.

DQN (:mod:`dtlab.algos.dqn`) and PPO (:mod:`dtlab.algos.ppo`) are the paper's future work; four methods, all
trained by the one trainer loop (:mod:`dtlab.algos.trainer`) and evaluated by the one evaluation path
(:mod:`dtlab.algos.evaluate`); ``dqn_features`` and ``ppo_features`` also play the slew variant:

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
(:func:`dtlab.envs.make_env` with ``days=`` the training days, ``mode="train"``): ``num_envs`` rows,
windows of ``horizon`` steps from random days and random start steps, start SOC uniform in
``0..capacity`` (``start_soc: random``, so every battery level is visited) or full. A window that
ends before its day is *truncated* (the value bootstraps from the next state); the end of a day is
*terminated*. One trainer batch = one collector batch of ``num_envs * steps_per_batch`` frames,
shape ``[num_envs, steps_per_batch]``. Rewards (1 / 10 / 100 per sample) are multiplied by
``reward_scale`` (default 0.01) before the losses; logged rewards are unscaled. In the slew
variant the env is the slew world's: ``features`` ``(15 + 2 M,)`` and a ``Categorical(2 M)``
action over moves x sample with its ``action_mask``.

Action mask
-----------
The env's ``action_mask`` ``(B, 2) bool`` is ``[True, SOC >= min_soc]``. DQN: the
``QValueModule`` sets the Q-value of masked actions to the dtype's minimum before the argmax, and
``EGreedyModule`` draws its random actions from the mask, so a masked action is never taken; the
double-DQN target picks its next action with the same masked argmax (online network) and values it
with the target network. PPO: the actor is a ``ProbabilisticActor`` with a ``MaskedCategorical``
distribution (``mask = action_mask``), so masked actions have probability 0. Every batch logs
``masked_taken`` (count of ``action == 1`` where ``action_mask[1]`` is False); it is always 0.

Networks (:mod:`dtlab.algos.nets`)
---------------------------------
``features``: MLP on ``[SOC / capacity, 12 scene features]`` (``features: default``) or on those
plus the 5 rich look-ahead columns of :mod:`dtlab.envs.features` (``features: rich``, appended by
the ``RichFeatures`` env transform from ``(day, t)``) with widths ``hidden``.
``image``: the lookahead image ``(101, 201) uint8`` is pooled into per-class pixel counts on blocks
of ``block`` pixels (:func:`dtlab.algos.nets.pool_lookahead`, computed from ``(day, t)`` by the torchrl
transform :class:`dtlab.envs.transforms.PooledLookahead` with :func:`dtlab.envs.features.pool_steps`, so the
env never builds the 20 kB image and the replay buffer stores ``(3, 13, 26) uint8``), a CNN
(``channels``, stride 2) embeds it into ``embed`` units, and an MLP of widths ``hidden`` reads
``[SOC / capacity, embedding]``. In the slew variant the feature input is the slew world's
``features`` (``SOC / capacity`` first) and the head has ``2 M`` outputs.

Planners (evaluation)
---------------------
:class:`DeepPlanner` is the greedy masked policy of the Q-network (DQN) or of the actor's logits
(PPO). :meth:`DeepPlanner.act` reads the world's observations (the policy itself); in the base
problem ``action_table[t, s] = 1`` iff ``s >= min_soc`` and ``out(t, s)[1] > out(t, s)[0]`` (ties:
off) is the exact fast path.
It evaluates the network on all ``T * n_soc`` states of a day: the step part (features, or the CNN
embedding of the image of step ``t``, computed once per step in chunks) is combined with all 101
SOC levels in the split first layer (:class:`dtlab.algos.nets.SplitHead`), so no state is
evaluated twice. Image planners rebuild the exact env image of every step from the scene
(``needs_scene = True``).

Seeds
-----
``seed`` (the trainer's) seeds the network initialisation (``torch.manual_seed`` inside a forked
RNG), the env generator (``seed * 7919 + pos`` at each start of :meth:`batches`) and the torch RNG
of exploration / minibatch shuffling. On CPU the same config and seed give the same model.
Resume restores networks, optimiser, target network, replay buffer, ε schedule, position, the
collector's env rows and carrier, and torch's generator (:mod:`dtlab.algos.collector_state`): a run
killed anywhere and resumed ends with the same model and metrics rows as one never stopped.
"""


from __future__ import annotations

import copy
import math
from abc import ABC, abstractmethod
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch
from torch import nn

from dtlab.algos.base import DayInput, Learner, Planner, TrainContext
from dtlab.algos.collector_state import collector_snapshot, restore_collector
from dtlab.algos.evaluate import day_input
from dtlab.algos.model_file import read_model, write_model
from dtlab.algos.nets import build_net, pooled_shape
from dtlab.algos.schema import Field
from dtlab.algos.threads import set_torch_threads
from dtlab.envs import variants
from dtlab.envs.battery import Battery
from dtlab.envs.features import FEATURE_SETS, n_features, pool_rich_table, pool_steps, rich_features

METHODS = ("dqn_features", "dqn_image", "ppo_features", "ppo_image", "bc_image")
INPUTS = ("features", "image")
IMAGE_SHAPE = (101, 201)  # (R_L + 1, 2 R_L + 1) with the default geometry
POOLED_KEY = "lookahead_pooled"


# ----------------------------------------------------------------------------------------------
# the training env
# ----------------------------------------------------------------------------------------------
def _scenario_of(days) -> str:
    from dtlab.envs.scene import Scene

    for d in days:
        sc = d if isinstance(d, Scene) else d[0] if isinstance(d, tuple) else getattr(d, "scene", None) if isinstance(d, DayInput) else None
        if isinstance(sc, Scene):
            return sc.scenario
        name = str(getattr(d, "name", ""))
        if name.startswith("storm"):
            return "storm"
    return "cloud"


def _env_days(days, need_scene: bool) -> list:
    """Days in a form :func:`dtlab.envs.make_env` accepts: benchmark ``Day`` / ``Scene`` / ``SceneTables`` /
    ``(Scene, SceneTables)`` pass unchanged; a :class:`DayInput` becomes ``(scene, tables)`` (or its
    tables when it has no scene and the input needs none)."""
    out = []
    for d in days:
        if isinstance(d, DayInput):
            if d.scene is None and need_scene:
                raise ValueError(f"day {d.name!r}: this input needs the scene pixels (DayInput.scene is None)")
            out.append((d.scene, d.tables) if d.scene is not None else d.tables)
        else:
            out.append(d)
    return out


def make_train_env(days, inp: str, num_envs: int, horizon, start_soc, battery: Battery, seed: int, block=(8, 8),
                   feature_set: str = "default", variant=None, extra: tuple[str, ...] = ()):
    """The batched training env of ``days`` for input ``inp`` (``features`` | ``image``) in ``variant``.

    Observations: the world's ``features`` (base: 13; more in variants, e.g. slew ``15 + 2 M``),
    with 5 more columns for ``feature_set="rich"``, + ``action_mask`` (feature input) or ``soc``
    + ``lookahead_pooled`` + ``action_mask`` (image input), plus the world's ``day`` and ``t``
    (the transforms of :mod:`dtlab.envs.transforms` read them), and the world's observations
    ``extra`` (what a shaping potential reads). ``horizon`` longer than the shortest day is cut to it.
    """
    from dtlab.envs import make_env

    opts = variants.coerce(variant)
    obs = ("features", "action_mask", "day", "t") if inp == "features" else ("soc", "action_mask", "day", "t")
    obs = (*obs, *(k for k in extra if k not in obs))
    shortest = min(day_input(d, battery, i).tables.T for i, d in enumerate(days))
    h = None if horizon is None else min(int(horizon), shortest)
    need_scene = inp == "image" or variants.of(opts).needs_scene
    env = make_env(_scenario_of(days), batch_size=num_envs, days=_env_days(days, need_scene), mode="train", horizon=h,
                   start_soc=start_soc, observations=obs, battery=battery, seed=int(seed), check_actions=False,
                   variant=opts)
    tfs = []
    if inp == "image":
        from dtlab.envs.transforms import PooledLookahead

        tfs.append(PooledLookahead(env.pool, block))
    elif feature_set == "rich":
        from dtlab.envs.transforms import RichFeatures

        tfs.append(RichFeatures(env.pool))
    if tfs:
        from torchrl.envs import Compose, TransformedEnv

        env = TransformedEnv(env, Compose(*tfs))
    return env


def world_io(days, variant, battery: Battery) -> tuple[int, int, tuple[str, ...]]:
    """``(width of features, number of actions, every observation key)`` of ``variant``'s world over
    ``days`` (a one-row probe world: what a network reads and outputs there)."""
    from dtlab.envs.make import make_world

    opts = variants.coerce(variant)
    world = make_world(_scenario_of(days), 1, days=_env_days(days[:1], variants.of(opts).needs_scene), mode="eval",
                       observations=("features", "action_mask"), battery=battery, variant=opts)
    return (int(world.observation_specs()["features"].shape[0]), int(world.action_spec().n), tuple(world.observation_keys))


def day_step_features(day: DayInput, feature_set: str) -> np.ndarray:
    """``(T, F - 1) float32``: the SOC-free network input of every step of ``day``, in the order the
    env gives it: the 12 scene features, the timeline's extra features, then (``rich``) the 5
    look-ahead columns of :mod:`dtlab.envs.features`."""
    parts = [day.tables.scene_features(), day.timeline().extras]
    if feature_set == "rich":
        parts.append(rich_features(day.tables))
    elif feature_set not in FEATURE_SETS:
        raise ValueError(f"unknown feature set {feature_set!r}; expected one of {FEATURE_SETS}")
    return np.ascontiguousarray(np.concatenate(parts, axis=1), dtype=np.float32)


def in_keys_of(inp: str) -> list[str]:
    """Tensordict keys the network reads."""
    return ["features"] if inp == "features" else ["soc", POOLED_KEY]


def day_pooled_images(day: DayInput, block) -> torch.Tensor:
    """``(T, 3, gh, gw) uint8``: the pooled lookahead image of every step of a day.

    Each image is exactly ``pool_lookahead`` of the world's ``lookahead`` observation at that step
    (rebuilt from the scene's class rows, :meth:`dtlab.envs.pool.ScenePool.image_rows`, disk mask
    applied) computed without building the image (:func:`dtlab.envs.features.pool_steps`).
    """
    from dtlab.envs.pool import build_pool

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
        arch: the network description (:func:`dtlab.algos.nets.build_net`), with ``block`` for images,
            ``variant`` / ``variant_options`` (the variant it was trained in) and ``timeline`` (its
            agent state is ``(t, SOC)``: the policy has an action table).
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
        self._pairs = None  # act's SplitHead.pairs_fn, made on first use (the net is frozen)
        self.variant = str(self.arch.get("variant", "base"))
        #: whether the variant's agent state is (t, SOC), so that the policy has an action table
        self.timeline = bool(self.arch.get("timeline", self.arch["n_out"] == 2))
        self.needs_scene = self.arch["input"] == "image"
        if self.arch["input"] == "image":
            self.observations = ("soc", "action_mask")
        else:
            self.observations = ("features", "action_mask")

    def __getstate__(self) -> dict:
        return {**self.__dict__, "_pairs": None}  # a local function does not pickle; made again on use

    def _check_battery(self, b: Battery) -> None:
        if b.capacity != self.capacity or b.min_soc != self.min_soc:
            raise ValueError(f"this {self.name} model was trained for capacity {self.capacity} / min_soc {self.min_soc}; "
                             f"the day's battery has {b.capacity} / {b.min_soc}")

    # ---- exact fast path (base problem)
    @torch.no_grad()
    def step_embeddings(self, day: DayInput) -> torch.Tensor:
        """``(T, E) float32``: the SOC-free part of the input of every step."""
        if self.arch["input"] == "features":
            return torch.from_numpy(day_step_features(day, self.arch.get("features", "default")))
        pooled = day_pooled_images(day, self.arch["block"])
        return torch.cat([self.net.embed(pooled[i : i + 1024]) for i in range(0, pooled.shape[0], 1024)])

    @torch.no_grad()
    def outputs(self, day: DayInput) -> torch.Tensor:
        """``(T, n_soc, 2) float32``: Q-values (DQN) or logits (PPO) at every ``(t, SOC)``."""
        soc = torch.arange(day.battery.n_soc, dtype=torch.float32) / self.capacity
        return self.net.head.table(self.step_embeddings(day), soc, self.chunk)

    def action_table(self, day: DayInput) -> np.ndarray | None:
        if not self.timeline:
            return None  # a larger agent state (a pointing cell ...) is played by act()
        b = day.battery
        self._check_battery(b)
        out = self.outputs(day)
        act = out[..., 1] > out[..., 0]
        act[:, : b.min_soc] = False  # the mask: sampling needs SOC >= min_soc
        return act.numpy().astype(np.int8)

    # ---- the policy over observations
    def bind(self, days: Sequence[DayInput]) -> None:
        self._check_battery(days[0].battery)
        self._rich = None
        self._rows = None
        if self.arch["input"] == "features" and self.arch.get("features", "default") == "rich":
            from dtlab.envs.pool import build_pool

            pool = build_pool([d.tables for d in days], "disk")
            self._rich = torch.from_numpy(pool_rich_table(pool))
            self._stride = pool.stride
        if self.arch["input"] == "image":
            from dtlab.envs.pool import build_pool

            pool = build_pool([(d.scene, d.tables) for d in days], "disk")
            self._rows, self._img_stride = pool.image_rows(), pool.image_stride
            self._radius = pool.geometry.lookahead_radius

    @torch.no_grad()
    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        mask = torch.from_numpy(np.ascontiguousarray(obs["action_mask"]))
        if self.arch["input"] == "features":
            f = torch.from_numpy(np.ascontiguousarray(obs["features"]))
            if self._rich is not None:
                idx = torch.from_numpy(obs["day"] * self._stride + obs["t"])
                f = torch.cat([f, self._rich.index_select(0, idx)], dim=-1)
            soc, emb = f[:, 0], f[:, 1:]
        else:
            base = obs["day"] * self._img_stride + obs["t"]
            pooled = torch.from_numpy(pool_steps(self._rows, base, self._radius, self.arch["block"]))
            soc, emb = torch.from_numpy(obs["soc"][:, 0]), self.net.embed(pooled)
        if self._pairs is None:  # the split head, computed as the action table computes it
            self._pairs = self.net.head.pairs_fn()
        out = self._pairs(emb, soc)
        out = out.masked_fill(~mask, -math.inf)
        if out.shape[-1] == 2:  # ties go to off, as in the action table
            return (out[:, 1] > out[:, 0]).numpy().astype(np.int64)
        return out.argmax(dim=-1).numpy().astype(np.int64)

    # ---- files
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


#: what the networks read of a world, per input (the methods play every variant whose worlds offer it)
NEEDS = {"features": ("features", "action_mask"), "image": ("lookahead", "soc", "action_mask")}


def needs_of(method: str) -> tuple[str, ...]:
    """The world observations method ``method`` (``dqn_features``, ``ppo_image`` ...) reads."""
    return NEEDS[method.split("_", 1)[1]]


def register_loaders(methods: Sequence[str]) -> None:
    """Register :meth:`DeepPlanner.load` as the model-file loader of ``methods`` (every variant whose
    worlds offer what they read; the file names the variant it was trained in)."""
    from dtlab.algos.registry import ANY, register_learned

    for m in methods:
        register_learned(m, ANY, needs_of(m))(lambda path, _m=m: DeepPlanner.load(path, expect=_m))


# ----------------------------------------------------------------------------------------------
# learner base
# ----------------------------------------------------------------------------------------------
COMMON_PARAMS: dict[str, Field] = {
    "hidden": Field(list, [32, 32], item=int, min=1, doc="hidden widths of the MLP head"),
    "features": Field(str, "default", choices=FEATURE_SETS,
                      doc="feature input: 'default' (13 BC features; slew: 15 + 2M) or 'rich' (+5, dtlab.envs.features)"),
    "channels": Field(list, [16, 32], item=int, min=1, doc="image input: CNN channels (3x3, stride 2)"),
    "embed": Field(int, 64, min=1, doc="image input: CNN embedding width"),
    "encoder": Field(str, "conv", choices=("conv", "linear"),
                     doc="image input: 'conv' (channels, stride 2) or 'linear' (flattened fractions -> embed)"),
    "pixels": Field(str, "fraction", choices=("fraction", "presence", "both"),
                    doc="image input per block: class fraction, class presence (count > 0) or both"),
    "block": Field(list, [8, 8], item=int, min=1, doc="image input: pooling block (rows, columns) in pixels"),
    "num_envs": Field(int, 32, min=1, doc="env rows B stepped together"),
    "steps_per_batch": Field(int, 64, min=1, doc="env steps per collected batch (B * this frames)"),
    "horizon": Field(int, 2000, nullable=True, min=1, doc="window length of a training episode (null: whole days)"),
    "start_soc": Field(str, "random", choices=("random", "full"), doc="start SOC of a training episode"),
    "gamma": Field(float, 0.995, min=0.0, max=1.0, doc="discount per step"),
    "lr": Field(float, 1e-3, min=0.0, doc="Adam learning rate"),
    "reward_scale": Field(float, 0.01, min=0.0, doc="rewards are multiplied by this before the loss"),
    "max_grad_norm": Field(float, 10.0, min=0.0, doc="gradient norm clip"),
    "threads": Field(int, 1, nullable=True, min=1, doc="torch CPU threads while training (null: leave torch's setting)"),
    "shaping": Field(str, "none", choices=("none", "value_of_charge"),
                     doc="potential-based reward shaping with the value of charge g(SOC) of the training days' DP "
                         "(r + gamma g(SOC') - g(SOC); the optimal policy is unchanged): a sample's cost in charge is "
                         "seen at once instead of hundreds of steps later (slew: g(cell, SOC), so is a move's)"),
}


def int_list(p: dict, key: str, method: str, n: int | None = None) -> list[int]:
    """``p[key]`` as a list of positive ints (of length ``n``); ``ValueError`` naming the key."""
    v = p[key]
    if not isinstance(v, list) or not v or not all(isinstance(x, int) and not isinstance(x, bool) and x > 0 for x in v) \
            or (n is not None and len(v) != n):
        want = f"{n} " if n else "a non-empty list of "
        raise ValueError(f"{method}.params.{key}: expected {want}positive ints, got {v!r}")
    return [int(x) for x in v]


class CollectorSource(ABC):
    """The data source of the torchrl learners (DQN, PPO, IPPO/MAPPO): a torchrl ``Collector`` over
    a fresh training env per (re)start, seeded from the run seed and the batch position (a resumed
    run continues with the next batch), with torch's threads pinned while it runs.

    The learner sets ``self.p`` (``threads``, ``num_envs``, ``steps_per_batch``), ``self.ctx``,
    ``self.pos`` and implements :meth:`_train_env` and :meth:`_collector_policy`.
    """

    _collector = None
    _threads_before: int | None = None
    _resume_snapshot: dict | None = None  # set by load_source_state, applied by the next batches()

    @abstractmethod
    def _train_env(self, seed: int):
        """The torchrl env the collector runs, seeded with ``seed``."""

    @abstractmethod
    def _collector_policy(self):
        """The exploration policy the collector runs."""

    def batches(self):
        from torchrl.collectors import Collector

        self.close()
        self._threads_before = set_torch_threads(self.p["threads"])
        seed = int(self.ctx.seed) * 7919 + self.pos
        torch.manual_seed(seed)
        env = self._train_env(seed)
        fpb = self.p["num_envs"] * self.p["steps_per_batch"]
        self._collector = Collector(env, self._collector_policy(), frames_per_batch=fpb, total_frames=-1, device="cpu",
                                    auto_register_policy_transforms=False)
        if self._resume_snapshot is not None:  # continue the interrupted run's stream exactly
            snap, self._resume_snapshot = self._resume_snapshot, None
            restore_collector(self._collector, snap)
        for batch in self._collector:
            yield batch

    def source_state(self) -> dict | None:
        """The collector's rows, carrier and torch generator (:func:`collector_snapshot`), or ``None``
        before the first batch; a learner's ``state_dict`` stores it under ``"source"``."""
        return None if self._collector is None else collector_snapshot(self._collector)

    def load_source_state(self, snap: dict | None) -> None:
        """Make the next :meth:`batches` continue from ``snap`` (``None``: a fresh stream seeded
        from the position, as a checkpoint written before the first batch describes)."""
        self._resume_snapshot = snap

    def close(self) -> None:
        if self._collector is not None:
            try:
                self._collector.shutdown()
            finally:
                self._collector = None
        if self._threads_before is not None:
            set_torch_threads(self._threads_before)
            self._threads_before = None


class DeepLearner(CollectorSource, Learner):
    """Shared plumbing of DQN and PPO: architecture, collector data source, seeds, planner snapshots."""

    model_suffix = ".pt"
    algo = ""

    def __init__(self, name: str, params: dict, ctx: TrainContext):
        self.name = name
        self.inp = name.split("_", 1)[1]
        self.p = p = dict(params)
        self.ctx, self.battery = ctx, ctx.battery
        self.variant = ctx.variant
        if not ctx.train_days:
            raise ValueError(f"{name}: no training days")
        hidden = int_list(p, "hidden", name)
        n_feat, n_out, keys = world_io(ctx.train_days, self.variant, self.battery)
        provides = variants.of(self.variant).provides
        self.arch: dict = {"input": self.inp, "hidden": hidden, "n_out": n_out}
        if self.inp == "image":
            if "lookahead" not in keys or n_out != 2:
                raise ValueError(f"{name}: the {self.variant.variant} variant's world has no lookahead image for a "
                                 "two-action policy (take the feature input)")
            block = int_list(p, "block", name, 2)
            self.arch.update(block=block, block_area=block[0] * block[1], pooled=list(pooled_shape(IMAGE_SHAPE, block)),
                             channels=int_list(p, "channels", name), embed=int(p["embed"]), encoder=p["encoder"],
                             pixels=p["pixels"])
        else:
            if p["features"] == "rich" and "timeline" not in provides:
                raise ValueError(f"{name}: the rich look-ahead columns need a variant whose agent state is (t, SOC), "
                                 f"not {self.variant.variant} (take features: default)")
            self.arch.update(features=p["features"], n_features=n_feat + n_features(p["features"]) - n_features("default"))
        self.arch.update(variant=self.variant.variant, variant_options=self.variant.as_dict(), timeline="timeline" in provides)
        self.n_out = self.arch["n_out"]
        self.pos = 0  # collector batches consumed
        self.frames_seen = 0
        self.g = self._potential()
        self._build()

    # -- reward shaping (params.shaping), shared by DQN and PPO --
    def _potential(self) -> torch.Tensor | None:
        """The shaping potential (``shaping: value_of_charge``): the variant's value of its state beyond
        the step's reward, a table indexed by ``self.g_keys`` then the SOC
        (:meth:`~dtlab.algos.variants.Problem.charge_potential`; the base problem: g(SOC))."""
        self.g_keys: tuple[str, ...] = ()
        if self.p["shaping"] == "none":
            return None
        from dtlab.algos.variants import problem_of

        got = problem_of(self.variant).charge_potential(self.ctx.train_days, self.battery, self.variant)
        if got is None:
            from dtlab.algos.schema import ConfigError

            raise ConfigError(f"{self.name}.params.shaping: value_of_charge needs the oracle's value of the agent's state, "
                              f"which the {variants.of(self.variant).name} variant does not give")
        table, self.g_keys = got
        return torch.as_tensor(table, dtype=torch.float32)

    def _soc_index(self, td) -> torch.Tensor:
        """Integer SOC of every row of ``td`` (from ``soc`` or the first feature, both SOC / capacity)."""
        x = td["soc"][..., 0] if "soc" in td.keys() else td["features"][..., 0]
        return torch.round(x * self.battery.capacity).long().clamp(0, self.battery.capacity)

    def _shape_rewards(self, batch) -> None:
        """Potential-based shaping (Ng et al. 1999): reward += gamma g(SOC') - g(SOC), with
        g(terminal) = 0 at the end of a day; in reward units, before ``reward_scale``."""
        g = self.g

        def value(td):
            return g[(*(td[k].long() for k in self.g_keys), self._soc_index(td))]

        nxt_td = batch["next"]
        now, nxt = value(batch), value(nxt_td)
        term = nxt_td["terminated"][..., 0] if "terminated" in nxt_td.keys() else torch.zeros_like(now, dtype=torch.bool)
        nxt = torch.where(term, torch.zeros(()), nxt)
        batch["next", "reward"] = batch["next", "reward"] + (self.p["gamma"] * nxt - now).unsqueeze(-1)

    # -- implemented by DQNLearner / PPOLearner --
    @abstractmethod
    def _build(self) -> None:
        """Create the networks, loss, optimiser (and replay buffer) from ``self.p`` / ``self.arch``."""

    @abstractmethod
    def _policy(self):
        """The exploration policy the collector runs (a TensorDictModule writing ``action``)."""

    @abstractmethod
    def _greedy_net(self) -> nn.Module:
        """The network whose outputs rank the actions for the greedy planner."""

    # -- data source (CollectorSource) --
    def _train_env(self, seed: int):
        return make_train_env(self.ctx.train_days, self.inp, self.p["num_envs"], self.p["horizon"],
                              "random" if self.p["start_soc"] == "random" else None, self.battery, seed,
                              self.arch.get("block", (8, 8)), self.p["features"], self.variant, self.g_keys)

    def _collector_policy(self):
        return self._policy()

    def frames(self, batch) -> int:
        return int(batch.numel())

    def _prepared(self, batch):
        """``(stats, batch)``: the collected batch's statistics (:meth:`_batch_stats`), then the batch
        without the collector's keys, its rewards shaped (``shaping``) and scaled (``reward_scale``)."""
        stats = self._batch_stats(batch)
        batch = batch.exclude("collector")
        if self.g is not None:
            self._shape_rewards(batch)
        batch["next", "reward"] = batch["next", "reward"] * self.p["reward_scale"]
        return stats, batch

    def _batch_stats(self, batch) -> dict:
        a = batch["action"].reshape(-1)
        mask = batch["action_mask"].reshape(-1, self.n_out)
        r = batch["next", "reward"].reshape(-1)
        taken = mask.gather(1, a.view(-1, 1).long()).view(-1)
        return {"reward_per_step": float(r.mean()), "sample_share": float((a % 2).float().mean()),
                "masked_taken": int((~taken).sum())}

    # -- planner / persistence --
    def planner(self) -> DeepPlanner:
        sd = copy.deepcopy(self._greedy_net().state_dict())
        meta = {**self.p, "seed": int(self.ctx.seed), "batches": self.pos, "frames": self.frames_seen}
        return DeepPlanner(self.arch, sd, self.name, self.battery.capacity, self.battery.min_soc, meta)

    def summary(self) -> dict:
        return {"frames_collected": self.frames_seen, "batches": self.pos, "algo": self.algo, "input": self.inp}

    def _net(self, n_out: int) -> nn.Module:
        return build_net({**self.arch, "n_out": n_out})
