"""Per-step tables of a scene: everything that does not depend on the agent's choices.

For one scene and one ground-track column these are computed once (numba kernels) and then only
gathered from: the DP, the heuristics, Q-learning, BC and the torchrl env all read the same arrays.

* ``best_class[cap]`` ``(T,) int8``: the highest class a sample with capability ``cap``
  (``nadir``/``lateral``/``disk``) can reach at step ``t``; ``-1`` when only no-data is in reach.
* ``best_pixel[cap]`` ``(T,) int16``: index into :meth:`Geometry.offsets` of the pixel taken
  (the tie rule of docs/model.md); ``-1`` when nothing can be sampled.
* ``primary_counts`` / ``lookahead_counts`` ``(T, 3) int16``: pixels of each class in the primary
  disk and in the lookahead view (no-data and off-scene pixels counted in neither).

Derived: rewards, class presence (Q-learning bits), class fractions (BC features; fraction of the
region's pixel count, so no-data lowers every fraction).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numba as nb
import numpy as np

from dtlab.envs.files import FileProblem, read_npz
from dtlab.envs.geometry import CAPABILITIES, Geometry
from dtlab.envs.scenarios import N_CLASSES
from dtlab.envs.scene import Scene


@nb.njit(cache=True, parallel=True)
def _packed_row_cumsum(classes):
    """Cumulative class counts along each row, three classes packed in the bytes of one int32.

    ``cum[r, j]`` holds, in byte ``k``, the number of class-``k`` pixels in ``classes[r, :j]``;
    shape ``(T, W + 1)``. Bytes never overflow because the caller passes at most 255 columns (the
    window of the lookahead view around the track).
    """
    T, W = classes.shape
    cum = np.zeros((T, W + 1), dtype=np.int32)
    for r in nb.prange(T):
        acc = 0
        for j in range(W):
            v = classes[r, j]
            if v < 3:
                acc += 1 << (8 * v)
            cum[r, j + 1] = acc
    return cum


@nb.njit(cache=True, parallel=True)
def _region_counts(cum, track_col, dt_min, half_widths):
    """Class counts ``(T, 3)`` in the region whose row ``dt_min + i`` spans ``|dj| <= half_widths[i]``."""
    T = cum.shape[0]
    W = cum.shape[1] - 1
    out = np.zeros((T, 3), dtype=np.int16)
    n_rows = half_widths.shape[0]
    for t in nb.prange(T):
        c0 = 0
        c1 = 0
        c2 = 0
        for i in range(n_rows):
            r = t + dt_min + i
            if r < 0 or r >= T:
                continue
            h = half_widths[i]
            lo = max(track_col - h, 0)
            hi = min(track_col + h, W - 1)
            if lo > hi:
                continue
            d = cum[r, hi + 1] - cum[r, lo]
            c0 += d & 0xFF
            c1 += (d >> 8) & 0xFF
            c2 += (d >> 16) & 0xFF
        out[t, 0] = c0
        out[t, 1] = c1
        out[t, 2] = c2
    return out


@nb.njit(cache=True, parallel=True)
def _scan_best(classes, track_col, offsets, known_best):
    """Best class and chosen pixel per step by scanning ``offsets`` in tie order.

    If ``known_best[t] >= -1`` the best class is already known (from region counts) and the scan
    stops at its first occurrence; otherwise (``known_best`` all ``-2``) the scan keeps the first
    pixel of the highest class. Returns ``(best_class int8 (T,), best_pixel int16 (T,))``.
    """
    T, W = classes.shape
    n = offsets.shape[0]
    best = np.full(T, -1, dtype=np.int8)
    pix = np.full(T, -1, dtype=np.int16)
    for t in nb.prange(T):
        target = known_best[t]
        if target == -1:
            continue
        b = -1
        p = -1
        for i in range(n):
            r = t + offsets[i, 0]
            j = track_col + offsets[i, 1]
            if r < 0 or r >= T or j < 0 or j >= W:
                continue
            v = classes[r, j]
            if v >= 3:
                continue
            if target >= 0:
                if v == target:
                    b = v
                    p = i
                    break
            elif v > b:
                b = v
                p = i
                if b == 2:
                    break
        best[t] = b
        pix[t] = p
    return best, pix


@dataclass
class SceneTables:
    """Per-step tables of one scene seen from one ground-track column (see module docstring)."""

    track_col: int
    rewards: np.ndarray  # (3,) int64 reward of each class
    best_class: dict[str, np.ndarray]
    best_pixel: dict[str, np.ndarray]
    primary_counts: np.ndarray
    lookahead_counts: np.ndarray
    primary_size: int
    lookahead_size: int
    visible_steps: int = 73  # R_L - R_P of the geometry: the future steps whose primary disk the view holds whole
    _cache: dict = field(default_factory=dict, repr=False)

    @property
    def T(self) -> int:
        """Number of steps."""
        return int(self.primary_counts.shape[0])

    def best_reward(self, capability: str = "disk") -> np.ndarray:
        """Reward of the best reachable pixel per step, ``(T,) int64`` (0 where nothing can be sampled)."""
        key = ("reward", capability)
        if key not in self._cache:
            bc = self.best_class[capability].astype(np.int64)
            self._cache[key] = np.where(bc >= 0, self.rewards[np.maximum(bc, 0)], 0)
        return self._cache[key]

    @property
    def primary_presence(self) -> np.ndarray:
        """``(T, 3) bool``: class ``k`` present in the primary disk."""
        return self.primary_counts > 0

    @property
    def lookahead_presence(self) -> np.ndarray:
        """``(T, 3) bool``: class ``k`` present in the lookahead view."""
        return self.lookahead_counts > 0

    @property
    def primary_fraction(self) -> np.ndarray:
        """``(T, 3) float32``: share of the primary disk's pixels that hold class ``k``."""
        return (self.primary_counts / np.float32(self.primary_size)).astype(np.float32)

    @property
    def lookahead_fraction(self) -> np.ndarray:
        """``(T, 3) float32``: share of the lookahead view's pixels that hold class ``k``."""
        return (self.lookahead_counts / np.float32(self.lookahead_size)).astype(np.float32)

    def qbits(self) -> np.ndarray:
        """``(T,) int64`` in ``0..63``: bit ``k`` = class ``k`` in the primary disk, bit ``3+k`` = in the lookahead."""
        if "qbits" not in self._cache:
            w = 1 << np.arange(2 * N_CLASSES)
            bits = np.concatenate([self.primary_presence, self.lookahead_presence], axis=1)
            self._cache["qbits"] = (bits.astype(np.int64) * w).sum(axis=1)
        return self._cache["qbits"]

    def scene_features(self) -> np.ndarray:
        """``(T, 12) float32``: the 12 SOC-free BC features (docs/model.md) per step.

        Order: presence in the primary disk (3), presence in the lookahead (3), fraction in the
        primary disk (3), fraction in the lookahead (3). The full 13-vector prepends ``SOC / 100``.
        """
        if "features" not in self._cache:
            self._cache["features"] = np.concatenate(
                [self.primary_presence, self.lookahead_presence, self.primary_fraction, self.lookahead_fraction],
                axis=1,
            ).astype(np.float32)
        return self._cache["features"]

    # ---- persistence (the benchmark caches tables beside its scenes) ----
    def to_arrays(self) -> dict[str, np.ndarray]:
        """Flat dict of arrays for ``np.savez``."""
        out = {
            "track_col": np.asarray(self.track_col),
            "rewards": self.rewards,
            "primary_counts": self.primary_counts,
            "lookahead_counts": self.lookahead_counts,
            "primary_size": np.asarray(self.primary_size),
            "lookahead_size": np.asarray(self.lookahead_size),
            "visible_steps": np.asarray(self.visible_steps),
        }
        for cap in self.best_class:
            out[f"best_class_{cap}"] = self.best_class[cap]
            out[f"best_pixel_{cap}"] = self.best_pixel[cap]
        return out

    @classmethod
    def from_arrays(cls, a) -> "SceneTables":
        """Inverse of :meth:`to_arrays`."""
        caps = [k[len("best_class_") :] for k in a.keys() if k.startswith("best_class_")]
        return cls(
            track_col=int(a["track_col"]),
            rewards=np.asarray(a["rewards"], dtype=np.int64),
            best_class={c: np.asarray(a[f"best_class_{c}"]) for c in caps},
            best_pixel={c: np.asarray(a[f"best_pixel_{c}"]) for c in caps},
            primary_counts=np.asarray(a["primary_counts"]),
            lookahead_counts=np.asarray(a["lookahead_counts"]),
            primary_size=int(a["primary_size"]),
            lookahead_size=int(a["lookahead_size"]),
            visible_steps=int(a["visible_steps"]) if "visible_steps" in a else 73,
        )

    def save(self, path: str | Path) -> None:
        """Write the tables to an ``.npz`` file."""
        np.savez(path, **self.to_arrays())

    @classmethod
    def load(cls, path: str | Path) -> "SceneTables":
        """Read tables written by :meth:`save` (:class:`dtlab.envs.files.FileProblem` when damaged)."""
        a = read_npz(path, "tables", required=("track_col", "rewards", "primary_counts", "lookahead_counts",
                                               "primary_size", "lookahead_size"))
        try:
            return cls.from_arrays(a)
        except (KeyError, ValueError, TypeError) as exc:
            raise FileProblem(f"{path}: damaged tables file ({type(exc).__name__}: {exc})") from None


def compute_tables(
    scene: Scene,
    geometry: Geometry | None = None,
    track_col: int | None = None,
    rewards: tuple[int, int, int] | None = None,
) -> SceneTables:
    """Compute the per-step tables of ``scene`` seen from ground-track column ``track_col``.

    Args:
        scene: the scene (``classes`` ``(T, W)``).
        geometry: sensor radii; default :class:`Geometry()` (R_P = 27, R_L = 100).
        track_col: ground-track column; default ``W // 2``. Columns outside the swath are no data.
        rewards: reward of classes 0, 1, 2; default the scenario's (1, 10, 100).
    """
    geometry = geometry or Geometry()
    classes = scene.classes
    T, W = classes.shape
    c = W // 2 if track_col is None else int(track_col)
    if not 0 <= c < W:
        raise ValueError(f"ground-track column {c} is outside the scene (width {W})")
    R = geometry.lookahead_radius
    if 2 * R + 1 > 255:
        raise ValueError(f"lookahead radius {R} > 127 px is not supported by the packed counters")
    rw = np.asarray(rewards if rewards is not None else scene.spec.rewards, dtype=np.int64)
    # only the columns of the lookahead view around the track count (any scene width)
    lo, hi = max(0, c - R), min(W, c + R + 1)
    cum = _packed_row_cumsum(np.ascontiguousarray(classes[:, lo:hi]))
    p_dt0, p_h = geometry.primary_rows
    l_dt0, l_h = geometry.lookahead_rows
    pc = _region_counts(cum, c - lo, p_dt0, p_h)
    lc = _region_counts(cum, c - lo, l_dt0, l_h)
    del cum
    disk_best = np.where(pc[:, 2] > 0, 2, np.where(pc[:, 1] > 0, 1, np.where(pc[:, 0] > 0, 0, -1))).astype(np.int8)
    best_class, best_pixel = {}, {}
    unknown = np.full(T, -2, dtype=np.int8)
    for cap in CAPABILITIES:
        known = disk_best if cap == "disk" else unknown
        best_class[cap], best_pixel[cap] = _scan_best(classes, c, geometry.offsets(cap), known)
    return SceneTables(
        track_col=c,
        rewards=rw,
        best_class=best_class,
        best_pixel=best_pixel,
        primary_counts=pc,
        lookahead_counts=lc,
        primary_size=geometry.primary_size,
        lookahead_size=geometry.lookahead_size,
        visible_steps=geometry.visible_steps,
    )
