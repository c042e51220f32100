"""A Gymnasium env of one satellite (base or slew variant), for users of other RL libraries.

Registered on import under ``dtlab/DynamicTargeting-v0``::

    import gymnasium as gym
    import envs.gym_adapter  # registers the id
    env = gym.make("dtlab/DynamicTargeting-v0", scenario="storm", observation="features", quick=True)

A thin adapter over a one-row :class:`~envs.world.World` (the same world and step rule as the
torchrl env; this module does not import torchrl).

* ``observation="features"``: ``Box(.., (F,), float32)``, the world's ``features`` (base: the 13 BC
  features; slew: ``15 + 2 P``, docs/env.md).
* ``observation="image"`` (base only): ``Dict(image=Box(0, 255, (R_L + 1, 2 R_L + 1), uint8),
  soc=Box(0, 1, (1,), float32))``: the class image of the lookahead view (255 outside the view
  disk or the scene).
* action: ``Discrete(2)`` (base: 0 off, 1 sample) or ``Discrete(2 M)`` (slew: ``move * 2 + sample``);
  reward: the class reward (1 / 10 / 100) when a sample is taken, else 0.
* ``info``: ``day`` (pool index), ``t`` (step in the day), ``soc_level`` (integer SOC),
  ``action_mask`` (``int8``; base ``[1, SOC >= min_soc]``), and ``cell`` in the slew variant.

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
from envs.make import make_world
from envs.pool import MODES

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
        capability: ``disk`` | ``lateral`` | ``nadir`` (base variant).
        battery: battery rule (default :class:`Battery()`).
        variant: ``"base"`` | ``"slew"``; slew options ``cell``, ``rate``, ``cost``.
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
        variant: str = "base",
        **options,
    ):
        if observation not in OBSERVATIONS:
            raise ValueError(f"unknown observation {observation!r}; expected one of {OBSERVATIONS}")
        if mode not in MODES:
            raise ValueError(f"unknown mode {mode!r}; expected one of {MODES}")
        if render_mode is not None:
            raise ValueError("DynamicTargetingGym has no render modes")
        if variant not in ("base", "slew"):
            raise ValueError(f"the Gymnasium env plays one satellite: variant must be 'base' or 'slew', got {variant!r}")
        if observation == "image" and variant != "base":
            raise ValueError("observation='image' is available in the base variant only")
        keys = ("features", "action_mask", "day", "t", "soc_level") + (("cell",) if variant == "slew" else ())
        if observation == "image":
            keys = ("soc", "lookahead", "action_mask", "day", "t", "soc_level")
        # the world draws nothing itself: every reset is told its day, window and SOC (from np_random)
        self.world = make_world(scenario, 1, variant=variant, mode="train", split=split or ("test" if mode == "eval" else None),
                                quick=quick, days=days, horizon=None, observations=keys, capability=capability,
                                battery=battery, cache_dir=cache_dir, **options)
        self.pool, self.battery = self.world.pool, self.world.battery
        from envs.pool import check_horizon, check_start_soc

        self.mode, self.observation, self.scenario, self.variant = mode, observation, scenario, variant
        self.horizon = check_horizon(self.pool, mode, horizon)
        self._soc_lo, self._soc_hi = check_start_soc(self.battery, mode, start_soc)
        n_actions = self.world.action_spec().n
        self.action_space = spaces.Discrete(n_actions)
        specs = self.world.observation_specs()
        if observation == "features":
            f = specs["features"]
            self.observation_space = spaces.Box(f.low, f.high, shape=f.shape, dtype=np.float32)
        else:
            self.observation_space = spaces.Dict(
                {
                    "image": spaces.Box(0, 255, shape=self.pool.image_shape, dtype=np.uint8),
                    "soc": spaces.Box(0.0, 1.0, shape=(1,), dtype=np.float32),
                }
            )
        self._next_day = 0
        self._last: dict | None = None

    # ------------------------------------------------------------------ gymnasium API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start a pass; returns ``(observation, info)``."""
        super().reset(seed=seed)
        if seed is not None:
            self._next_day = 0  # a seeded reset restarts the eval cycle at day 0 (determinism)
        pool, rng, w = self.pool, self.np_random, self.world
        day = None if not options else options.get("day")
        if day is not None and not (isinstance(day, (int, np.integer)) and 0 <= int(day) < pool.n_days):
            raise ValueError(f"options['day'] must be an integer in 0..{pool.n_days - 1}, got {day!r}")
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
        w.start_row(0, int(day), start, end, soc)
        self._last = w.observe()
        return self._obs(), self._info()

    def step(self, action):
        """One step (the world's rule); returns ``(obs, reward, terminated, truncated, info)``."""
        n = self.action_space.n
        a = np.asarray(action)
        if a.shape not in ((), (1,)) or a.dtype.kind not in "iu" or not 0 <= int(a.reshape(())) < n:
            raise ValueError(f"action must be an integer in 0..{n - 1}, got {action!r}")
        if self._last is None or self.world.done_rows()[0]:
            raise ValueError("step() called after the episode ended; call reset() first")
        out = self.world.step(a.reshape(1).astype(np.int64))
        self._last = out
        return self._obs(), float(out["reward"][0, 0]), bool(out["terminated"][0, 0]), bool(out["truncated"][0, 0]), self._info()

    # ------------------------------------------------------------------ helpers
    def _obs(self):
        o = self._last
        if self.observation == "features":
            return o["features"][0].copy()
        return {"image": o["lookahead"][0].copy(), "soc": o["soc"][0].copy()}

    def _info(self) -> dict:
        o = self._last
        info = {"day": int(o["day"][0]), "t": int(o["t"][0]), "soc_level": int(o["soc_level"][0]),
                "action_mask": o["action_mask"][0].astype(np.int8)}
        if "cell" in o:
            info["cell"] = int(o["cell"][0])
        return info


if ENV_ID not in gym.registry:
    gym.register(id=ENV_ID, entry_point="envs.gym_adapter:DynamicTargetingGym")
