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

This module also defines the base variant (:class:`BaseWorld`, the paper's problem) and the exact
table rollout of the base problem (:func:`play_table`); :mod:`dtlab.envs.slew` and
:mod:`dtlab.envs.constellation` define the other variants on the same core.
"""

from __future__ import annotations

import sys
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass

import numba as nb
import numpy as np

from dtlab.envs.battery import Battery
from dtlab.envs.pool import MODES, N_QBITS, NO_DATA, ScenePool, check_horizon, check_observations, check_start_soc
from dtlab.envs.rules import base_step

BASE_OBSERVATIONS = ("soc", "soc_level", "features", "qstate", "lookahead", "action_mask", "day", "t")
"""Every observation the base world can produce (docs/env.md)."""
BASE_DEFAULT_OBSERVATIONS = ("soc", "features", "qstate", "action_mask", "day", "t")
"""Observations produced when ``observations`` is not given (everything but the costly image)."""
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
    #: variant name (``base`` | ``slew`` | ``constellation``)
    variant: str = "base"
    #: every observation key this world can produce, and the default subset
    observation_keys: tuple[str, ...] = BASE_OBSERVATIONS
    default_observations: tuple[str, ...] = BASE_DEFAULT_OBSERVATIONS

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


# ----------------------------------------------------------------------------------------------
# the base variant
# ----------------------------------------------------------------------------------------------
@nb.njit(cache=True, nogil=True)
def _gather_kernel(rec64, base, t, end, loc):
    """Copy the record of each row's next step into ``loc`` ``(B, 2) int64`` (16 bytes per row).

    A tight loop of independent loads, so that the CPU keeps many cache misses in flight; the
    arithmetic then runs on ``loc`` in :func:`_base_step_kernel` (about 2.5x faster than one loop
    doing both once the pool outgrows the caches).
    """
    for i in range(t.shape[0]):
        ti = t[i]
        row = base[i] + ti + (1 if ti < end[i] else 0)  # record of step t + 1 (stays at t when frozen)
        loc[i, 0] = rec64[row, 0]
        loc[i, 1] = rec64[row, 1]


@nb.njit(cache=True, nogil=True)
def _base_step_kernel(rec, t, end, soc, term, act, cap, cost, recharge, min_soc, sizes,
                      t_out, soc_out, reward, done, terminated, truncated, socf, feats, qstate, mask,
                      want_soc, want_f, want_q, want_m):  # fmt: skip
    """One step of every row of the base world (the rule: :func:`dtlab.envs.rules.base_step`).

    ``rec`` holds each row's record ``(B, 8) int16`` (from :func:`_gather_kernel`, fields of
    :func:`base_records`); ``t, end, soc`` ``(B,) int64`` and ``term`` ``(B,) bool`` the row state;
    ``act`` ``(B,)`` integer actions (non-zero = sample). Writes the next ``t``/``soc``, the reward,
    the done flags and the wanted observations into the output arrays.
    """
    for i in range(t.shape[0]):
        ti = t[i]
        s = soc[i]
        r = 0
        if ti < end[i]:
            s, r, _on = base_step(s, act[i], rec[i, 0], cap, cost, recharge, min_soc)
            ti += 1
        reward[i] = np.float32(r)
        t_out[i] = ti
        soc_out[i] = s
        d = ti >= end[i]
        done[i] = d
        terminated[i] = d and term[i]
        truncated[i] = d and not term[i]
        sf = np.float32(s) / np.float32(cap)
        if want_soc:
            socf[i] = sf
        if want_f:
            feats[i, 0] = sf
            for k in range(6):
                c = rec[i, 2 + k]
                feats[i, 1 + k] = np.float32(1.0) if c > 0 else np.float32(0.0)
                feats[i, 7 + k] = np.float32(c) / sizes[k]
        if want_q:
            qstate[i] = s * N_QBITS + rec[i, 1]
        if want_m:
            mask[i, 0] = True
            mask[i, 1] = s >= min_soc


@nb.njit(cache=True, nogil=True)
def _base_observe_kernel(rec, soc, cap, min_soc, sizes, socf, feats, qstate, mask, want_soc, want_f, want_q, want_m):
    """The wanted observations of every row from its current record and SOC (resets).

    The same observation code stands in :func:`_base_step_kernel` on purpose: moved into a shared
    row function (inlined or not) the step ran at 6-9 M instead of 18 M env-steps/s at B = 65,536
    (``benchmarks/bench_env.py``), the compiler no longer hoisting the ``want_*`` tests out of the loop.
    """
    for i in range(soc.shape[0]):
        s = soc[i]
        sf = np.float32(s) / np.float32(cap)
        if want_soc:
            socf[i] = sf
        if want_f:
            feats[i, 0] = sf
            for k in range(6):
                c = rec[i, 2 + k]
                feats[i, 1 + k] = np.float32(1.0) if c > 0 else np.float32(0.0)
                feats[i, 7 + k] = np.float32(c) / sizes[k]
        if want_q:
            qstate[i] = s * N_QBITS + rec[i, 1]
        if want_m:
            mask[i, 0] = True
            mask[i, 1] = s >= min_soc


def base_records(pool: ScenePool) -> np.ndarray:
    """The packed per-step records the base world gathers from: ``(D * S, 8) int16``.

    Record ``d * S + j`` holds what a step *into* step ``j`` needs: field 0 the reward of step
    ``j - 1`` (``-1`` where nothing was reachable, 0 for ``j = 0``), field 1 the Q-bits of step
    ``j``, fields 2..7 the class counts of step ``j`` (primary disk 0, 1, 2, lookahead 0, 1, 2).
    A step of a row at ``t`` gathers record ``t + 1``; a reset gathers record ``start``. Each
    record is 16 bytes (a quarter of a cache line: rows stepping through time reuse lines).
    """
    D, S = pool.n_days, pool.stride
    if pool.max_reward > np.iinfo(np.int16).max:
        raise ValueError(f"class rewards up to {np.iinfo(np.int16).max} are supported, got {pool.max_reward:g}")
    rec = np.zeros((D, S, 8), dtype=np.int16)
    prev = np.where(pool.reachable, pool.reward, -1).reshape(D, S)
    rec[:, 1:, 0] = prev[:, :-1]
    rec[:, :, 1] = pool.qbits.reshape(D, S)
    rec[:, :, 2:] = pool.counts.reshape(D, S, 6)
    return rec.reshape(D * S, 8)


class BaseWorld(World):
    """The paper's problem: one satellite per row, action ``0`` off / ``1`` sample.

    Observations (shapes per row): ``soc`` ``(1,) float32`` SOC / capacity; ``soc_level`` ``()``
    integer SOC; ``features`` ``(13,) float32`` [SOC / capacity, presence of each class in the
    primary disk (3) and in the lookahead view (3), fraction of each class in both (3 + 3)];
    ``qstate`` ``()`` ``SOC * 64 + qbits``; ``lookahead`` ``(R_L + 1, 2 R_L + 1) uint8`` class image
    of the lookahead view (255 outside the view or the scene); ``action_mask`` ``(2,) bool``
    ``[True, SOC >= min_soc]``; ``day`` and ``t``. See docs/env.md.
    """

    variant = "base"

    def __init__(self, pool: ScenePool, batch_size=None, **kw):
        super().__init__(pool, batch_size, **kw)
        if "lookahead" in self.observations:
            pool.image_rows()  # fail now (tables-only days) rather than at the first reset
        self._rec = base_records(pool)
        self._rec64 = self._rec.view(np.int64).reshape(-1, 2)
        self._loc = np.empty((self.B, 2), dtype=np.int64)
        self._loc16 = self._loc.view(np.int16)
        p, l_ = pool.region_sizes
        self._sizes = np.array([p] * 3 + [l_] * 3, dtype=np.float32)
        self._want = {k: k in self.observations for k in BASE_OBSERVATIONS}

    # ------------------------------------------------------------------ specs
    def observation_specs(self) -> dict[str, Spec]:
        C, pool = self.battery.capacity, self.pool
        all_specs = {
            "soc": Spec("box", (1,), "float32", 0.0, 1.0),
            "soc_level": Spec("box", (), "int64", 0, C),
            "features": Spec("box", (13,), "float32", 0.0, 1.0),
            "qstate": Spec("categorical", (), "int64", n=(C + 1) * N_QBITS),
            "lookahead": Spec("box", pool.image_shape, "uint8", 0, NO_DATA),
            "action_mask": Spec("binary", (2,), "bool"),
            "day": Spec("categorical", (), "int64", n=pool.n_days),
            "t": Spec("box", (), "int64", 0, pool.max_len),
        }
        return {k: all_specs[k] for k in self.observations}

    def action_spec(self) -> Spec:
        return Spec("categorical", (), "int64", n=2)

    # ------------------------------------------------------------------ observe / step
    def _outputs(self) -> dict[str, np.ndarray]:
        B, w, e = self.B, self._want, self._empty
        return {
            "socf": e("soc", (B if w["soc"] else 0, 1), np.float32),
            "feats": e("features", (B if w["features"] else 0, 13), np.float32),
            "qstate": e("qstate", (B if w["qstate"] else 0,), np.int64),
            "mask": e("action_mask", (B if w["action_mask"] else 0, 2), np.bool_),
        }

    def _pack(self, o: dict, t: np.ndarray, soc: np.ndarray) -> dict[str, np.ndarray]:
        w, out = self._want, {}
        if w["soc"]:
            out["soc"] = o["socf"]
        if w["features"]:
            out["features"] = o["feats"]
        if w["qstate"]:
            out["qstate"] = o["qstate"]
        if w["lookahead"]:
            out["lookahead"] = self.pool.lookahead_images(self.day, t)
        if w["action_mask"]:
            out["action_mask"] = o["mask"]
        return self._pack_state(out, t, soc)

    def observe(self) -> dict[str, np.ndarray]:
        o, w, b = self._outputs(), self._want, self.battery
        rec = self._rec[self.day * self.pool.stride + self.t]
        _base_observe_kernel(rec, self.soc, b.capacity, b.min_soc, self._sizes, o["socf"][:, 0], o["feats"], o["qstate"],
                             o["mask"], w["soc"], w["features"], w["qstate"], w["action_mask"])
        return self._pack(o, self.t, self.soc)

    def _step(self, action, end: np.ndarray) -> dict[str, np.ndarray]:
        a = self.check_action_array(action, 2)
        w, b = self._want, self.battery
        o = self._outputs()
        t_out, soc_out, reward, done, terminated, truncated = self._step_arrays()
        _gather_kernel(self._rec64, self.day * self.pool.stride, self.t, end, self._loc)
        _base_step_kernel(self._loc16, self.t, end, self.soc, self.term, a, b.capacity, b.sample_cost, b.recharge,
                          b.min_soc, self._sizes, t_out, soc_out, reward[:, 0], done[:, 0], terminated[:, 0],
                          truncated[:, 0], o["socf"][:, 0], o["feats"], o["qstate"], o["mask"],
                          w["soc"], w["features"], w["qstate"], w["action_mask"])  # fmt: skip
        self.t, self.soc = t_out, soc_out
        out = self._pack(o, t_out, soc_out)
        out.update(reward=reward, done=done, terminated=terminated, truncated=truncated)
        return out


# ----------------------------------------------------------------------------------------------
# exact table rollouts of the base problem (evaluation)
# ----------------------------------------------------------------------------------------------
@nb.njit(cache=True)
def play_table(action, cls, rewards, start_soc, capacity, cost, recharge, min_soc):
    """Follow ``action[t, soc]`` from ``start_soc`` through :func:`dtlab.envs.rules.base_step`.

    ``cls`` ``(T,) int8`` is the class a sample takes at each step (``-1``: nothing reachable),
    ``rewards`` ``(3,)`` the class rewards. Returns ``(total int64, mix (4,) int64)`` with ``mix``
    = steps off, on class 0, on class 1, on class 2.
    """
    T = action.shape[0]
    soc = start_soc
    total = 0
    mix = np.zeros(4, dtype=np.int64)
    for t in range(T):
        k = cls[t]
        r = rewards[k] if k >= 0 else -1
        soc, got, on = base_step(soc, action[t, soc], r, capacity, cost, recharge, min_soc)
        if on:
            total += got
            mix[1 + k] += 1
        else:
            mix[0] += 1
    return total, mix


@nb.njit(cache=True)
def play_rewards_trace(action, reward, start_soc, capacity, cost, recharge, min_soc):
    """Follow ``action[t, soc]`` with per-step rewards ``reward`` ``(T,)`` (``-1``: nothing reachable).

    Returns the trajectory: ``(total, sampled (T,) int8, soc before each step (T,) int16)``.
    """
    T = action.shape[0]
    soc = start_soc
    total = 0
    acts = np.zeros(T, dtype=np.int8)
    socs = np.zeros(T, dtype=np.int16)
    for t in range(T):
        socs[t] = soc
        soc, got, on = base_step(soc, action[t, soc], reward[t], capacity, cost, recharge, min_soc)
        if on:
            total += got
            acts[t] = 1
    return total, acts, socs
