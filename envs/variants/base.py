"""The base variant: the paper's problem, one satellite whose agent state is ``(t, SOC)``.

Its options are none; its world is :class:`BaseWorld` (action ``0`` off / ``1`` sample, the rule
:func:`dtlab.envs.rules.base_step`); its days' timelines are uniform (docs/variants.md). The same
world plays every variant that only changes the battery profile or what the satellite knows
(they give it other :class:`~dtlab.envs.timeline.Timeline` data: ``eclipse``). This module also
holds the exact table rollouts of such a world (:func:`play_table`, :func:`play_rewards_trace`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numba as nb
import numpy as np

from dtlab.envs.battery import Battery
from dtlab.envs.pool import N_QBITS, NO_DATA, ScenePool
from dtlab.envs.rules import base_step
from dtlab.envs.timeline import Timeline
from dtlab.envs.variants import Variant, VariantOptions
from dtlab.envs.world import Spec, World

BASE_OBSERVATIONS = ("soc", "soc_level", "features", "qstate", "lookahead", "action_mask", "day", "t")
"""Every observation the base world can produce (docs/env.md)."""
BASE_DEFAULT_OBSERVATIONS = ("soc", "features", "qstate", "action_mask", "day", "t")
"""Observations produced when ``observations`` is not given (everything but the costly image)."""
N_SCENE_FEATURES = 13  # SOC / capacity and the 12 scene features of the primary disk and the lookahead view


@dataclass(frozen=True)
class BaseOptions(VariantOptions):
    """The base problem has no options."""

    variant = "base"


# ----------------------------------------------------------------------------------------------
# kernels
# ----------------------------------------------------------------------------------------------
@nb.njit(cache=True, nogil=True)
def _gather_kernel(rec64, base, t, end, loc, profile, prof):
    """Copy the record of each row's next step into ``loc`` ``(B, 2) int64`` (16 bytes per row)
    and, with a non-uniform timeline, its recharge now and context next into ``prof`` ``(B, 2)``.

    A tight loop of independent loads, so that the CPU keeps many cache misses in flight; the
    arithmetic then runs on ``loc`` in :func:`_base_step_kernel` (about 2.5x faster than one loop
    doing both once the pool outgrows the caches). ``profile``: ``(recharge, context)`` flat per
    pool row, or empty arrays for a uniform timeline.
    """
    rch, ctx = profile
    use = rch.shape[0] > 0
    for i in range(t.shape[0]):
        ti = t[i]
        row = base[i] + ti + (1 if ti < end[i] else 0)  # record of step t + 1 (stays at t when frozen)
        loc[i, 0] = rec64[row, 0]
        loc[i, 1] = rec64[row, 1]
        if use:
            prof[i, 0] = rch[base[i] + ti]
            prof[i, 1] = ctx[row]


@nb.njit(cache=True, nogil=True)
def _base_step_kernel(rec, prof, t, end, soc, term, act, bat, sizes, state_out, obs_out, want):
    """One step of every row of the base world (the rule: :func:`dtlab.envs.rules.base_step`).

    ``rec`` holds each row's record ``(B, 8) int16`` (from :func:`_gather_kernel`, fields of
    :func:`base_records`), ``prof`` ``(B, 2)`` its recharge and next context (empty: uniform);
    ``t, end, soc`` ``(B,) int64`` and ``term`` ``(B,) bool`` the row state; ``act`` ``(B,)``
    integer actions (non-zero = sample); ``bat`` = ``(capacity, sample cost, recharge, min_soc,
    n_context)``. Writes the next ``t`` / SOC, the reward and the done flags (``state_out``) and
    the wanted observations (``obs_out``; ``want`` says which).
    """
    cap, cost, recharge, min_soc, n_ctx = bat
    t_out, soc_out, reward, done, terminated, truncated = state_out
    socf, feats, qstate, mask = obs_out
    want_soc, want_f, want_q, want_m = want
    use = prof.shape[0] > 0
    for i in range(t.shape[0]):
        ti = t[i]
        s = soc[i]
        r = 0
        if ti < end[i]:
            s, r, _on = base_step(s, act[i], rec[i, 0], cap, cost, prof[i, 0] if use else recharge, min_soc)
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
            qstate[i] = ((s * n_ctx + (prof[i, 1] if use else 0)) * N_QBITS) + rec[i, 1]
        if want_m:
            mask[i, 0] = True
            mask[i, 1] = s >= min_soc


@nb.njit(cache=True, nogil=True)
def _base_observe_kernel(rec, ctx, soc, bat, sizes, obs_out, want):
    """The wanted observations of every row from its current record, context (empty: uniform)
    and SOC (resets).

    The same observation code stands in :func:`_base_step_kernel` on purpose: moved into a shared
    row function (inlined or not) the step ran at 6-9 M instead of 18 M env-steps/s at B = 65,536
    (``benchmarks/bench_env.py``), the compiler no longer hoisting the ``want_*`` tests out of the loop.
    """
    cap, _cost, _recharge, min_soc, n_ctx = bat
    socf, feats, qstate, mask = obs_out
    want_soc, want_f, want_q, want_m = want
    use = ctx.shape[0] > 0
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
            qstate[i] = ((s * n_ctx + (ctx[i] if use else 0)) * N_QBITS) + rec[i, 1]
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


@dataclass
class PoolTimeline:
    """The timelines of a pool's days, flat like its other tables (row ``d * S + t``).

    ``recharge`` and ``context`` ``(D * S,) int64`` and ``extras`` ``(D * S, k) float32``;
    all empty (``uniform``) when every day's timeline is the base problem's.
    """

    recharge: np.ndarray
    context: np.ndarray
    extras: np.ndarray
    n_context: int
    extra_names: tuple[str, ...]
    uniform: bool

    @classmethod
    def of_pool(cls, pool: ScenePool, timeline_of: Callable[[int], Timeline] | None) -> "PoolTimeline":
        empty = cls(np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 0), np.float32), 1, (), True)
        if timeline_of is None:
            return empty
        lines = [timeline_of(d).padded(pool.stride) for d in range(pool.n_days)]
        if all(tl.uniform for tl in lines):
            return empty
        names = {tl.extra_names for tl in lines}
        n_ctx = {tl.n_context for tl in lines}
        if len(names) != 1 or len(n_ctx) != 1:
            raise ValueError("the days of one world must have timelines of one shape (extra features and contexts)")
        return cls(np.concatenate([tl.recharge for tl in lines]), np.concatenate([tl.context for tl in lines]),
                   np.concatenate([tl.extras for tl in lines]).astype(np.float32), n_ctx.pop(), names.pop(), False)


class BaseWorld(World):
    """One satellite per row, action ``0`` off / ``1`` sample (the paper's problem).

    Observations (shapes per row): ``soc`` ``(1,) float32`` SOC / capacity; ``soc_level`` ``()``
    integer SOC; ``features`` ``(13 + k,) float32`` [SOC / capacity, presence of each class in the
    primary disk (3) and in the lookahead view (3), fraction of each class in both (3 + 3), then
    the ``k`` extra features of the timeline (none in the base problem)]; ``qstate`` ``()``
    ``(SOC * n_context + context) * 64 + qbits`` (``SOC * 64 + qbits`` in the base problem);
    ``lookahead`` ``(R_L + 1, 2 R_L + 1) uint8`` class image of the lookahead view (255 outside
    the view or the scene); ``action_mask`` ``(2,) bool`` ``[True, SOC >= min_soc]``; ``day`` and
    ``t``. See docs/env.md.

    Args:
        pool: the days.
        options: the variant's options (default: the base problem's).
        timeline_of: ``f(d) -> Timeline`` of pool day ``d`` (default: uniform, the base problem).
        other arguments: as :class:`~dtlab.envs.world.World`.
    """

    observation_keys = BASE_OBSERVATIONS
    default_observations = BASE_DEFAULT_OBSERVATIONS

    def __init__(self, pool: ScenePool, batch_size=None, *, options: VariantOptions | None = None,
                 timeline_of: Callable[[int], Timeline] | None = None, **kw):
        super().__init__(pool, batch_size, **kw)
        self.options = options if options is not None else BaseOptions()
        if "lookahead" in self.observations:
            pool.image_rows()  # fail now (tables-only days) rather than at the first reset
        self._rec = base_records(pool)
        self._rec64 = self._rec.view(np.int64).reshape(-1, 2)
        self._loc = np.empty((self.B, 2), dtype=np.int64)
        self._loc16 = self._loc.view(np.int16)
        p, l_ = pool.region_sizes
        self._sizes = np.array([p] * 3 + [l_] * 3, dtype=np.float32)
        self._want = {k: k in self.observations for k in BASE_OBSERVATIONS}
        self.timeline = PoolTimeline.of_pool(pool, timeline_of)
        tl = self.timeline
        self._prof = np.empty((0 if tl.uniform else self.B, 2), dtype=np.int64)
        b = self.battery
        self._bat = (b.capacity, b.sample_cost, b.recharge, b.min_soc, tl.n_context)

    @property
    def n_features(self) -> int:
        """Width of the ``features`` observation: 13 and the timeline's extra features."""
        return N_SCENE_FEATURES + len(self.timeline.extra_names)

    # ------------------------------------------------------------------ specs
    def observation_specs(self) -> dict[str, Spec]:
        C, pool = self.battery.capacity, self.pool
        all_specs = {
            "soc": Spec("box", (1,), "float32", 0.0, 1.0),
            "soc_level": Spec("box", (), "int64", 0, C),
            "features": Spec("box", (self.n_features,), "float32", 0.0, 1.0),
            "qstate": Spec("categorical", (), "int64", n=(C + 1) * self.timeline.n_context * N_QBITS),
            "lookahead": Spec("box", pool.image_shape, "uint8", 0, NO_DATA),
            "action_mask": Spec("binary", (2,), "bool"),
            "day": Spec("categorical", (), "int64", n=pool.n_days),
            "t": Spec("box", (), "int64", 0, pool.max_len),
        }
        return {k: all_specs[k] for k in self.observations}

    def action_spec(self) -> Spec:
        return Spec("categorical", (), "int64", n=2)

    # ------------------------------------------------------------------ observe / step
    def _outputs(self) -> tuple:
        B, w, e = self.B, self._want, self._empty
        return (e("soc", (B if w["soc"] else 0, 1), np.float32),
                e("features", (B if w["features"] else 0, self.n_features), np.float32),
                e("qstate", (B if w["qstate"] else 0,), np.int64),
                e("action_mask", (B if w["action_mask"] else 0, 2), np.bool_))

    def _flags(self) -> tuple:
        w = self._want
        return w["soc"], w["features"], w["qstate"], w["action_mask"]

    def _pack(self, o: tuple, t: np.ndarray, soc: np.ndarray) -> dict[str, np.ndarray]:
        w, out = self._want, {}
        socf, feats, qstate, mask = o
        if w["soc"]:
            out["soc"] = socf
        if w["features"]:
            if self.timeline.extra_names:
                feats[:, N_SCENE_FEATURES:] = self.timeline.extras[self.day * self.pool.stride + t]
            out["features"] = feats
        if w["qstate"]:
            out["qstate"] = qstate
        if w["lookahead"]:
            out["lookahead"] = self.pool.lookahead_images(self.day, t)
        if w["action_mask"]:
            out["action_mask"] = mask
        return self._pack_state(out, t, soc)

    def _obs_views(self, o: tuple) -> tuple:
        socf, feats, qstate, mask = o
        return socf[:, 0], feats, qstate, mask

    def observe(self) -> dict[str, np.ndarray]:
        o = self._outputs()
        row = self.day * self.pool.stride + self.t
        ctx = self.timeline.context[row] if not self.timeline.uniform else self.timeline.context
        _base_observe_kernel(self._rec[row], ctx, self.soc, self._bat, self._sizes, self._obs_views(o), self._flags())
        return self._pack(o, self.t, self.soc)

    def _step(self, action, end: np.ndarray) -> dict[str, np.ndarray]:
        a = self.check_action_array(action, 2)
        o = self._outputs()
        t_out, soc_out, reward, done, terminated, truncated = self._step_arrays()
        tl = self.timeline
        _gather_kernel(self._rec64, self.day * self.pool.stride, self.t, end, self._loc, (tl.recharge, tl.context),
                       self._prof)
        _base_step_kernel(self._loc16, self._prof, self.t, end, self.soc, self.term, a, self._bat, self._sizes,
                          (t_out, soc_out, reward[:, 0], done[:, 0], terminated[:, 0], truncated[:, 0]),
                          self._obs_views(o), self._flags())
        self.t, self.soc = t_out, soc_out
        out = self._pack(o, t_out, soc_out)
        out.update(reward=reward, done=done, terminated=terminated, truncated=truncated)
        return out


class BaseVariant(Variant):
    """The paper's problem (docs/model.md)."""

    name = "base"
    Options = BaseOptions
    summary = "the paper's problem: one satellite, sample or not"
    provides = ("timeline",)
    observations = BASE_OBSERVATIONS

    def make_world(self, pool, batch_size, options, **kw) -> BaseWorld:
        battery = kw.get("battery") or Battery()
        return BaseWorld(pool, batch_size, options=options,
                         timeline_of=lambda d: self.timeline(pool.tables[d], battery, options), **kw)

    def timeline(self, tables, battery, options, lag: int = 0) -> Timeline:
        return Timeline.constant(tables.T, battery)

    def periodic_timeline(self, battery, options) -> Timeline:
        return Timeline.constant(1, battery)


VARIANT = BaseVariant()


# ----------------------------------------------------------------------------------------------
# exact table rollouts (evaluation)
# ----------------------------------------------------------------------------------------------
@nb.njit(cache=True)
def play_table(action, cls, rewards, recharge, start_soc, bat):
    """Follow ``action[t, soc]`` from ``start_soc`` through :func:`dtlab.envs.rules.base_step`.

    ``cls`` ``(T,) int8`` is the class a sample takes at each step (``-1``: nothing reachable),
    ``rewards`` ``(3,)`` the class rewards, ``recharge`` ``(T,)`` the timeline's recharge,
    ``bat`` = ``(capacity, sample cost, min_soc)``. Returns ``(total int64, mix (4,) int64)``
    with ``mix`` = steps off, on class 0, on class 1, on class 2.
    """
    capacity, cost, min_soc = bat
    T = action.shape[0]
    soc = start_soc
    total = 0
    mix = np.zeros(4, dtype=np.int64)
    for t in range(T):
        k = cls[t]
        r = rewards[k] if k >= 0 else -1
        soc, got, on = base_step(soc, action[t, soc], r, capacity, cost, recharge[t], min_soc)
        if on:
            total += got
            mix[1 + k] += 1
        else:
            mix[0] += 1
    return total, mix


@nb.njit(cache=True)
def play_rewards_trace(action, reward, recharge, start_soc, bat):
    """Follow ``action[t, soc]`` with per-step rewards ``reward`` ``(T,)`` (``-1``: nothing reachable)
    and recharge ``recharge`` ``(T,)``; ``bat`` = ``(capacity, sample cost, min_soc)``.

    Returns the trajectory: ``(total, sampled (T,) int8, soc before each step (T,) int16)``.
    """
    capacity, cost, min_soc = bat
    T = action.shape[0]
    soc = start_soc
    total = 0
    acts = np.zeros(T, dtype=np.int8)
    socs = np.zeros(T, dtype=np.int16)
    for t in range(T):
        socs[t] = soc
        soc, got, on = base_step(soc, action[t, soc], reward[t], capacity, cost, recharge[t], min_soc)
        if on:
            total += got
            acts[t] = 1
    return total, acts, socs
