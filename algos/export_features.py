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

With a timeline (:class:`PassTimeline`, the eclipse variant) the features gain its extra columns
and the Q-state its context. With pointing cells (:class:`PointingCells`, the slew variant: the
primary's boresight points at a cell of a grid) ``features``, ``qstate`` take the boresight's
``cell`` and give the slew world's inputs, and :meth:`FeatureExtractor.action_mask`,
:meth:`FeatureExtractor.cell_classes` and :meth:`FeatureExtractor.next_cell` give the allowed
action codes, the best class of every cell now and ahead, and where the boresight points next;
:meth:`FeatureExtractor.direction_state` gives the slew Q-table's direction state.

The sensor
----------
The lookahead image of step ``t`` is ``(R_L + 1, 2 R_L + 1) uint8`` (``(101, 201)`` by default):
row ``dt = 0 .. R_L`` is the ground row ``dt`` steps ahead of nadir (row 0 = the nadir row),
column ``R_L + dj`` is ``dj`` pixels across the ground track. Values 0 / 1 / 2 are the classes
(low / medium / high science value); anything else (255) is no data. Pixels outside the view disk
``dt**2 + dj**2 <= R_L**2`` are ignored (treated as no data) whatever they hold.

The primary disk (radius ``R_P``, 27 px) reaches ``R_P`` rows *behind* nadir too, which the current
image does not show: the extractor keeps the ground rows it has passed. After
:meth:`FeatureExtractor.reset` the ``R_P`` rows behind the first nadir are no data (a day's first
rows have nothing behind them), or the rows given as ``past_rows`` (a pass that starts mid-day).

How it works (O(R_L) per step, not O(image)). Successive images show one ground track moved on by
one row, so from each image the extractor reads only the pixels that no earlier image of the pass
showed: one per column, the one that enters the view disk (image row ``floor(sqrt(R_L**2 -
dj**2))`` of column ``dj``; the whole view disk of the pass's first image), into a buffer of
ground rows. The class counts of the view, of the primary disk of step ``t`` and of that of step
``t + R_L - R_P`` (the farthest one the view holds whole) are running sums, updated with the pixels
that enter and leave each region; the last gives that step's best class, final from then on, kept
per step for the rich columns and ``rewards_ahead``. ``pooled`` counts the buffer's rows under the
view. A pixel keeps the value it had when first seen: dtlab's images of a pass agree wherever they
overlap; where a sensor's later image shows a pixel otherwise, the extractor does not see it.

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

Speed: ``FeatureExtractor(spec, cells, compiled=True)`` runs a step in one compiled call (numba,
imported only then; :func:`_kernels`; the pointing cells' footprint codes in the same call): the
same integers and float32 roundings, so the same outputs to the bit. The numpy code is the reference,
and needs nothing but numpy.

Usage, once per step::

    ex = FeatureExtractor(spec)            # spec: the export's spec.json (or None: dtlab's defaults)
    ex.reset(day_steps=L)                  # at the start of each pass
    for each step:
        ex.step(lookahead_image)           # (101, 201) uint8
        x = ex.features(soc)               # or ex.qstate(soc), ex.pooled((8, 8)), ex.rewards_ahead(73)
"""

from __future__ import annotations

import math
import sys

import numpy as np

NO_DATA = 255
N_CLASSES = 3
N_QBITS = 64
N_BASE_FEATURES = 13
N_RICH = 5
FEATURE_SETS = ("default", "rich", "window")  # window: pointing cells only
FEATURE_NAMES = (
    "soc",
    "primary_has0", "primary_has1", "primary_has2",
    "lookahead_has0", "lookahead_has1", "lookahead_has2",
    "primary_frac0", "primary_frac1", "primary_frac2",
    "lookahead_frac0", "lookahead_frac1", "lookahead_frac2",
)
RICH_NAMES = ("dist_ge0", "dist_ge1", "dist_ge2", "share_eq2", "share_ge1")
MAX_LOOKAHEAD = 127  # dtlab's per-step tables count a view row (2 R_L + 1 pixels) in one byte

_UINT8 = np.dtype(np.uint8)
# class counts packed in one integer: class k in bits 24 k .. 24 k + 23 (a pixel of class k weighs
# 2**(24 k), no data 0; a sum of at most 255 weights fits an int64)
_FIELD = 24
_F2 = 2 * _FIELD
_MASK = (1 << _FIELD) - 1
_BYTES_SUM = np.uint64(0x0101010101010101)
_reduceat = np.add.reduceat

#: dtlab's defaults (Geometry(), Battery(), the scenarios' rewards)
DEFAULTS = {"primary_radius": 27, "lookahead_radius": 100, "capacity": 100, "sample_cost": 5, "min_soc": 5,
            "rewards": (1, 10, 100)}
_THIRDS = np.array([0.0, 1.0 / 3.0, 2.0 / 3.0, 1.0], dtype=np.float32)  # (class + 1) / 3 of a cell column

_KERNELS: dict = {}


def _kernels() -> dict:
    """The compiled step of ``FeatureExtractor(..., compiled=True)`` (numba, imported and built here,
    once per import of this file, a few seconds; the numpy code is the reference): the same reads,
    writes and integer sums as the numpy code of :meth:`FeatureExtractor.step`, the whole step in
    one call (with pointing cells, their footprint codes and window too: ``step_slide``)."""
    if _KERNELS:
        return _KERNELS
    try:
        import numba
    except ImportError:
        raise ValueError("compiled=True needs numba (pip install numba); compiled=False is the numpy reference") from None
    jit = numba.njit(nogil=True, cache=False)

    @jit
    def _segment(g, off, read, weight, b, e):
        acc = 0
        for i in range(b, e):
            acc += weight[g[off + read[i]]]
        return acc

    @jit
    def step(img, g, codes, codes_b, st, px, cols, write, read, seg_starts, weight):
        # FeatureExtractor.step after a pass's first image, whole; returns the step's presence bits
        # (0 past the day's end). st (int64): t of the last step, the ground buffer's base row, the
        # pass length (-1: unknown), the packed class counts of the view, of the disk of t and of
        # the disk of t + A, then the constants R_L, R_P, A, W
        t = st[0] + 1
        base, L = st[1], st[2]
        R_L, R_P, A, W = st[6], st[7], st[8], st[9]
        lo = hi = 0  # new pixels of rows at or after the day's end (columns lo .. hi - 1): no data
        if L >= 0 and t + R_L >= L:
            n = L - t
            if n <= 0:
                hi = W
            else:
                x = R_L * R_L - n * n  # hv[j] >= n  <=>  |dj| <= isqrt(x)
                w = int(math.sqrt(x))
                while w * w > x:
                    w -= 1
                while (w + 1) * (w + 1) <= x:
                    w += 1
                lo, hi = R_L - w, R_L + w + 1
        # the step's new pixels (flat index px[i] of the image, column cols[i], in address
        # order: fewer cache misses) into the ground buffer, then the packed class counts of the six
        # segments: view in (the new pixels) / out, disk of t in / out, disk of t + A in / out
        off = (t - 1 - R_P - base) * W
        flat = img.ravel()  # a view of a C-ordered image (a copy of another)
        acc = 0
        for i in range(px.shape[0]):
            j = cols[i]
            v = NO_DATA if lo <= j < hi else flat[px[i]]
            g[off + write[i]] = v
            acc += weight[v]
        sums = (acc,
                _segment(g, off, read, weight, seg_starts[1], seg_starts[2]),
                _segment(g, off, read, weight, seg_starts[2], seg_starts[3]),
                _segment(g, off, read, weight, seg_starts[3], seg_starts[4]),
                _segment(g, off, read, weight, seg_starts[4], seg_starts[5]),
                _segment(g, off, read, weight, seg_starts[5], read.shape[0]))
        view = st[3] + sums[0] - sums[1]
        disk = st[4] + sums[2] - sums[3]
        front = st[5] + sums[4] - sums[5]
        u = t + A  # its disk is whole now: its best class is final
        if front != 0 and (L < 0 or u < L):
            c = 3 if front >> 48 else 2 if front >> 24 else 1
            codes[u - base] = c
            codes_b[u - base] = c
        m = (1 << 24) - 1
        bits = 0
        if L < 0 or t < L:
            bits = ((1 if disk & m else 0) | (2 if (disk >> 24) & m else 0) | (4 if disk >> 48 else 0)
                    | (8 if view & m else 0) | (16 if (view >> 24) & m else 0) | (32 if view >> 48 else 0))
        st[0], st[3], st[4], st[5] = t, view, disk, front
        return bits

    @jit
    def _window_slide(ccodes, row_now, row_in, wc, na):
        # the cells' look-ahead window moves on: step t's row (row_now) leaves it, row t + ahead
        # (row_in) enters; na: the codes now, and the best in the window
        for c in range(wc.shape[0]):
            now = ccodes[row_now, c]
            wc[c, now] -= 1
            wc[c, ccodes[row_in, c]] += 1
            na[0, c] = now
            na[1, c] = 3 if wc[c, 3] else 2 if wc[c, 2] else 1 if wc[c, 1] else 0

    @jit
    def cell_step(g, off, write_u, row_u, row_now, row_in, fp, fp_starts, code_lut, ccodes, wc, na):
        # the best code of each cell's footprint in the disk of step u (flat offset off; row row_u),
        # then the window of the next `ahead` steps slides on: step t's row (row_now) leaves it and
        # row t + ahead (row_in) enters; na: the codes now, and the best in the window
        P, n = fp_starts.shape[0], fp.shape[0]
        if write_u:
            for c in range(P):
                e = fp_starts[c + 1] if c + 1 < P else n
                m = 0
                for i in range(fp_starts[c], e):
                    v = code_lut[g[off + fp[i]]]
                    if v > m:
                        m = v
                ccodes[row_u, c] = m
        _window_slide(ccodes, row_now, row_in, wc, na)

    @jit
    def cell_slide(g, st, weight, ahead, px, enter, leave, pair_starts, wv, cnt, ccodes, wc, na):
        # cell_step with each footprint's packed class counts kept (cnt): the footprint of step u is
        # that of step u - 1 moved on one ground row, so per footprint column one pixel enters
        # (wv[enter[i]]) and one leaves (wv[leave[i]]); wv: the weights of the pixels px (flat
        # offsets from the disk of step u), each read once (the pixel that leaves a cell enters the
        # one behind it); st: the step's state, after this step's pixels are in
        t, base, L, R_P, A, W = st[0], st[1], st[2], st[7], st[8], st[9]
        u = t + A
        off = (u - R_P - base) * W
        for j in range(px.shape[0]):
            wv[j] = weight[g[off + px[j]]]
        write_u = L < 0 or u < L
        for c in range(cnt.shape[0]):
            acc = cnt[c]
            for i in range(pair_starts[c], pair_starts[c + 1]):
                acc += wv[enter[i]] - wv[leave[i]]
            cnt[c] = acc
            if write_u:
                ccodes[u - base, c] = 3 if acc >> 48 else 2 if acc >> 24 else 1 if acc else 0
        _window_slide(ccodes, t - base, t + ahead - base, wc, na)

    @jit
    def step_slide(img, g, codes, codes_b, st, px, cols, write, read, seg_starts, weight,
                   ahead, cpx, enter, leave, pair_starts, wv, cnt, ccodes, wc, na):
        # step and cell_slide in one call (the slew variant's compiled step); the presence bits
        bits = step(img, g, codes, codes_b, st, px, cols, write, read, seg_starts, weight)
        cell_slide(g, st, weight, ahead, cpx, enter, leave, pair_starts, wv, cnt, ccodes, wc, na)
        return bits

    @jit
    def window_init(ccodes, row_now, ahead, wc, na):
        # the window of rows row_now + 1 .. row_now + ahead from scratch (a pass's first step)
        wc[:] = 0
        for c in range(ccodes.shape[1]):
            for r in range(row_now + 1, row_now + 1 + ahead):
                wc[c, ccodes[r, c]] += 1
            na[0, c] = ccodes[row_now, c]
            na[1, c] = 3 if wc[c, 3] else 2 if wc[c, 2] else 1 if wc[c, 1] else 0

    @jit
    def cell_features(out, d, v, soc, cap, ps, vs, uv, p, na, tgt2, thirds):
        # the slew world's 15 + 2 M columns (FeatureExtractor._cell_features: the same float64
        # quotients, rounded once to float32)
        out[0] = soc / cap if cap < 16777216 else np.float32(soc) / np.float32(cap)
        out[1] = uv[p, 0]
        out[2] = uv[p, 1]
        m = (1 << 24) - 1
        d0, d1, d2 = d & m, (d >> 24) & m, d >> 48
        v0, v1, v2 = v & m, (v >> 24) & m, v >> 48
        out[3] = 1.0 if d0 else 0.0
        out[4] = 1.0 if d1 else 0.0
        out[5] = 1.0 if d2 else 0.0
        out[6] = 1.0 if v0 else 0.0
        out[7] = 1.0 if v1 else 0.0
        out[8] = 1.0 if v2 else 0.0
        out[9] = d0 / ps
        out[10] = d1 / ps
        out[11] = d2 / ps
        out[12] = v0 / vs
        out[13] = v1 / vs
        out[14] = v2 / vs
        flat = na.reshape(-1)
        for k in range(tgt2.shape[1]):
            out[15 + k] = thirds[flat[tgt2[p, k]]]

    _KERNELS.update(step=step, cell_step=cell_step, cell_slide=cell_slide, step_slide=step_slide,
                    window_init=window_init, cell_features=cell_features)
    return _KERNELS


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
    sample_cost = _int(bat.get("sample_cost", DEFAULTS["sample_cost"]), "sample_cost", 0)
    min_soc = _int(bat.get("min_soc", DEFAULTS["min_soc"]), "min_soc", 0)
    rewards = spec.get("rewards", DEFAULTS["rewards"])
    if not isinstance(rewards, (list, tuple, np.ndarray)) or len(rewards) != N_CLASSES:
        raise ValueError(f"rewards must hold one reward per class ({N_CLASSES}), got {rewards!r}")
    rewards = tuple(_int(r, "a class reward", 0) for r in rewards)
    rich = spec.get("rich_horizon", geo.get("rich_horizon"))
    rich = R_L - R_P if rich is None else _int(rich, "rich_horizon", 1, R_L - R_P)
    return {"lookahead_radius": R_L, "primary_radius": R_P, "width": width, "capacity": capacity,
            "sample_cost": sample_cost, "min_soc": min_soc, "rewards": rewards, "rich_horizon": rich}


class FeatureExtractor:
    """Inputs of dtlab's base-problem planners from the lookahead images of one pass (module docstring).

    Args:
        spec: geometry, battery capacity and class rewards (:func:`parse_spec`); ``None``: dtlab's
            defaults (R_P = 27, R_L = 100, capacity 100, rewards 1 / 10 / 100).
        cells: the pointing cells of the slew variant (:class:`PointingCells`), else ``None``.
        compiled: run each step in one compiled call (numba; ``ValueError`` without it),
            the same outputs to the bit; ``False``: the numpy reference.

    Attributes:
        t: steps since :meth:`reset` of the current image (0 at the first :meth:`step`; -1 before it).
        primary_size, lookahead_size: pixels in the primary disk and in the lookahead view.
        max_ahead: the longest :meth:`rewards_ahead` horizon, ``R_L - R_P + 1`` (74): the steps
            ``t .. t + R_L - R_P`` have their whole primary disk in the view or behind nadir.
    """

    def __init__(self, spec: dict | None = None, cells: "PointingCells | None" = None, compiled: bool = False):
        self._k = _kernels() if compiled else None
        self._st = None  # compiled: the step's state, shared with the kernel (_kernels' step)
        s = parse_spec(spec)
        self.spec = s
        R_L, R_P = s["lookahead_radius"], s["primary_radius"]
        self.lookahead_radius, self.primary_radius = R_L, R_P
        self.capacity = s["capacity"]
        self.rewards = np.array(s["rewards"], dtype=np.int64)
        self.rich_horizon = s["rich_horizon"]
        W = 2 * R_L + 1
        c = R_L  # the ground-track column of the image
        A = R_L - R_P  # step t + A: the farthest whose primary disk the view holds whole
        self.image_shape = (R_L + 1, W)
        self.max_ahead = A + 1
        self._W, self._A = W, A
        cols = np.arange(W)
        hv = _half_widths(R_L, range(-R_L, R_L + 1))  # the view disk: column j shows image rows 0 .. hv[j]
        hp = _half_widths(R_P, range(-R_P, R_P + 1))  # the primary disk: rows -hp .. hp of column c + dj
        inside = np.arange(R_L + 1)[:, None] <= hv[None, :]  # dt**2 + dj**2 <= R_L**2
        self.lookahead_size = int(inside.sum())
        self._outside = np.where(inside, 0, NO_DATA).astype(np.uint8)  # OR-ed in: 255 outside the disk
        self._new_px = (hv * W + cols).astype(np.intp)  # in the image: the pixels seen first at a step
        # what a step reads in the ground buffer, flat offsets from the start of ground row t - 1 - R_P:
        # its new pixels (ground row t + hv), the row that leaves the view (t - 1), the pixels that
        # enter / leave the primary disk of step t (rows t + hp / t - 1 - hp) and of step t + A
        pc = c + np.arange(-R_P, R_P + 1)
        segs = [(R_P + 1 + hv) * W + cols, R_P * W + cols,
                (R_P + 1 + hp) * W + pc, (R_P - hp) * W + pc,
                (R_P + 1 + A + hp) * W + pc, (R_P + A - hp) * W + pc]
        self._read = np.concatenate(segs).astype(np.intp)
        self._write = self._read[:W]
        self._seg_starts = np.cumsum([0] + [len(x) for x in segs[:-1]]).astype(np.intp)
        # a disk's pixels, flat offsets from the start of its first row (its centre row - R_P)
        rows = np.repeat(np.arange(2 * R_P + 1), 2 * hp + 1)
        dcols = np.concatenate([np.arange(c - h, c + h + 1) for h in hp])
        self._disk_px = (rows * W + dcols).astype(np.intp)
        self.primary_size = int(self._disk_px.size)
        # at the first step, the best class of the disks of steps s = 0 .. A at once: the max over the
        # disk's rows i of the best class of window row s + i within |dj| <= hp[i] (window: ground rows
        # -R_P .. R_L); flat index (2 R_P + 1, max_ahead) into the table rowbest (R_P + 1, window rows)
        n_rows = R_P + R_L + 1
        self._ahead_idx = (hp[:, None] * n_rows + np.arange(self.max_ahead)[None, :]
                           + np.arange(2 * R_P + 1)[:, None]).astype(np.intp)
        self._weight = np.zeros(256, dtype=np.int64)  # of each pixel value, for the packed counts
        self._weight[:N_CLASSES] = 1 << (_FIELD * np.arange(N_CLASSES))
        # the code of a step: 1 + the best class in its primary disk (0: nothing in reach)
        self._reward_of_code = np.concatenate([[-1], self.rewards]).astype(np.int64)
        self._class_of_code = np.arange(-1, N_CLASSES, dtype=np.int8)
        self._sizes = (float(self.primary_size), float(self.lookahead_size))
        # the ground buffer: ground row g of the pass at row g - base (255: no data, or not seen yet);
        # the code of step u at u - base (_codes for gathers, _codes_b for bytes.find)
        self._live = R_P + R_L + 2  # rows t - 1 - R_P .. t + R_L
        self._n = 2 * self._live + 512
        self._g = np.full((self._n, W), NO_DATA, dtype=np.uint8)
        self._gflat = self._g.reshape(-1)
        self._codes = np.zeros(self._n, dtype=np.intp)
        self._codes_b = bytearray(self._n)
        self._pool: dict = {}
        self._tie_px = None
        self.cells = cells
        if cells is not None:
            self._setup_cells(cells)
        if self._k is not None:
            if self.lookahead_size >= 1 << 15:
                raise ValueError("compiled=True: the packed class counts of a view this large overflow int64")
            self._kstep = self._k["step"]
            o = np.argsort(self._new_px, kind="stable")  # the new pixels in address order (fewer cache misses)
            self._kargs = (self._new_px[o], o.astype(np.intp), self._write[o], self._read, self._seg_starts, self._weight)
            self._codes_v = np.frombuffer(self._codes_b, dtype=np.uint8)  # the kernel writes _codes_b through it
            self._st = np.zeros(10, dtype=np.int64)
            self._st[6:] = R_L, R_P, A, W
            if cells is not None:
                self._wc = np.zeros((cells.n_cells, 4), dtype=np.int64)  # per cell: the window's codes, counted
                slide = self._slide_pairs(cells)
                self._kslide = self._cargs = None
                if slide is not None:  # cell_slide's arguments after (g, st, weight), step_slide's after the step's
                    self._cnt = np.zeros(cells.n_cells, dtype=np.int64)  # per footprint: its packed class counts
                    cell = (cells.ahead, *slide, np.zeros(slide[0].size, dtype=np.int64), self._cnt, self._ccodes,
                            self._wc, self._na)
                    self._kslide = self._k["step_slide"]
                    self._cargs = (self._gflat, self._st, self._weight) + cell
                    self._sargs = self._kargs + cell
                self._uv = np.array(self._uv_rows, dtype=np.float32).reshape(-1, 2)
        self.reset()
        if self._k is not None:  # compile now, not at the first step: blank images
            for _ in range(3):
                self.step(np.full(self.image_shape, NO_DATA, dtype=np.uint8))
            if cells is not None:
                self.features(0, cell=0)
            self.reset()

    def _setup_cells(self, c: "PointingCells") -> None:
        """Pointing cells (the slew variant): per step, the best code (1 + class, 0: none) of every
        cell's footprint, kept per ground row like the disk codes (``_ccodes``)."""
        R_L, R_P, W = self.lookahead_radius, self.primary_radius, self._W
        off = c.offsets
        if (off[:, 0] ** 2 + off[:, 1] ** 2 > R_P * R_P).any():
            raise ValueError("cells: a footprint pixel lies outside the primary disk of this geometry")
        if not 1 <= c.ahead <= self._A:
            raise ValueError(f"cells: ahead ({c.ahead}) must be in 1..R_L - R_P = {self._A}")
        # footprint pixels, flat offsets from the start of the disk's first row (its centre row - R_P)
        self._fp = ((off[:, 0] + R_P) * W + (R_L + off[:, 1])).astype(np.intp)
        self._fp_starts = c.start[:-1].astype(np.intp)
        P = c.n_cells
        self._ccodes = np.zeros((self._n, P), dtype=np.uint8)
        # the cells' class window: ahead + 1 rows of codes, padded with zeros to whole blocks
        self._wbuf = np.zeros((-(-(c.ahead + 1) // c.window_block) * c.window_block, P), dtype=np.uint8)
        self._tgt = np.where(c.move_target < 0, P, c.move_target).astype(np.intp)  # P: off the grid (code 0)
        self._valid = c.move_target >= 0
        uv = c.cells.astype(np.float32) / c.cell_scale.astype(np.float32)  # float32 division, as dtlab
        self._uv_rows = [tuple(float(x) for x in row) for row in uv]
        cap, cost, lo = self.capacity, self.spec["sample_cost"], self.spec["min_soc"]
        dmax = int(c.move_dist.max()) if c.move_dist.size else 0
        s_, d_ = np.arange(cap + 1)[:, None], np.arange(dmax + 1)[None, :]
        move_ok = s_ - c.slew_cost * d_ >= 0  # dtlab's slew_feasible: soc - slew_cost * d - cost * a >= 0, ...
        sample_ok = (s_ >= lo) & (s_ - c.slew_cost * d_ - cost >= 0)  # ... and a sample needs soc >= min_soc
        self._feas = np.stack([move_ok, sample_ok], axis=2)[:, c.move_dist]  # (SOC, move, sample flag)
        n = (cap + 1) * P * 2 * c.n_moves
        # every (SOC, cell)'s mask at once when small (a few MB): one copy per call
        self._masks = ((self._feas[:, None] & self._valid[None, :, :, None]).reshape(cap + 1, P, -1)
                       if n <= 1 << 23 else None)
        self._code_lut = np.zeros(256, dtype=np.uint8)
        self._code_lut[:N_CLASSES] = np.arange(1, N_CLASSES + 1)  # pixel value -> code (1 + class; no data 0)
        self._na = np.zeros((2, P + 1), dtype=np.uint8)  # codes now / ahead of step _na_t, then 0 (off the grid)
        self._na_t = self._na_base = None
        self._tgt2 = np.concatenate([self._tgt, self._tgt + P + 1], axis=1)  # (P, 2 M) into _na.ravel()

    def _slide_pairs(self, c: "PointingCells"):
        """The compiled step's footprint update (``_kernels`` ``cell_slide``): ``(px, enter, leave,
        starts)``: the pixels read (flat offsets from the disk's first row, each once) and, per cell
        (``starts``) and footprint column, the index into ``px`` of the pixel that enters and of the
        one that leaves when the disk moves on one row; ``None`` where a footprint column is not one
        run of rows (then each step reads whole footprints)."""
        R_P, R_L, W = self.primary_radius, self.lookahead_radius, self._W
        enter, leave, starts = [], [], [0]
        for p in range(c.n_cells):
            off = c.offsets[c.start[p]: c.start[p + 1]]
            for dj in np.unique(off[:, 1]):
                dt = np.sort(off[off[:, 1] == dj, 0])
                if dt[-1] - dt[0] + 1 != dt.size:  # not one run (or a pixel twice)
                    return None
                enter.append((dt[-1] + R_P) * W + R_L + dj)
                leave.append((dt[0] - 1 + R_P) * W + R_L + dj)
            starts.append(len(enter))
        px, idx = np.unique(np.array(enter + leave, dtype=np.intp), return_inverse=True)
        n = len(enter)
        return px.astype(np.intp), idx[:n].astype(np.intp), idx[n:].astype(np.intp), np.array(starts, dtype=np.intp)

    def _cell_codes(self, first_rows: np.ndarray) -> np.ndarray:
        """``(n, P) uint8``: the cell codes of the steps whose disks start at the flat buffer offsets
        ``first_rows`` ``(n,)``."""
        v = self._code_lut.take(self._gflat[first_rows[:, None] + self._fp[None, :]])
        return np.maximum.reduceat(v, self._fp_starts, axis=1)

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
        day_steps = None if day_steps is None else _int(day_steps, "day_steps", 0)
        p = None if past_rows is None else self._as_image(past_rows, ndim=2, what="past_rows")
        self.day_steps = day_steps
        R_P = self.primary_radius
        self._g.fill(NO_DATA)
        self._codes.fill(0)
        self._codes_b[:] = bytes(self._n)
        if self.cells is not None:
            self._ccodes.fill(0)
            self._na_t = self._na_base = None  # a new pass: no cached codes
            if self._k is not None:
                self._wc.fill(0)
        self._base = -1 - R_P  # the ground row at buffer row 0
        self._compact_at = self._n - self.lookahead_radius + self._base - 1  # the step fast path runs while t is below
        if p is not None:
            m = min(p.shape[0], R_P)
            if m:
                self._g[1 + R_P - m: 1 + R_P] = p[p.shape[0] - m:]
        self.t = -1
        # class counts (packed) of the view, of the primary disk of step t and of that of step t + A
        # (compiled: set by the first step, then kept in _st by the kernel; _counts reads them there)
        self._view = self._disk = self._front = 0
        if self._st is not None:
            self._st[:6] = -1, self._base, -1 if day_steps is None else day_steps, 0, 0, 0
            self._qbits = 0

    def step(self, lookahead: np.ndarray) -> None:
        """Take the lookahead image of the next step (call once per step, in order)."""
        st = self._st
        if (st is not None and type(lookahead) is np.ndarray and lookahead.dtype is _UINT8 and lookahead.shape ==
                self.image_shape and 0 <= self.t < self._compact_at):
            if self.cells is None:
                self._qbits = self._kstep(lookahead, self._gflat, self._codes, self._codes_v, st, *self._kargs)
                self.t += 1
            elif self._kslide is not None:  # the step and the footprints in one call
                self._qbits = self._kslide(lookahead, self._gflat, self._codes, self._codes_v, st, *self._sargs)
                self.t += 1
                self._na_t, self._na_base = self.t, self._base
            else:
                self._qbits = self._kstep(lookahead, self._gflat, self._codes, self._codes_v, st, *self._kargs)
                self.t += 1
                self._cells_step()
            return
        a = np.asarray(lookahead)
        if a.dtype is not _UINT8 or a.shape != self.image_shape:
            a = self._as_image(a, ndim=2, what="lookahead")
            if a.shape[0] != self.image_shape[0]:
                raise ValueError(f"lookahead must have shape {self.image_shape}, got {a.shape}")
        t = self.t + 1
        if t == 0:
            return self._first_step(a)
        R_L, base, L = self.lookahead_radius, self._base, self.day_steps
        if t + R_L - base >= self._n:
            self._compact(t)
            base = self._base
        if self._st is not None:  # compiled: the whole step in one call
            self._qbits = self._kstep(a, self._gflat, self._codes, self._codes_v, self._st, *self._kargs)
            self.t = t
            if self.cells is not None:
                self._cells_step()
            return
        lo = hi = 0  # new pixels of rows at or after the day's end (columns lo .. hi - 1): no data
        if L is not None and t + R_L >= L:
            n = L - t
            if n <= 0:
                lo, hi = 0, self._W
            else:
                w = math.isqrt(R_L * R_L - n * n)  # hv[j] >= n  <=>  |dj| <= w
                lo, hi = R_L - w, R_L + w + 1
        off = (t - 1 - self.primary_radius - base) * self._W
        new = a.ravel()[self._new_px]
        if hi:
            new[lo:hi] = NO_DATA
        g = self._gflat[off:]
        g[self._write] = new
        s0, s1, s2, s3, s4, s5 = _reduceat(self._weight.take(g[self._read]), self._seg_starts).tolist()
        self._view += s0 - s1
        self._disk += s2 - s3
        f = self._front = self._front + s4 - s5
        u = t + self._A  # its disk is whole now: its best class is final
        if f and (L is None or u < L):
            self._codes[u - base] = self._codes_b[u - base] = 3 if f >> _F2 else 2 if f >> _FIELD else 1
        if self.cells is not None and (L is None or u < L):
            g = self._gflat[(u - self.primary_radius - base) * self._W:]
            self._ccodes[u - base] = np.maximum.reduceat(self._code_lut.take(g.take(self._fp)), self._fp_starts)
        self.t = t

    def _cells_step(self) -> None:
        """The compiled step's footprint codes of step ``t + A`` and the window of step ``t`` (after the step's pixels)."""
        t, base = self.t, self._base
        if self._cargs is not None:
            self._k["cell_slide"](*self._cargs)
        else:
            u, L = t + self._A, self.day_steps
            self._k["cell_step"](self._gflat, (u - self.primary_radius - base) * self._W, L is None or u < L,
                                 u - base, t - base, t + self.cells.ahead - base, self._fp, self._fp_starts,
                                 self._code_lut, self._ccodes, self._wc, self._na)
        self._na_t, self._na_base = t, base

    def _first_step(self, a: np.ndarray) -> None:
        """The first image of a pass: all of its view disk is new."""
        R_L, R_P, A, W, L = self.lookahead_radius, self.primary_radius, self._A, self._W, self.day_steps
        r0 = -self._base  # the buffer row of ground row 0 (1 + R_P)
        img = self._g[r0: r0 + R_L + 1]
        np.bitwise_or(a, self._outside, out=img)
        if L is not None and L <= R_L:
            img[L:] = NO_DATA
        w = self._weight
        self._view = int(w[img].sum(dtype=np.uint64))
        self._disk = int(w[self._gflat[(r0 - R_P) * W:][self._disk_px]].sum(dtype=np.uint64))
        self._front = int(w[self._gflat[(r0 + A - R_P) * W:][self._disk_px]].sum(dtype=np.uint64))
        # the codes of steps 0 .. A; v: the codes of the pixels |dj| <= R_P, laid out (dj, window row);
        # row h of m: the best code within |dj| <= h
        v = np.minimum(self._g[r0 - R_P: r0 + R_L + 1, R_L - R_P: R_L + R_P + 1].T, N_CLASSES)
        v += 1
        v &= 3
        m = np.maximum(v[R_P::-1], v[R_P:])
        np.maximum.accumulate(m, axis=0, out=m)
        codes = m.ravel()[self._ahead_idx].max(axis=0)
        if L is not None:
            codes[L:] = 0
        self._codes[r0: r0 + A + 1] = codes
        self._codes_b[r0: r0 + A + 1] = codes.tobytes()
        if self.cells is not None:
            cc = self._cell_codes((r0 - R_P + np.arange(A + 1)) * W)
            if L is not None:
                cc[L:] = 0
            self._ccodes[r0: r0 + A + 1] = cc
            if self._k is not None:
                self._k["window_init"](self._ccodes, r0, self.cells.ahead, self._wc, self._na)
                self._na_t, self._na_base = 0, self._base
                if self._cargs is not None:  # the footprints' class counts of step A
                    np.add.reduceat(w[self._gflat[(r0 + A - R_P) * W:][self._fp]], self._fp_starts, out=self._cnt)
        self.t = 0
        if self._st is not None:
            self._st[0] = 0
            self._st[3:6] = self._view, self._disk, self._front
            self._qbits = self._presence_bits(self._disk, self._view) if L is None or L > 0 else 0

    def _compact(self, t: int) -> None:
        """Move the buffers' live rows (ground rows t - 1 - R_P .. t - 1 + R_L) to their start."""
        s = t - 1 - self.primary_radius - self._base
        k = self._live - 1
        self._g[:k] = self._g[s: s + k]
        self._g[k:] = NO_DATA
        self._codes[:k] = self._codes[s: s + k]
        self._codes[k:] = 0
        self._codes_b[:] = self._codes_b[s: s + k] + bytes(self._n - k)
        if self.cells is not None:
            self._ccodes[:k] = self._ccodes[s: s + k]
            self._ccodes[k:] = 0
        self._base += s
        self._compact_at = self._n - self.lookahead_radius + self._base - 1
        if self._st is not None:
            self._st[1] = self._base

    @property
    def past_end(self) -> bool:
        """Whether the current step is at or after the day's end (only with ``day_steps``)."""
        return self.day_steps is not None and self.t >= self.day_steps

    # ------------------------------------------------------------------ outputs
    def _counts(self) -> tuple:
        """The packed class counts ``(primary disk, view)``; ``(0, 0)`` past the day's end."""
        t, L = self.t, self.day_steps
        if t < 0:
            self._check_stepped()
        if L is not None and t >= L:
            return 0, 0
        st = self._st
        if st is not None:
            return int(st[4]), int(st[3])
        return self._disk, self._view

    def counts(self) -> np.ndarray:
        """``(6,) int64``: pixels of class 0, 1, 2 in the primary disk, then in the lookahead view."""
        d, v = self._counts()
        return np.array([d & _MASK, d >> _FIELD & _MASK, d >> _F2, v & _MASK, v >> _FIELD & _MASK, v >> _F2],
                        dtype=np.int64)

    def features(self, soc: int, feature_set: str = "default", extras=None, cell: int | None = None) -> np.ndarray:
        """The network input at SOC ``soc`` (integer percent, ``0 .. capacity``): ``(13,) float32``
        (``"default"``: the world's ``features``) or ``(18,) float32`` (``"rich"``: the 13 and the 5
        rich columns). ``extras``: a timeline's extra features of the step (:class:`PassTimeline`,
        e.g. the eclipse variant's illumination), put after the 13 and before the rich columns, as
        dtlab's world orders them. With pointing cells (the slew variant) the boresight's ``cell``
        is required and the input is the slew world's: ``[SOC, u / max|u|, v / max|v|, the 12
        scene features, per move the (class + 1) / 3 of the cell it leads to now, then the same
        ahead]`` (:meth:`cell_columns`), ``15 + 2 M`` columns, then the rich 5, or with ``"window"``
        a one-hot of the cell (``P``) and :meth:`window_columns` (``2 n_window P``). A new array."""
        if feature_set != "default" and feature_set != "rich" and feature_set != "window":
            raise ValueError(f"unknown feature set {feature_set!r}; expected one of {FEATURE_SETS}")
        cap = self.capacity
        if type(soc) is not int or not 0 <= soc <= cap:
            soc = _int(soc, "soc", 0, cap)
        if self.cells is not None or cell is not None:
            return self._cell_features(soc, feature_set, extras, cell)
        if feature_set == "window":
            raise ValueError("feature set 'window' needs pointing cells (the slew variant)")
        x = self._base_list(soc)
        if extras is not None:
            x += [float(e) for e in extras]  # float32 values: exact through float64
        if feature_set == "rich":
            x += self._rich()
        return np.array(x, dtype=np.float32)

    def _base_list(self, soc: int) -> list:
        """The 13 base features at ``soc`` (checked) as Python floats (float32 values)."""
        cap = self.capacity
        d, v = self._counts()
        d0, d1, d2 = d & _MASK, d >> _FIELD & _MASK, d >> _F2
        v0, v1, v2 = v & _MASK, v >> _FIELD & _MASK, v >> _F2
        ps, vs = self._sizes
        # float64 quotients of integers below 2**24, rounded once to float32 (by np.array), are the
        # float32 quotients (float64 has more than 2 * 24 + 2 bits)
        x = [soc / cap if cap < 1 << 24 else float(np.float32(soc) / np.float32(cap)),
             1.0 if d0 else 0.0, 1.0 if d1 else 0.0, 1.0 if d2 else 0.0,
             1.0 if v0 else 0.0, 1.0 if v1 else 0.0, 1.0 if v2 else 0.0,
             d0 / ps, d1 / ps, d2 / ps, v0 / vs, v1 / vs, v2 / vs]
        return x

    def _cell_features(self, soc: int, feature_set: str, extras, cell) -> np.ndarray:
        p = self._check_cell(cell)
        n = 2 * self.cells.n_moves
        tail = [] if extras is None else [float(e) for e in extras]
        if feature_set == "rich":
            tail += self._rich()
        P = self.cells.n_cells
        n_win = P + 2 * self.n_window * P if feature_set == "window" else 0  # the cell one-hot, the window columns
        out = np.empty(15 + n + len(tail) + n_win, dtype=np.float32)
        if n_win:
            w0 = 15 + n + len(tail)
            out[w0: w0 + P] = 0.0
            out[w0 + p] = 1.0
            self.window_columns(out=out[w0 + P:])
        if self._k is not None:
            d, v = self._counts()
            self._k["cell_features"](out, d, v, soc, self.capacity, self._sizes[0], self._sizes[1], self._uv, p,
                                     self._cell_now_ahead(), self._tgt2, _THIRDS)
        else:
            x = self._base_list(soc)  # the 13 of the base problem, the cell inserted after the SOC (the slew world's order)
            x[1:1] = self._uv_rows[p]
            out[:15] = x
            self.cell_columns(p, out=out[15: 15 + n])
        if tail:
            out[15 + n: 15 + n + len(tail)] = tail
        return out

    def _check_cell(self, cell) -> int:
        if self.cells is None:
            raise ValueError("this extractor has no pointing cells (FeatureExtractor(spec, cells=PointingCells.load(...)))")
        if type(cell) is not int or not 0 <= cell < self.cells.n_cells:
            cell = _int(cell, "cell", 0, self.cells.n_cells - 1)
        return cell

    def cell_classes(self) -> tuple:
        """``(now, ahead)``, each ``(P,) int8``: the best class in every cell's footprint at this
        step, and the best it reaches within the next ``cells.ahead`` steps (``-1``: none)."""
        if self.cells is None:
            self._check_cell(0)
        na = self._cell_now_ahead()[:, :-1].astype(np.int8) - 1
        return na[0], na[1]

    @property
    def n_window(self) -> int:
        """Blocks of :meth:`cell_window`: ``ceil((cells.ahead + 1) / cells.window_block)``."""
        c = self.cells
        return -(-(c.ahead + 1) // c.window_block)

    def cell_window(self) -> np.ndarray:
        """``(n_window, P) int8``: the best class in every cell's footprint over each block of
        ``cells.window_block`` steps of ``t .. t + cells.ahead`` (the last block shorter; ``-1``: none),
        the slew world's ``cell_window``."""
        if self.cells is None:
            self._check_cell(0)
        return self._window_codes().astype(np.int8) - 1

    def _window_codes(self) -> np.ndarray:
        """``(n_window, P) uint8``: the best code (1 + class, 0: none) of every cell per block."""
        self._check_stepped()
        c, i = self.cells, self.t - self._base
        buf = self._wbuf  # rows past the window stay 0
        buf[: c.ahead + 1] = self._ccodes[i: i + c.ahead + 1]
        return buf.reshape(self.n_window, c.window_block, -1).max(axis=1)

    def window_columns(self, out: np.ndarray | None = None) -> np.ndarray:
        """``(2 n_window P,) float32``: per block of :meth:`cell_window`, a 1 for every cell whose best
        class there is 1, then for every cell whose best is 2 (the slew BC's window input); into
        ``out`` when given, else a new array."""
        if self.cells is None:
            self._check_cell(0)
        m = self._window_codes()
        nw, P = m.shape
        o = np.empty(2 * nw * P, dtype=np.float32) if out is None else out
        v = o.reshape(nw, 2, P)
        np.equal(m, 2, out=v[:, 0])  # code 2: class 1
        np.equal(m, 3, out=v[:, 1])  # code 3: class 2
        return o

    def _cell_now_ahead(self):
        """``(2, P + 1) uint8`` the codes now and ahead of every cell at this step (column ``P``: 0), computed once a step."""
        if self._na_t != self.t or self._na_base != self._base:
            self._check_stepped()
            i = self.t - self._base
            na = self._na
            na[0, :-1] = self._ccodes[i]  # (the compiled step keeps _na current: not here then)
            np.maximum.reduce(self._ccodes[i + 1: i + 1 + self.cells.ahead], axis=0, out=na[1, :-1])
            self._na_t, self._na_base = self.t, self._base
        return self._na

    def direction_state(self, soc: int, cell: int, order, toward, dist) -> int:
        """The slew Q-table's *direction* state (dtlab's ``qlearning`` with ``state: direction``)
        ``SOC * Z + ((m_now * 4 + k_now + 1) * M + m_ahead) * 4 + k_ahead + 1``, ``Z = 16 M**2``:
        ``k_now`` the best class of the cells one move reaches from ``cell`` and ``m_now`` the first
        move (in ``order``, the policy file's move order: hold, then shorter moves) reaching it;
        ``k_ahead`` the best class any cell reaches ahead and ``m_ahead = toward[cell, q]``, the
        first step towards the nearest (``dist``) such cell ``q`` (the first of equal distance in
        cell order). ``order``, ``toward``, ``dist`` come with the policy (``policy.npz``)."""
        p = self._check_cell(cell)
        if type(soc) is not int or not 0 <= soc <= self.capacity:
            soc = _int(soc, "soc", 0, self.capacity)
        now, ahead = self.cell_classes()
        target = self.cells.move_target
        M = self.cells.n_moves
        k_now, m_now = -2, int(order[0])
        for m in order:
            q = int(target[p, m])
            if q >= 0 and int(now[q]) > k_now:
                k_now, m_now = int(now[q]), int(m)
        k_ahead, best, bd = -1, p, 1 << 30
        for q in range(ahead.shape[0]):
            a, d = int(ahead[q]), int(dist[p, q])
            if a > k_ahead or (a == k_ahead and d < bd):
                k_ahead, best, bd = a, q, d
        z = ((m_now * 4 + (k_now + 1)) * M + int(toward[p, best])) * 4 + (k_ahead + 1)
        return soc * 16 * M * M + z

    def cell_columns(self, cell: int, out: np.ndarray | None = None) -> np.ndarray:
        """``(2 M,) float32``: per move ``m``, ``(class + 1) / 3`` of the cell it leads to from
        ``cell`` at this step, then of the best class that cell reaches ahead (0: off the grid, or
        only no data); written into ``out`` when given."""
        p = self._check_cell(cell)
        return _THIRDS.take(self._cell_now_ahead().take(self._tgt2[p]), out=out)

    def action_mask(self, soc: int, cell: int) -> np.ndarray:
        """``(2 M,) bool``: action ``move * 2 + sample`` is allowed at ``soc`` from ``cell``: the move
        stays on the grid, ``SOC - slew_cost * d - sample_cost * sample >= 0`` and a sample needs
        ``SOC >= min_soc`` (the slew world's ``action_mask``)."""
        p = self._check_cell(cell)
        if type(soc) is not int or not 0 <= soc <= self.capacity:
            soc = _int(soc, "soc", 0, self.capacity)
        if self._masks is not None:
            return self._masks[soc, p].copy()
        return (self._feas[soc] & self._valid[p][:, None]).reshape(-1)

    def next_cell(self, cell: int, action: int, soc: int) -> int:
        """Where the boresight points after action ``action`` (``move * 2 + sample``) taken at
        ``soc`` from ``cell``: the move's target, or ``cell`` when the move leaves the grid or
        the charge cannot pay ``slew_cost * d`` (dtlab's slew rule holds then)."""
        p = self._check_cell(cell)
        c = self.cells
        m = int(action) >> 1
        if not 0 <= m < c.n_moves:
            raise ValueError(f"action must be in 0..{2 * c.n_moves - 1}, got {action!r}")
        q = int(c.move_target[p, m])
        if q < 0 or int(soc) - c.slew_cost * int(c.move_dist[m]) < 0:
            return p
        return q

    def disk_pixels(self) -> np.ndarray:
        """``(K,) uint8``: the pixels of this step's primary disk in dtlab's tie order (distance to
        nadir, then ``dt``, then ``dj``: :func:`tie_order`), no data 255."""
        self._check_stepped()
        if self._tie_px is None:
            R_P, R_L, W = self.primary_radius, self.lookahead_radius, self._W
            off = tie_order(R_P)
            self._tie_px = ((off[:, 0] + R_P) * W + (R_L + off[:, 1])).astype(np.intp)
        return self._gflat[(self.t - self.primary_radius - self._base) * self._W:].take(self._tie_px)

    def rich(self) -> np.ndarray:
        """``(5,) float32``: ``dist_ge0, dist_ge1, dist_ge2`` (steps ``s`` in ``1..H`` to the first step
        ``t + s`` whose sample earns class ``>= k``, over ``H``; 1.0 when none) and ``share_eq2,
        share_ge1`` (share of the steps ``t + 1 .. t + H`` whose sample earns class 2 / class >= 1),
        ``H = rich_horizon`` (73)."""
        return np.array(self._rich(), dtype=np.float32)

    def _rich(self) -> list:
        H = self.rich_horizon
        if H < 1:
            raise ValueError("the rich features need lookahead_radius > primary_radius (H = R_L - R_P >= 1)")
        self._check_stepped()
        i = self.t + 1 - self._base
        b = self._codes_b[i: i + H]  # the codes of steps t + 1 .. t + H
        s0 = H - len(b.lstrip(b"\0"))  # steps before the first with code >= 1 (class >= 0)
        s1 = H - len(b.lstrip(b"\0\1"))
        s2 = b.find(3)
        n2 = b.count(3)
        return [(s0 + 1) / H if s0 < H else 1.0, (s1 + 1) / H if s1 < H else 1.0,
                (s2 + 1) / H if s2 >= 0 else 1.0, n2 / H, (n2 + b.count(2)) / H]

    def qstate(self, soc: int, context: int = 0, n_context: int = 1, cell: int | None = None) -> int:
        """The Q-learning state ``(SOC * n_context + context) * 64 + bits`` (bits 0-2: class in the
        primary disk, 3-5: in the view; ``context``: the timeline's context of the step, one of
        ``n_context``, :class:`PassTimeline`; the base problem has one: ``SOC * 64 + bits``). With
        pointing cells: ``(bits * (capacity + 1) + SOC) * P + cell`` (the slew world's)."""
        st = self._st
        if (st is not None and cell is None and n_context == 1 and self.cells is None and self.t >= 0
                and type(soc) is int and 0 <= soc <= self.capacity and not context):
            return soc * N_QBITS + self._qbits  # compiled: the step's presence bits
        if (st is not None and self.cells is not None and type(cell) is int and 0 <= cell < self.cells.n_cells
                and self.t >= 0 and type(soc) is int and 0 <= soc <= self.capacity and n_context == 1 and not context):
            return (self._qbits * (self.capacity + 1) + soc) * self.cells.n_cells + cell
        if type(soc) is not int or not 0 <= soc <= self.capacity:
            soc = _int(soc, "soc", 0, self.capacity)
        if self.cells is not None or cell is not None:
            p = self._check_cell(cell)
            if n_context != 1 or context:
                raise ValueError("a Q-state with pointing cells has no timeline context")
            return (self._bits() * (self.capacity + 1) + soc) * self.cells.n_cells + p
        if n_context != 1 or context:
            if not 0 <= int(context) < int(n_context):
                raise ValueError(f"context must be in 0..{int(n_context) - 1}, got {context!r}")
            soc = soc * int(n_context) + int(context)
        return soc * N_QBITS + self._bits()

    def _bits(self) -> int:
        """The 6 presence bits of the step (bits 0-2: class in the primary disk, 3-5: in the view)."""
        if self._st is not None and self.t >= 0:
            return self._qbits  # the compiled step's
        d, v = self._counts()
        return self._presence_bits(d, v)

    @staticmethod
    def _presence_bits(d: int, v: int) -> int:
        """The presence bits of the packed counts ``d`` (primary disk) and ``v`` (view)."""
        return ((d & _MASK > 0) | (d >> _FIELD & _MASK > 0) << 1 | (d >> _F2 > 0) << 2
                | (v & _MASK > 0) << 3 | (v >> _FIELD & _MASK > 0) << 4 | (v >> _F2 > 0) << 5)

    def classes_ahead(self, H: int) -> np.ndarray:
        """``(H,) int8``: the best class in the primary disk of steps ``t .. t + H - 1`` (``-1``: only
        no data in reach, or past the day's end); ``H`` in ``1 .. max_ahead``."""
        if type(H) is not int or not 1 <= H <= self.max_ahead:
            H = _int(H, "H", 1, self.max_ahead)
        self._check_stepped()
        i = self.t - self._base
        return self._class_of_code[self._codes[i: i + H]]

    def rewards_ahead(self, H: int) -> np.ndarray:
        """``(H,) int64``: what a sample earns at steps ``t .. t + H - 1`` (the reward of the best
        class in its primary disk; ``-1`` where only no data is in reach or past the day's end);
        ``H`` in ``1 .. max_ahead`` (74)."""
        if type(H) is not int or not 1 <= H <= self.max_ahead:
            H = _int(H, "H", 1, self.max_ahead)
        self._check_stepped()
        i = self.t - self._base
        return self._reward_of_code[self._codes[i: i + H]]

    def pooled(self, block=(8, 8)) -> np.ndarray:
        """``(3, ceil((R_L + 1) / bt), ceil((2 R_L + 1) / bj)) uint8``: pixels of class ``k`` of the
        current image in each ``bt x bj`` block (the image padded with no data at the bottom and
        the right); ``bt * bj <= 255``. A new array."""
        self._check_stepped()
        try:  # a block seen before, given as Python ints: checked then
            st = self._pool.get(block) if type(block) is tuple else None
        except TypeError:
            st = None
        if st is None or type(block[0]) is not int or type(block[1]) is not int:
            bt, bj = (_int(b, "block size", 1) for b in block)
            if bt * bj > 255:
                raise ValueError(f"block {(bt, bj)} holds more than 255 pixels; counts would overflow uint8")
            st = self._pool.get((bt, bj))
            if st is None:
                st = self._pool[(bt, bj)] = _Pooling(self.image_shape, bt, bj)
        r = self.t - self._base
        return st(self._g[r: r + self.image_shape[0]])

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


class _Pooling:
    """:meth:`FeatureExtractor.pooled` for one block ``bt x bj``: the image's rows regrouped ``(bt, gh,
    width)`` (row ``a bt + i`` at ``[i, a]``, padded with no data), one-hot per class, summed over
    ``i`` and over each block's columns, 8 bytes (8 pixels) per uint64 at a time (no byte's sum
    exceeds 255)."""

    def __init__(self, shape: tuple, bt: int, bj: int):
        H, W = shape
        gh, gw = -(-H // bt), -(-W // bj)
        self.bt, self.bj, self.W, self.gw = bt, bj, W, gw
        self.full, self.rest = divmod(H, bt)
        wp = -(-gw * bj // 8) * 8
        self.x = np.full((bt, gh, wp), NO_DATA, dtype=np.uint8)
        self.xt = self.x.transpose(1, 0, 2)[:, :, :W]  # (gh, bt, W): image row a bt + i at [a, i]
        self.onehot = np.empty((N_CLASSES, bt, gh, wp), dtype=np.bool_)
        self.onehot64 = self.onehot.view(np.uint8).view(np.uint64)
        self.rows = np.empty((N_CLASSES, gh, wp), dtype=np.uint8)  # per column: class pixels in the bt rows
        self.rows64 = self.rows.view(np.uint64)
        self.top_bytes = self.rows[:, :, 7 if sys.byteorder == "little" else 0:: 8]  # of each uint64
        self.ks = np.arange(N_CLASSES, dtype=np.uint8)[:, None, None, None]

    def __call__(self, img: np.ndarray) -> np.ndarray:
        """``img``: the image (no data outside the view disk)."""
        f, bt = self.full, self.bt
        if f:
            np.copyto(self.xt[:f], img[: f * bt].reshape(f, bt, self.W))
        if self.rest:
            np.copyto(self.xt[f, : self.rest], img[f * bt:])
        np.equal(self.x, self.ks, out=self.onehot)
        np.add.reduce(self.onehot64, axis=1, out=self.rows64)  # bytewise: each byte <= bt
        if self.bj == 8:  # a uint64 holds a block's 8 columns: their sum is the top byte of x * 0x0101..01
            np.multiply(self.rows64, _BYTES_SUM, out=self.rows64)
            return self.top_bytes.copy()
        n = self.gw * self.bj
        return np.add.reduce(self.rows[:, :, :n].reshape(self.rows.shape[:2] + (self.gw, self.bj)), axis=3,
                             dtype=np.uint8)


class PassTimeline:
    """The per-step battery profile of a pass: what an export of a variant with a periodic timeline
    (the eclipse variant: no recharge in Earth's shadow) reads beside the lookahead images.

    The export's ``timeline.npz`` holds one period ``P`` of it: ``recharge (P,) int64`` (SOC gained
    in the step taken at that step), ``context (P,) int64`` (the Q-learning and MPC context:
    ``0 .. n_context - 1``) and ``extras (P, k) float32`` (the extra features, ``spec.json``'s
    ``timeline.extra_names``). Step ``t`` of a pass reads row ``(t + offset) mod P``; ``offset`` is
    where on the period the pass starts (0 for the pass the export was made for). The base problem's
    timeline (no file) is one row: the battery's recharge, context 0, no extras.

    Usage: ``tl = PassTimeline.load("timeline.npz")`` (or ``PassTimeline.constant(recharge)``), then
    ``tl.extras(t)``, ``tl.context(t)``, ``tl.recharge_ahead(t, H)``.
    """

    def __init__(self, recharge, context, extras, n_context: int, offset: int = 0):
        self._recharge = np.ascontiguousarray(recharge, dtype=np.int64).reshape(-1)
        P = self._recharge.shape[0]
        self._context = np.ascontiguousarray(context, dtype=np.int64).reshape(-1)
        self._extras = np.ascontiguousarray(extras, dtype=np.float32).reshape(P, -1)
        if P < 1 or self._context.shape != (P,):
            raise ValueError(f"a timeline needs recharge and context of one length >= 1, got {self._recharge.shape} / "
                             f"{self._context.shape}")
        self.period = P
        self.n_context = _int(n_context, "n_context", 1)
        if self._context.min() < 0 or self._context.max() >= self.n_context:
            raise ValueError(f"timeline contexts must be in 0..{self.n_context - 1}")
        self.offset = _int(offset, "offset", 0)
        self._extras_rows = [tuple(float(x) for x in row) for row in self._extras]

    @classmethod
    def constant(cls, recharge: int) -> "PassTimeline":
        """The base problem's timeline: ``recharge`` every step, one context, no extras."""
        return cls([recharge], [0], np.zeros((1, 0), np.float32), 1)

    @classmethod
    def load(cls, path, n_context: int | None = None, offset: int = 0) -> "PassTimeline":
        """Read an export's ``timeline.npz`` (plain arrays, no pickles)."""
        with np.load(path, allow_pickle=False) as z:
            n = int(z["n_context"]) if n_context is None else n_context
            return cls(z["recharge"], z["context"], z["extras"], n, offset)

    @property
    def n_extras(self) -> int:
        return int(self._extras.shape[1])

    def _row(self, t: int) -> int:
        return (int(t) + self.offset) % self.period

    def recharge(self, t: int) -> int:
        """SOC (percent) the battery gains in the step taken at step ``t``."""
        return int(self._recharge[self._row(t)])

    def context(self, t: int) -> int:
        return int(self._context[self._row(t)])

    def extras(self, t: int) -> tuple:
        """The extra features of step ``t`` (float32 values, as Python floats)."""
        return self._extras_rows[self._row(t)]

    def recharge_ahead(self, t: int, H: int) -> np.ndarray:
        """``(H,) int64``: the recharge of steps ``t .. t + H - 1``."""
        return self._recharge[(np.arange(int(t), int(t) + int(H)) + self.offset) % self.period]


class PointingCells:
    """The pointing-cell grid of the slew variant (an export's ``cells.npz``): where the primary's
    boresight can point, which pixels each cell's footprint covers, and how moves connect cells.

    A cell ``p`` is ``cells[p] = (u, v)`` (along, across track, in cells); its footprint is the
    pixels ``offsets[start[p]:start[p + 1]]`` ``(dt, dj)`` from nadir (rows ahead, columns across),
    the cells' footprints tiling the primary disk. An action is ``move * 2 + sample``; move ``m``
    is ``moves[m] = (du, dv)`` of Chebyshev length ``move_dist[m]``, and leads from cell ``p`` to
    ``move_target[p, m]`` (``-1``: off the grid, the boresight holds). A move costs ``slew_cost *
    move_dist`` SOC; a pass starts at cell ``center``; ``hold`` is the move ``(0, 0)``; the ``ahead``
    feature columns look ``ahead`` steps on. ``cell_scale`` ``(2,) float32``: the largest ``|u|``,
    ``|v|`` (the features divide the cell by them).

    Usage: ``cells = PointingCells.load("cells.npz")``, ``ex = FeatureExtractor(spec, cells)``;
    per step ``ex.features(soc, cell=cell)``, ``ex.action_mask(soc, cell)``, then ``cell =
    ex.next_cell(cell, action, soc)``.
    """

    KEYS = ("cells", "moves", "move_target", "move_dist", "offsets", "start", "cell_scale", "center", "hold",
            "slew_cost", "ahead")

    def __init__(self, arrays: dict):
        missing = [k for k in self.KEYS if k not in arrays]
        if missing:
            raise ValueError(f"pointing cells lack {', '.join(missing)}")
        a = {k: np.asarray(arrays[k]) for k in self.KEYS}
        self.cells = np.ascontiguousarray(a["cells"], dtype=np.int64)
        self.moves = np.ascontiguousarray(a["moves"], dtype=np.int64)
        self.move_target = np.ascontiguousarray(a["move_target"], dtype=np.int64)
        self.move_dist = np.ascontiguousarray(a["move_dist"], dtype=np.int64)
        self.offsets = np.ascontiguousarray(a["offsets"], dtype=np.int64)
        self.start = np.ascontiguousarray(a["start"], dtype=np.int64)
        self.cell_scale = np.ascontiguousarray(a["cell_scale"], dtype=np.float32)
        P, M = self.cells.shape[0], self.moves.shape[0]
        if (self.cells.ndim != 2 or self.cells.shape[1] != 2 or P < 1 or self.moves.shape != (M, 2) or M < 1
                or self.move_target.shape != (P, M) or self.move_dist.shape != (M,) or self.start.shape != (P + 1,)
                or self.offsets.ndim != 2 or self.offsets.shape[1] != 2 or self.cell_scale.shape != (2,)):
            raise ValueError("pointing cells: inconsistent shapes of cells, moves, move_target, move_dist, start, offsets")
        if (self.start[0] != 0 or self.start[-1] != self.offsets.shape[0] or (np.diff(self.start) < 1).any()
                or self.move_target.min() < -1 or self.move_target.max() >= P or (self.move_dist < 0).any()
                or not (self.cell_scale > 0).all()):
            raise ValueError("pointing cells: a footprint is empty, a move target is out of range, or a scale is not positive")
        self.center = _int(int(a["center"]), "center", 0, P - 1)
        self.hold = _int(int(a["hold"]), "hold", 0, M - 1)
        self.slew_cost = _int(int(a["slew_cost"]), "slew_cost", 0)
        self.ahead = _int(int(a["ahead"]), "ahead", 1)
        # steps per block of the cells' class window (exports before it: dtlab's 4)
        self.window_block = _int(int(np.asarray(arrays.get("window_block", 4))), "window_block", 1)

    @classmethod
    def load(cls, path) -> "PointingCells":
        """Read an export's ``cells.npz`` (plain arrays, no pickles)."""
        with np.load(path, allow_pickle=False) as z:
            return cls({k: z[k] for k in z.files})

    @property
    def n_cells(self) -> int:
        return int(self.cells.shape[0])

    @property
    def n_moves(self) -> int:
        return int(self.moves.shape[0])

    @property
    def n_actions(self) -> int:
        return 2 * self.n_moves


def tie_order(radius: int) -> np.ndarray:
    """``(K, 2) int64``: the offsets ``(dt, dj)`` of a primary disk of ``radius`` in dtlab's tie
    order: by distance to nadir, then ``dt``, then ``dj`` (a sample takes the first pixel of its
    best value in this order)."""
    R = _int(radius, "radius", 0)
    dt, dj = np.meshgrid(np.arange(-R, R + 1), np.arange(-R, R + 1), indexing="ij")
    inside = dt * dt + dj * dj <= R * R
    dt, dj = dt[inside], dj[inside]
    order = np.lexsort((dj, dt, dt * dt + dj * dj))
    return np.stack([dt[order], dj[order]], axis=1).astype(np.int64)


class Crosslink:
    """One satellite of a formation that shares its targets (the constellation variant): what the
    others sampled, the value left in its primary disk, its policy's observation and the pixel its
    sample takes (docs/export.md).

    The rule. A pixel another satellite sampled is worth ``revisit_value`` (rho) times its class
    reward to this one afterwards (its own revisits are not discounted). With ``crosslink`` the
    satellite knows what the others sampled (their messages, :meth:`mark`) and its sample takes
    the pixel of highest remaining value in its disk: the first not-taken pixel of the disk's best
    class in tie order, or, when every pixel of that class was taken, the first pixel of the
    highest remaining value; without it the sample takes the base choice (the first pixel of the
    best class) and earns rho times its reward if another satellite took it. Within a global step
    the satellites act in index order: the messages of lower-index satellites of the same step
    count for :meth:`take`, not for that step's :meth:`observation`.

    Coordinates. A message names a scene pixel ``(row, col)``: the ground row (satellite ``i``
    is over row ``t`` at its local step ``t``, global step ``t + lags[i]``) and the scene column
    (satellite ``i``'s track is column ``scene_width // 2 + offsets[i]``).

    Args:
        spec: the export's ``spec.json`` (its ``formation``, ``geometry``, ``rewards``, ``battery``).
        satellite: this satellite's index ``i``.
    """

    def __init__(self, spec: dict, satellite: int):
        f = spec.get("formation") if isinstance(spec, dict) else None
        if not isinstance(f, dict):
            raise ValueError("spec has no formation section (not an export of a formation's policy)")
        s = parse_spec(spec)
        self.n = _int(f["n_satellites"], "n_satellites", 1)
        self.i = _int(satellite, "satellite", 0, self.n - 1)
        self.lags = [_int(x, "a lag", 0) for x in f["lags"]]
        self.offsets = [_int(x, "an offset", -(1 << 30)) for x in f["offsets"]]
        if len(self.lags) != self.n or len(self.offsets) != self.n:
            raise ValueError("formation: lags and offsets need one entry per satellite")
        self.scene_width = _int(f["scene_width"], "scene_width", 1)
        self.rho = float(f["revisit_value"])
        if not 0.0 <= self.rho <= 1.0:
            raise ValueError(f"revisit_value must be in [0, 1], got {self.rho}")
        self.crosslink = bool(f["crosslink"])
        self.lag, self.offset = self.lags[self.i], self.offsets[self.i]
        self.col = self.scene_width // 2 + self.offset
        self.primary_radius = R = s["primary_radius"]
        self.capacity = s["capacity"]
        rw = np.array(s["rewards"], dtype=np.float64)
        self._reward = np.full(256, -1.0)
        self._reward[:N_CLASSES] = rw  # pixel value -> reward (no data -1)
        self._rmax = float(max(rw.max(), 1.0))
        off = tie_order(R)
        self._grid_idx = ((off[:, 0] + R) * (2 * R + 1) + (off[:, 1] + R)).astype(np.intp)  # tie pixel -> (dt, dj) grid
        self._dt = off[:, 0]
        self._dj = off[:, 1]
        self._lag_f = float(self.lag) / float(max(max(self.lags), 1))
        self._off_f = float(self.offset) / float(max(self.scene_width // 2, 1))
        self.reset()

    def reset(self) -> None:
        """Start a pass: no messages yet."""
        self._marks: dict = {}  # ground row -> (2 R_P + 1,) bool over dj = -R_P .. R_P of this track

    def mark(self, row: int, col: int) -> None:
        """Another satellite sampled the scene pixel ``(row, col)`` (a crosslink message)."""
        dj = int(col) - self.col
        R = self.primary_radius
        if -R <= dj <= R:
            m = self._marks.get(int(row))
            if m is None:
                m = self._marks[int(row)] = np.zeros(2 * R + 1, dtype=np.bool_)
            m[dj + R] = True

    def _taken(self, t: int) -> np.ndarray | None:
        """``(K,) bool`` in tie order: the disk pixels of step ``t`` another satellite sampled (``None``: none)."""
        R = self.primary_radius
        for r in [r for r in self._marks if r < t - R]:
            del self._marks[r]  # rows this satellite has passed
        rows = [(r, m) for r, m in self._marks.items() if r <= t + R]
        if not rows:
            return None
        grid = np.zeros((2 * R + 1, 2 * R + 1), dtype=np.bool_)
        for r, m in rows:
            grid[r - t + R] = m
        return grid.ravel().take(self._grid_idx)

    def _best(self, ex, taken) -> tuple:
        """``(tie index, value)`` of the pixel a sample takes now (``(-1, -1.0)``: nothing in reach)."""
        px = ex.disk_pixels()
        rew = self._reward.take(px)
        valid = rew >= 0
        if not valid.any():
            return -1, -1.0
        top = float(rew.max())
        first = int(np.argmax(rew == top))  # the base choice: the first pixel of the best class
        if not self.crosslink:
            return first, top * self.rho if taken is not None and taken[first] else top
        if taken is None:
            return first, top
        free_top = (rew == top) & ~taken
        if free_top.any():
            return int(np.argmax(free_top)), top
        v = np.where(taken, rew * self.rho, rew)
        v[~valid] = -1.0
        best = float(v.max())
        return int(np.argmax(v == best)), best

    def value(self, ex) -> float:
        """The value a sample would earn now (``-1.0``: nothing in reach): what remains of the best
        pixel with ``crosslink``; without it the base best reward (what the satellite believes)."""
        taken = self._taken(ex.t) if self.crosslink else None
        if taken is None:  # nothing taken in reach (or not known): the base best, from the extractor's codes
            return float(ex.rewards_ahead(1)[0])
        return self._best(ex, taken)[1]

    def observation(self, ex, soc: int) -> np.ndarray:
        """``(16,) float32``: this satellite's policy input at ``soc`` from its extractor ``ex``
        (stepped with its own lookahead image): ``[SOC / capacity, the 12 scene features of its track,
        max(value, 0) / the top class reward, lag / max lag, offset / (scene_width // 2)]`` (the
        constellation world's ``observation``)."""
        x = ex._base_list(soc if type(soc) is int else _int(soc, "soc", 0, self.capacity))
        x += [max(self.value(ex), 0.0) / self._rmax, self._lag_f, self._off_f]
        return np.array(x, dtype=np.float32)

    def take(self, ex) -> tuple | None:
        """The sample of this step: ``(row, col, earned)``, the scene pixel it takes (to send to
        the others) and what it earns; ``None`` when nothing is in reach. Call it after the
        messages of this step's lower-index satellites."""
        j, v = self._best(ex, self._taken(ex.t))
        if j < 0:
            return None
        return int(ex.t + self._dt[j]), int(self.col + self._dj[j]), v
