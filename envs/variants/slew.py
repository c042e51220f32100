"""The slew-cost variant: the primary's boresight is a pointing cell that costs charge to move.

Pointing cells (docs/slew.md). The boresight sits at a cell ``(u, v)`` (``u`` along track, ``v``
across) of a grid of odd size ``g`` pixels. The cell's *footprint* is the pixels ``(dt, dj)`` with
``|dt - g u| <= (g - 1) / 2`` and ``|dj - g v| <= (g - 1) / 2`` that lie in the primary disk; the
allowed cells are those whose footprint is not empty (45 for ``g = 9`` and ``R_P = 27``). The
boresight is fixed relative to nadir: holding a cell sweeps its footprint along the ground.

Step (the rule: :func:`dtlab.envs.rules.slew_step`). State ``(t, SOC, cell)``, start ``(0, 100, (0, 0))``.
An action is a *move* ``(du, dv)`` with ``|du|, |dv| <= rate`` and a sample flag ``a``, encoded
``move * 2 + a``; moves are numbered row-major over ``du, dv in -rate .. rate`` (so the hold move
is ``M // 2``). The move costs ``cost * d`` SOC (``d`` = Chebyshev distance in cells); the sample
is taken at the new cell and earns the best class reward in its footprint at step ``t``.

This module holds the cell geometry, the per-step cell tables of a scene (computed once, numba),
the :class:`SlewWorld` and the exact table rollout of the variant (:func:`play_slew_table`).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
import numba as nb
import numpy as np

from dtlab.envs.geometry import Geometry
from dtlab.envs.pool import N_QBITS, NO_DATA, ScenePool
from dtlab.envs.rules import resolve_move, slew_feasible, slew_step
from dtlab.envs.variants import Variant, VariantOptions, option
from dtlab.envs.variants.base import base_records
from dtlab.envs.world import Spec, World

SLEW_OBSERVATIONS = ("soc", "soc_level", "cell", "features", "cell_map", "cell_window", "qstate", "action_mask", "day",
                     "t")
"""Every observation the slew world offers its learners (docs/env.md)."""
SLEW_WORLD_OBSERVATIONS = (*SLEW_OBSERVATIONS, "lookahead")
"""What a slew world can produce: its observations and the raw lookahead image (what the sensor
sees; an export's replay feeds it to the exported extractor, docs/export.md). The image alone does
not tell the agent where it points, so no learner is offered it in this variant."""
SLEW_DEFAULT_OBSERVATIONS = ("soc", "cell", "features", "qstate", "action_mask", "day", "t")
_THIRDS = np.array([0.0, 1.0 / 3.0, 2.0 / 3.0, 1.0], dtype=np.float32)
#: steps per block of the ``cell_window`` observation (the best class of each cell over the block)
WINDOW_BLOCK = 4
#: batch size from which a step runs its rows in parallel over the CPU's cores (numba threads)
PARALLEL_ROWS = 8192
#: chunks of rows a parallel step splits its batch into (a few per core)
PARALLEL_CHUNKS = 8


@dataclass(frozen=True)
class SlewOptions(VariantOptions):
    """Slew-cost options (docs/slew.md).

    Attributes:
        cell: pointing-cell size ``g`` in pixels (odd, >= 1).
        rate: largest move per step, in cells (Chebyshev), ``>= 0``; a rate beyond the grid's span
            moves as the span does (every cell is within one step).
        slew_cost: SOC (percent) per cell moved, ``>= 0`` (the sample's own cost is the battery's
            ``sample_cost``).
    """

    variant = "slew"
    cell: int = option(9, "int", "pointing-cell size g, odd pixels", flag="--slew-cell", low=1, odd=True, unit="px")
    rate: int = option(1, "int", "largest move per step, cells (Chebyshev)", flag="--slew-rate", low=0)
    slew_cost: int = option(1, "int", "SOC percent per cell moved", flag="--slew-cost", low=0, unit="% SOC")


class SlewGeometry:
    """Cells, footprints and moves of a :class:`SlewOptions` over a :class:`~dtlab.envs.geometry.Geometry`.

    Attributes:
        cells: ``(P, 2) int64`` allowed cells ``(u, v)``, sorted by ``u`` then ``v``.
        center: index of cell ``(0, 0)``.
        moves: ``(M, 2) int64`` moves ``(du, dv)``, row-major over ``-w .. w`` with ``w`` the rate,
            or the grid's span when the rate exceeds it; ``hold`` is the index of ``(0, 0)``.
        move_dist: ``(M,) int64`` Chebyshev length of each move.
        move_target: ``(P, M) int64`` cell reached by move ``m`` from cell ``p`` (``-1``: not allowed).
    """

    def __init__(self, slew: SlewOptions | None = None, geometry: Geometry | None = None):
        self.slew = slew or SlewOptions()
        self.geometry = geometry or Geometry()
        g, R = self.slew.cell, self.geometry.primary_radius
        h = (g - 1) // 2
        n = R // g + 1
        cells = []
        for u in range(-n, n + 1):
            for v in range(-n, n + 1):
                if self._footprint(u, v, g, h, R).size:
                    cells.append((u, v))
        self.cells = np.array(cells, dtype=np.int64).reshape(-1, 2)
        index = {(int(u), int(v)): i for i, (u, v) in enumerate(self.cells)}
        self.center = index[(0, 0)]
        span = int(np.abs(self.cells[:, None, :] - self.cells[None, :, :]).max()) if len(self.cells) else 0
        w = min(self.slew.rate, span)  # a longer move leaves the grid from every cell: the span moves anywhere
        self.rate = w
        du, dv = np.meshgrid(np.arange(-w, w + 1), np.arange(-w, w + 1), indexing="ij")
        self.moves = np.stack([du.ravel(), dv.ravel()], axis=1).astype(np.int64)
        self.hold = int(len(self.moves) // 2)
        self.move_dist = np.maximum(np.abs(self.moves[:, 0]), np.abs(self.moves[:, 1])).astype(np.int64)
        P, M = len(self.cells), len(self.moves)
        target = np.full((P, M), -1, dtype=np.int64)
        for p, (u, v) in enumerate(self.cells):
            for m, (a, b) in enumerate(self.moves):
                target[p, m] = index.get((int(u + a), int(v + b)), -1)
        self.move_target = target

    @staticmethod
    def _footprint(u: int, v: int, g: int, h: int, R: int) -> np.ndarray:
        dt, dj = np.meshgrid(np.arange(g * u - h, g * u + h + 1), np.arange(g * v - h, g * v + h + 1), indexing="ij")
        inside = dt * dt + dj * dj <= R * R
        return np.stack([dt[inside], dj[inside]], axis=1).astype(np.int64)

    @property
    def n_cells(self) -> int:
        """``P``: number of allowed cells."""
        return int(len(self.cells))

    @property
    def n_moves(self) -> int:
        """``M = (2 rate + 1)**2``."""
        return int(len(self.moves))

    @property
    def n_actions(self) -> int:
        """``2 M``: moves times sample flag."""
        return 2 * self.n_moves

    @property
    def span(self) -> int:
        """Largest Chebyshev distance between two allowed cells (a rate of at least this moves anywhere)."""
        c = self.cells
        return int(np.abs(c[:, None, :] - c[None, :, :]).max()) if len(c) else 0

    @cached_property
    def footprints(self) -> tuple[np.ndarray, np.ndarray]:
        """``(offsets (K, 2) int64, start (P + 1,) int64)``: footprint pixels of cell ``p`` are
        ``offsets[start[p]:start[p + 1]]`` (``(dt, dj)``; together they tile the primary disk)."""
        g, R = self.slew.cell, self.geometry.primary_radius
        h = (g - 1) // 2
        parts = [self._footprint(int(u), int(v), g, h, R) for u, v in self.cells]
        start = np.zeros(len(parts) + 1, dtype=np.int64)
        start[1:] = np.cumsum([len(p) for p in parts])
        return np.concatenate(parts).astype(np.int64), start

    @cached_property
    def cell_scale(self) -> np.ndarray:
        """``(2,) float32``: largest ``|u|`` and ``|v|`` (observations divide the cell by them)."""
        return np.maximum(np.abs(self.cells).max(axis=0), 1).astype(np.float32)


@nb.njit(cache=True, parallel=True)
def _cell_best_kernel(classes, track_col, offsets, start, out):
    T, W = classes.shape
    P = start.shape[0] - 1
    for t in nb.prange(T):
        for p in range(P):
            b = -1
            for i in range(start[p], start[p + 1]):
                r = t + offsets[i, 0]
                j = track_col + offsets[i, 1]
                if r < 0 or r >= T or j < 0 or j >= W:
                    continue
                v = classes[r, j]
                if v < 3 and v > b:
                    b = v
                    if b == 2:
                        break
            out[t, p] = b


@nb.njit(cache=True)
def _ahead_kernel(cls, horizon, out):
    """``out[t, p]``: highest class of ``cls[u, p]`` over ``u in t+1 .. t+horizon`` (``-1``: none)."""
    T, P = cls.shape
    for p in range(P):
        nxt = np.full(3, 1 << 40, dtype=np.int64)  # first u > t with cls[u, p] >= k
        for t in range(T - 1, -1, -1):
            if t + 1 < T:
                c = cls[t + 1, p]
                for k in range(3):
                    if c >= k:
                        nxt[k] = t + 1
            b = -1
            for k in range(2, -1, -1):
                if nxt[k] - t <= horizon:
                    b = k
                    break
            out[t, p] = b


def cell_classes(classes: np.ndarray, track_col: int, sg: SlewGeometry) -> np.ndarray:
    """``(T, P) int8``: the best class in each cell's footprint at every step (``-1``: only no data)."""
    offsets, start = sg.footprints
    out = np.empty((classes.shape[0], sg.n_cells), dtype=np.int8)
    _cell_best_kernel(np.ascontiguousarray(classes), int(track_col), offsets, start, out)
    return out


def cell_ahead(cls: np.ndarray, horizon: int) -> np.ndarray:
    """``(T, P) int8``: the best class each cell will reach within the next ``horizon`` steps."""
    out = np.empty(cls.shape, dtype=np.int8)
    _ahead_kernel(np.ascontiguousarray(cls), int(horizon), out)
    return out


def day_cell_classes(scene_or_day, tables, sg: SlewGeometry) -> np.ndarray:
    """Cell classes of a day (cached on its tables), from a :class:`~dtlab.envs.scene.Scene` or a benchmark day."""
    key = ("cell_classes", sg.slew.cell, sg.geometry)
    cache = tables._cache
    if key not in cache:
        scene = getattr(scene_or_day, "scene", scene_or_day)
        if scene is None or not hasattr(scene, "classes"):
            raise ValueError("the slew variant needs the scene pixels of every day (pass Scenes or benchmark days, not tables)")
        cache[key] = cell_classes(scene.classes, tables.track_col, sg)
    return cache[key]


@dataclass
class SlewTables:
    """The per-step cell tables of a pool, flat like its other tables (row ``d * S + t``).

    ``cls`` and ``ahead`` are ``(D * S, P) int8`` (padding rows: ``-1``). ``records`` packs, per
    row, the base record (:func:`dtlab.envs.world.base_records`, 16 bytes) and one byte per cell,
    ``(cls + 1) | (ahead + 1) << 4``, into ``(D * S, K) uint8`` with ``K`` a multiple of 64 bytes
    (one cache line for ``P <= 48``), so that the step of a row reads two adjacent records
    (steps ``t`` and ``t + 1``) and nothing else.
    """

    cls: np.ndarray
    ahead: np.ndarray
    records: np.ndarray | None = None

    def pack(self, base_rec: np.ndarray) -> None:
        """Build :attr:`records` from the base records ``(D * S, 8) int16``."""
        n, P = self.cls.shape
        K = -(-(16 + P) // 64) * 64
        rec = np.zeros((n, K), dtype=np.uint8)
        rec[:, :16] = base_rec.view(np.uint8).reshape(n, 16)
        rec[:, 16 : 16 + P] = (self.cls + 1).astype(np.uint8) | ((self.ahead + 1).astype(np.uint8) << 4)
        self.records = rec

    @classmethod
    def of_pool(cls, pool: ScenePool, sg: SlewGeometry) -> "SlewTables":
        D, S, P = pool.n_days, pool.stride, sg.n_cells
        H = pool.geometry.visible_steps
        c = np.full((D, S, P), -1, dtype=np.int8)
        a = np.full((D, S, P), -1, dtype=np.int8)
        for d, (item, tb) in enumerate(zip(pool.scenes, pool.tables)):
            cc = day_cell_classes(item, tb, sg)
            c[d, : tb.T] = cc
            a[d, : tb.T] = cell_ahead(cc, H)
        return cls(c.reshape(D * S, P), a.reshape(D * S, P))


# ----------------------------------------------------------------------------------------------
# the world
# ----------------------------------------------------------------------------------------------
@nb.njit(cache=True, nogil=True)
def _slew_gather_rows(lo, hi, rec, rows, act, moves, width, out):
    """Rows ``lo .. hi - 1``: copy what each row's step reads into scratch: the first ``width``
    int64 words of its record of step ``t + 1`` into ``loc`` and the class of the cell it points at (after its move) at step
    ``t`` into ``loc_cls``. Independent loads, so the CPU keeps many cache misses in flight.

    ``rec`` = ``(records uint8, their int64 view)``, ``rows`` = ``(base, t, end, cell)`` per row,
    ``moves`` = ``(target, mdist)`` (:class:`SlewGeometry`), ``out`` = ``(loc, loc_cls)``."""
    R, R64 = rec
    base, t, end, cell = rows
    target, mdist = moves
    loc, loc_cls = out
    for i in range(lo, hi):
        ti = t[i]
        row = base[i] + ti
        q, _d = resolve_move(cell[i], act[i] >> 1, target, mdist)
        loc_cls[i] = np.int8(R[row, 16 + q] & 15) - 1
        nxt = row + (1 if ti < end[i] else 0)
        for k in range(width):
            loc[i, k] = R64[nxt, k]


@nb.njit(cache=True, nogil=True)
def _slew_gather_kernel(rec, rows, act, moves, width, out):
    """:func:`_slew_gather_rows` of every row."""
    # np.int64(0), not 0: the parallel kernels' argument type, so the row kernels compile once, not twice
    _slew_gather_rows(np.int64(0), rows[1].shape[0], rec, rows, act, moves, width, out)


@nb.njit(cache=True, nogil=True, parallel=True)
def _slew_gather_kernel_par(rec, rows, act, moves, width, out):
    """:func:`_slew_gather_kernel` with the rows split in chunks over the CPU's cores (large batches)."""
    n, k = rows[1].shape[0], PARALLEL_CHUNKS
    for c in nb.prange(k):
        _slew_gather_rows(c * n // k, (c + 1) * n // k, rec, rows, act, moves, width, out)


@nb.njit(cache=True, nogil=True)
def _slew_step_rows(lo, hi, rec, state, act, moves, rule, consts, state_out, obs_out, want):
    """Rows ``lo .. hi - 1``: one step of each row of the slew world (the rule:
    :func:`dtlab.envs.rules.slew_step`).

    ``rec`` = ``(L, L16, loc_cls)``: each row's gathered record of step ``t + 1`` (int8 / int16
    views) and the class at the cell it moves to (:func:`_slew_gather_kernel`); ``state`` =
    ``(t, end, soc, cell, term)``; ``act`` the actions ``move * 2 + sample``; ``moves`` =
    ``(target, mdist, feas)``; ``rule`` = ``(P, capacity, sample cost, recharge, min_soc, slew
    cost)``; ``consts`` = ``(class rewards, region sizes, cells, cell scale)``; ``state_out`` =
    ``(t, soc, cell, reward, done, terminated, truncated)``; ``obs_out`` and ``want``: the
    observations (:func:`_slew_obs_row`).
    """
    L, L16, loc_cls = rec
    t, end, soc, cell, term = state
    target, mdist, _feas = moves
    _P, cap, cost, recharge, min_soc, slew_cost = rule
    rewards = consts[0]
    t_out, soc_out, cell_out, reward, done, terminated, truncated = state_out
    for i in range(lo, hi):
        ti = t[i]
        s = soc[i]
        p = cell[i]
        r = 0
        if ti < end[i]:
            q, d = resolve_move(p, act[i] >> 1, target, mdist)
            k = loc_cls[i]
            rew = rewards[k] if k >= 0 else -1
            s, r, _on, dd = slew_step(s, d, act[i] & 1, rew, cap, cost, recharge, min_soc, slew_cost)
            if dd == d:
                p = q
            ti += 1
        reward[i] = np.float32(r)
        t_out[i] = ti
        soc_out[i] = s
        cell_out[i] = p
        dn = ti >= end[i]
        done[i] = dn
        terminated[i] = dn and term[i]
        truncated[i] = dn and not term[i]
        _slew_obs_row(i, i, s, p, (L, L16), moves, rule, consts, obs_out, want)


@nb.njit(cache=True, nogil=True)
def _slew_step_kernel(rec, state, act, moves, rule, consts, state_out, obs_out, want):
    """:func:`_slew_step_rows` of every row."""
    _slew_step_rows(np.int64(0), state[0].shape[0], rec, state, act, moves, rule, consts, state_out, obs_out, want)


@nb.njit(cache=True, nogil=True, parallel=True)
def _slew_step_kernel_par(rec, state, act, moves, rule, consts, state_out, obs_out, want):
    """:func:`_slew_step_kernel` with the rows split in chunks over the CPU's cores (large batches;
    each chunk is one call of the serial loop)."""
    n, k = state[0].shape[0], PARALLEL_CHUNKS
    for c in nb.prange(k):
        _slew_step_rows(c * n // k, (c + 1) * n // k, rec, state, act, moves, rule, consts, state_out, obs_out, want)


@nb.njit(cache=True, nogil=True, inline="always")
def _slew_obs_row(i, row, s, p, rec, moves, rule, consts, obs_out, want):
    """The observations of row ``i`` in state ``(s, p)`` from record ``row`` of ``rec`` = ``(R, R16)``
    (``moves``, ``rule``, ``consts`` as :func:`_slew_step_kernel`); ``obs_out`` = ``(socf, feats,
    qstate, mask, cell_map)``, ``want`` = which of them ``(soc, features, qstate, mask, cell_map)``."""
    R, R16 = rec
    target, mdist, feas = moves
    P, cap = rule[0], rule[1]
    _rewards, sizes, cells, scale = consts
    socf, feats, qstate, mask, ccls_out = obs_out
    want_soc, want_f, want_q, want_m, want_c = want
    M = mdist.shape[0]
    sf = np.float32(s) / np.float32(cap)
    if want_soc:
        socf[i] = sf
    if want_f:
        feats[i, 0] = sf
        feats[i, 1] = np.float32(cells[p, 0]) / scale[0]
        feats[i, 2] = np.float32(cells[p, 1]) / scale[1]
        for k in range(6):
            c = R16[row, 2 + k]
            feats[i, 3 + k] = np.float32(1.0) if c > 0 else np.float32(0.0)
            feats[i, 9 + k] = np.float32(c) / sizes[k]
        for m in range(M):  # per move: the target cell's class now and ahead, (class + 1) / 3
            q = target[p, m]
            if q >= 0:
                c = R[row, 16 + q]
                feats[i, 15 + m] = _THIRDS[c & 15]
                feats[i, 15 + M + m] = _THIRDS[c >> 4]
            else:
                feats[i, 15 + m] = np.float32(0.0)
                feats[i, 15 + M + m] = np.float32(0.0)
    if want_q:
        qstate[i] = (R16[row, 1] * (cap + 1) + s) * P + p
    if want_m:  # feasibility by (SOC, move length, sample) from the table of slew_feasible (SlewWorld.feas)
        for m in range(M):
            ok = target[p, m] >= 0
            d = mdist[m]
            mask[i, 2 * m] = ok and feas[s, d, 0]
            mask[i, 2 * m + 1] = ok and feas[s, d, 1]
    if want_c:
        for q in range(P):
            c = R[row, 16 + q]
            ccls_out[i, 0, q] = np.int8(c & 15) - 1
            ccls_out[i, 1, q] = np.int8(c >> 4) - 1


@nb.njit(cache=True, nogil=True)
def _slew_observe_kernel(rec, rows, moves, rule, consts, obs_out, want):
    """The observations of rows in states ``rows`` = ``(base, t, soc, cell)`` (resets, :meth:`SlewWorld.observe_at`)."""
    base, t, soc, cell = rows
    for i in range(t.shape[0]):
        _slew_obs_row(i, base[i] + t[i], soc[i], cell[i], rec, moves, rule, consts, obs_out, want)


@nb.njit(cache=True, nogil=True)
def _slew_window_kernel(R, rows, horizon, block, stride, out):
    """``out[i, b, q]``: the best class of cell ``q`` over the steps ``t + b * block .. t + (b + 1) *
    block - 1`` that lie within ``t .. t + horizon`` (``-1``: none), of rows ``rows`` = ``(base, t)``
    (flat record row ``base + t``; rows of the next day, ``t >= stride``, are never read)."""
    base, t = rows
    nb_, P = out.shape[1], out.shape[2]
    for i in range(t.shape[0]):
        row0 = base[i] + t[i]
        last = min(horizon, stride - 1 - t[i])  # the last step offset in this day's rows
        for b in range(nb_):
            for q in range(P):
                out[i, b, q] = 0
            k0 = b * block
            for k in range(k0, min(k0 + block - 1, last) + 1):
                r = row0 + k
                for q in range(P):
                    c = np.int8(R[r, 16 + q] & 15)
                    if c > out[i, b, q]:
                        out[i, b, q] = c
            for q in range(P):
                out[i, b, q] -= 1


class SlewWorld(World):
    """The slew-cost variant (module docstring): one satellite per row with a pointing cell.

    Observations (per row): ``soc`` ``(1,)``; ``soc_level`` ``()``; ``cell`` ``()`` the cell index
    (``geometry.cells[cell]`` is ``(u, v)``); ``features`` ``(15 + 2 M,) float32`` = [SOC / capacity,
    ``u / max|u|``, ``v / max|v|``, the 12 base scene features, then per move the best class now
    of the cell it leads to, then per move the best class that cell will reach within the next
    ``R_L - R_P`` steps, each as ``(class + 1) / 3`` (0 = only no data or off the grid)];
    ``cell_map`` ``(2, P) int8`` the best class of every cell now and ahead (``-1``: none);
    ``cell_window`` ``(n_window, P) int8`` the best class of every cell over each block of
    ``WINDOW_BLOCK`` steps of ``t .. t + R_L - R_P`` (the steps whose footprints the lookahead holds
    whole; :attr:`n_window` blocks, the last one shorter; ``-1``: none);
    ``qstate`` ``()`` ``(qbits * n_soc + SOC) * P + cell``; ``action_mask`` ``(2 M,) bool`` (move
    allowed, sample allowed, per move); ``day``; ``t``; ``lookahead`` the raw lookahead image (as the
    base world's; not offered to learners).
    Action: ``move * 2 + sample`` in ``0 .. 2 M - 1``.

    Args:
        pool: the days (needs their scene pixels).
        options: the :class:`SlewOptions`.
        other arguments: as :class:`~dtlab.envs.world.World`.
    """

    observation_keys = SLEW_WORLD_OBSERVATIONS
    default_observations = SLEW_DEFAULT_OBSERVATIONS
    state_keys = (*World.state_keys, "cell")  # + where the primary points

    def __init__(self, pool: ScenePool, batch_size=None, *, options: SlewOptions | None = None, **kw):
        super().__init__(pool, batch_size, **kw)
        if pool.capability != "disk":
            raise ValueError(f"the slew variant samples with the primary disk; capability {pool.capability!r} is not used by it")
        self.slew = self.options = options or SlewOptions()
        self.sg = SlewGeometry(self.slew, pool.geometry)
        self.tables = SlewTables.of_pool(pool, self.sg)
        self.tables.pack(base_records(pool))
        self._R = self.tables.records
        self._R16 = self._R.view(np.int16)
        self._R64 = self._R.view(np.int64)
        w = {k: k in self.observations for k in SLEW_WORLD_OBSERVATIONS}
        if w["lookahead"]:
            pool.image_rows()  # fail now (tables-only days) rather than at the first reset
        self._width = self._R64.shape[1] if (w["features"] or w["cell_map"]) else 2
        self._loc = np.empty((self.B, self._R64.shape[1]), dtype=np.int64)
        self._loc8 = self._loc.view(np.uint8)
        self._loc16 = self._loc.view(np.int16)
        self._loc_cls = np.empty(self.B, dtype=np.int8)
        self._rewards = np.asarray(pool.tables[0].rewards, dtype=np.int64)
        p, l_ = pool.region_sizes
        self._sizes = np.array([p] * 3 + [l_] * 3, dtype=np.float32)
        self.cell = np.full(self.B, self.sg.center, dtype=np.int64)
        self._want = w
        b = self.battery
        dmax = int(self.sg.move_dist.max())
        #: (SOC, move length, sample) -> feasible, from the rule (dtlab.envs.rules.slew_feasible)
        self.feas = np.array([[[slew_feasible.py_func(s, d, a, self.slew.slew_cost, b.sample_cost, b.min_soc) for a in (0, 1)]
                               for d in range(dmax + 1)] for s in range(b.n_soc)], dtype=np.bool_)

    @property
    def n_features(self) -> int:
        """Width of the ``features`` observation: ``15 + 2 M``."""
        return 15 + 2 * self.sg.n_moves

    @property
    def n_window(self) -> int:
        """Blocks of the ``cell_window`` observation: ``ceil((R_L - R_P + 1) / WINDOW_BLOCK)``."""
        return -(-(self.pool.geometry.visible_steps + 1) // WINDOW_BLOCK)

    def cell_window_at(self, day: np.ndarray, t: np.ndarray) -> np.ndarray:
        """``(N, n_window, P) int8``: the ``cell_window`` observation of day rows ``day`` at steps
        ``t`` (arrays of length ``N``), as a row there observes it (the same kernel)."""
        day, t = (np.ascontiguousarray(x, dtype=np.int64) for x in (day, t))
        return self._window_into(day, t, np.empty((t.shape[0], self.n_window, self.sg.n_cells), dtype=np.int8))

    def _window_into(self, day: np.ndarray, t: np.ndarray, out: np.ndarray) -> np.ndarray:
        """``cell_window`` of day rows ``day`` at steps ``t`` into ``out`` ``(N, n_window, P) int8``."""
        _slew_window_kernel(self._R, (day * self.pool.stride, t), self.pool.geometry.visible_steps, WINDOW_BLOCK,
                            self.pool.stride, out)
        return out

    def pointing(self) -> np.ndarray:
        """``(B, 2) int64``: the cell ``(u, v)`` each row points at."""
        return self.sg.cells[self.cell]

    def footprint(self, b: int) -> np.ndarray:
        """``(K, 2) int64``: the footprint offsets ``(dt, dj)`` of row ``b``'s cell."""
        offsets, start = self.sg.footprints
        p = int(self.cell[b])
        return offsets[start[p]:start[p + 1]]

    def _reset_agents(self, soc: np.ndarray, mask: np.ndarray | None) -> None:
        super()._reset_agents(soc, mask)
        center = np.full(self.B, self.sg.center, dtype=np.int64)
        self.cell = center if mask is None else np.where(mask, center, self.cell)

    # ------------------------------------------------------------------ specs
    def observation_specs(self) -> dict[str, Spec]:
        C, pool, P = self.battery.capacity, self.pool, self.sg.n_cells
        all_specs = {
            "soc": Spec("box", (1,), "float32", 0.0, 1.0),
            "soc_level": Spec("box", (), "int64", 0, C),
            "cell": Spec("categorical", (), "int64", n=P),
            "features": Spec("box", (self.n_features,), "float32", -1.0, 1.0),
            "cell_map": Spec("box", (2, P), "int8", -1, 2),
            "cell_window": Spec("box", (self.n_window, P), "int8", -1, 2),
            "qstate": Spec("categorical", (), "int64", n=(C + 1) * P * N_QBITS),
            "action_mask": Spec("binary", (self.sg.n_actions,), "bool"),
            "day": Spec("categorical", (), "int64", n=pool.n_days),
            "t": Spec("box", (), "int64", 0, pool.max_len),
            "lookahead": Spec("box", pool.image_shape, "uint8", 0, NO_DATA),
        }
        return {k: all_specs[k] for k in self.observations}

    def action_spec(self) -> Spec:
        return Spec("categorical", (), "int64", n=self.sg.n_actions)

    # ------------------------------------------------------------------ observe / step
    def _outputs(self) -> dict[str, np.ndarray]:
        B, w, P, e = self.B, self._want, self.sg.n_cells, self._empty
        return {
            "socf": e("soc", (B if w["soc"] else 0, 1), np.float32),
            "feats": e("features", (B if w["features"] else 0, self.n_features), np.float32),
            "qstate": e("qstate", (B if w["qstate"] else 0,), np.int64),
            "mask": e("action_mask", (B if w["action_mask"] else 0, self.sg.n_actions), np.bool_),
            "ccls": e("cell_map", (B if w["cell_map"] else 0, 2, P), np.int8),
        }

    def _args(self):
        """``(moves, rule, consts)`` of the kernels (:func:`_slew_step_kernel`)."""
        sg, b = self.sg, self.battery
        return ((sg.move_target, sg.move_dist, self.feas),
                (sg.n_cells, b.capacity, b.sample_cost, b.recharge, b.min_soc, int(self.slew.slew_cost)),
                (self._rewards, self._sizes, sg.cells, sg.cell_scale))

    def _obs_out(self, o: dict) -> tuple:
        return o["socf"][:, 0], o["feats"], o["qstate"], o["mask"], o["ccls"]

    def _pack(self, o: dict, t: np.ndarray, soc: np.ndarray, cell: np.ndarray) -> dict[str, np.ndarray]:
        w, out = self._want, {}
        if w["soc"]:
            out["soc"] = o["socf"]
        if w["cell"]:
            out["cell"] = self._copy("cell", cell)
        if w["features"]:
            out["features"] = o["feats"]
        if w["cell_map"]:
            out["cell_map"] = o["ccls"]
        if w["cell_window"]:
            out["cell_window"] = self._window_into(self.day, t, self._empty("cell_window", (self.B, self.n_window,
                                                                                      self.sg.n_cells), np.int8))
        if w["qstate"]:
            out["qstate"] = o["qstate"]
        if w["action_mask"]:
            out["action_mask"] = o["mask"]
        if w["lookahead"]:
            out["lookahead"] = self.pool.lookahead_images(self.day, t)
        return self._pack_state(out, t, soc)

    def _flags(self):
        w = self._want
        return w["soc"], w["features"], w["qstate"], w["action_mask"], w["cell_map"]

    def observe(self) -> dict[str, np.ndarray]:
        o = self._outputs()
        _slew_observe_kernel((self._R, self._R16), (self.day * self.pool.stride, self.t, self.soc, self.cell), *self._args(),
                             self._obs_out(o), self._flags())
        return self._pack(o, self.t, self.soc, self.cell)

    def observe_at(self, day: np.ndarray, t: np.ndarray, soc: np.ndarray, cell: np.ndarray) -> dict[str, np.ndarray]:
        """``features`` and ``action_mask`` of arbitrary states ``(day, t, soc, cell)`` (arrays of
        length ``N``), exactly as a row in that state would observe them (the same kernel)."""
        day, t, soc, cell = (np.ascontiguousarray(x, dtype=np.int64) for x in (day, t, soc, cell))
        N = t.shape[0]
        feats = np.empty((N, self.n_features), dtype=np.float32)
        mask = np.empty((N, self.sg.n_actions), dtype=np.bool_)
        _slew_observe_kernel((self._R, self._R16), (day * self.pool.stride, t, soc, cell), *self._args(),
                             (np.empty(0, np.float32), feats, np.empty(0, np.int64), mask,
                              np.empty((0, 2, self.sg.n_cells), np.int8)), (False, True, False, True, False))
        return {"features": feats, "action_mask": mask}

    def _step(self, action, end: np.ndarray) -> dict[str, np.ndarray]:
        a = self.check_action_array(action, self.sg.n_actions)
        B = self.B
        o = self._outputs()
        t_out, soc_out, reward, done, terminated, truncated = self._step_arrays()
        cell_out = self._empty("state_cell", (B,), np.int64)
        moves, rule, consts = self._args()
        base = self.day * self.pool.stride
        par = B >= PARALLEL_ROWS  # rows in parallel: worth the threads' start only for large batches
        (_slew_gather_kernel_par if par else _slew_gather_kernel)(
            (self._R, self._R64), (base, self.t, end, self.cell), a, moves[:2], self._width, (self._loc, self._loc_cls))
        (_slew_step_kernel_par if par else _slew_step_kernel)(
            (self._loc8, self._loc16, self._loc_cls), (self.t, end, self.soc, self.cell, self.term), a, moves, rule, consts,
            (t_out, soc_out, cell_out, reward[:, 0], done[:, 0], terminated[:, 0], truncated[:, 0]), self._obs_out(o),
            self._flags())
        self.t, self.soc, self.cell = t_out, soc_out, cell_out
        out = self._pack(o, t_out, soc_out, cell_out)
        out.update(reward=reward, done=done, terminated=terminated, truncated=truncated)
        return out


class SlewVariant(Variant):
    """The slew-cost variant (module docstring)."""

    name = "slew"
    Options = SlewOptions
    summary = "the radar points at cells of a grid; moving it costs charge and time"
    provides = ("cells",)
    needs_scene = True
    observations = SLEW_OBSERVATIONS
    info_keys = ("cell",)

    def make_world(self, pool, batch_size, options, **kw) -> SlewWorld:
        return SlewWorld(pool, batch_size, options=options, **kw)

    def periodic_timeline(self, battery, options):
        """The battery recharges the same every step: the base problem's one-step timeline."""
        from dtlab.envs.timeline import Timeline

        return Timeline.constant(1, battery)

    def export_data(self, options, geometry) -> dict:
        """The pointing-cell grid as plain arrays (:class:`SlewGeometry`): ``cells (P, 2)``,
        ``moves (M, 2)``, ``move_target (P, M)``, ``move_dist (M,)``, the footprints ``offsets (K,
        2)`` / ``start (P + 1,)``, ``cell_scale (2,) float32``, ``center``, ``hold``, ``slew_cost``
        and ``ahead`` (the horizon of the ``ahead`` feature columns, ``R_L - R_P`` steps)."""
        sg = SlewGeometry(options, geometry)
        offsets, start = sg.footprints
        return {"kind": "cells", "arrays": {
            "cells": sg.cells, "moves": sg.moves, "move_target": sg.move_target, "move_dist": sg.move_dist,
            "offsets": offsets, "start": start, "cell_scale": sg.cell_scale, "center": np.asarray(sg.center),
            "hold": np.asarray(sg.hold), "slew_cost": np.asarray(int(options.slew_cost)),
            "ahead": np.asarray(int(geometry.visible_steps)), "window_block": np.asarray(WINDOW_BLOCK)}}


VARIANT = SlewVariant()


# ----------------------------------------------------------------------------------------------
# exact table rollout (evaluation)
# ----------------------------------------------------------------------------------------------
@nb.njit(cache=True, inline="always")
def play_code(soc, p, code, t, ccls, rewards, target, mdist, capacity, cost, recharge, min_soc, slew_cost, mix):
    """One step of a day played from ``(soc, cell p)`` at step ``t`` with action code ``code``
    (``move * 2 + sample``) through :func:`dtlab.envs.rules.slew_step`; the step is counted in
    ``mix`` (off, class 0, 1, 2). Returns ``(soc', cell', earned, cells moved)``."""
    q, d = resolve_move(p, code >> 1, target, mdist)
    k = ccls[t, q]
    soc, got, on, dd = slew_step(soc, d, code & 1, rewards[k] if k >= 0 else -1, capacity, cost, recharge, min_soc,
                                 slew_cost)
    if dd == d:  # else the move was refused (dd = 0): the boresight holds
        p = q
    if on:
        mix[1 + k] += 1
        return soc, p, got, dd
    mix[0] += 1
    return soc, p, 0, dd


@nb.njit(cache=True)
def play_slew_table(action, ccls, rewards, target, mdist, start_soc, start_cell, capacity, cost, recharge, min_soc,
                    slew_cost):
    """Follow ``action[t, soc, cell]`` (codes ``move * 2 + sample``) through :func:`dtlab.envs.rules.slew_step`.

    ``ccls`` ``(T, P) int8``: best class per cell and step. Returns ``(total, mix (4,), cells moved)``.
    """
    T = action.shape[0]
    soc = start_soc
    p = start_cell
    total = 0
    moved = 0
    mix = np.zeros(4, dtype=np.int64)
    for t in range(T):
        soc, p, got, dd = play_code(soc, p, action[t, soc, p], t, ccls, rewards, target, mdist, capacity, cost, recharge,
                                    min_soc, slew_cost, mix)
        total += got
        moved += dd
    return total, mix, moved
