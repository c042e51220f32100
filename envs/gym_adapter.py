"""A Gymnasium env of one satellite, for users of other RL libraries.

Registered on import under ``dtlab/DynamicTargeting-v0``::

    import gymnasium as gym
    import envs.gym_adapter  # registers the id
    env = gym.make("dtlab/DynamicTargeting-v0", scenario="storm", observation="features", quick=True)

It plays the same world as the torchrl :class:`~envs.targeting_env.DynamicTargetingEnv` (same
scene pool, same step semantics, see that module's docstring) for a single pass at a time, in
numpy, without importing torchrl.

* ``observation="features"``: ``Box(0, 1, (13,), float32)``, the BC vector
  ``[SOC/capacity, presence primary (3), presence lookahead (3), fraction primary (3),
  fraction lookahead (3)]``.
* ``observation="image"``: ``Dict(image=Box(0, 255, (R_L + 1, 2 R_L + 1), uint8),
  soc=Box(0, 1, (1,), float32))``; the image is the class image of the lookahead view (255
  outside the view disk or the scene).
* action: ``Discrete(2)`` (0 off, 1 sample); reward: the class reward (1 / 10 / 100) when a sample
  is taken, else 0.
* ``info``: ``day`` (pool index), ``t`` (step in the day), ``soc_level`` (integer SOC) and
  ``action_mask`` (``int8 (2,)``: ``[1, SOC >= min_soc]``).

Modes: ``train`` (each reset draws a day, a window of ``horizon`` steps and a start SOC from the
env's ``np_random``) and ``eval`` (successive resets play the pool's days in order, whole, from
the battery's start SOC; a seeded reset restarts at day 0; ``reset(options={"day": i})`` picks
day ``i`` in either mode).
"""

from __future__ import annotations

from collections.abc import Sequence

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from envs.battery import Battery
from envs.make import (
    MODES,
    build_pool,
    check_horizon,
    check_start_soc,
    resolve_days,
)

ENV_ID = "dtlab/DynamicTargeting-v0"
OBSERVATIONS = ("features", "image")


class DynamicTargetingGym(gym.Env):
    """One satellite pass at a time over a scene pool (module docstring).

    Args:
        scenario: ``"cloud"`` | ``"storm"``.
        observation: ``"features"`` | ``"image"``.
        mode: ``"train"`` | ``"eval"``.
        split, quick, days, cache_dir: the pool, as in :func:`envs.make.make_env`.
        horizon: train-mode window length; ``"auto"`` (default) = min(1000, shortest day); ``None`` = whole days.
        start_soc: train-mode start SOC (``None``, int, ``"random"`` or ``(lo, hi)``).
        capability: ``disk`` | ``lateral`` | ``nadir``.
        battery: battery rule (default :class:`Battery()`).
    """

    metadata = {"render_modes": []}

    def __init__(
        self,
        scenario: str = "cloud",
        *,
        observation: str = "features",
        mode: str = "train",
        split: str | None = None,
        quick: bool = False,
        days: Sequence | None = None,
        horizon: int | str | None = "auto",
        start_soc=None,
        capability: str = "disk",
        battery: Battery | None = None,
        cache_dir=None,
        render_mode=None,
    ):
        if observation not in OBSERVATIONS:
            raise ValueError(f"unknown observation {observation!r}; expected one of {OBSERVATIONS}")
        if mode not in MODES:
            raise ValueError(f"unknown mode {mode!r}; expected one of {MODES}")
        if render_mode is not None:
            raise ValueError("DynamicTargetingGym has no render modes")
        pool_days, geometry = resolve_days(scenario, days, split, mode, quick, cache_dir)
        self.pool = build_pool(pool_days, capability, geometry)
        self.battery = battery or Battery()
        self.mode, self.observation, self.scenario = mode, observation, scenario
        self.horizon = check_horizon(self.pool, mode, horizon)
        self._soc_lo, self._soc_hi = check_start_soc(self.battery, mode, start_soc)
        self.action_space = spaces.Discrete(2)
        if observation == "features":
            self.observation_space = spaces.Box(0.0, 1.0, shape=(13,), dtype=np.float32)
        else:
            self.pool.image_rows()  # needs scenes: fail at construction
            self._outside = ~self.pool.image_disk()
            self.observation_space = spaces.Dict(
                {
                    "image": spaces.Box(0, 255, shape=self.pool.image_shape, dtype=np.uint8),
                    "soc": spaces.Box(0.0, 1.0, shape=(1,), dtype=np.float32),
                }
            )
        self._next_day = 0
        self._day = self._t = self._end = 0
        self._soc = self.battery.start_soc
        self._term = True

    # ------------------------------------------------------------------ gymnasium API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start a pass; returns ``(observation, info)``."""
        super().reset(seed=seed)
        if seed is not None:
            self._next_day = 0  # a seeded reset restarts the eval cycle at day 0 (determinism)
        pool, rng = self.pool, self.np_random
        day = None if not options else options.get("day")
        if day is not None and not 0 <= int(day) < pool.n_days:
            raise ValueError(f"options['day'] must be in 0..{pool.n_days - 1}, got {day}")
        if self.mode == "eval":
            if day is None:
                day, self._next_day = self._next_day, (self._next_day + 1) % pool.n_days
            start, soc = 0, self.battery.start_soc
            end = int(pool.lengths[day])
        else:
            day = int(rng.integers(pool.n_days)) if day is None else int(day)
            L = int(pool.lengths[day])
            if self.horizon is None:
                start, end = 0, L
            else:
                start = int(rng.integers(0, L - self.horizon + 1))
                end = start + self.horizon
            soc = int(rng.integers(self._soc_lo, self._soc_hi + 1))
        self._day, self._t, self._end, self._soc = int(day), start, end, soc
        self._term = end >= int(pool.lengths[day])
        return self._obs(), self._info()

    def step(self, action):
        """One step (same rule as the torchrl env); returns ``(obs, reward, terminated, truncated, info)``."""
        a = np.asarray(action)
        if a.shape not in ((), (1,)) or a.dtype.kind not in "iu" or int(a.reshape(())) not in (0, 1):
            raise ValueError(f"action must be 0 (off) or 1 (sample), got {action!r}")
        action = int(a.reshape(()))
        if self._t >= self._end:
            raise ValueError("step() called after the episode ended; call reset() first")
        pool, b = self.pool, self.battery
        i = self._day * pool.stride + self._t
        sampled = bool(action) and self._soc >= b.min_soc and bool(pool.reachable[i])
        reward = float(pool.reward[i]) if sampled else 0.0
        self._soc = min(b.capacity, self._soc - b.sample_cost * sampled + b.recharge)
        self._t += 1
        done = self._t >= self._end
        return self._obs(), reward, done and self._term, done and not self._term, self._info()

    # ------------------------------------------------------------------ helpers
    def _obs(self):
        pool = self.pool
        socf = np.float32(self._soc) / np.float32(self.battery.capacity)
        if self.observation == "features":
            f = pool.features[self._day * pool.stride + self._t].copy()
            f[0] = socf
            return f
        rows = pool.image_rows()
        base = self._day * pool.image_stride + self._t
        img = rows[base : base + pool.image_shape[0]].copy()
        img[self._outside] = 255
        return {"image": img, "soc": np.array([socf], dtype=np.float32)}

    def _info(self) -> dict:
        return {
            "day": self._day,
            "t": self._t,
            "soc_level": self._soc,
            "action_mask": np.array([1, int(self._soc >= self.battery.min_soc)], dtype=np.int8),
        }


if ENV_ID not in gym.registry:
    gym.register(id=ENV_ID, entry_point="envs.gym_adapter:DynamicTargetingGym")
