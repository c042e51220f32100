"""A Gymnasium env of one satellite (base or slew variant), for users of other RL libraries.

Registered under ``dtlab/DynamicTargeting-v0`` by ``import dtlab`` (and by importing this module)::

    import gymnasium as gym
    import dtlab  # registers the id
    env = gym.make("dtlab/DynamicTargeting-v0", scenario="storm", observation="features", quick=True)

A process that has not imported dtlab (a vector-env worker started by another library) finds the
id as ``gym.make("dtlab:dtlab/DynamicTargeting-v0")`` (Gymnasium imports the module named before
the colon); ``gym.make_vec`` and workers of scripts that import dtlab need nothing extra.

A thin adapter over a one-row :class:`~dtlab.envs.world.World` (the same world and step rule as the
torchrl env; this module does not import torchrl).

* ``observation="features"``: ``Box(.., (F,), float32)``, the world's ``features`` (base: the 13 BC
  features; slew: ``15 + 2 P``, docs/env.md).
* ``observation="features+mask"``: the features with the action mask appended as 0 / 1 floats,
  ``Box(.., (F + A,), float32)`` (a policy that reads the mask from its input, SB3's ``MlpPolicy``).
* ``observation="image"`` (base only): ``Dict(image=Box(0, 255, (1, R_L + 1, 2 R_L + 1), uint8),
  soc=Box(0, 1, (1,), float32))``: the class image of the lookahead view, channel first (class
  index 0 / 1 / 2; 255 outside the view disk or the scene); SB3's ``MultiInputPolicy``.
* ``observation="pixels"`` (base only): ``Box(0, 255, (2, R_L + 1, 2 R_L + 1), uint8)``: channel 0
  the view with classes 0 / 1 / 2 as 85 / 170 / 255 and no data as 0, channel 1 a constant plane
  ``round(255 SOC / capacity)``; SB3's ``CnnPolicy``.
* action: ``Discrete(2)`` (base: 0 off, 1 sample) or ``Discrete(2 M)`` (slew: ``move * 2 + sample``);
  ints, numpy integers and bools are accepted. Reward: the class reward (1 / 10 / 100) when a
  sample is taken, else 0, times ``reward_scale`` (default 1).
* ``render_mode="rgb_array"``: :meth:`DynamicTargetingGym.render` draws the view (scene in the
  scenario's colours, lookahead view, primary disk, pointing, last samples) as ``uint8 H x W x 3``.
* ``info``: ``day`` (pool index), ``t`` (step in the day), ``soc_level`` (integer SOC),
  ``action_mask`` (``int8``; base ``[1, SOC >= min_soc]``), and ``cell`` in the slew variant.
  :meth:`DynamicTargetingGym.action_masks` returns the same mask as ``bool`` (sb3-contrib's
  ``MaskablePPO`` calls it).

Modes: ``train`` (each reset draws a day, a window of ``horizon`` steps and a start SOC from the
env's ``np_random``) and ``eval`` (successive resets play the pool's days in order, whole, from
the battery's start SOC; a seeded reset restarts at day 0; ``reset(options={"day": i})`` picks
day ``i`` in either mode).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from dtlab.envs.battery import Battery
from dtlab.envs.make import make_world, resolve_variant
from dtlab.envs.pool import MODES, check_reward_scale, plan_pass

ENV_ID = "dtlab/DynamicTargeting-v0"  # dtlab.GYM_ID
OBSERVATIONS = ("features", "features+mask", "image", "pixels")
RENDER_SAMPLES = 40  # samples marked by render()
#: ``pixels`` observation: class 0, 1, 2 -> 85, 170, 255; no data (and outside the view) -> 0
PIXEL_LEVELS = np.zeros(256, dtype=np.uint8)
PIXEL_LEVELS[:3] = (85, 170, 255)


class DynamicTargetingGym(gym.Env):
    """One satellite pass at a time over a scene pool (module docstring).

    Args:
        scenario: ``"cloud"`` | ``"storm"``.
        observation: ``"features"`` | ``"features+mask"`` | ``"image"`` | ``"pixels"``.
        mode: ``"train"`` | ``"eval"``.
        split, quick, days, cache_dir: the pool, as in :func:`dtlab.envs.make.make_env`.
        horizon: train-mode window length; ``"auto"`` (default) = min(1000, shortest day); ``None`` = whole days.
        start_soc: train-mode start SOC (``None``, int, ``"random"`` or ``(lo, hi)``).
        capability: ``disk`` | ``lateral`` | ``nadir`` (base variant).
        battery: battery rule (default :class:`Battery()`).
        variant: a single-satellite variant (``"base"``, ``"slew"``, ``"eclipse"`` ...; docs/variants.md),
            its options as further keyword arguments (slew: ``cell``, ``rate``, ``slew_cost``);
            an unknown keyword is a ``TypeError`` (torchrl's ``GymEnv`` relies on it).
        render_mode: ``None`` | ``"rgb_array"``.
        reward_scale: factor on every reward (default 1: the paper's 1 / 10 / 100).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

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
        reward_scale: float = 1.0,
        **options,
    ):
        if observation not in OBSERVATIONS:
            raise ValueError(f"unknown observation {observation!r}; expected one of {OBSERVATIONS}")
        if mode not in MODES:
            raise ValueError(f"unknown mode {mode!r}; expected one of {MODES}")
        self.reward_scale = check_reward_scale(reward_scale)
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"unknown render_mode {render_mode!r}; expected None or 'rgb_array'")
        v, opts = resolve_variant(variant, options)
        if v.multi_agent:
            raise ValueError(f"the Gymnasium env plays one satellite; the {v.name} variant is multi-agent "
                             "(use dtlab.envs.constellation_v0, PettingZoo)")
        if observation in ("image", "pixels") and "lookahead" not in v.observations:
            raise ValueError(f"observation={observation!r} needs the lookahead image, which the {v.name} variant's world "
                             "does not have")
        keys = ("features", "action_mask", "day", "t", "soc_level") + v.info_keys
        if observation in ("image", "pixels"):
            keys = ("soc", "lookahead", "action_mask", "day", "t", "soc_level")
        # the world draws nothing itself: every reset is told its day, window and SOC (from np_random)
        self.world = make_world(scenario, 1, variant=opts, mode="train", split=split or ("test" if mode == "eval" else None),
                                quick=quick, days=days, horizon=None, observations=keys, capability=capability,
                                battery=battery, cache_dir=cache_dir)
        self.info_keys = v.info_keys
        self.pool, self.battery = self.world.pool, self.world.battery
        from dtlab.envs.pool import check_horizon, check_start_soc

        self.mode, self.observation, self.scenario, self.variant = mode, observation, scenario, v.name
        self.horizon = check_horizon(self.pool, mode, horizon)
        self._soc_lo, self._soc_hi = check_start_soc(self.battery, mode, start_soc)
        n_actions = self.world.action_spec().n
        self.action_space = spaces.Discrete(n_actions)
        specs = self.world.observation_specs()
        if observation in ("features", "features+mask"):
            f = specs["features"]
            low, high = np.broadcast_to(np.asarray(f.low, np.float32), f.shape), np.broadcast_to(np.asarray(f.high, np.float32), f.shape)
            if observation == "features+mask":
                low, high = np.concatenate([low, np.zeros(n_actions, np.float32)]), np.concatenate([high, np.ones(n_actions, np.float32)])
            self.observation_space = spaces.Box(low, high, dtype=np.float32)
        elif observation == "image":
            self.observation_space = spaces.Dict(
                {
                    "image": spaces.Box(0, 255, shape=(1, *self.pool.image_shape), dtype=np.uint8),
                    "soc": spaces.Box(0.0, 1.0, shape=(1,), dtype=np.float32),
                }
            )
        else:
            self.observation_space = spaces.Box(0, 255, shape=(2, *self.pool.image_shape), dtype=np.uint8)
        self.render_mode = render_mode
        self._next_day = 0
        self._last: dict | None = None
        self._samples: deque = deque(maxlen=RENDER_SAMPLES)

    # ------------------------------------------------------------------ gymnasium API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start a pass; returns ``(observation, info)``."""
        super().reset(seed=seed)
        if seed is not None:
            self._next_day = 0  # a seeded reset restarts the eval cycle at day 0 (determinism)
        pool, rng, w = self.pool, self.np_random, self.world
        day, start, end, soc, self._next_day = plan_pass(pool, self.mode, rng, None if not options else options.get("day"),
                                                         self._next_day, self.horizon, (self._soc_lo, self._soc_hi),
                                                         self.battery.start_soc)
        w.start_row(0, int(day), start, end, soc)
        self._last = w.observe()
        self._samples.clear()
        return self._obs(), self._info()

    def step(self, action):
        """One step (the world's rule); returns ``(obs, reward, terminated, truncated, info)``.

        ``action``: an int, a numpy integer or bool, or a 0-d / 1-element integer or bool array.
        """
        n = self.action_space.n
        a = np.asarray(action)
        if a.shape not in ((), (1,)) or a.dtype.kind not in "iub" or not 0 <= int(a.reshape(())) < n:
            raise ValueError(f"action must be an integer in 0..{n - 1}, got {action!r}")
        if self._last is None or self.world.done_rows()[0]:
            raise ValueError("step() called after the episode ended; call reset() first")
        before = self._last
        t, day = int(before["t"][0]), int(before["day"][0])
        out = self.world.step(a.reshape(1).astype(np.int64))
        self._last = out
        reward = float(out["reward"][0, 0])
        if reward > 0 and self.render_mode is not None:  # every class earns > 0: a positive reward is a sample
            pixel = self._pointing(day, t)
            if pixel is not None:
                self._samples.append(pixel)
        return self._obs(), reward * self.reward_scale, bool(out["terminated"][0, 0]), bool(out["truncated"][0, 0]), self._info()

    def render(self):
        """``render_mode="rgb_array"``: the view at the current step as ``(H, W, 3) uint8``: the
        scene from ``R_P`` rows behind nadir to ``R_L`` ahead in the scenario's colours, dimmed
        outside the lookahead view, the primary disk's outline (yellow), nadir (white), the pixel a
        sample would take now (magenta), the pointing cell's footprint (tinted magenta; slew) and
        the last samples (dark); :func:`dtlab.envs.render.render_view`."""
        if self.render_mode is None:
            return None
        from dtlab.envs.render import render_view

        o = self._last
        day, t = (int(o["day"][0]), int(o["t"][0])) if o is not None else (0, 0)
        classes = self._classes(day)
        g = self.pool.geometry
        col = int(self.pool.track_cols[day])
        pointing = self._pointing(day, t) if t < int(self.pool.lengths[day]) else None
        fp = self.world.footprint(0)
        footprint = None if fp is None else np.stack([t + fp[:, 0], col + fp[:, 1]], axis=1)
        return render_view(classes, self.scenario, t, col, g.primary_radius, g.lookahead_radius, pointing, self._samples,
                           footprint=footprint)

    def action_masks(self) -> np.ndarray:
        """``(A,) bool``: the actions allowed now (sb3-contrib's ``MaskablePPO`` reads it; the same as
        ``info["action_mask"]``)."""
        if self._last is None:
            raise ValueError("action_masks() called before reset()")
        return self._last["action_mask"][0].astype(np.bool_)

    def _pointing(self, day: int, t: int) -> tuple[int, int] | None:
        """Scene pixel ``(row, column)`` a sample at step ``t`` of ``day`` takes (``None``: nothing
        reachable): the tables' best pixel, or (a variant with a pointing state) the first pixel of
        the highest class in the cell's footprint."""
        col = int(self.pool.track_cols[day])
        fp = self.world.footprint(0)
        if fp is not None:
            classes = self._classes(day)
            if classes is None:
                return None
            r, c = t + fp[:, 0], col + fp[:, 1]
            ok = (r >= 0) & (r < classes.shape[0]) & (c >= 0) & (c < classes.shape[1])
            if not ok.any():
                return None
            k = classes[r[ok], c[ok]].astype(np.int64)
            k[k >= 3] = -1  # no data
            if k.max() < 0:
                return None
            j = int(np.argmax(k))
            return int(r[ok][j]), int(c[ok][j])
        cap = self.pool.capability
        idx = int(self.pool.tables[day].best_pixel[cap][t])
        if idx < 0:
            return None
        dt, dj = self.pool.geometry.offsets(cap)[idx]
        return t + int(dt), col + int(dj)

    # ------------------------------------------------------------------ helpers
    def _classes(self, day: int) -> np.ndarray | None:
        """The ``(T, W)`` classes of pool day ``day`` (``None``: a pool built from tables alone)."""
        scene = self.pool.scenes[day] if self.pool.scenes is not None else None
        if scene is not None and not hasattr(scene, "classes"):
            scene = scene.scene  # a benchmark Day
        return None if scene is None else scene.classes

    def _obs(self):
        o = self._last
        if self.observation == "features":
            return o["features"][0].copy()
        if self.observation == "features+mask":
            return np.concatenate([o["features"][0], o["action_mask"][0].astype(np.float32)])
        img = o["lookahead"][0]
        if self.observation == "image":
            return {"image": img[None].copy(), "soc": o["soc"][0].copy()}
        pixels = np.empty((2, *img.shape), dtype=np.uint8)  # class intensities; SOC as a constant plane
        pixels[0] = PIXEL_LEVELS[img]
        pixels[1] = np.uint8(round(255 * float(o["soc"][0, 0])))
        return pixels

    def _info(self) -> dict:
        o = self._last
        info = {"day": int(o["day"][0]), "t": int(o["t"][0]), "soc_level": int(o["soc_level"][0]),
                "action_mask": o["action_mask"][0].astype(np.int8)}
        for k in self.info_keys:  # the variant's own per-row state (slew: the pointing cell)
            info[k] = int(o[k][0])
        return info


def register() -> None:
    """Register :data:`ENV_ID` with Gymnasium (idempotent; ``import dtlab`` calls it too)."""
    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point="dtlab.envs.gym_adapter:DynamicTargetingGym")


register()
