"""The world core: rows of satellite passes over a scene pool, their state, resets and the step.

A :class:`World` holds ``B`` rows. Each row is one pass over one day of a
:class:`~dtlab.envs.pool.ScenePool`: its day, current step ``t``, end step, whether that end is the end
of the day, and the state of each of its satellites (SOC, and in the variants a pointing cell or
shared-target memory). Everything is numpy; the step of all rows is one compiled numba kernel that
applies the rule of :mod:`dtlab.envs.rules`. The env adapters (torchrl, Gymnasium, PettingZoo) only
translate a world's numpy dictionaries into their own types; they hold no dynamics.

Semantics of one step of a row at step ``t`` (docs/world.md):

* the satellites act (:mod:`dtlab.envs.rules`); the row earns the sum of their rewards;
* ``t <- t + 1``; the row is done when ``t`` reaches its end: ``terminated`` when that is the end
  of the day (eval mode, whole-day windows, or a window that ends with its day), ``truncated``
  when a train-mode window ends inside its day (the day goes on: bootstrap from it);
* stepping a row that is already done (without a reset) changes nothing and earns 0.

Modes: ``train`` (each reset draws a day uniformly, a start uniformly among the windows of
``horizon`` steps that fit in it, and a start SOC from ``start_soc``, from the world's own numpy
generator) and ``eval`` (row ``i`` plays day ``i`` from step 0 at the battery's start SOC; ``B``
equals the number of days; every eval episode lasts ``T_max`` steps, so a shorter day's tail is no
data, earns 0, and all rows end together).

The variants define their worlds on this core, each in its own module of
:mod:`dtlab.envs.variants` (the base problem: :mod:`dtlab.envs.variants.base`).
"""

from __future__ import annotations

import sys
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from dtlab.envs.battery import Battery
from dtlab.envs.pool import MODES, ScenePool, check_horizon, check_observations, check_start_soc

DONE_KEYS = ("done", "terminated", "truncated")


@dataclass(frozen=True)
class Spec:
    """What one observation (or the action) of one row looks like; adapters turn it into their own spec.

    Attributes:
        kind: ``box`` (bounded values), ``categorical`` (integers ``0 .. n - 1``) or ``binary`` (bools).
        shape: shape per row (per agent in multi-agent worlds), without the batch dimension.
        dtype: numpy dtype name.
        low, high: bounds of a ``box``.
        n: number of categories of a ``categorical``.
    """

    kind: str
    shape: tuple[int, ...]
    dtype: str
    low: float = 0.0
    high: float = 1.0
    n: int = 0


_getrefcount = sys.getrefcount


class Recycler:
    """Output arrays, handed out fresh and taken back once nobody else holds them.

    Every step returns new arrays (a caller may keep them, e.g. a collector's batch), but
    allocating megabytes of new memory per step costs a page fault per 4 kB. An array whose only
    remaining reference is this pool's (``sys.getrefcount``) is handed out again instead; one still
    referenced anywhere (a tensor made with ``torch.from_numpy`` keeps its array alive) never is.
    """

    def __init__(self, keep: int = 4):
        self.keep = keep
        self.pools: dict = {}

    def empty(self, key, shape, dtype) -> np.ndarray:
        """An array of ``shape`` and ``dtype`` that no caller holds (contents undefined)."""
        k = (key, shape, dtype)  # called several times a step: no normalisation of the key
        pool = self.pools.get(k)
        if pool is None:
            pool = self.pools[k] = []
        for a in pool:
            if _getrefcount(a) <= 3:  # the pool's list, the loop variable, getrefcount's argument
                return a
        a = np.empty(shape, dtype=dtype)
        if len(pool) < self.keep:
            pool.append(a)
        return a


def batch_rows(batch_size, default: int) -> int:
    """``B`` from an int, ``[B]``, ``(B,)`` or ``None`` (-> ``default``); ``ValueError`` otherwise."""
    if batch_size is None:
        return default
    if isinstance(batch_size, (int, np.integer)) and not isinstance(batch_size, bool):
        b = int(batch_size)
    elif isinstance(batch_size, Sequence) or type(batch_size).__name__ == "Size":
        if len(batch_size) != 1:
            raise ValueError(f"batch_size must be an int B or [B] (one batch dimension), got {batch_size!r}")
        b = int(batch_size[0])
    else:
        raise ValueError(f"batch_size must be an int B or [B] (one batch dimension), got {batch_size!r}")
    if b < 1:
        raise ValueError(f"batch_size must be >= 1, got {b}")
    return b


def check_seed(seed) -> int | None:
    """A seed must be ``None`` or a non-negative integer (any size)."""
    if seed is None:
        return None
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer or None, got {seed!r}")
    return int(seed)


class World(ABC):
    """Rows of passes over a scene pool (module docstring). Subclasses are the variants.

    Args:
        pool: the days (:func:`dtlab.envs.pool.build_pool`).
        batch_size: ``B``; train default 1, eval must equal (default) the number of days ``D``.
        mode: ``"train"`` | ``"eval"``.
        horizon: train-mode window length in steps; ``"auto"`` = min(1000, shortest day); ``None`` = whole days.
        start_soc: train-mode start SOC: ``None`` (battery start), int, ``"random"`` or ``(lo, hi)``.
        battery: the battery rule (default :class:`Battery()`).
        seed: seed of the reset generator (``None``: fresh entropy).
        observations: observation keys to produce (subset of :attr:`observation_keys`).
        check_actions: raise ``ValueError`` on actions outside the action space.
    """

    #: satellites per row
    n_agents: int = 1
    #: per-agent outputs (``[B, N, ...]``, even for one satellite)
    multi_agent: bool = False
    #: every observation key this world can produce, and the default subset
    observation_keys: tuple[str, ...] = ()
    default_observations: tuple[str, ...] = ()
    #: the variant's options (:class:`dtlab.envs.variants.VariantOptions`), set by the variant's world
    options = None

    @property
    def variant(self) -> str:
        """The name of the variant this world plays."""
        return str(getattr(self.options, "variant", "base"))

    def __init__(self, pool: ScenePool, batch_size=None, *, mode: str = "train", horizon="auto", start_soc=None,
                 battery: Battery | None = None, seed: int | None = None, observations: Sequence[str] | None = None,
                 check_actions: bool = True):
        if mode not in MODES:
            raise ValueError(f"unknown mode {mode!r}; expected one of {MODES}")
        self.pool = pool
        self.mode = mode
        self.battery = battery or Battery()
        D = pool.n_days
        self.B = batch_rows(batch_size, D if mode == "eval" else 1)
        if mode == "eval" and self.B != D:
            raise ValueError(f"eval mode plays each of the {D} days once: batch_size must be {D} (or None), got {self.B}")
        self.horizon = check_horizon(pool, mode, horizon)
        self._soc_lo, self._soc_hi = check_start_soc(self.battery, mode, start_soc)
        obs = self.default_observations if observations is None else observations
        self.observations = check_observations(obs, self.observation_keys)
        self.check_actions = bool(check_actions)
        #: longest episode in steps (eval: T_max; train: horizon, or T_max for whole days)
        self.max_steps = pool.max_len if (mode == "eval" or self.horizon is None) else self.horizon
        B = self.B
        self.day = np.zeros(B, dtype=np.int64)
        self.t = np.zeros(B, dtype=np.int64)
        self.end = np.zeros(B, dtype=np.int64)
        self.term = np.ones(B, dtype=np.bool_)
        self.soc = np.full(B * self.n_agents, self.battery.start_soc, dtype=np.int64)
        self.rng = np.random.default_rng(check_seed(seed))
        self._rc = Recycler()

    #: the arrays that make up the rows' dynamic state (:meth:`get_state`); a variant adds its own
    state_keys: tuple[str, ...] = ("day", "t", "end", "term", "soc")

    def get_state(self) -> dict:
        """A copy of every row's dynamic state and of the reset generator: ``{name: array}`` for
        :attr:`state_keys` and ``"rng"`` (the generator's state dict). :meth:`set_state` of it on a
        world over the same pool and options continues exactly as this one would (a resumed
        training run restores its env this way)."""
        out = {k: np.array(getattr(self, k), copy=True) for k in self.state_keys}
        out["rng"] = self.rng.bit_generator.state
        return out

    def set_state(self, state: dict) -> None:
        """Restore a :meth:`get_state` snapshot; ``ValueError`` when it does not fit this world
        (another batch size, formation or pointing grid)."""
        if not isinstance(state, dict) or set(state) != {*self.state_keys, "rng"}:
            got = sorted(state) if isinstance(state, dict) else type(state).__name__
            raise ValueError(f"world state: expected the keys {sorted({*self.state_keys, 'rng'})}, got {got}")
        arrays = {}
        for k in self.state_keys:
            cur, new = getattr(self, k), np.asarray(state[k])
            if new.shape != cur.shape or new.dtype != cur.dtype:
                raise ValueError(f"world state: {k} has shape {new.shape} {new.dtype}, this world's is {cur.shape} {cur.dtype}")
            arrays[k] = new.copy()
        rng = np.random.default_rng()
        try:
            rng.bit_generator.state = state["rng"]
        except (TypeError, ValueError, KeyError) as exc:
            raise ValueError(f"world state: not a generator state ({exc})") from None
        for k, v in arrays.items():
            setattr(self, k, v)
        self.rng = rng

    def _empty(self, key: str, shape, dtype) -> np.ndarray:
        """A fresh-or-recycled output array (see :class:`Recycler`)."""
        return self._rc.empty(key, shape, dtype)

    def _copy(self, key: str, a: np.ndarray) -> np.ndarray:
        out = self._rc.empty(key, a.shape, a.dtype)
        np.copyto(out, a)
        return out

    def _step_arrays(self):
        """Fresh-or-recycled arrays a step kernel writes: next ``t`` ``(B,)``, next SOC
        ``(B * n_agents,)``, ``reward`` ``(B, 1)`` (``(B, n_agents, 1)`` in a multi-agent world) and
        the done / terminated / truncated flags ``(B, 1)``."""
        B, N, e = self.B, self.n_agents, self._empty
        rshape = (B, N, 1) if self.multi_agent else (B, 1)
        return (e("state_t", (B,), np.int64), e("state_soc", (B * N,), np.int64), e("reward", rshape, np.float32),
                e("done", (B, 1), np.bool_), e("terminated", (B, 1), np.bool_), e("truncated", (B, 1), np.bool_))

    def _pack_state(self, out: dict, t: np.ndarray, soc: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """Add the wanted state observations (``soc_level`` when ``soc`` is given, ``day``, ``t``) to ``out``."""
        w = self._want
        if soc is not None and w.get("soc_level"):
            out["soc_level"] = self._copy("soc_level", soc)
        if w.get("day"):
            out["day"] = self._copy("day", self.day)
        if w.get("t"):
            out["t"] = self._copy("t", t)
        return out

    # ------------------------------------------------------------------ seeding and resets
    def seed(self, seed: int | None) -> None:
        """Re-seed the reset generator (``None``: fresh entropy)."""
        self.rng = np.random.default_rng(check_seed(seed))

    def _draw_starts(self):
        """``(day, start, end, soc)`` of a fresh pass for every row (module docstring)."""
        B, pool = self.B, self.pool
        if self.mode == "eval":
            day = np.arange(B, dtype=np.int64)
            start = np.zeros(B, dtype=np.int64)
            end = np.full(B, pool.max_len, dtype=np.int64)
            soc = np.full(B, self.battery.start_soc, dtype=np.int64)
            return day, start, end, soc
        rng = self.rng
        day = rng.integers(0, pool.n_days, B, dtype=np.int64)
        L = pool.lengths[day]
        if self.horizon is None:
            start, end = np.zeros(B, dtype=np.int64), L.copy()
        else:
            u = rng.random(B)
            start = (u * (L - self.horizon + 1)).astype(np.int64)
            end = start + self.horizon
        if self._soc_lo == self._soc_hi:
            soc = np.full(B, self._soc_lo, dtype=np.int64)
        else:
            soc = rng.integers(self._soc_lo, self._soc_hi + 1, B, dtype=np.int64)
        return day, start, end, soc

    def reset(self, mask: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """Start new passes on the rows flagged by ``mask`` ``(B,) bool`` (all rows when ``None``).

        Returns the observations of every row and its done flags (new arrays).
        """
        day, start, end, soc = self._draw_starts()
        term = end >= self.pool.lengths[day]
        if mask is not None:
            mask = np.asarray(mask, dtype=np.bool_).reshape(self.B)
            day = np.where(mask, day, self.day)
            start = np.where(mask, start, self.t)
            end = np.where(mask, end, self.end)
            term = np.where(mask, term, self.term)
        self.day, self.t, self.end, self.term = day, start, end, term
        self._reset_agents(soc, mask)
        out = self.observe()
        done = (start >= end)[:, None]
        out["done"] = done
        out["terminated"] = done & term[:, None]
        out["truncated"] = done & ~term[:, None]
        return out

    def start_row(self, i: int, day: int, start: int, end: int, soc: int) -> None:
        """Start row ``i`` on a given pass: ``day``, steps ``start .. end - 1``, start SOC ``soc``
        (for adapters that draw their own starts, e.g. Gymnasium's ``np_random``)."""
        L = int(self.pool.lengths[day])
        if not (0 <= start <= end <= L and 0 <= soc <= self.battery.capacity):
            raise ValueError(f"bad pass: day {day} ({L} steps), steps {start}..{end}, SOC {soc}")
        mask = np.zeros(self.B, dtype=np.bool_)
        mask[i] = True
        for name, v in (("day", day), ("t", start), ("end", end)):
            arr = getattr(self, name).copy()
            arr[i] = v
            setattr(self, name, arr)
        term = self.term.copy()
        term[i] = end >= L
        self.term = term
        self._reset_agents(np.full(self.B, soc, dtype=np.int64), mask)

    def _reset_agents(self, soc: np.ndarray, mask: np.ndarray | None) -> None:
        """Set the per-satellite state of the reset rows (``mask``; all when ``None``) from the drawn
        start SOC ``soc`` ``(B,)`` (the base world: the SOC alone)."""
        self.soc = soc.astype(np.int64) if mask is None else np.where(mask, soc, self.soc)

    # ------------------------------------------------------------------ the variant's part
    def step(self, action, active: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """Step every row with ``action`` (the variant's action layout); returns the observations,
        ``reward`` ``(B, 1) float32`` and the done flags ``(B, 1) bool`` as new arrays.

        ``active`` ``(B,) bool`` (optional): rows not flagged are not stepped (they change nothing
        and earn 0, as a row that is already done); their done flags are reported unchanged.
        """
        if active is None:
            return self._step(action, self.end)
        active = np.asarray(active, dtype=np.bool_).reshape(self.B)
        out = self._step(action, np.where(active, self.end, np.minimum(self.t, self.end)))
        done = (self.t >= self.end)[:, None]
        out["done"] = done
        out["terminated"] = done & self.term[:, None]
        out["truncated"] = done & ~self.term[:, None]
        return out

    @abstractmethod
    def _step(self, action, end: np.ndarray) -> dict[str, np.ndarray]:
        """:meth:`step` with the end step of each row given (a row with ``t >= end`` is frozen)."""

    @abstractmethod
    def observe(self) -> dict[str, np.ndarray]:
        """The wanted observations of every row at its current state (new arrays)."""

    @abstractmethod
    def observation_specs(self) -> dict[str, Spec]:
        """Spec of each produced observation (per row)."""

    @abstractmethod
    def action_spec(self) -> Spec:
        """Spec of the action of one row."""

    @property
    def max_reward(self) -> float:
        """Largest reward one step of one row can earn."""
        return max(self.pool.max_reward, 1.0) * self.n_agents

    def pointing(self) -> np.ndarray | None:
        """``(B, 2) int64`` where each row's primary points (a variant with a pointing state: its
        cell ``(u, v)``), or ``None`` when the primary has no pointing state (it reaches its whole disk)."""
        return None

    def footprint(self, b: int) -> np.ndarray | None:
        """``(K, 2) int64`` offsets ``(dt, dj)`` from nadir that a sample of row ``b`` can take now (a
        variant with a pointing state: its cell's footprint), or ``None`` when the primary reaches
        its whole capability region (the scene tables' best pixel is the sample)."""
        return None

    def done_rows(self) -> np.ndarray:
        """``(B,) bool``: rows whose pass has ended."""
        return self.t >= self.end

    def check_action_array(self, action, n: int, shape: tuple[int, ...] = ()) -> np.ndarray:
        """``action`` as a contiguous int64 array of shape ``(B, *shape)``; ``ValueError`` naming the problem."""
        a = np.asarray(action)
        want = self.B * int(np.prod(shape, dtype=np.int64))
        if a.size != want:
            raise ValueError(f"action must have one entry per row{' and agent' if shape else ''}: "
                             f"shape ({self.B}{''.join(', ' + str(s) for s in shape)}), got {a.shape}")
        if a.dtype.kind not in "biu":
            raise ValueError(f"action must be an integer or bool array, got dtype {a.dtype}")
        a = np.ascontiguousarray(a.reshape(self.B, *shape), dtype=np.int64)
        if self.check_actions and a.size:
            lo, hi = int(a.min()), int(a.max())
            if lo < 0 or hi >= n:
                bad = a[(a < 0) | (a >= n)].ravel()[:3].tolist()
                raise ValueError(f"action out of range: expected 0 .. {n - 1}, got {bad}")
        return a
