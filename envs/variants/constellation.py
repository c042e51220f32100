"""The constellation variant: N satellites over one scene, sharing its targets (docs/constellation.md).

Formation. Satellite ``i`` has an along-track lag ``L_i >= 0`` steps and a cross-track offset
``o_i`` pixels (its ground track is column ``W // 2 + o_i``). At global step ``g`` it is over row
``g - L_i``; it flies exactly the scene's ``T`` rows (active at ``L_i .. L_i + T - 1``; before and
after it reaches nothing and does not charge), so one satellite alone is the base problem. Each
satellite has the base geometry and its own battery; an episode of a whole day lasts ``T + max L`` steps.

Shared targets. A pixel sampled by one satellite is worth ``revisit_value`` (``rho``, default 0)
times its class reward to every *other* satellite afterwards (a satellite's own revisits are
scored as in the base problem, so one satellite, or ``rho = 1``, is the base problem exactly);
within a step the satellites act in index order. With
``crosslink`` (default on) a satellite knows what was sampled and its sample takes the pixel of
highest *remaining* value in reach (the base tie rule); without it, it takes the base choice (the
highest class) and earns what remains of it. The battery rule is :func:`dtlab.envs.rules.base_step`;
the choice of pixel and its remaining value is :func:`take_sample` — together the step rule.

Memory. Which pixels each satellite sampled is kept per row in a ring of bitmaps over the rows
any satellite can still reach, ``N x (max L - min L + 2 R_P + 2)`` rows of bits over the columns
any satellite can reach (55 for one track): bounded by the reach window, never by the day.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numba as nb
import numpy as np

from dtlab.envs.limits import check_limit
from dtlab.envs.pool import N_QBITS, ScenePool
from dtlab.envs.rules import base_step
from dtlab.envs.tables import SceneTables, compute_tables
from dtlab.envs.variants import OptionError, Variant, VariantOptions, option
from dtlab.envs.world import Spec, World

CONSTELLATION_OBSERVATIONS = ("observation", "features", "soc", "soc_level", "qstate", "action_mask", "local_t", "day", "t")
"""Every observation of the constellation world (per agent unless ``day`` / ``t``; docs/constellation.md)."""
CONSTELLATION_WORLD_OBSERVATIONS = (*CONSTELLATION_OBSERVATIONS, "lookahead")
"""What a constellation world can produce: its observations and each satellite's raw lookahead image
of its own track (what its sensor sees; an export's replay feeds it to the exported extractor,
docs/export.md). No learner is offered the image."""
CONSTELLATION_DEFAULT_OBSERVATIONS = ("observation", "action_mask", "day", "t")
N_OBS = 16  # width of the per-agent "observation" vector
REC = 19  # int16 fields per satellite and global step (see ConstellationTables)
K_TOP = 8  # top-class candidates per record (the first K pixels of the top class in tie order)


@dataclass(frozen=True)
class ConstellationOptions(VariantOptions):
    """Constellation options (docs/constellation.md).

    Attributes:
        n_satellites: ``N >= 1`` (default: one per entry of ``lags`` or ``offsets`` when given, else 2).
        lags: ``N`` along-track lags in steps (``>= 0``); default ``0, 40, 80, ...``.
        offsets: ``N`` cross-track offsets in pixels; default all 0 (one track).
        revisit_value: ``rho`` in ``[0, 1]``: a sampled pixel is worth ``rho`` times its reward afterwards.
        crosslink: satellites know which pixels were sampled (and pick the best remaining one).
    """

    variant = "constellation"
    n_satellites: int = option(2, "int", "N satellites (default: the number of --lags)", low=1)
    lags: tuple | None = option(None, "ints", "along-track lags in steps behind the leader, e.g. 0,40 (default 0,40,80,...)",
                                low=0)
    offsets: tuple | None = option(None, "ints", "cross-track offsets in px, e.g. -60,60 (default all 0)")
    revisit_value: float = option(0.0, "float", "a sampled pixel is worth this times its reward afterwards", low=0.0, high=1.0)
    crosslink: bool = option(True, "bool", "satellites do not know what the others sampled", flag="--no-crosslink")

    def check(self) -> None:
        n = self.n_satellites
        lags = tuple(40 * i for i in range(n)) if self.lags is None else self.lags
        offsets = tuple(0 for _ in range(n)) if self.offsets is None else self.offsets
        for name, v in (("lags", lags), ("offsets", offsets)):
            if len(v) != n:
                raise OptionError(f"constellation option {name} has {len(v)} entries but n_satellites is {n} (lags and "
                                  "offsets need one per satellite)")
        try:
            check_limit("satellites", n, "constellation option n_satellites")
            check_limit("lag", max(lags), "constellation option lags (the largest)")
        except ValueError as exc:
            raise OptionError(str(exc)) from None
        object.__setattr__(self, "lags", lags)
        object.__setattr__(self, "offsets", offsets)

    @classmethod
    def complete(cls, values: dict, given: dict) -> dict:
        if "n_satellites" not in given and (given.get("lags") or given.get("offsets")):
            values = {**values, "n_satellites": len(given.get("lags") or given.get("offsets"))}
            for k in ("lags", "offsets"):  # the config's list of another length does not carry over
                if k not in given and values.get(k) is not None and len(values[k]) != values["n_satellites"]:
                    values[k] = None
        return values

    @classmethod
    def infer(cls, values: dict) -> dict:
        """``n_satellites`` from ``lags`` or ``offsets`` when it is not given."""
        if "n_satellites" not in values and (values.get("lags") or values.get("offsets")):
            given = values.get("lags") or values.get("offsets")
            if hasattr(given, "__len__") and not isinstance(given, (str, bytes)):
                values = {**values, "n_satellites": len(given)}
        return values

    @property
    def max_lag(self) -> int:
        return max(self.lags)

    def check_scene_width(self, W: int, where: str = "scene") -> None:
        """``ValueError`` unless every track ``W // 2 + o_i`` lies in ``0 .. W - 1``."""
        bad = [o for o in self.offsets if not 0 <= W // 2 + o < W]
        if bad:
            raise ValueError(f"offsets {bad} put a ground track outside the {where} (width {W}: offsets must be in "
                             f"{-(W // 2)}..{W - 1 - W // 2})")


# ----------------------------------------------------------------------------------------------
# tables
# ----------------------------------------------------------------------------------------------
def disk_half_widths(geometry) -> np.ndarray:
    """``(2 R_P + 1,) int64``: the half width of each row ``dt = -R_P .. R_P`` of the primary disk
    (the disk's offsets are exactly ``|dj| <= h[dt]``)."""
    R = geometry.primary_radius
    h = geometry.half_widths(R, -R)
    off = geometry.offsets("disk")
    if len(off) != int(np.sum(2 * h + 1)) or np.any(np.abs(off[:, 1]) > h[off[:, 0] + R]):
        raise AssertionError("the primary disk's offsets are not its rows' spans")
    return h


def satellite_tables(scene, tables: SceneTables, offset: int, geometry) -> SceneTables:
    """The per-step tables of a day seen from the track of a satellite at cross-track ``offset``
    (the day's own tables for the centre track): exactly the base problem's tables of that track.
    Computed once per track and cached on the day's tables."""
    col = scene.W // 2 + offset
    same = (tables.primary_size, tables.lookahead_size, tables.visible_steps) == (
        geometry.primary_size, geometry.lookahead_size, geometry.visible_steps)
    if col == tables.track_col and same:
        return tables
    key = ("constellation_track", col, geometry)
    if key not in tables._cache:
        tables._cache[key] = compute_tables(scene, geometry, col)
    return tables._cache[key]


@dataclass
class ConstellationTables:
    """Per-satellite records on the global step axis, flat over days (row ``d * S + g``).

    ``rec`` ``(D * S, N, 19) int16`` holds for satellite ``i`` at global step ``g`` (its row
    ``g - L_i``): 0 the best reward in reach (``-1``: nothing), 1 the Q-bits, 2..7 the class counts
    (primary disk 0, 1, 2, lookahead 0, 1, 2), 8 the index of the base choice in the tie-ordered
    disk offsets, 9 its class, 10..17 the indices of the first 8 pixels of that class in tie order
    (``-1``: fewer), 18 the recharge of its step. A satellite flies exactly its own ``T`` scene rows
    (active at ``L_i .. L_i + T - 1``, docs/constellation.md): before and after, nothing is in
    reach and it does not charge (recharge 0), so each satellite alone is the base problem.
    ``classes`` ``(D, T_max, W) uint8`` are the pixels (crosslink scans).
    """

    rec: np.ndarray
    classes: np.ndarray
    stride: int
    lengths: np.ndarray
    cols: np.ndarray
    lags: np.ndarray
    tables: list = field(default_factory=list)  # [day][satellite] SceneTables

    @classmethod
    def of_pool(cls, pool: ScenePool, c: ConstellationOptions, battery=None, recharge_of=None) -> "ConstellationTables":
        """The records of a pool's days; ``recharge_of(d, i) -> (T,)``: the recharge of satellite
        ``i``'s pass over day ``d`` (default, or ``None`` from it: the battery's at every step)."""
        from dtlab.envs.battery import Battery

        battery = battery or Battery()
        D, N, maxL = pool.n_days, c.n_satellites, c.max_lag
        S = pool.max_len + maxL + 1
        W = {(_scene(x)).W for x in pool.scenes}
        if len(W) != 1:
            raise ValueError(f"the constellation needs days of one width, got widths {sorted(W)}")
        W = W.pop()
        c.check_scene_width(W)
        rec = np.zeros((D, S, N, REC), dtype=np.int16)
        rec[..., 0] = -1
        rec[..., 8] = -1
        rec[..., 9] = -1
        rec[..., 10:18] = -1
        classes = np.full((D, pool.max_len, W), 255, dtype=np.uint8)
        per_day = []
        for d, (item, tb) in enumerate(zip(pool.scenes, pool.tables)):
            scene = _scene(item)
            T = tb.T
            classes[d, :T] = scene.classes
            sats = []
            for i, (lag, off) in enumerate(zip(c.lags, c.offsets)):
                st = satellite_tables(scene, tb, off, pool.geometry)
                sats.append(st)
                # active at global steps lag .. lag + T - 1 (its row j = g - lag of the scene)
                j = np.arange(T)
                g = j + lag
                rec[d, g, i, 0] = np.where(st.best_class["disk"][j] >= 0, st.best_reward("disk")[j], -1)
                rec[d, g, i, 1] = st.qbits()[j]
                rec[d, g, i, 2:5] = st.primary_counts[j]
                rec[d, g, i, 5:8] = st.lookahead_counts[j]
                rec[d, g, i, 8] = st.best_pixel["disk"][j]
                rec[d, g, i, 9] = st.best_class["disk"][j]
                rec[d, g, i, 10:18] = top_candidates(st, scene, pool.geometry)[j]
                r = None if recharge_of is None else recharge_of(d, i)
                r = np.full(T, battery.recharge, np.int64) if r is None else np.asarray(r)
                if r.shape != (T,) or r.min(initial=0) < 0 or r.max(initial=0) > np.iinfo(np.int16).max:
                    raise ValueError(f"recharge of satellite {i} on day {d}: expected ({T},) values in 0..32767")
                rec[d, g, i, 18] = r
            per_day.append(sats)
        cols = np.array([W // 2 + o for o in c.offsets], dtype=np.int64)
        return cls(rec.reshape(D * S, N, REC), classes, S, pool.lengths + maxL, cols, np.array(c.lags, np.int64), per_day)


def _scene(item):
    return item if hasattr(item, "classes") else item.scene


#: agent-rows (batch x satellites) from which a step runs its rows in parallel over the CPU's cores
PARALLEL_AGENT_ROWS = 8192
#: chunks of rows a parallel step splits its batch into (a few per core)
PARALLEL_CHUNKS = 8


@nb.njit(cache=True, parallel=True)
def _top_kernel(classes, track_col, offsets, best, K, out):
    T, W = classes.shape
    for t in nb.prange(T):
        k = best[t]
        n = 0
        if k < 0:
            continue
        for j in range(offsets.shape[0]):
            r = t + offsets[j, 0]
            c = track_col + offsets[j, 1]
            if r < 0 or r >= T or c < 0 or c >= W:
                continue
            if classes[r, c] == k:
                out[t, n] = j
                n += 1
                if n == K:
                    break


def top_candidates(tables: SceneTables, scene, geometry) -> np.ndarray:
    """``(T, 8) int16``: per step, the tie-order indices of the first 8 pixels of the top class in
    the primary disk (``-1``: fewer), of the scene the tables were computed on (cached)."""
    key = ("top_candidates", K_TOP, tables.track_col)
    if key not in tables._cache:
        out = np.full((tables.T, K_TOP), -1, dtype=np.int16)
        _top_kernel(scene.classes, tables.track_col, geometry.offsets("disk"),
                    np.ascontiguousarray(tables.best_class["disk"]), K_TOP, out)
        tables._cache[key] = out
    return tables._cache[key]


# ----------------------------------------------------------------------------------------------
# the step rule of a shared target
# ----------------------------------------------------------------------------------------------
@nb.njit(cache=True, inline="always")
def sampled_by_others(mem, i, r, c, WN):
    """Whether a satellite other than ``i`` sampled pixel ``(r, c)`` (``mem`` ``(WN, N, words)``,
    one row's slot of every satellite in one cache line; ``r`` offset by a multiple of ``WN`` so
    that it is not negative, ``c`` relative to the first reachable column)."""
    slot = r % WN
    w = c >> 6
    bit = np.uint64(1) << np.uint64(c & 63)
    for j in range(mem.shape[1]):
        if j != i and (mem[slot, j, w] & bit):
            return True
    return False


@nb.njit(cache=True, inline="always")
def _mark(mem, i, r, c, WN):
    slot = r % WN
    mem[slot, i, c >> 6] |= np.uint64(1) << np.uint64(c & 63)


@nb.njit(cache=True, inline="always")
def _disk_best_value(mem, i, WN, col0, classes_d, T, W, trow, col, halfw, rewards, rho, ceiling):
    """The highest remaining value for satellite ``i`` in its primary disk over row ``trow`` at column
    ``col`` (``-1.0``: nothing in reach): one pass over the disk row by row (``halfw[dt + R]`` the
    half width of disk row ``dt``), reading each scene row and bitmap slot contiguously, that stops
    as soon as it finds ``ceiling``, a value nothing in the disk can exceed."""
    R = (halfw.shape[0] - 1) // 2
    best = -1.0
    for dt in range(-R, R + 1):
        r = trow + dt
        if r < 0 or r >= T:
            continue
        h = halfw[dt + R]
        lo = max(col - h, 0)
        hi = min(col + h, W - 1)
        for c in range(lo, hi + 1):
            k = classes_d[r, c]
            if k >= 3:
                continue
            v = float(rewards[k])
            if v > best:  # a taken pixel is worth rho * v <= v: only a possible improvement is looked up
                if sampled_by_others(mem, i, r + 2 * WN, c - col0, WN):
                    v *= rho
                if v > best:
                    best = v
                    if best >= ceiling:
                        return best
    return best


@nb.njit(cache=True, inline="always")
def best_remaining(mem, i, WN, col0, classes_d, T, W, trow, col, offsets, halfw, rec_i, rewards, rho, need_index=True):
    """``(offset index, value)`` of the highest remaining value for satellite ``i`` in its primary
    disk over row ``trow`` at column ``col`` (base tie order; ``(-1, -1.0)``: nothing in reach).

    ``rec_i`` is the satellite's record (:class:`ConstellationTables`): its top-class candidates
    come first (the first one no other satellite sampled is the answer: nothing remains worth
    more, and every pixel before it in tie order is of a lower class); only when all of them were
    taken is the disk scanned: its best value row by row (:func:`_disk_best_value`), then, if
    ``need_index``, the first pixel of that value in tie order (otherwise the index is ``-1``).
    With eight candidates taken more top-class pixels may follow: ``need_index`` looks for the
    next in tie order; the value alone is the row-by-row scan's, which stops at any of them.
    """
    first = rec_i[8]
    if first < 0:
        return -1, -1.0
    top = rec_i[9]
    n_cand = 0
    for k in range(8):
        j = rec_i[10 + k]
        if j < 0:
            break
        n_cand += 1
        r = trow + offsets[j, 0]
        c = col + offsets[j, 1]
        if not sampled_by_others(mem, i, r + 2 * WN, c - col0, WN):
            return j, float(rewards[top])
    n = offsets.shape[0]
    if n_cand == 8 and not need_index:  # the value alone: any untaken top-class pixel gives it, so
        # the disk is scanned row by row (contiguous) up to the first one, else to its best value
        return -1, _disk_best_value(mem, i, WN, col0, classes_d, T, W, trow, col, halfw, rewards, rho,
                                    float(rewards[top]))
    if n_cand == 8:  # more top-class pixels may follow the candidates
        for j in range(rec_i[17] + 1, n):
            r = trow + offsets[j, 0]
            c = col + offsets[j, 1]
            if r < 0 or r >= T or c < 0 or c >= W:
                continue
            if classes_d[r, c] == top and not sampled_by_others(mem, i, r + 2 * WN, c - col0, WN):
                return j, float(rewards[top])
    # every top-class pixel was taken: the best of what remains, over the whole disk, which is at
    # most a taken top-class pixel's rho share or the best reward of a lower class
    ceiling = rho * float(rewards[top])
    for k in range(top):
        ceiling = max(ceiling, float(rewards[k]))
    best = _disk_best_value(mem, i, WN, col0, classes_d, T, W, trow, col, halfw, rewards, rho, ceiling)
    if best < 0.0 or not need_index:
        return -1, best
    for j in range(n):
        r = trow + offsets[j, 0]
        c = col + offsets[j, 1]
        if r < 0 or r >= T or c < 0 or c >= W:
            continue
        k = classes_d[r, c]
        if k >= 3:
            continue
        v = float(rewards[k])
        if v < best:
            continue
        if sampled_by_others(mem, i, r + 2 * WN, c - col0, WN):
            v *= rho
        if v == best:
            return j, best
    return -1, best  # not reached: the pass above found a pixel of value ``best``


@nb.njit(cache=True, inline="always")
def take_sample(mem, i, WN, col0, classes_d, T, W, trow, col, offsets, halfw, rec_i, rewards, rho, crosslink):
    """The value satellite ``i``'s sample earns and the pixel it takes (marked as its own in ``mem``).

    With ``crosslink`` the pixel of highest remaining value (:func:`best_remaining`); without it
    the base choice ``first`` (the highest class), which earns ``rho`` times its reward when
    another satellite sampled it before.
    """
    if crosslink:
        j, v = best_remaining(mem, i, WN, col0, classes_d, T, W, trow, col, offsets, halfw, rec_i, rewards, rho)
    else:
        j = rec_i[8]
        r0 = trow + offsets[j, 0]
        c0 = col + offsets[j, 1]
        v = float(rewards[rec_i[9]])
        if sampled_by_others(mem, i, r0 + 2 * WN, c0 - col0, WN):
            v *= rho
    r = trow + offsets[j, 0]
    c = col + offsets[j, 1]
    _mark(mem, i, r + 2 * WN, c - col0, WN)
    return v


@nb.njit(cache=True, inline="always")
def _clear_row(mem, r, WN):
    slot = r % WN
    for j in range(mem.shape[1]):
        for w in range(mem.shape[2]):
            mem[slot, j, w] = np.uint64(0)


@nb.njit(cache=True, nogil=True)
def _gather_rows(lo, hi, rec, stride, day, t, out):
    """Copy each row's records of its step into ``out`` ``(B, N, 19)``: independent loads, so the
    CPU keeps many cache misses in flight (the kernels then read a contiguous scratch)."""
    N = rec.shape[1]
    F = rec.shape[2]
    for b in range(lo, hi):
        row = day[b] * stride + t[b]
        for i in range(N):
            for f in range(F):
                out[b, i, f] = rec[row, i, f]


@nb.njit(cache=True, nogil=True)
def _gather_records(rec, stride, day, t, out):
    """:func:`_gather_rows` of every row."""
    # np.int64(0), not 0: the parallel kernels' argument type, so the row kernels compile once, not twice
    _gather_rows(np.int64(0), t.shape[0], rec, stride, day, t, out)


@nb.njit(cache=True, nogil=True, parallel=True)
def _gather_records_par(rec, stride, day, t, out):
    """:func:`_gather_records` with the rows split in chunks over the CPU's cores (large batches)."""
    n, k = t.shape[0], PARALLEL_CHUNKS
    for c in nb.prange(k):
        _gather_rows(c * n // k, (c + 1) * n // k, rec, stride, day, t, out)


@nb.njit(cache=True, nogil=True)
def _step_rows(lo, hi, loc, classes, rows, act, mem, form, bat, state_out):
    """Rows ``lo .. hi - 1``: one step of each row of the constellation world, the satellites in
    index order (the rule: :func:`dtlab.envs.rules.base_step` for the battery, :func:`take_sample`
    for the shared target).

    ``loc`` ``(B, N, 19)``: each row's records of its step (:func:`_gather_records`); ``classes``
    the days' pixels; ``rows`` = ``(day, t, end, soc, term)``; ``act`` ``(B * N,)``; ``mem`` the
    rows' sample bitmaps; ``form`` = the formation's constants (:meth:`ConstellationWorld._form`);
    ``bat`` = ``(capacity, sample cost, min_soc)``; ``state_out`` = ``(t, soc, reward, done,
    terminated, truncated)``."""
    day, t, end, soc, term = rows
    WN, col0, min_lag, R_P, cols, lags, _offs, offsets, halfw, rewards, rho, crosslink = form
    cap, cost, min_soc = bat
    t_out, soc_out, reward, done, terminated, truncated = state_out
    N = cols.shape[0]
    T_all = classes.shape[1]
    W = classes.shape[2]
    for b in range(lo, hi):
        g = t[b]
        d = day[b]
        memb = mem[b]
        active = g < end[b]
        for i in range(N):
            s = soc[b * N + i]
            r = 0.0
            if active:
                s, _got, on = base_step(s, act[b * N + i], loc[b, i, 0], cap, cost, loc[b, i, 18], min_soc)
                if on:
                    r = take_sample(memb, i, WN, col0, classes[d], T_all, W, g - lags[i], cols[i], offsets, halfw, loc[b, i],
                                    rewards, rho, crosslink)
            reward[b, i, 0] = np.float32(r)
            soc_out[b * N + i] = s
        gn = g + 1 if active else g
        t_out[b] = gn
        dn = gn >= end[b]
        done[b, 0] = dn
        terminated[b, 0] = dn and term[b]
        truncated[b, 0] = dn and not term[b]
        if active and not dn:  # the newest row in reach at the next step enters the ring (empty)
            _clear_row(memb, gn - min_lag + R_P + 2 * WN, WN)


@nb.njit(cache=True, nogil=True)
def _constellation_step_kernel(loc, classes, rows, act, mem, form, bat, state_out):
    """:func:`_step_rows` of every row."""
    _step_rows(np.int64(0), rows[1].shape[0], loc, classes, rows, act, mem, form, bat, state_out)


@nb.njit(cache=True, nogil=True, parallel=True)
def _constellation_step_kernel_par(loc, classes, rows, act, mem, form, bat, state_out):
    """:func:`_constellation_step_kernel` with the rows split in chunks over the CPU's cores (large batches)."""
    n, k = rows[1].shape[0], PARALLEL_CHUNKS
    for c in nb.prange(k):
        _step_rows(c * n // k, (c + 1) * n // k, loc, classes, rows, act, mem, form, bat, state_out)


@nb.njit(cache=True, nogil=True)
def _observe_rows(lo, hi, rec, classes, rows, mem, form, bat, scales, obs_out, want):
    """The per-agent observations of every row at its current state (docs/constellation.md).

    ``rec`` ``(B, N, 19)``: each row's records of its step (:func:`_gather_records`); ``rows`` =
    ``(day, t, soc)``; ``form``, ``bat`` as :func:`_constellation_step_kernel`; ``scales`` =
    ``(region sizes, top reward, lag scale, offset scale)``; ``obs_out`` = ``(observation, features,
    soc, soc_level, qstate, action_mask, local_t)`` and ``want`` which of them."""
    day, t, soc = rows
    WN, col0, _min_lag, _R_P, cols, lags, offs, offsets, halfw, rewards, rho, crosslink = form
    cap, _cost, min_soc = bat
    sizes, rmax, lag_scale, off_scale = scales
    obs, feats, socf, soclvl, qstate, mask, local_t = obs_out
    want_o, want_f, want_s, want_l, want_q, want_m, want_t = want
    N = cols.shape[0]
    T_all = classes.shape[1]
    W = classes.shape[2]
    for b in range(lo, hi):
        g = t[b]
        d = day[b]
        row = b
        for i in range(N):
            s = soc[b * N + i]
            sf = np.float32(s) / np.float32(cap)
            if want_o or want_f:
                for k in range(6):
                    c = rec[row, i, 2 + k]
                    pres = np.float32(1.0) if c > 0 else np.float32(0.0)
                    frac = np.float32(c) / sizes[k]
                    if want_o:
                        obs[b, i, 1 + k] = pres
                        obs[b, i, 7 + k] = frac
                    if want_f:
                        feats[b, i, 1 + k] = pres
                        feats[b, i, 7 + k] = frac
                if want_f:
                    feats[b, i, 0] = sf
                if want_o:
                    obs[b, i, 0] = sf
                    v = -1.0
                    if rec[row, i, 0] >= 0:
                        if crosslink:
                            _j, v = best_remaining(mem[b], i, WN, col0, classes[d], T_all, W, g - lags[i], cols[i], offsets,
                                                   halfw, rec[row, i], rewards, rho, False)
                        else:
                            v = float(rec[row, i, 0])
                    obs[b, i, 13] = np.float32(max(v, 0.0) / rmax)
                    obs[b, i, 14] = np.float32(lags[i]) / lag_scale
                    obs[b, i, 15] = np.float32(offs[i]) / off_scale
            if want_s:
                socf[b, i, 0] = sf
            if want_l:
                soclvl[b, i] = s
            if want_q:
                qstate[b, i] = s * N_QBITS + rec[row, i, 1]
            if want_m:
                mask[b, i, 0] = True
                mask[b, i, 1] = s >= min_soc
            if want_t:
                local_t[b, i] = g - lags[i]


@nb.njit(cache=True, nogil=True)
def _constellation_observe_kernel(rec, classes, rows, mem, form, bat, scales, obs_out, want):
    """:func:`_observe_rows` of every row."""
    _observe_rows(np.int64(0), rows[1].shape[0], rec, classes, rows, mem, form, bat, scales, obs_out, want)


@nb.njit(cache=True, nogil=True, parallel=True)
def _constellation_observe_kernel_par(rec, classes, rows, mem, form, bat, scales, obs_out, want):
    """:func:`_constellation_observe_kernel` with the rows split in chunks over the CPU's cores (large batches)."""
    n, k = rows[1].shape[0], PARALLEL_CHUNKS
    for c in nb.prange(k):
        _observe_rows(c * n // k, (c + 1) * n // k, rec, classes, rows, mem, form, bat, scales, obs_out, want)


# ----------------------------------------------------------------------------------------------
# the world
# ----------------------------------------------------------------------------------------------
class ConstellationWorld(World):
    """``N`` satellites per row over one scene, sharing its targets (module docstring).

    Observations (``[B, N, ...]`` per agent; ``day`` and ``t``, the global step, per row):
    ``observation`` ``(16,) float32`` = [SOC / capacity, the 12 base scene features of its own
    track and row, the best remaining value in reach / the top class reward (crosslink; without it
    the base best), its lag / max lag, its offset / (W / 2)]; ``features`` ``(13,)`` (the base
    problem's vector on its own track: a single-satellite planner reads it); ``soc`` ``(1,)``;
    ``soc_level``; ``qstate`` (base encoding); ``action_mask`` ``(2,)``; ``local_t`` (its own row
    ``g - L_i``). Action ``[B, N]`` in ``{0, 1}``; reward ``[B, N, 1]`` (what each satellite earned).
    """

    multi_agent = True
    observation_keys = CONSTELLATION_WORLD_OBSERVATIONS
    default_observations = CONSTELLATION_DEFAULT_OBSERVATIONS
    state_keys = (*World.state_keys, "mem")  # + each satellite's sample bitmaps

    def __init__(self, pool: ScenePool, batch_size=None, *, options: ConstellationOptions | None = None, recharge_of=None,
                 **kw):
        c = options or ConstellationOptions()
        self.options = c
        self.n_agents = c.n_satellites
        self.constellation = c
        if pool.capability != "disk":
            raise ValueError(f"the constellation samples with the primary disk; capability {pool.capability!r} is not used")
        self._extend_pool_lengths(pool, c)
        super().__init__(pool, batch_size, **kw)
        self.tables = ConstellationTables.of_pool(pool, c, self.battery, recharge_of)
        self.max_steps = pool.max_len if (self.mode == "eval" or self.horizon is None) else self.horizon
        R_P = pool.geometry.primary_radius
        self.R_P = R_P
        self.min_lag = min(c.lags)
        self.WN = c.max_lag - self.min_lag + 2 * R_P + 2
        W = self.tables.classes.shape[2]
        # bitmap columns: only those any satellite can reach (col0 .. col0 + width - 1)
        self.col0 = int(self.tables.cols.min()) - R_P
        width = int(self.tables.cols.max()) - int(self.tables.cols.min()) + 2 * R_P + 1
        self.mem = np.zeros((self.B, self.WN, self.n_agents, -(-width // 64)), dtype=np.uint64)
        self._loc = np.empty((self.B, self.n_agents, REC), dtype=np.int16)  # scratch: the gathered records
        self._offsets = pool.geometry.offsets("disk")
        self._halfw = disk_half_widths(pool.geometry)
        self._rewards = np.asarray(pool.tables[0].rewards, dtype=np.int64)
        p, l_ = pool.region_sizes
        self._sizes = np.array([p] * 3 + [l_] * 3, dtype=np.float32)
        self._rmax = float(max(self._rewards.max(), 1))
        self._lag_scale = float(max(c.max_lag, 1))
        self._off_scale = float(max(W // 2, 1))
        self._want = {k: k in self.observations for k in CONSTELLATION_WORLD_OBSERVATIONS}
        self._padded = None  # the days' pixels padded with no data (the lookahead images), built on first use

    @staticmethod
    def _extend_pool_lengths(pool: ScenePool, c: ConstellationOptions) -> None:
        """A day lasts ``T + max L`` global steps: the pool's lengths and padding grow by ``max L``."""
        if getattr(pool, "_constellation_extension", None) is not None:
            if pool._constellation_extension != c.max_lag:
                raise ValueError("this scene pool was already extended for another formation; build a new one")
            return
        pool.lengths = pool.lengths + c.max_lag
        pool._constellation_extension = c.max_lag

    # ------------------------------------------------------------------ resets
    def _reset_agents(self, soc: np.ndarray, mask: np.ndarray | None) -> None:
        N = self.n_agents
        full = np.repeat(soc.astype(np.int64), N)
        if mask is None:
            self.soc = full
            self.mem[:] = 0
        else:
            m = np.repeat(np.asarray(mask, dtype=np.bool_), N)
            self.soc = np.where(m, full, self.soc)
            self.mem[np.asarray(mask, dtype=np.bool_)] = 0

    # ------------------------------------------------------------------ specs
    def observation_specs(self) -> dict[str, Spec]:
        C, pool = self.battery.capacity, self.pool
        all_specs = {
            "observation": Spec("box", (N_OBS,), "float32", -1.0, 1.0),
            "features": Spec("box", (13,), "float32", 0.0, 1.0),
            "soc": Spec("box", (1,), "float32", 0.0, 1.0),
            "soc_level": Spec("box", (), "int64", 0, C),
            "qstate": Spec("categorical", (), "int64", n=(C + 1) * N_QBITS),
            "action_mask": Spec("binary", (2,), "bool"),
            "local_t": Spec("box", (), "int64", -self.constellation.max_lag, pool.max_len),
            "day": Spec("categorical", (), "int64", n=pool.n_days),
            "t": Spec("box", (), "int64", 0, pool.max_len),
            "lookahead": Spec("box", pool.image_shape, "uint8", 0, 255),
        }
        return {k: all_specs[k] for k in self.observations}

    #: observations that are per row, not per agent
    ROW_KEYS = ("day", "t")

    def action_spec(self) -> Spec:
        return Spec("categorical", (), "int64", n=2)

    @property
    def max_reward(self) -> float:
        return self._rmax * self.n_agents

    # ------------------------------------------------------------------ observe / step
    def _outputs(self) -> dict[str, np.ndarray]:
        B, N, w, e = self.B, self.n_agents, self._want, self._empty

        def z(key, shape, dtype):
            return e(key, (B if w[key] else 0, N, *shape), dtype)

        return {"observation": z("observation", (N_OBS,), np.float32), "features": z("features", (13,), np.float32),
                "soc": z("soc", (1,), np.float32), "soc_level": z("soc_level", (), np.int64),
                "qstate": z("qstate", (), np.int64), "action_mask": z("action_mask", (2,), np.bool_),
                "local_t": z("local_t", (), np.int64)}

    def _flags(self):
        w = self._want
        return (w["observation"], w["features"], w["soc"], w["soc_level"], w["qstate"], w["action_mask"], w["local_t"])

    def _form(self) -> tuple:
        """The formation's constants the kernels read: ``(ring rows WN, first bitmap column, min
        lag, R_P, track columns, lags, offsets, the disk's offsets, its half widths, class rewards,
        rho, crosslink)``."""
        c, tb = self.constellation, self.tables
        return (self.WN, self.col0, self.min_lag, self.R_P, tb.cols, tb.lags, np.array(c.offsets, np.int64), self._offsets,
                self._halfw, self._rewards, float(c.revisit_value), bool(c.crosslink))

    def _pack(self, o: dict, t: np.ndarray) -> dict[str, np.ndarray]:
        out = {k: v for k, v in o.items() if self._want[k]}
        if self._want["lookahead"]:
            out["lookahead"] = self.lookahead_images(t)
        return self._pack_state(out, t)

    def lookahead_images(self, t: np.ndarray) -> np.ndarray:
        """``(B, N, R_L + 1, 2 R_L + 1) uint8``: each satellite's lookahead image of its own track at
        global step ``t`` (its row ``t - L_i``; rows and columns outside its scene, the view disk
        or its pass are no data, 255), as the base world's ``lookahead`` is for the centre track."""
        R_L = self.pool.geometry.lookahead_radius
        tb = self.tables
        D, T_max, W = tb.classes.shape
        if self._padded is None:
            self._padded = np.full((D, T_max + R_L + 1, W + 2 * R_L), 255, dtype=np.uint8)
            self._padded[:, :T_max, R_L: R_L + W] = tb.classes
        local = np.asarray(t, dtype=np.int64)[:, None] - tb.lags[None, :]  # (B, N)
        lengths = self.pool.lengths[self.day] - self.constellation.max_lag  # each day's T
        on = (local >= 0) & (local < lengths[:, None])
        rows = np.where(on, local, T_max)[:, :, None] + np.arange(R_L + 1)  # (B, N, R_L + 1): no data when off
        cols = tb.cols[:, None] + np.arange(2 * R_L + 1)  # (N, 2 R_L + 1) in padded columns
        img = self._padded[self.day[:, None, None, None], rows[..., None], cols[None, :, None, :]]
        img[:, :, ~self.pool.image_disk()] = 255
        return img

    def _parallel(self) -> bool:
        """Rows in parallel over the CPU's cores: worth the threads' start only for large batches."""
        return self.B * self.n_agents >= PARALLEL_AGENT_ROWS

    def _observe_into(self, o: dict, t: np.ndarray, soc: np.ndarray) -> None:
        tb, par = self.tables, self._parallel()
        (_gather_records_par if par else _gather_records)(tb.rec, tb.stride, self.day, t, self._loc)
        (_constellation_observe_kernel_par if par else _constellation_observe_kernel)(self._loc, tb.classes, (self.day, t, soc), self.mem, self._form(), self.battery.rule,
            (self._sizes, self._rmax, self._lag_scale, self._off_scale),
            (o["observation"], o["features"], o["soc"], o["soc_level"], o["qstate"], o["action_mask"], o["local_t"]),
            self._flags())

    def observe(self) -> dict[str, np.ndarray]:
        o = self._outputs()
        self._observe_into(o, self.t, self.soc)
        return self._pack(o, self.t)

    def _step(self, action, end: np.ndarray) -> dict[str, np.ndarray]:
        a = self.check_action_array(action, 2, (self.n_agents,)).reshape(-1)
        tb = self.tables
        o = self._outputs()
        t_out, soc_out, reward, done, terminated, truncated = self._step_arrays()
        par = self._parallel()
        (_gather_records_par if par else _gather_records)(tb.rec, tb.stride, self.day, self.t, self._loc)
        (_constellation_step_kernel_par if par else _constellation_step_kernel)(
            self._loc, tb.classes, (self.day, self.t, end, self.soc, self.term), a, self.mem, self._form(),
            self.battery.rule, (t_out, soc_out, reward, done, terminated, truncated))
        self.t, self.soc = t_out, soc_out
        self._observe_into(o, t_out, soc_out)
        out = self._pack(o, t_out)
        out.update(reward=reward, done=done, terminated=terminated, truncated=truncated)
        return out


class ConstellationVariant(Variant):
    """N satellites over one scene, sharing its targets (module docstring)."""

    name = "constellation"
    Options = ConstellationOptions
    summary = "N satellites share one scene's targets (oracle bounds, a multi-agent env)"
    provides = ("formation",)
    multi_agent = True
    needs_scene = True
    observations = CONSTELLATION_OBSERVATIONS
    formation = True

    def make_world(self, pool, batch_size, options, **kw) -> ConstellationWorld:
        return ConstellationWorld(pool, batch_size, options=options, **kw)

    def periodic_timeline(self, battery, options):
        """Every satellite's battery recharges the same every step: the base problem's one-step timeline."""
        from dtlab.envs.timeline import Timeline

        return Timeline.constant(1, battery)

    def export_data(self, options, geometry) -> dict:
        """The formation and its shared-target rule (module docstring), for one satellite's
        exported policy: each satellite's lag and offset, ``revisit_value``, ``crosslink``."""
        return {"kind": "formation", "n_satellites": int(options.n_satellites), "lags": [int(x) for x in options.lags],
                "offsets": [int(x) for x in options.offsets], "revisit_value": float(options.revisit_value),
                "crosslink": bool(options.crosslink)}


VARIANT = ConstellationVariant()
