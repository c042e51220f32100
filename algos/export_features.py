"""Reference feature extractor of an exported dtlab policy: numpy and the standard library only.

This file is copied into an export folder (as ``features.py``) and runs on the flight computer. It
turns what the satellite's lookahead sensor saw into exactly the inputs dtlab's learned planners
read in the *base* problem (one satellite, sample or not), bit for bit:

* :meth:`FeatureExtractor.features`: the world's ``features`` observation, ``(13,) float32``
  ``[SOC / capacity, presence of class 0, 1, 2 in the primary disk, presence in the lookahead
  view, fraction of each class in the primary disk, fraction in the view]``; with
  ``feature_set="rich"`` ``(18,)``: the 13 and the 5 rich columns ``dist_ge0, dist_ge1, dist_ge2,
  share_eq2, share_ge1`` (dtlab's ``features: rich``).
* :meth:`FeatureExtractor.qstate`: the Q-learning state ``SOC * 64 + bits`` (bit ``k`` = class
  ``k`` in the primary disk, bit ``3 + k`` = class ``k`` in the lookahead view).
* :meth:`FeatureExtractor.pooled`: the pooled lookahead image ``(3, gh, gw) uint8`` of the image
  networks (per-class pixel counts in ``block`` cells).
* :meth:`FeatureExtractor.rewards_ahead`: what a sample would earn at the next ``H`` steps (``-1``
  where only no data is in reach), what MPC plans over.

The sensor
----------
The lookahead image of step ``t`` is ``(R_L + 1, 2 R_L + 1) uint8`` (``(101, 201)`` by default):
row ``dt = 0 .. R_L`` is the ground row ``dt`` steps ahead of nadir (row 0 = the nadir row),
column ``R_L + dj`` is ``dj`` pixels across the ground track. Values 0 / 1 / 2 are the classes
(low / medium / high science value); anything else (255) is no data. Pixels outside the view disk
``dt**2 + dj**2 <= R_L**2`` are ignored (treated as no data) whatever they hold.

The primary disk (radius ``R_P``, 27 px) reaches ``R_P`` rows *behind* nadir too, which the current
image does not show: the extractor keeps the nadir rows (row 0) of the last ``R_P`` images. After
:meth:`FeatureExtractor.reset` they are no data (a day's first rows have nothing behind them), or
the rows given as ``past_rows`` (a pass that starts in the middle of a day).

The day's end. dtlab's tables treat the rows after a day's last row as no data and, once the day is
over (``t >= L``), report nothing at all (features of an empty scene, ``rewards_ahead`` all ``-1``).
Give the pass length to :meth:`FeatureExtractor.reset` (``day_steps``) and the extractor does the
same: image rows at or after the end are ignored, and steps at or after it earn ``-1``. Without it
the extractor trusts the images alone, which matches dtlab at every step ``t < L`` for the 13
features, the Q-state and the pooled image (dtlab's images are no data past the end), but not the
rich columns nor ``rewards_ahead`` for steps that look past the end (the last ``R_L`` steps).

Arithmetic (as dtlab's): counts are integers; a fraction is ``float32(count) / float32(region
size)`` (2,289 pixels for the disk, 15,809 for the view by default: no data lowers every fraction);
``SOC / capacity`` is ``float32(SOC) / float32(capacity)``; the rich distances and shares are
``float64(steps) / H`` rounded once to float32 (``H = R_L - R_P = 73``).

Usage, once per step::

    ex = FeatureExtractor(spec)            # spec: the export's spec.json (or None: dtlab's defaults)
    ex.reset(day_steps=L)                  # at the start of each pass
    for each step:
        ex.step(lookahead_image)           # (101, 201) uint8
        x = ex.features(soc)               # or ex.qstate(soc), ex.pooled((8, 8)), ex.rewards_ahead(73)
"""

from __future__ import annotations

import math

import numpy as np

NO_DATA = 255
N_CLASSES = 3
N_QBITS = 64
N_BASE_FEATURES = 13
N_RICH = 5
FEATURE_SETS = ("default", "rich")
FEATURE_NAMES = (
    "soc",
    "primary_has0", "primary_has1", "primary_has2",
    "lookahead_has0", "lookahead_has1", "lookahead_has2",
    "primary_frac0", "primary_frac1", "primary_frac2",
    "lookahead_frac0", "lookahead_frac1", "lookahead_frac2",
)
RICH_NAMES = ("dist_ge0", "dist_ge1", "dist_ge2", "share_eq2", "share_ge1")
MAX_LOOKAHEAD = 127  # dtlab's per-step tables count a view row (2 R_L + 1 pixels) in one byte

#: dtlab's defaults (Geometry(), Battery(), the scenarios' rewards)
DEFAULTS = {"primary_radius": 27, "lookahead_radius": 100, "capacity": 100, "rewards": (1, 10, 100)}


def _int(value, name: str, lo: int, hi: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name} must be an integer, got {value!r}")
    v = int(value)
    if v < lo or (hi is not None and v > hi):
        raise ValueError(f"{name} must be in {lo}..{'' if hi is None else hi}, got {v}")
    return v


def _half_widths(radius: int, dts) -> np.ndarray:
    """Half width ``floor(sqrt(R**2 - dt**2))`` of each disk row ``dt`` (exact integers), int64."""
    return np.array([math.isqrt(radius * radius - d * d) for d in dts], dtype=np.int64)


def parse_spec(spec: dict | None) -> dict:
    """The extractor's settings from ``spec``: a flat dict (``lookahead_radius``,
    ``primary_radius``, ``width``, ``capacity``, ``rewards``, ``rich_horizon``) or an export's
    ``spec.json`` (``geometry`` and ``battery`` sections; other keys are ignored). Missing keys take
    dtlab's defaults. Returns a flat dict; ``ValueError`` on a bad value."""
    spec = {} if spec is None else spec
    if not isinstance(spec, dict):
        raise ValueError(f"spec must be a dict or None, got {type(spec).__name__}")
    geo = spec.get("geometry", spec)
    bat = spec.get("battery", spec)
    if not isinstance(geo, dict) or not isinstance(bat, dict):
        raise ValueError("spec: 'geometry' and 'battery' must be objects")
    R_L = _int(geo.get("lookahead_radius", DEFAULTS["lookahead_radius"]), "lookahead_radius", 0, MAX_LOOKAHEAD)
    R_P = _int(geo.get("primary_radius", DEFAULTS["primary_radius"]), "primary_radius", 0, R_L)
    width = _int(geo.get("width", 2 * R_L + 1), "width", 1)
    if width != 2 * R_L + 1:
        raise ValueError(f"width ({width}) must be 2 * lookahead_radius + 1 = {2 * R_L + 1}")
    capacity = _int(bat.get("capacity", DEFAULTS["capacity"]), "capacity", 1)
    rewards = spec.get("rewards", DEFAULTS["rewards"])
    if not isinstance(rewards, (list, tuple, np.ndarray)) or len(rewards) != N_CLASSES:
        raise ValueError(f"rewards must hold one reward per class ({N_CLASSES}), got {rewards!r}")
    rewards = tuple(_int(r, "a class reward", 0) for r in rewards)
    rich = spec.get("rich_horizon", geo.get("rich_horizon"))
    rich = R_L - R_P if rich is None else _int(rich, "rich_horizon", 1, R_L - R_P)
    return {"lookahead_radius": R_L, "primary_radius": R_P, "width": width, "capacity": capacity,
            "rewards": rewards, "rich_horizon": rich}


class FeatureExtractor:
    """Inputs of dtlab's base-problem planners from the lookahead images of one pass (module docstring).

    Args:
        spec: geometry, battery capacity and class rewards (:func:`parse_spec`); ``None``: dtlab's
            defaults (R_P = 27, R_L = 100, capacity 100, rewards 1 / 10 / 100).

    Attributes:
        t: steps since :meth:`reset` of the current image (0 at the first :meth:`step`; -1 before it).
        primary_size, lookahead_size: pixels in the primary disk and in the lookahead view.
        max_ahead: the longest :meth:`rewards_ahead` horizon, ``R_L - R_P + 1`` (74): the steps
            ``t .. t + R_L - R_P`` have their whole primary disk in the view or behind nadir.
    """

    def __init__(self, spec: dict | None = None):
        s = parse_spec(spec)
        self.spec = s
        R_L, R_P = s["lookahead_radius"], s["primary_radius"]
        self.lookahead_radius, self.primary_radius = R_L, R_P
        self.capacity = s["capacity"]
        self.rewards = np.array(s["rewards"], dtype=np.int64)
        self.rich_horizon = s["rich_horizon"]
        W = 2 * R_L + 1
        c = R_L  # the ground-track column of the image
        self.image_shape = (R_L + 1, W)
        self.max_ahead = R_L - R_P + 1
        # window: R_P past nadir rows (oldest first), then the R_L + 1 rows of the current image
        self._win = np.full((R_P + R_L + 1, W), NO_DATA, dtype=np.uint8)
        self._img = self._win[R_P:]  # a view: the current image (outside the view disk: always 255)
        dt, dj = np.meshgrid(np.arange(R_L + 1), np.arange(-R_L, R_L + 1), indexing="ij")
        self._inside = dt * dt + dj * dj <= R_L * R_L
        self.lookahead_size = int(self._inside.sum())
        # primary disk: window rows R_P + dt (dt = -R_P .. R_P), columns c - h .. c + h
        hp = _half_widths(R_P, range(-R_P, R_P + 1))
        rows = np.repeat(np.arange(2 * R_P + 1), 2 * hp + 1)
        cols = np.concatenate([np.arange(c - h, c + h + 1) for h in hp])
        self._primary_idx = (rows * W + cols).astype(np.intp)
        self.primary_size = int(self._primary_idx.size)
        # best class of the disk of step t + s (s = 0 .. R_L - R_P): the max over its rows i of the best
        # class of window row s + i within |dj| <= hp[i]; flat index (2 R_P + 1, max_ahead) into the
        # table rowbest (R_P + 1, window rows) of :meth:`classes_ahead`
        n_rows = self._win.shape[0]
        s_ = np.arange(self.max_ahead)[None, :]
        i_ = np.arange(2 * R_P + 1)[:, None]
        self._ahead_idx = (hp[:, None] * n_rows + s_ + i_).astype(np.intp)
        self._sizes = (np.float32(self.primary_size), np.float32(self.lookahead_size))
        self._bit_weights = (1 << np.arange(2 * N_CLASSES)).astype(np.int64)
        self._ks = np.arange(N_CLASSES, dtype=np.int8)[:, None]
        self._pool_cells: dict[tuple[int, int], np.ndarray] = {}
        self.reset()

    # ------------------------------------------------------------------ the pass
    def reset(self, day_steps: int | None = None, past_rows: np.ndarray | None = None) -> None:
        """Start a pass: the rows behind nadir are no data (or ``past_rows``).

        Args:
            day_steps: steps of the day from this pass's first image on (the day's length ``L``
                when the pass starts at its first step, ``L - start`` otherwise); ``None``: unknown
                (module docstring, "The day's end").
            past_rows: ``(n, 2 R_L + 1)`` nadir rows (row 0 of the images) of the ``n`` steps before
                the pass, oldest first (a pass that starts mid-day); the last ``R_P`` are kept.
        """
        self.day_steps = None if day_steps is None else _int(day_steps, "day_steps", 0)
        self._win[:] = NO_DATA
        if past_rows is not None:
            p = self._as_image(past_rows, ndim=2, what="past_rows")
            R_P = self.primary_radius
            m = min(p.shape[0], R_P)
            if m:
                self._win[R_P - m: R_P] = p[p.shape[0] - m:]
        self.t = -1
        self._cache: dict = {}

    def step(self, lookahead: np.ndarray) -> None:
        """Take the lookahead image of the next step (call once per step, in order)."""
        img = self._as_image(lookahead, ndim=2, what="lookahead")
        if img.shape[0] != self.image_shape[0]:
            raise ValueError(f"lookahead must have shape {self.image_shape}, got {img.shape}")
        R_P = self.primary_radius
        if self.t >= 0 and R_P > 0:  # the previous nadir row moves behind nadir
            self._win[: R_P - 1] = self._win[1:R_P]
            self._win[R_P - 1] = self._win[R_P]
        np.copyto(self._img, img, where=self._inside)
        self.t += 1
        if self.day_steps is not None:  # rows at or after the day's end are no data
            n = self.day_steps - self.t
            if n < self.image_shape[0]:
                self._img[max(n, 0):] = NO_DATA
        self._cache = {}

    @property
    def past_end(self) -> bool:
        """Whether the current step is at or after the day's end (only with ``day_steps``)."""
        return self.day_steps is not None and self.t >= self.day_steps

    # ------------------------------------------------------------------ outputs
    def counts(self) -> np.ndarray:
        """``(6,) int64``: pixels of class 0, 1, 2 in the primary disk, then in the lookahead view."""
        self._check_stepped()
        out = self._cache.get("counts")
        if out is None:
            out = np.zeros(2 * N_CLASSES, dtype=np.int64)
            if not self.past_end:
                disk = self._win.ravel()[self._primary_idx]
                for k in range(N_CLASSES):
                    out[k] = np.count_nonzero(disk == k)
                    out[N_CLASSES + k] = np.count_nonzero(self._img == k)  # 255 outside the view disk
            self._cache["counts"] = out
        return out

    def features(self, soc: int, feature_set: str = "default") -> np.ndarray:
        """The network input at SOC ``soc`` (integer percent, ``0 .. capacity``): ``(13,) float32``
        (``"default"``: the world's ``features``) or ``(18,) float32`` (``"rich"``: the 13 and the 5
        rich columns). A new array."""
        if feature_set not in FEATURE_SETS:
            raise ValueError(f"unknown feature set {feature_set!r}; expected one of {FEATURE_SETS}")
        soc = _int(soc, "soc", 0, self.capacity)
        n = N_BASE_FEATURES + (N_RICH if feature_set == "rich" else 0)
        out = np.empty(n, dtype=np.float32)
        out[0] = np.float32(soc) / np.float32(self.capacity)
        c = self.counts()
        out[1:7] = c > 0
        out[7:10] = c[:N_CLASSES].astype(np.float32) / self._sizes[0]
        out[10:13] = c[N_CLASSES:].astype(np.float32) / self._sizes[1]
        if feature_set == "rich":
            out[13:] = self.rich()
        return out

    def rich(self) -> np.ndarray:
        """``(5,) float32``: ``dist_ge0, dist_ge1, dist_ge2`` (steps ``s`` in ``1..H`` to the first step
        ``t + s`` whose sample earns class ``>= k``, over ``H``; 1.0 when none) and ``share_eq2,
        share_ge1`` (share of the steps ``t + 1 .. t + H`` whose sample earns class 2 / class >= 1),
        ``H = rich_horizon`` (73)."""
        H = self.rich_horizon
        if H < 1:
            raise ValueError("the rich features need lookahead_radius > primary_radius (H = R_L - R_P >= 1)")
        b = self.classes_ahead(H + 1)[1:]
        hit = b[None, :] >= self._ks  # (3, H)
        out = np.empty(N_RICH, dtype=np.float64)  # float64(steps) / H, then rounded once to float32
        out[:N_CLASSES] = np.where(hit.any(axis=1), (hit.argmax(axis=1) + 1) / H, 1.0)
        out[3] = np.count_nonzero(b == 2) / H
        out[4] = np.count_nonzero(hit[1]) / H
        return out.astype(np.float32)

    def qstate(self, soc: int) -> int:
        """The Q-learning state ``SOC * 64 + bits`` (bits 0-2: class in the primary disk, 3-5: in the view)."""
        soc = _int(soc, "soc", 0, self.capacity)
        bits = int(((self.counts() > 0).astype(np.int64) * self._bit_weights).sum())
        return soc * N_QBITS + bits

    def classes_ahead(self, H: int) -> np.ndarray:
        """``(H,) int8``: the best class in the primary disk of steps ``t .. t + H - 1`` (``-1``: only
        no data in reach, or past the day's end); ``H`` in ``1 .. max_ahead``."""
        H = _int(H, "H", 1, self.max_ahead)
        self._check_stepped()
        best = self._cache.get("ahead")
        if best is None:
            R_P = self.primary_radius
            c = self.lookahead_radius
            # class + 1 (0 = no data) of the columns |dj| <= R_P, laid out (dj, window row)
            v = np.minimum(self._win[:, c - R_P: c + R_P + 1].T, N_CLASSES)
            v += 1
            v &= 3
            m = np.maximum(v[R_P::-1], v[R_P:])  # row h: |dj| = h
            np.maximum.accumulate(m, axis=0, out=m)  # row h: best within |dj| <= h
            best = m.ravel()[self._ahead_idx].max(axis=0).astype(np.int8) - np.int8(1)
            if self.day_steps is not None:
                best[max(self.day_steps - self.t, 0):] = -1
            self._cache["ahead"] = best
        return best[:H].copy()

    def rewards_ahead(self, H: int) -> np.ndarray:
        """``(H,) int64``: what a sample earns at steps ``t .. t + H - 1`` (the reward of the best
        class in its primary disk; ``-1`` where only no data is in reach or past the day's end);
        ``H`` in ``1 .. max_ahead`` (74)."""
        b = self.classes_ahead(H).astype(np.int64)
        return np.where(b >= 0, self.rewards[np.maximum(b, 0)], -1)

    def pooled(self, block=(8, 8)) -> np.ndarray:
        """``(3, ceil((R_L + 1) / bt), ceil((2 R_L + 1) / bj)) uint8``: pixels of class ``k`` of the
        current image in each ``bt x bj`` block (the image padded with no data at the bottom and
        the right); ``bt * bj <= 255``. A new array."""
        self._check_stepped()
        bt, bj = (_int(b, "block size", 1) for b in block)
        if bt * bj > 255:
            raise ValueError(f"block {(bt, bj)} holds more than 255 pixels; counts would overflow uint8")
        Hh, W = self.image_shape
        gh, gw = -(-Hh // bt), -(-W // bj)
        cell = self._pool_cells.get((bt, bj))
        if cell is None:  # 4 * (block of each image pixel), row-major
            blk = (np.arange(Hh)[:, None] // bt) * gw + np.arange(W)[None, :] // bj
            cell = self._pool_cells[(bt, bj)] = (4 * blk).ravel().astype(np.intp)
        ids = cell + np.minimum(self._img.ravel(), N_CLASSES)  # bin 4 * block + class (3: no data)
        n = np.bincount(ids, minlength=4 * gh * gw).reshape(gh, gw, 4)
        return np.ascontiguousarray(n[:, :, :N_CLASSES].transpose(2, 0, 1), dtype=np.uint8)

    # ------------------------------------------------------------------ helpers
    def _check_stepped(self) -> None:
        if self.t < 0:
            raise RuntimeError("no lookahead image yet: call step(image) first")

    def _as_image(self, a, ndim: int, what: str) -> np.ndarray:
        a = np.asarray(a)
        if a.ndim != ndim or a.shape[-1] != self.image_shape[1]:
            raise ValueError(f"{what} must have {self.image_shape[1]} columns ({ndim}-d), got shape {a.shape}")
        if a.dtype != np.uint8:
            if a.dtype.kind not in "iu" or (a.size and (a.min() < 0 or a.max() > 255)):
                raise ValueError(f"{what} must hold integers 0 .. 255 (uint8), got {a.dtype}")
            a = a.astype(np.uint8)
        return a
