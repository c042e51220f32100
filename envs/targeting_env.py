"""The TensorDict-native batched torchrl environment of one satellite per row (base and slew).

A thin adapter over a :class:`~dtlab.envs.world.World` (:class:`~dtlab.envs.world.BaseWorld` or
:class:`~dtlab.envs.variants.slew.SlewWorld`): the world holds the state and steps every row with one compiled
kernel of the one step rule (:mod:`dtlab.envs.rules`); this class declares the torchrl specs once,
turns the world's numpy outputs into TensorDicts (zero-copy on CPU) and its actions back into
numpy. Semantics of a step, modes and resets: :mod:`dtlab.envs.world` and docs/env.md.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Binary, Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from dtlab.envs.pool import check_reward_scale
from dtlab.envs.world import Spec, World

_DTYPES = {"float32": torch.float32, "int64": torch.int64, "uint8": torch.uint8, "bool": torch.bool, "int16": torch.int16,
           "int8": torch.int8}


def torch_spec(spec: Spec, batch: tuple[int, ...], device):
    """The torchrl spec of a world :class:`~dtlab.envs.world.Spec` with leading ``batch`` dimensions."""
    shape = (*batch, *spec.shape)
    dtype = _DTYPES[spec.dtype]
    if spec.kind == "categorical":
        return Categorical(spec.n, shape=shape, dtype=dtype, device=device)
    if spec.kind == "binary":
        return Binary(spec.shape[-1], shape=shape, dtype=dtype, device=device)
    if spec.kind == "box":
        return Bounded(spec.low, spec.high, shape=shape, dtype=dtype, device=device)
    raise ValueError(f"unknown spec kind {spec.kind!r}")


class WorldEnv(EnvBase):
    """What the torchrl adapters share: the world, seeding, the step (actions and torchrl's partial
    steps into the world, its outputs back through :meth:`_wrap`) and moving outputs to a device.
    Subclasses declare the specs and implement ``_wrap(out) -> TensorDict`` (the world's numpy
    outputs as the env's TensorDict) and ``_reset``."""

    batch_locked = True
    _world_action_key: str | tuple = "action"  # where _step reads the action

    def __init__(self, world: World, device, reward_scale: float, unbatched: bool = False):
        super().__init__(device=torch.device(device), batch_size=torch.Size([] if unbatched else [world.B]))
        self.world, self.reward_scale, self.unbatched = world, check_reward_scale(reward_scale), bool(unbatched)
        self._cpu = self.device.type == "cpu"

    @property
    def pool(self):
        """The world's scene pool."""
        return self.world.pool

    @property
    def max_steps(self) -> int:
        """Longest episode in steps."""
        return self.world.max_steps

    @property
    def variant(self) -> str:
        return self.world.variant

    def _set_seed(self, seed: int | None) -> None:
        if seed is None:
            seed = int(torch.randint(0, 2**62, (), dtype=torch.int64).item())
        self.world.seed(int(seed))

    def step(self, tensordict: TensorDictBase) -> TensorDictBase:
        """torchrl's ``step``, after checking the tensordict's batch size and the action's shape
        (a ``ValueError`` that says what the env expects, instead of a tensordict shape error)."""
        if tensordict.batch_size != self.batch_size:
            raise ValueError(f"step: expected a tensordict with batch_size {list(self.batch_size)} (one row per world "
                             f"row), got {list(tensordict.batch_size)}")
        key, want = self._action_shape
        a = tensordict.get(key, None)
        if a is not None and a.shape != want:
            raise ValueError(f"step: action {key!r} must have shape {list(want)}, got {list(a.shape)}")
        return super().step(tensordict)

    @functools.cached_property
    def _action_shape(self) -> tuple:
        """``(action key, action shape)``, looked up once (a spec lookup costs tens of µs)."""
        return self.action_key, self.full_action_spec[self.action_key].shape

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        key = self._world_action_key
        a = tensordict.get(key, None)
        if a is None:
            raise ValueError(f"the step tensordict has no {key!r} entry")
        if a.is_floating_point() or a.is_complex():
            raise ValueError(f"action must be an integer or bool tensor, got dtype {a.dtype}")
        a = a.detach()
        if a.dtype == torch.bool:
            a = a.to(torch.uint8)
        partial = tensordict.get("_step", None)
        active = None if partial is None else partial.reshape(-1).to(torch.bool).cpu().numpy()
        a = a.cpu().numpy()
        return self._wrap(self.world.step(a.reshape(1) if self.unbatched else a, active))

    def to(self, device):
        """Move the outputs (and specs) to ``device``; the world keeps stepping on the CPU."""
        out = super().to(device)
        self._cpu = self.device.type == "cpu"
        return out


class DynamicTargetingEnv(WorldEnv):
    """Batched dynamic-targeting env (torchrl ``EnvBase``, ``batch_size=[B]``) over a world.

    Observations: the world's (:meth:`World.observation_specs`; docs/env.md lists them per
    variant), each with a leading ``B``. Action: ``Categorical`` ``(B,)`` int64 (base: 0 off /
    1 sample; slew: ``move * 2 + sample``). Reward: ``(B, 1)`` float32, ``Unbounded`` (multiplied
    by ``reward_scale``). ``done`` / ``terminated`` / ``truncated``: ``(B, 1)`` bool.

    Args:
        world: the world to adapt (its batch size is the env's).
        device: torch device of every output tensor (the world steps on the CPU).
        seed: seed of the world's reset generator (default: drawn from torch's global RNG, so
            ``torch.manual_seed`` makes a run reproducible).
        scenario: label only (``cloud`` | ``storm``), kept as ``env.scenario``.
        reward_scale: rewards are multiplied by this (default 1: the class rewards 1 / 10 / 100).
    """

    def __init__(self, world: World, *, device="cpu", seed: int | None = None, scenario: str | None = None,
                 reward_scale: float = 1.0, unbatched: bool = False):
        if world.n_agents != 1:
            raise ValueError(f"DynamicTargetingEnv adapts single-satellite worlds; this one has {world.n_agents} "
                             "satellites per row (use dtlab.envs.multiagent_env.ConstellationEnv)")
        if unbatched and world.B != 1:
            raise ValueError(f"an unbatched env adapts a one-row world; this one has {world.B} rows")
        super().__init__(world, device, reward_scale, unbatched)
        self.scenario = scenario
        bs, dev = tuple(self.batch_size), self.device
        self.observation_spec = Composite(
            {k: torch_spec(s, bs, dev) for k, s in world.observation_specs().items()}, shape=bs, device=dev)
        self.action_spec = torch_spec(world.action_spec(), bs, dev)
        self.reward_spec = Unbounded(shape=(*bs, 1), dtype=torch.float32, device=dev)
        self.done_spec = Composite(
            done=Categorical(2, shape=(*bs, 1), dtype=torch.bool, device=dev),
            terminated=Categorical(2, shape=(*bs, 1), dtype=torch.bool, device=dev),
            truncated=Categorical(2, shape=(*bs, 1), dtype=torch.bool, device=dev),
            shape=bs, device=dev)
        self._set_seed(seed)

    # ------------------------------------------------------------------ pass-through attributes
    @property
    def battery(self):
        return self.world.battery

    @property
    def mode(self) -> str:
        return self.world.mode

    @property
    def horizon(self):
        return self.world.horizon

    @property
    def day_names(self) -> list[str]:
        """Report labels of the pool's days (index = the ``day`` observation)."""
        return list(self.world.pool.names)

    # ------------------------------------------------------------------ torchrl API
    def _wrap(self, out: dict[str, np.ndarray]) -> TensorDictBase:
        if self.unbatched:  # the one row, without its batch dimension
            out = {k: v[0:1].reshape(v.shape[1:]) for k, v in out.items()}
        td = {k: torch.from_numpy(v) for k, v in out.items()}
        if "reward" in td and self.reward_scale != 1.0:
            td["reward"] = td["reward"] * self.reward_scale
        if not self._cpu:
            td = {k: v.to(self.device) for k, v in td.items()}
        return TensorDict._new_unsafe(td, batch_size=self.batch_size, device=self.device)

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        mask = None
        if tensordict is not None:
            m = tensordict.get("_reset", None)
            if m is not None:
                mask = m.reshape(self.world.B).to(torch.bool).cpu().numpy()
        return self._wrap(self.world.reset(mask))

    # ------------------------------------------------------------------ conveniences
    def pad_days(self, arrays: Sequence[np.ndarray], fill) -> torch.Tensor:
        """Per-day arrays ``(L_d, ...)`` as one padded tensor ``(D, T_max + 1, ...)`` on the env's device.

        Table-lookup policies index it with the ``day`` and ``t`` observations, e.g. a DP action
        table: ``A = env.pad_days([sol.action for sol in sols], 0)``, then
        ``action = A[td["day"], td["t"], td["soc_level"]]``.
        """
        return torch.as_tensor(self.world.pool.pad(arrays, fill), device=self.device)
