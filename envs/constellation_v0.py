"""PettingZoo env of the constellation: satellites ``sat_0 … sat_{N-1}`` over one scene.

::

    from dtlab.envs import constellation_v0

    env = constellation_v0.parallel_env(scenario="storm", quick=True, n_satellites=2, lags=[0, 40])
    observations, infos = env.reset(seed=0)
    while env.agents:
        actions = {a: env.action_space(a).sample(observations[a]["action_mask"]) for a in env.agents}
        observations, rewards, terminations, truncations, infos = env.step(actions)

``parallel_env(**options)`` is the parallel API, ``env(**options)`` the AEC API (the parallel env
through PettingZoo's ``parallel_to_aec`` and its order-enforcing wrapper), ``raw_env(**options)``
the AEC env without that wrapper. A thin adapter over a one-row
:class:`~dtlab.envs.variants.constellation.ConstellationWorld` (the same world and step rule as the torchrl
env; numpy only, no torch).

* observation per agent: ``Dict(observation=Box(-1, 1, (16,), float32),
  action_mask=Box(0, 1, (2,), int8))`` (the world's per-agent observation and mask);
* action: ``Discrete(2)`` (0 off, 1 sample); reward: the team reward (sum over the satellites)
  for every agent, or each agent's own with ``shared_reward=False``;
* an episode is one pass (train mode: a random window of ``horizon`` steps of a random day, start
  SOC from ``start_soc``; eval mode: the days in order, whole); it is *truncated* after
  ``max_cycles`` steps when that is set (PettingZoo's test sets it), *terminated* at the end of
  its day;
* ``infos[agent]``: ``day``, ``t`` (the global step), ``local_t`` (the agent's own row),
  ``soc_level``.

Options: those of :func:`dtlab.envs.make.make_world` for the constellation (``scenario``, ``quick``,
``split``, ``days``, ``horizon``, ``start_soc``, ``battery``, ``n_satellites``, ``lags``,
``offsets``, ``revisit_value``, ``crosslink``), plus ``mode``, ``shared_reward``, ``max_cycles``.
"""

from __future__ import annotations

import functools

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv
from pettingzoo.utils import conversions, wrappers

from dtlab.envs.variants.constellation import N_OBS
from dtlab.envs.make import make_world
from dtlab.envs.pool import MODES, check_horizon, check_start_soc, plan_pass

__all__ = ["ConstellationParallelEnv", "parallel_env", "env", "raw_env"]


class ConstellationParallelEnv(ParallelEnv):
    """The parallel PettingZoo env (module docstring)."""

    metadata = {"name": "constellation_v0", "render_modes": [], "is_parallelizable": True}

    def __init__(self, scenario: str = "cloud", *, mode: str = "train", split: str | None = None, quick: bool = False,
                 days=None, horizon="auto", start_soc=None, battery=None, cache_dir=None, shared_reward: bool = True,
                 max_cycles: int | None = None, render_mode=None, n_satellites: int = 2, lags=None, offsets=None,
                 revisit_value: float = 0.0, crosslink: bool = True):
        if mode not in MODES:
            raise ValueError(f"unknown mode {mode!r}; expected one of {MODES}")
        if render_mode is not None:
            raise ValueError("constellation_v0 has no render modes")
        self.world = make_world(scenario, 1, variant="constellation", mode="train",
                                split=split or ("test" if mode == "eval" else None), quick=quick, days=days, horizon=None,
                                battery=battery, cache_dir=cache_dir, n_satellites=n_satellites, lags=lags,
                                offsets=offsets, revisit_value=revisit_value, crosslink=crosslink,
                                observations=("observation", "action_mask", "soc_level", "local_t", "day", "t"))
        self.pool, self.battery = self.world.pool, self.world.battery
        self.mode, self.scenario, self.shared_reward = mode, scenario, bool(shared_reward)
        self.horizon = check_horizon(self.pool, mode, horizon)
        self._soc_lo, self._soc_hi = check_start_soc(self.battery, mode, start_soc)
        if max_cycles is not None and (isinstance(max_cycles, bool) or not isinstance(max_cycles, (int, np.integer))
                                       or max_cycles < 1):
            raise ValueError(f"max_cycles must be a positive integer or None, got {max_cycles!r}")
        self.max_cycles = max_cycles
        self.render_mode = None
        self.possible_agents = [f"sat_{i}" for i in range(self.world.n_agents)]
        self.agents: list[str] = []
        self._next_day = 0
        self._rng = np.random.default_rng()
        self._last = None
        self._steps = 0

    # ------------------------------------------------------------------ spaces (the same objects every call)
    @functools.lru_cache(maxsize=None)
    def observation_space(self, agent):
        return spaces.Dict({"observation": spaces.Box(-1.0, 1.0, shape=(N_OBS,), dtype=np.float32),
                            "action_mask": spaces.Box(0, 1, shape=(2,), dtype=np.int8)})

    @functools.lru_cache(maxsize=None)
    def action_space(self, agent):
        return spaces.Discrete(2)

    # ------------------------------------------------------------------ API
    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self._rng = np.random.default_rng(seed)
            self._next_day = 0
        day, start, end, soc, self._next_day = plan_pass(self.pool, self.mode, self._rng,
                                                         None if not options else options.get("day"), self._next_day,
                                                         self.horizon, (self._soc_lo, self._soc_hi), self.battery.start_soc)
        self.world.start_row(0, int(day), start, end, soc)
        self._last = self.world.observe()
        self._steps = 0
        self.agents = list(self.possible_agents)
        return self._observations(), self._infos()

    def step(self, actions: dict):
        if not self.agents:
            raise ValueError("step() called after the episode ended; call reset() first")
        a = np.zeros((1, len(self.possible_agents)), dtype=np.int64)
        for i, agent in enumerate(self.possible_agents):
            if agent not in actions:
                raise ValueError(f"no action for {agent!r} (every live agent acts each step)")
            v = np.asarray(actions[agent])
            if v.shape not in ((), (1,)) or v.dtype.kind not in "biu" or int(v.reshape(())) not in (0, 1):
                raise ValueError(f"action of {agent!r} must be 0 (off) or 1 (sample), got {actions[agent]!r}")
            a[0, i] = int(v.reshape(()))
        out = self.world.step(a)
        self._last = out
        self._steps += 1
        r = out["reward"][0, :, 0].astype(np.float64)
        team = float(r.sum())
        rewards = {ag: (team if self.shared_reward else float(r[i])) for i, ag in enumerate(self.possible_agents)}
        term = bool(out["terminated"][0, 0])
        trunc = bool(out["truncated"][0, 0]) or (self.max_cycles is not None and self._steps >= self.max_cycles and not term)
        terminations = {ag: term for ag in self.possible_agents}
        truncations = {ag: trunc for ag in self.possible_agents}
        obs, infos = self._observations(), self._infos()
        if term or trunc:
            self.agents = []
        return obs, rewards, terminations, truncations, infos

    def close(self) -> None:
        pass

    # ------------------------------------------------------------------ helpers
    def _observations(self) -> dict:
        o = self._last
        return {ag: {"observation": o["observation"][0, i].copy(), "action_mask": o["action_mask"][0, i].astype(np.int8)}
                for i, ag in enumerate(self.possible_agents)}

    def _infos(self) -> dict:
        o = self._last
        return {ag: {"day": int(o["day"][0]), "t": int(o["t"][0]), "local_t": int(o["local_t"][0, i]),
                     "soc_level": int(o["soc_level"][0, i])} for i, ag in enumerate(self.possible_agents)}


def parallel_env(**options) -> ConstellationParallelEnv:
    """The parallel API env (module docstring)."""
    return ConstellationParallelEnv(**options)


def raw_env(**options):
    """The AEC API env, without PettingZoo's order-enforcing wrapper."""
    return conversions.parallel_to_aec(parallel_env(**options))


def env(**options):
    """The AEC API env, wrapped as PettingZoo's own envs are (order enforcing)."""
    return wrappers.OrderEnforcingWrapper(raw_env(**options))
