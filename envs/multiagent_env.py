"""The torchrl multi-agent env of the constellation: group ``"agents"`` with ``[B, N, ...]`` leaves.

A thin adapter over a :class:`~dtlab.envs.variants.constellation.ConstellationWorld` (the world steps every row
with its one compiled kernel; this class only declares specs and wraps arrays), written to the
conventions of torchrl's multi-agent tools (``MultiAgentMLP``, ``ClipPPOLoss`` with
``("agents", ...)`` keys, VMAS-style groups):

* ``("agents", "observation")`` ``[B, N, 16]``, ``("agents", "action_mask")`` ``[B, N, 2]`` and any
  other per-agent observation asked for; ``day`` and ``t`` (the global step) at the root ``[B]``;
* ``("agents", "action")`` ``[B, N]`` in ``{0, 1}``;
* ``("agents", "reward")`` ``[B, N, 1]``: the team reward (sum over the satellites) copied to
  every agent, or each agent's own with ``shared_reward=False``;
* ``done`` / ``terminated`` / ``truncated`` at the root ``[B, 1]`` and per agent
  ``("agents", ...)`` ``[B, N, 1]`` (the agents of a row end together).
"""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Categorical, Composite, Unbounded
from dtlab.envs.variants.constellation import ConstellationWorld
from dtlab.envs.targeting_env import WorldEnv, torch_spec

GROUP = "agents"


class ConstellationEnv(WorldEnv):
    """Batched multi-agent env (torchrl ``EnvBase``, ``batch_size=[B]``) over a constellation world.

    Args:
        world: the :class:`~dtlab.envs.variants.constellation.ConstellationWorld`.
        device: torch device of every output (the world steps on the CPU).
        seed: reset generator seed (default drawn from torch's global RNG).
        scenario: label only.
        reward_scale: rewards are multiplied by this.
        shared_reward: every agent gets the team reward (default) or its own.
    """

    _world_action_key = ("agents", "action")

    def __init__(self, world: ConstellationWorld, *, device="cpu", seed: int | None = None, scenario: str | None = None,
                 reward_scale: float = 1.0, shared_reward: bool = True):
        if not world.multi_agent:
            raise ValueError("ConstellationEnv adapts a multi-agent world (dtlab.envs.make_env(..., variant='constellation'))")
        super().__init__(world, device, reward_scale)
        B, N = world.B, world.n_agents
        self.scenario, self.shared_reward = scenario, bool(shared_reward)
        self.n_agents = N
        self.group_map = {GROUP: [f"sat_{i}" for i in range(N)]}
        dev = self.device
        specs = world.observation_specs()
        agent = {k: torch_spec(s, (B, N), dev) for k, s in specs.items() if k not in world.ROW_KEYS}
        row = {k: torch_spec(s, (B,), dev) for k, s in specs.items() if k in world.ROW_KEYS}
        self.observation_spec = Composite({GROUP: Composite(agent, shape=(B, N), device=dev), **row}, shape=(B,), device=dev)
        self.action_spec = Composite({GROUP: Composite({"action": Categorical(2, shape=(B, N), dtype=torch.int64, device=dev)},
                                                       shape=(B, N), device=dev)}, shape=(B,), device=dev)
        self.reward_spec = Composite({GROUP: Composite({"reward": Unbounded(shape=(B, N, 1), device=dev)}, shape=(B, N),
                                                       device=dev)}, shape=(B,), device=dev)

        def flags(shape):
            return {k: Categorical(2, shape=shape, dtype=torch.bool, device=dev) for k in ("done", "terminated", "truncated")}

        self.done_spec = Composite({**flags((B, 1)), GROUP: Composite(flags((B, N, 1)), shape=(B, N), device=dev)},
                                   shape=(B,), device=dev)
        self._set_seed(seed)

    def _wrap(self, out: dict[str, np.ndarray]) -> TensorDictBase:
        B, N, empty = self.world.B, self.n_agents, self.world._empty
        agents, root = {}, {}
        for k, v in out.items():
            if k in ("done", "terminated", "truncated"):  # per row, and copied to every agent
                root[k] = torch.from_numpy(v)
                per_agent = empty("agent_" + k, (B, N, 1), np.bool_)
                np.copyto(per_agent, v[:, None, :])
                agents[k] = torch.from_numpy(per_agent)
            elif k == "reward":
                if self.shared_reward:  # the team's reward, copied to every agent
                    team = empty("team_reward", (B, 1, 1), np.float32)
                    np.copyto(team[:, 0], v[:, 0])
                    for i in range(1, N):  # N adds: a reduction over the short agent axis is 15x slower
                        np.add(team[:, 0], v[:, i], out=team[:, 0])
                    r = empty("agent_reward", (B, N, 1), np.float32)
                    np.copyto(r, team)
                    v = r
                if self.reward_scale != 1.0:
                    v *= np.float32(self.reward_scale)  # v is this step's own array
                agents[k] = torch.from_numpy(v)
            elif k in self.world.ROW_KEYS:
                root[k] = torch.from_numpy(v)
            else:
                agents[k] = torch.from_numpy(v)
        td = {GROUP: TensorDict._new_unsafe(agents, batch_size=torch.Size([B, N])), **root}
        out_td = TensorDict._new_unsafe(td, batch_size=self.batch_size)
        return out_td if self._cpu else out_td.to(self.device)

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        mask = None
        if tensordict is not None:
            B = self.world.B
            m = tensordict.get("_reset", None)
            ma = tensordict.get((GROUP, "_reset"), None)
            parts = []
            if m is not None:
                parts.append(m.reshape(B, -1).any(-1))
            if ma is not None:
                parts.append(ma.reshape(B, -1).any(-1))
            if parts:
                mask = torch.stack(parts).any(0).cpu().numpy()
        return self._wrap(self.world.reset(mask))
