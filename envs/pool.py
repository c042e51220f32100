"""Scene pools: the days a world plays, with their per-step tables stacked into padded arrays.

A *scene pool* is the list of days a world (:mod:`dtlab.envs.world`) plays, with every per-step table
it needs stacked into padded flat numpy arrays. It also holds the validators of the options every
world and env shares (observations, horizon, start SOC).

Padded layout. With ``D`` days of lengths ``L_d`` and ``T_max = max L_d``, every per-step table
has ``S = T_max + 1`` rows per day (``stride``) and is stored flat, day ``d`` step ``t`` at row
``d * S + t``. Rows ``t >= L_d`` are *no data*: nothing reachable, reward 0, all scene features 0,
Q-bits 0. The extra row ``T_max`` is the observation after a day's last step.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dtlab.envs.battery import Battery
from dtlab.envs.geometry import CAPABILITIES, Geometry
from dtlab.envs.scene import Scene
from dtlab.envs.tables import SceneTables, compute_tables

MODES = ("train", "eval")
N_QBITS = 64  # 6 presence bits: 3 classes in the primary disk, 3 in the lookahead view
NO_DATA = 255
DEFAULT_HORIZON = 1000


@dataclass
class ScenePool:
    """The days an environment plays, as padded flat per-step tables (module docstring).

    Attributes:
        names: ``D`` report labels.
        lengths: ``(D,) int64`` steps of each day.
        stride: ``S = max(lengths) + 1`` rows per day in the flat tables.
        reward: ``(D * S,) float32`` reward a sample earns at each step (0 where nothing is reachable).
        reachable: ``(D * S,) bool`` something can be sampled (``best_class[capability] >= 0``).
        features: ``(D * S, 13) float32`` BC feature rows with column 0 (``SOC / capacity``) left 0.
        qbits: ``(D * S,) int64`` Q-learning presence bits in ``0..63``.
        counts: ``(D * S, 6) int16`` pixels of class 0, 1, 2 in the primary disk, then in the
            lookahead view (the features' presence is ``counts > 0``, their fractions
            ``counts / region_sizes``).
        region_sizes: ``(primary disk, lookahead view)`` pixel counts.
        cls: ``(D * S,) int8`` class a sample takes (``-1`` = nothing reachable).
        capability: which ``best_class`` table decides what a sample earns.
        geometry: sensor radii (the lookahead image is ``(R_L + 1, 2 R_L + 1)``).
        track_cols: ``(D,)`` ground-track column of each day.
        scenes: the scenes, or the benchmark Days holding them (``None`` where only tables
            were given; the lookahead image needs scenes).
        tables: the :class:`SceneTables` of each day (for table-lookup policies: DP, heuristics).
    """

    names: list[str]
    lengths: np.ndarray
    stride: int
    reward: np.ndarray
    reachable: np.ndarray
    features: np.ndarray
    qbits: np.ndarray
    counts: np.ndarray
    region_sizes: tuple[int, int]
    cls: np.ndarray
    capability: str
    geometry: Geometry
    track_cols: np.ndarray
    scenes: list[Any]
    tables: list[SceneTables]
    _image_rows: np.ndarray | None = field(default=None, repr=False)
    _outside: np.ndarray | None = field(default=None, repr=False)

    @property
    def n_days(self) -> int:
        """Number of days ``D``."""
        return len(self.names)

    @property
    def max_len(self) -> int:
        """Longest day, ``T_max`` steps."""
        return int(self.lengths.max())

    @property
    def max_reward(self) -> float:
        """Largest reward one step can earn (the reward spec's upper bound)."""
        return float(self.reward.max(initial=0.0))

    @property
    def image_shape(self) -> tuple[int, int]:
        """Shape ``(R_L + 1, 2 R_L + 1)`` of the lookahead image."""
        r = self.geometry.lookahead_radius
        return (r + 1, 2 * r + 1)

    @property
    def image_stride(self) -> int:
        """Rows per day in :meth:`image_rows` (``S + R_L``: the view of step ``T_max`` fits)."""
        return self.stride + self.geometry.lookahead_radius

    def image_disk(self) -> np.ndarray:
        """``(R_L + 1, 2 R_L + 1) bool``: pixels inside the lookahead view (``dt**2 + dj**2 <= R_L**2``)."""
        r = self.geometry.lookahead_radius
        dt, dj = np.meshgrid(np.arange(r + 1), np.arange(-r, r + 1), indexing="ij")
        return dt * dt + dj * dj <= r * r

    def image_rows(self) -> np.ndarray:
        """``(D * (S + R_L), 2 R_L + 1) uint8``: each day's classes re-centred on its ground track.

        Row ``d * (S + R_L) + r``, column ``R_L + dj`` holds pixel ``(r, track_col + dj)`` of day
        ``d``; pixels outside the scene (columns off the swath, rows ``>= L_d``) are 255. The
        lookahead image of step ``t`` is rows ``t .. t + R_L`` of the day with the pixels outside
        the view disk set to 255. Built on first call (about ``201`` bytes per step and day).
        """
        if self._image_rows is None:
            missing = [n for n, s in zip(self.names, self.scenes) if s is None]
            if missing:
                raise ValueError(
                    f"the 'lookahead' observation needs scenes, but days {missing[:3]} were given as tables only"
                )
            r = self.geometry.lookahead_radius
            width = 2 * r + 1
            rows = np.full((self.n_days, self.image_stride, width), NO_DATA, dtype=np.uint8)
            for d, scene in enumerate(self.scenes):
                scene = _as_scene(scene)
                c = int(self.track_cols[d])
                lo, hi = max(0, c - r), min(scene.W, c + r + 1)
                rows[d, : scene.T, lo - (c - r) : hi - (c - r)] = scene.classes[:, lo:hi]
            self._image_rows = rows.reshape(-1, width)
        return self._image_rows

    def lookahead_images(self, day: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Lookahead images of rows at ``(day[i], t[i])``: ``(B, R_L + 1, 2 R_L + 1) uint8`` (a new array)."""
        rows = self.image_rows()
        base = np.asarray(day, dtype=np.int64) * self.image_stride + np.asarray(t, dtype=np.int64)
        img = rows[base[:, None] + np.arange(self.image_shape[0])]
        img[:, self._image_outside()] = NO_DATA
        return img

    def _image_outside(self) -> np.ndarray:
        if self._outside is None:
            self._outside = ~self.image_disk()
        return self._outside

    def lookahead_image(self, day: int, t: int) -> np.ndarray:
        """Reference lookahead image of day ``day`` at step ``t``: ``(R_L + 1, 2 R_L + 1) uint8``."""
        rows = self.image_rows()
        base = day * self.image_stride + t
        img = rows[base : base + self.image_shape[0]].copy()
        img[~self.image_disk()] = NO_DATA
        return img

    def pad(self, arrays: Sequence[np.ndarray], fill) -> np.ndarray:
        """Stack per-day arrays ``(L_d, ...)`` into ``(D, S, ...)`` padded with ``fill``.

        Handy for table-lookup policies: e.g. a DP action table ``(L_d, 101)`` per day becomes
        ``(D, S, 101)`` and a policy reads ``padded[day, t, soc_level]``.
        """
        if len(arrays) != self.n_days:
            raise ValueError(f"pad needs one array per day ({self.n_days}), got {len(arrays)}")
        first = np.asarray(arrays[0])
        out = np.full((self.n_days, self.stride, *first.shape[1:]), fill, dtype=first.dtype)
        for d, a in enumerate(arrays):
            a = np.asarray(a)
            if a.shape[0] != self.lengths[d]:
                raise ValueError(f"pad: array {d} has {a.shape[0]} rows but day {self.names[d]!r} has {self.lengths[d]} steps")
            out[d, : a.shape[0]] = a
        return out


def _as_scene(obj) -> Scene:
    """The scene of a pool entry (loads a benchmark :class:`~dtlab.envs.benchmark.Day` lazily)."""
    return obj if isinstance(obj, Scene) else obj.scene


def _entry(item, geometry: Geometry, i: int) -> tuple[str, SceneTables, Any]:
    """Normalise one pool entry to ``(name, tables, scene-or-day-or-None)``."""
    if isinstance(item, SceneTables):
        return f"day{i:02d}", item, None
    if isinstance(item, Scene):
        return item.name, compute_tables(item, geometry), item
    if isinstance(item, tuple) and len(item) == 2 and isinstance(item[0], Scene) and isinstance(item[1], SceneTables):
        if item[0].T != item[1].T:
            raise ValueError(f"day {i}: scene has {item[0].T} steps but its tables have {item[1].T}")
        return item[0].name, item[1], item[0]
    if hasattr(item, "tables") and hasattr(item, "scene_path"):  # dtlab.envs.benchmark.Day (scene loaded lazily)
        return item.name, item.tables, item
    raise ValueError(
        f"day {i}: expected a Scene, SceneTables, (Scene, SceneTables) or benchmark Day, got {type(item).__name__}"
    )


def build_pool(days: Sequence, capability: str = "disk", geometry: Geometry | None = None) -> ScenePool:
    """Stack the per-step tables of ``days`` into a :class:`ScenePool`.

    Args:
        days: non-empty sequence of :class:`Scene` (tables computed here with ``geometry``),
            :class:`SceneTables` (no lookahead image then), ``(Scene, SceneTables)`` pairs, or
            benchmark :class:`~dtlab.envs.benchmark.Day` objects.
        capability: ``"disk"`` (default, the primary reach), ``"lateral"`` or ``"nadir"``: which
            ``best_class`` table decides what a sample takes and earns.
        geometry: sensor radii (default :class:`Geometry()`).
    """
    geometry = geometry or Geometry()
    if capability not in CAPABILITIES:
        raise ValueError(f"unknown capability {capability!r}; expected one of {CAPABILITIES}")
    if days is None or len(days) == 0:
        raise ValueError("the scene pool is empty: pass at least one day (or a benchmark split that has days)")
    entries = [_entry(item, geometry, i) for i, item in enumerate(days)]
    names = [e[0] for e in entries]
    tables = [e[1] for e in entries]
    for n, tb in zip(names, tables):
        if capability not in tb.best_class:
            raise ValueError(f"day {n!r}: its tables have no {capability!r} capability")
    lengths = np.array([tb.T for tb in tables], dtype=np.int64)
    D, S = len(tables), int(lengths.max()) + 1
    reward = np.zeros((D, S), dtype=np.float32)
    cls = np.full((D, S), -1, dtype=np.int8)
    features = np.zeros((D, S, 13), dtype=np.float32)
    qbits = np.zeros((D, S), dtype=np.int64)
    counts = np.zeros((D, S, 6), dtype=np.int16)
    sizes = {(tb.primary_size, tb.lookahead_size) for tb in tables}
    if len(sizes) != 1:
        raise ValueError(f"all days must share one geometry (primary and lookahead sizes), got {sorted(sizes)}")
    for d, tb in enumerate(tables):
        L = tb.T
        reward[d, :L] = tb.best_reward(capability)
        cls[d, :L] = tb.best_class[capability]
        features[d, :L, 1:] = tb.scene_features()
        qbits[d, :L] = tb.qbits()
        counts[d, :L, :3] = tb.primary_counts
        counts[d, :L, 3:] = tb.lookahead_counts
    return ScenePool(
        names=names,
        lengths=lengths,
        stride=S,
        reward=reward.reshape(-1),
        reachable=(cls >= 0).reshape(-1),
        features=features.reshape(D * S, 13),
        qbits=qbits.reshape(-1),
        counts=counts.reshape(D * S, 6),
        region_sizes=sizes.pop(),
        cls=cls.reshape(-1),
        capability=capability,
        geometry=geometry,
        track_cols=np.array([tb.track_col for tb in tables], dtype=np.int64),
        scenes=[e[2] for e in entries],
        tables=tables,
    )


def resolve_days(scenario: str, days=None, split: str | None = None, mode: str = "train", quick: bool = False, cache_dir=None):
    """The days an env plays and the geometry of their tables.

    With ``days`` given they are used as they are (a :class:`Scene` of another scenario than
    ``scenario`` is refused). Otherwise the benchmark of ``scenario`` (``quick`` or full) is loaded
    and its ``split`` taken (default ``train`` in train mode, ``test`` in eval mode).
    Returns ``(days, geometry)``.
    """
    if mode not in MODES:
        raise ValueError(f"unknown mode {mode!r}; expected one of {MODES}")
    if scenario not in ("cloud", "storm"):
        raise ValueError(f"unknown scenario {scenario!r}; expected 'cloud' or 'storm'")
    if days is not None:
        days = list(days)
        for i, item in enumerate(days):
            sc = item if isinstance(item, Scene) else item[0] if isinstance(item, tuple) and item else None
            if isinstance(sc, Scene) and sc.scenario != scenario:
                raise ValueError(f"day {i} ({sc.name!r}) is a {sc.scenario!r} scene but scenario={scenario!r}")
        return days, Geometry()
    from dtlab.envs.benchmark import SPLITS, load_benchmark

    split = split or ("train" if mode == "train" else "test")
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r}; expected one of {SPLITS}")
    bench = load_benchmark(scenario, quick=quick, cache_dir=cache_dir)
    chosen = bench.split(split)
    if not chosen:
        raise ValueError(f"the {scenario} benchmark{' (quick)' if quick else ''} has no {split!r} days: the scene pool is empty")
    return chosen, bench.spec.geometry


def check_observations(observations, valid: Sequence[str]) -> tuple[str, ...]:
    """Validate and de-duplicate observation keys (order kept); ValueError names the ``valid`` keys."""
    if isinstance(observations, str):
        observations = (observations,)
    obs = tuple(dict.fromkeys(observations))
    unknown = [k for k in obs if k not in valid]
    if unknown:
        raise ValueError(f"unknown observation key(s) {unknown}; valid keys are {tuple(valid)}")
    if not obs:
        raise ValueError(f"observations is empty; choose from {tuple(valid)}")
    return obs


def check_horizon(pool: ScenePool, mode: str, horizon) -> int | None:
    """Validate the train-mode window length; ValueError if longer than a day.

    ``None`` = whole days; ``"auto"`` = ``DEFAULT_HORIZON`` (1000) steps or the shortest day if
    that is shorter; an int = exactly that many steps (it must fit in every day).
    """
    if mode == "eval" or horizon is None:
        return None
    if horizon == "auto":
        return int(min(DEFAULT_HORIZON, pool.lengths.min()))
    if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) or horizon < 1:
        raise ValueError(f"horizon must be a positive integer number of steps or None, got {horizon!r}")
    shortest = int(pool.lengths.min())
    if horizon > shortest:
        d = int(pool.lengths.argmin())
        raise ValueError(f"horizon {horizon} is longer than day {pool.names[d]!r} ({shortest} steps)")
    return int(horizon)


def check_reward_scale(reward_scale) -> float:
    """The factor on every reward of an adapter: a positive finite number (``ValueError`` otherwise)."""
    if not (isinstance(reward_scale, (int, float, np.integer, np.floating)) and not isinstance(reward_scale, bool)
            and np.isfinite(reward_scale) and reward_scale > 0):
        raise ValueError(f"reward_scale must be a positive finite number, got {reward_scale!r}")
    return float(reward_scale)


def check_start_soc(battery: Battery, mode: str, start_soc) -> tuple[int, int]:
    """Start-SOC range ``(lo, hi)`` (inclusive) from ``None`` (battery start), an int, ``"random"`` or a pair."""
    if start_soc is None:
        return battery.start_soc, battery.start_soc
    if isinstance(start_soc, str):
        if start_soc != "random":
            raise ValueError(f"start_soc must be None, an int, 'random' or a (lo, hi) pair, got {start_soc!r}")
        lo, hi = 0, battery.capacity
    elif isinstance(start_soc, (int, np.integer)) and not isinstance(start_soc, bool):
        lo = hi = int(start_soc)
    elif isinstance(start_soc, (tuple, list)) and len(start_soc) == 2:
        lo, hi = (int(x) for x in start_soc)
    else:
        raise ValueError(f"start_soc must be None, an int, 'random' or a (lo, hi) pair, got {start_soc!r}")
    if not 0 <= lo <= hi <= battery.capacity:
        raise ValueError(f"start_soc range ({lo}, {hi}) must satisfy 0 <= lo <= hi <= capacity ({battery.capacity})")
    if mode == "eval" and lo != hi:
        raise ValueError("eval mode plays whole days from one fixed start SOC; a random start_soc is for train mode")
    return lo, hi


def plan_pass(pool: ScenePool, mode: str, rng: np.random.Generator, day, next_day: int, horizon: int | None,
              soc_range: tuple[int, int], start_soc: int) -> tuple[int, int, int, int, int]:
    """The next one-row pass of the single-pass adapters (Gymnasium, PettingZoo):
    ``(day, start, end, start SOC, next_day)``.

    Eval mode: ``day`` (or the eval cycle's ``next_day``, which then advances) whole, from
    ``start_soc``. Train mode: ``day`` (or one drawn from ``rng``), a window of ``horizon`` steps at
    a start drawn from ``rng`` (``None``: the whole day), a start SOC drawn from ``soc_range``.
    ``day`` must be ``None`` or a day index (``ValueError`` otherwise).
    """
    if day is not None and not (isinstance(day, (int, np.integer)) and 0 <= int(day) < pool.n_days):
        raise ValueError(f"options['day'] must be an integer in 0..{pool.n_days - 1}, got {day!r}")
    if mode == "eval":
        if day is None:
            day, next_day = next_day, (next_day + 1) % pool.n_days
        return int(day), 0, int(pool.lengths[day]), int(start_soc), next_day
    day = int(rng.integers(pool.n_days)) if day is None else int(day)
    L = int(pool.lengths[day])
    if horizon is None:
        start, end = 0, L
    else:
        start = int(rng.integers(0, L - horizon + 1))
        end = start + horizon
    return day, start, end, int(rng.integers(soc_range[0], soc_range[1] + 1)), next_day

