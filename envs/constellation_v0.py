"""PettingZoo env of the constellation: satellites ``sat_0 … sat_{N-1}`` over one scene.

::

    from dtlab.envs import constellation_v0

    env = constellation_v0.parallel_env(scenario="storm", n_satellites=2, lags=[0, 40])
    observations, infos = env.reset(seed=0)
    while env.agents:
        actions = {a: env.action_space(a).sample(observations[a]["action_mask"]) for a in env.agents}
        observations, rewards, terminations, truncations, infos = env.step(actions)

``parallel_env(**options)`` is the parallel API, ``env(**options)`` the AEC API (the parallel env
through PettingZoo's ``parallel_to_aec`` and its order-enforcing wrapper), ``raw_env(**options)``
the AEC env without that wrapper. A thin adapter over a one-row
:class:`~dtlab.envs.variants.constellation.ConstellationWorld` (the same world and step rule as the torchrl
env; numpy only, no torch).

* observation per agent, ``observation="dict"`` (default; PettingZoo's classic-env convention):
  ``Dict(observation=Box(-1, 1, (16,), float32), action_mask=Box(0, 1, (2,), int8))``;
  ``observation="box"``: the ``Box(-1, 1, (16,), float32)`` alone, for the stacks that take flat
  boxes (SuperSuit's wrappers, SB3's ``MlpPolicy``, RLlib's default encoders), the mask in
  ``infos[agent]["action_mask"]`` and :meth:`ConstellationParallelEnv.action_mask`;
* ``state()``: the global state for centralised critics, ``Box(-1, 1, (16 N,), float32)``: every
  satellite's observation in agent order (with the crosslink each one's best remaining value
  already counts what the others sampled);
* action: ``Discrete(2)`` (0 off, 1 sample); reward: the team reward (sum over the satellites)
  for every agent, or each agent's own with ``shared_reward=False``, times ``reward_scale``;
* an episode is one pass (train mode: a random window of ``horizon`` steps of a random day, start
  SOC from ``start_soc``; eval mode: the days in order, whole); it is *truncated* after
  ``max_cycles`` steps when that is set (PettingZoo's test sets it), *terminated* at the end of
  its day;
* ``infos[agent]``: ``day``, ``t`` (the global step), ``local_t`` (the agent's own row),
  ``soc_level``, and with ``observation="box"`` ``action_mask`` (``int8``);
* ``render_mode="rgb_array"``: :meth:`ConstellationParallelEnv.render` draws the scene around the
  formation, every satellite's track, primary disk and last samples; ``"human"`` shows the same
  picture in a matplotlib window.

Options: those of :func:`dtlab.envs.make.make_world` for the constellation (``scenario``,
``quick``, ``split``, ``days``, ``horizon``, ``start_soc``, ``battery``, ``n_satellites``,
``lags``, ``offsets``, ``revisit_value``, ``crosslink``), plus ``mode``, ``observation``,
``shared_reward``, ``reward_scale``, ``max_cycles`` and ``render_mode``. ``quick`` defaults to
``True`` (the small benchmark, so that PettingZoo's own tests, which pass no options, are fast);
``quick=False`` is the full benchmark. Unseeded, each env (and each copy made before its first
reset, as SuperSuit's vector envs make them) draws its own entropy at its first reset.
"""

from __future__ import annotations

import functools
from collections import deque

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv
from pettingzoo.utils import conversions, wrappers

from dtlab.envs.variants.constellation import N_OBS
from dtlab.envs.make import make_world
from dtlab.envs.pool import MODES, check_horizon, check_reward_scale, check_start_soc, plan_pass

OBSERVATIONS = ("dict", "box")
RENDER_SAMPLES = 40  # samples marked per satellite by render()

__all__ = ["ConstellationParallelEnv", "parallel_env", "env", "raw_env"]


class ConstellationParallelEnv(ParallelEnv):
    """The parallel PettingZoo env (module docstring)."""

    metadata = {"name": "constellation_v0", "render_modes": ["human", "rgb_array"], "render_fps": 10,
                "is_parallelizable": True}

    def __init__(self, scenario: str = "cloud", *, mode: str = "train", observation: str = "dict", split: str | None = None,
                 quick: bool = True, days=None, horizon="auto", start_soc=None, battery=None, cache_dir=None,
                 shared_reward: bool = True, reward_scale: float = 1.0, max_cycles: int | None = None, render_mode=None,
                 n_satellites: int = 2, lags=None, offsets=None, revisit_value: float = 0.0, crosslink: bool = True):
        if mode not in MODES:
            raise ValueError(f"unknown mode {mode!r}; expected one of {MODES}")
        if observation not in OBSERVATIONS:
            raise ValueError(f"unknown observation {observation!r}; expected one of {OBSERVATIONS}")
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"unknown render_mode {render_mode!r}; expected None or one of {self.metadata['render_modes']}")
        self.reward_scale = check_reward_scale(reward_scale)
        self.world = make_world(scenario, 1, variant="constellation", mode="train",
                                split=split or ("test" if mode == "eval" else None), quick=quick, days=days, horizon=None,
                                battery=battery, cache_dir=cache_dir, n_satellites=n_satellites, lags=lags,
                                offsets=offsets, revisit_value=revisit_value, crosslink=crosslink,
                                observations=("observation", "action_mask", "soc_level", "local_t", "day", "t"))
        self.pool, self.battery = self.world.pool, self.world.battery
        self.mode, self.scenario, self.shared_reward, self.observation = mode, scenario, bool(shared_reward), observation
        self.horizon = check_horizon(self.pool, mode, horizon)
        self._soc_lo, self._soc_hi = check_start_soc(self.battery, mode, start_soc)
        if max_cycles is not None and (isinstance(max_cycles, bool) or not isinstance(max_cycles, (int, np.integer))
                                       or max_cycles < 1):
            raise ValueError(f"max_cycles must be a positive integer or None, got {max_cycles!r}")
        self.max_cycles = max_cycles
        self.render_mode = render_mode
        self.possible_agents = [f"sat_{i}" for i in range(self.world.n_agents)]
        self.agents: list[str] = []
        self._next_day = 0
        self._rng: np.random.Generator | None = None  # drawn at the first reset (copies made before it differ)
        self._last = None
        self._steps = 0
        n = len(self.possible_agents)
        self.state_space = spaces.Box(-1.0, 1.0, shape=(n * N_OBS,), dtype=np.float32)
        self._samples = [deque(maxlen=RENDER_SAMPLES) for _ in range(n)]
        self._figure = None

    # ------------------------------------------------------------------ spaces (the same objects every call)
    @functools.lru_cache(maxsize=None)
    def observation_space(self, agent):
        box = spaces.Box(-1.0, 1.0, shape=(N_OBS,), dtype=np.float32)
        if self.observation == "box":
            return box
        return spaces.Dict({"observation": box, "action_mask": spaces.Box(0, 1, shape=(2,), dtype=np.int8)})

    @functools.lru_cache(maxsize=None)
    def action_space(self, agent):
        return spaces.Discrete(2)

    # ------------------------------------------------------------------ API
    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self._rng = np.random.default_rng(seed)
            self._next_day = 0
        elif self._rng is None:
            self._rng = np.random.default_rng()
        day, start, end, soc, self._next_day = plan_pass(self.pool, self.mode, self._rng,
                                                         None if not options else options.get("day"), self._next_day,
                                                         self.horizon, (self._soc_lo, self._soc_hi), self.battery.start_soc)
        self.world.start_row(0, int(day), start, end, soc)
        self._last = self.world.observe()
        self._steps = 0
        self.agents = list(self.possible_agents)
        for q in self._samples:
            q.clear()
        if self.render_mode == "human":
            self.render()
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
        before = self.world.mem[0].copy() if self.render_mode is not None else None
        out = self.world.step(a)
        if before is not None:
            self._record_samples(before)
        self._last = out
        self._steps += 1
        r = out["reward"][0, :, 0].astype(np.float64) * self.reward_scale
        team = float(r.sum())
        rewards = {ag: (team if self.shared_reward else float(r[i])) for i, ag in enumerate(self.possible_agents)}
        term = bool(out["terminated"][0, 0])
        trunc = bool(out["truncated"][0, 0]) or (self.max_cycles is not None and self._steps >= self.max_cycles and not term)
        terminations = {ag: term for ag in self.possible_agents}
        truncations = {ag: trunc for ag in self.possible_agents}
        obs, infos = self._observations(), self._infos()
        if term or trunc:
            self.agents = []
        if self.render_mode == "human":
            self.render()
        return obs, rewards, terminations, truncations, infos

    def action_mask(self, agent: str) -> np.ndarray:
        """``(2,) int8``: which actions ``agent`` may take now (``[1, SOC >= min SOC]``)."""
        i = self._index(agent)
        if self._last is None:
            raise ValueError("action_mask() called before reset()")
        return self._last["action_mask"][0, i].astype(np.int8)

    def state(self) -> np.ndarray:
        """The global state ``(16 N,) float32``: every satellite's observation, in agent order."""
        if self._last is None:
            raise ValueError("state() called before reset()")
        return self._last["observation"][0].reshape(-1).copy()

    def render(self):
        """The scene around the formation now (``rgb_array``: ``(H, W, 3) uint8``; ``human``: shown
        with matplotlib, returns ``None``; no render mode: ``None``): rows from the last
        satellite's disk to the leader's lookahead, every satellite's disk outline in its own
        colour, nadir in white, its last samples darkened; :func:`dtlab.envs.render.render_formation`."""
        if self.render_mode is None:
            return None
        from dtlab.envs.render import render_formation

        w, o = self.world, self._last
        day, g = (int(o["day"][0]), int(o["t"][0])) if o is not None else (0, 0)
        T = int(self.pool.lengths[day]) - self.world.constellation.max_lag
        rows = g - np.asarray(w.tables.lags, np.int64)
        geo = self.pool.geometry
        img = render_formation(w.tables.classes[day][:T], self.scenario, rows, np.asarray(w.tables.cols),
                               geo.primary_radius, geo.lookahead_radius, self._samples)
        if self.render_mode == "rgb_array":
            return img
        import matplotlib.pyplot as plt

        if self._figure is None:
            self._figure = plt.figure(f"constellation_v0 ({self.scenario})")
            self._image = self._figure.gca().imshow(img)
            self._figure.gca().set_axis_off()
        else:
            self._image.set_data(img)
        plt.pause(1.0 / self.metadata["render_fps"])
        return None

    def close(self) -> None:
        if self._figure is not None:
            import matplotlib.pyplot as plt

            plt.close(self._figure)
            self._figure = None

    # ------------------------------------------------------------------ helpers
    def _index(self, agent: str) -> int:
        try:
            return self.possible_agents.index(agent)
        except ValueError:
            raise ValueError(f"unknown agent {agent!r}; agents are {self.possible_agents}") from None

    def _record_samples(self, before: np.ndarray) -> None:
        """The pixels the last step sampled (for :meth:`render`): new bits in the row's sample
        bitmaps, decoded to scene ``(row, column)``."""
        w = self.world
        new = w.mem[0] & ~before  # (WN, N, words)
        slots, sats, words = np.nonzero(new)
        g = int(self._last["t"][0]) - 1  # the step just taken
        for slot, i, word in zip(slots.tolist(), sats.tolist(), words.tolist()):
            trow = g - int(w.tables.lags[i])
            bits = int(new[slot, i, word])
            for b in range(64):
                if bits >> b & 1:
                    r = trow - w.R_P + (slot - (trow - w.R_P)) % w.WN  # the row in trow - R_P .. that has this slot
                    self._samples[i].append((r, w.col0 + 64 * word + b))

    def _observations(self) -> dict:
        o = self._last
        if self.observation == "box":
            return {ag: o["observation"][0, i].copy() for i, ag in enumerate(self.possible_agents)}
        return {ag: {"observation": o["observation"][0, i].copy(), "action_mask": o["action_mask"][0, i].astype(np.int8)}
                for i, ag in enumerate(self.possible_agents)}

    def _infos(self) -> dict:
        o = self._last
        infos = {ag: {"day": int(o["day"][0]), "t": int(o["t"][0]), "local_t": int(o["local_t"][0, i]),
                      "soc_level": int(o["soc_level"][0, i])} for i, ag in enumerate(self.possible_agents)}
        if self.observation == "box":  # the mask's one place (with "dict" it is in the observation)
            for i, ag in enumerate(self.possible_agents):
                infos[ag]["action_mask"] = o["action_mask"][0, i].astype(np.int8)
        return infos


def parallel_env(**options) -> ConstellationParallelEnv:
    """The parallel API env (module docstring)."""
    return ConstellationParallelEnv(**options)


def raw_env(**options):
    """The AEC API env, without PettingZoo's order-enforcing wrapper."""
    return conversions.parallel_to_aec(parallel_env(**options))


def env(**options):
    """The AEC API env, wrapped as PettingZoo's own envs are (order enforcing)."""
    return wrappers.OrderEnforcingWrapper(raw_env(**options))
