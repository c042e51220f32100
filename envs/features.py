"""Per-day observation tables beyond the world's own: fast pooled lookahead images and rich features.

Both are computed once per day (numba) and *gathered by* ``(day, t)`` (the world's ``day`` and
``t`` observations) by the torchrl transforms of :mod:`dtlab.envs.transforms` and by the planners, so
the world itself needs no change and the raw ``(101, 201)`` lookahead image is never
materialised.

Pooled lookahead image
----------------------
:func:`pool_steps` gives exactly :func:`dtlab.algos.nets.pool_lookahead` of the env's ``lookahead``
observation (rows ``t .. t + R_L`` of the pool's re-centred class rows, pixels outside the view
disk = no data), without building the image: the view disk row ``dt`` spans the contiguous columns
``|dj| <= floor(sqrt(R_L**2 - dt**2))``, so each ``block`` cell is a few column ranges of scene
rows. About 0.02 us per pixel: ~0.3 s for a 12,000-step day (the image-then-pool path took ~7 s).

Rich features (``features: rich``)
----------------------------------
The 13-dim BC vector says *whether* a class is in the lookahead view, not *where*. ``rich`` appends
:data:`N_RICH` = 5 columns computed from ``best_class['disk']`` (the best class a sample earns at
each step) over the next ``H = R_L - R_P = 73`` steps, the steps whose whole primary disk lies in
the current lookahead view (so these are things the lookahead sensor sees)::

    dist_ge0, dist_ge1, dist_ge2   steps s in 1..H to the first step t+s whose sample earns class >= k,
                                   divided by H (1.0 when there is none within H)
    share_eq2, share_ge1           share of the steps t+1..t+H whose sample earns class 2 / class >= 1

Steps past the end of the day count as nothing reachable. The network input is then 18-dim:
``[SOC / capacity, 12 BC scene features, 5 rich features]``.
"""

from __future__ import annotations

import numba as nb
import numpy as np

N_RICH = 5
RICH_NAMES = ("dist_ge0", "dist_ge1", "dist_ge2", "share_eq2", "share_ge1")
FEATURE_SETS = ("default", "rich")


def n_features(feature_set: str) -> int:
    """Width of the network input (SOC included) of a feature set."""
    if feature_set not in FEATURE_SETS:
        raise ValueError(f"unknown feature set {feature_set!r}; expected one of {FEATURE_SETS}")
    return 13 + (N_RICH if feature_set == "rich" else 0)


# ----------------------------------------------------------------------------------------------
# rich features
# ----------------------------------------------------------------------------------------------
@nb.njit(cache=True)
def _rich_kernel(best, H):
    T = best.shape[0]
    out = np.zeros((T, 5), dtype=np.float32)
    nxt = np.full(3, 1 << 30, dtype=np.int64)  # first step > t with best >= k
    c2 = 0  # steps in (t, t + H] with best == 2
    c1 = 0  # ... with best >= 1
    # window counts over (t, t + H]: maintained backwards
    for t in range(T - 1, -1, -1):
        # add step t + 1, drop step t + H + 1
        a = t + 1
        if a < T:
            b = best[a]
            if b == 2:
                c2 += 1
            if b >= 1:
                c1 += 1
            for k in range(3):
                if b >= k:
                    nxt[k] = a
        d = t + H + 1
        if d < T:
            b = best[d]
            if b == 2:
                c2 -= 1
            if b >= 1:
                c1 -= 1
        for k in range(3):
            s = nxt[k] - t
            out[t, k] = (s / H) if s <= H else 1.0
        out[t, 3] = c2 / H
        out[t, 4] = c1 / H
    return out


def rich_features(tables, horizon: int | None = None) -> np.ndarray:
    """``(T, 5) float32`` rich columns of a day (module docstring), cached in the tables."""
    from dtlab.envs.geometry import Geometry

    g = Geometry()
    H = int(horizon) if horizon is not None else g.lookahead_radius - g.primary_radius
    key = ("deep_rich", H)
    cache = getattr(tables, "_cache", None)
    if cache is not None and key in cache:
        return cache[key]
    out = _rich_kernel(np.ascontiguousarray(tables.best_class["disk"], dtype=np.int64), H)
    if cache is not None:
        cache[key] = out
    return out


def step_features(tables, feature_set: str) -> np.ndarray:
    """``(T, n_features - 1) float32``: the SOC-free network input of every step of a day."""
    base = tables.scene_features()
    if feature_set == "default":
        return np.ascontiguousarray(base, dtype=np.float32)
    return np.ascontiguousarray(np.concatenate([base, rich_features(tables)], axis=1), dtype=np.float32)


def stacked_rich(tables_seq, length: int) -> np.ndarray:
    """``(D, length, 5) float32``: the rich columns of each day's tables in rows ``0 .. T - 1``; the
    rows after a day's end (padding, or a step off the pass) read "nothing within H"."""
    out = np.zeros((len(tables_seq), int(length), N_RICH), dtype=np.float32)
    out[:, :, :3] = 1.0  # padding rows: nothing within H
    for d, tb in enumerate(tables_seq):
        out[d, : tb.T] = rich_features(tb)
    return out


def pool_rich_table(pool) -> np.ndarray:
    """``(D * S, 5) float32``: rich columns at every flat row ``day * S + t`` of an env's scene pool."""
    return stacked_rich(pool.tables, pool.stride).reshape(-1, N_RICH)


# ----------------------------------------------------------------------------------------------
# pooled lookahead images
# ----------------------------------------------------------------------------------------------
def disk_ranges(radius: int, width: int, block) -> tuple[np.ndarray, np.ndarray]:
    """``lo, hi (radius + 1, gw) int64``: columns ``[lo, hi)`` of image row ``dt`` in block column ``j``
    that lie inside the view disk (``hi <= lo`` when none)."""
    bj = int(block[1])
    gw = -(-width // bj)
    dt = np.arange(radius + 1)
    h = np.floor(np.sqrt(np.maximum(radius * radius - dt * dt, 0))).astype(np.int64)
    # exact integer check (floating sqrt may be off by one)
    h = np.where((h + 1) ** 2 + dt * dt <= radius * radius, h + 1, h)
    h = np.where(h * h + dt * dt > radius * radius, h - 1, h)
    c = radius
    left, right = c - h, c + h + 1  # [left, right)
    j0 = np.arange(gw) * bj
    lo = np.maximum(left[:, None], j0[None, :])
    hi = np.minimum(np.minimum(right[:, None], j0[None, :] + bj), width)
    return lo.astype(np.int64), hi.astype(np.int64)


@nb.njit(cache=True)
def _pool_kernel(rows, base, lo, hi, bt, gh, out):
    N = base.shape[0]
    R1 = lo.shape[0]
    gw = lo.shape[1]
    for n in range(N):
        r0 = base[n]
        for dt in range(R1):
            row = rows[r0 + dt]
            i = dt // bt
            for j in range(gw):
                c0, c1 = lo[dt, j], hi[dt, j]
                n0 = 0
                n1 = 0
                n2 = 0
                for c in range(c0, c1):
                    v = row[c]
                    if v == 0:
                        n0 += 1
                    elif v == 1:
                        n1 += 1
                    elif v == 2:
                        n2 += 1
                out[n, 0, i, j] += n0
                out[n, 1, i, j] += n1
                out[n, 2, i, j] += n2
    return out


@nb.njit(cache=True)
def _box_kernel(rows, bt, bj, gw):
    """``box[r, k, j]``: pixels of class ``k`` in rows ``r .. r + bt - 1``, columns of block ``j``."""
    Nr, W = rows.shape
    n = Nr - bt + 1
    cb = np.zeros((Nr, 3, gw), dtype=np.uint8)
    for r in range(Nr):
        row = rows[r]
        for c in range(W):
            v = row[c]
            if v < 3:
                cb[r, v, c // bj] += 1
    box = np.zeros((max(n, 0), 3, gw), dtype=np.uint8)
    for r in range(n):
        for a in range(bt):
            for k in range(3):
                for j in range(gw):
                    box[r, k, j] += cb[r + a, k, j]
    return box


@nb.njit(cache=True)
def _pool_box_kernel(rows, box, base, lo, hi, full, bt, out):
    N = base.shape[0]
    R1 = lo.shape[0]
    gh, gw = full.shape
    for n in range(N):
        r0 = base[n]
        for i in range(gh):
            for j in range(gw):
                if full[i, j]:
                    for k in range(3):
                        out[n, k, i, j] = box[r0 + i * bt, k, j]
                else:
                    n0 = 0
                    n1 = 0
                    n2 = 0
                    for dt in range(i * bt, min(R1, (i + 1) * bt)):
                        row = rows[r0 + dt]
                        for c in range(lo[dt, j], hi[dt, j]):
                            v = row[c]
                            if v == 0:
                                n0 += 1
                            elif v == 1:
                                n1 += 1
                            elif v == 2:
                                n2 += 1
                    out[n, 0, i, j] = n0
                    out[n, 1, i, j] = n1
                    out[n, 2, i, j] = n2
    return out


def pool_steps(rows: np.ndarray, base: np.ndarray, radius: int, block, box: bool | None = None) -> np.ndarray:
    """Pooled lookahead images ``(N, 3, gh, gw) uint8`` of the steps whose view starts at flat row
    ``base[n]`` of ``rows`` (:meth:`dtlab.envs.pool.ScenePool.image_rows`): the same numbers as
    ``pool_lookahead(env lookahead image)``.

    ``box`` (default: when ``N >= 2048``, e.g. a planner's whole day): first sum every ``block`` of
    ``rows`` once, then the cells wholly inside the view disk are one lookup and only the cells on
    the disk's rim are counted pixel by pixel (~10x faster per step; costs one pass over ``rows``).
    """
    bt, bj = int(block[0]), int(block[1])
    if bt * bj > 255:
        raise ValueError(f"block {tuple(block)} holds more than 255 pixels; counts would overflow uint8")
    W = rows.shape[1]
    lo, hi = disk_ranges(radius, W, block)
    gh, gw = -(-(radius + 1) // bt), lo.shape[1]
    base = np.ascontiguousarray(base, dtype=np.int64)
    out = np.zeros((base.shape[0], 3, gh, gw), dtype=np.uint8)
    if base.shape[0] == 0:
        return out
    if box is None:
        box = base.shape[0] >= 2048
    if not box:
        return _pool_kernel(rows, base, lo, hi, bt, gh, out)
    r_lo, r_hi = int(base.min()), int(base.max()) + radius + 1
    sub = np.ascontiguousarray(rows[r_lo:r_hi])
    bx = _box_kernel(sub, bt, bj, gw)
    width = np.minimum(np.arange(gw) * bj + bj, W) - np.arange(gw) * bj
    full = np.zeros((gh, gw), dtype=np.bool_)
    for i in range(gh):
        dts = np.arange(i * bt, (i + 1) * bt)
        if dts[-1] > radius:
            continue  # the last block row is padded (no data) below the image
        full[i] = ((hi[dts] - lo[dts]) == width[None, :]).all(axis=0)
    return _pool_box_kernel(sub, bx, base - r_lo, lo, hi, full, bt, out)
