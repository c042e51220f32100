"""The TensorDict-native batched torchrl environment of the single-satellite problem.

Each of the ``B`` batch rows is an independent satellite pass over one day of a
:class:`~envs.make.ScenePool`: its own day, start step, end step and state of charge. The world
is the one of ``envs`` (DESIGN 2): per-step tables that do not depend on the agent are stacked
once into padded tensors on the env's device, and a step is a gather plus the battery rule for
all rows at once (two compiled numba kernels on CPU, about twenty tensor ops on other devices;
identical results); no Python loop runs over rows or pixels.

Semantics of one step of a row at step ``t`` with integer SOC ``s`` and action ``a`` (exactly
those of :func:`algos.evaluate.replay`):

* the sample is taken iff ``a == 1`` and ``s >= min_soc`` and something is reachable at ``t``
  (``best_class[capability][t] >= 0``); otherwise the step counts as *off* and earns 0;
* reward = the class reward of the best reachable pixel (1 / 10 / 100) when sampled;
* ``s <- min(capacity, s - sample_cost * sampled + recharge)``; ``t <- t + 1``;
* the row is done when ``t`` reaches its end: ``terminated`` when that is the end of the day
  (eval mode, whole-day windows, or a window that ends with its day), ``truncated`` when a
  train-mode window ends before its day does (the day goes on: bootstrap from it);
* stepping a row that is already done (without a reset) changes nothing and earns 0.

An action with ``a == 1`` at ``s < min_soc`` is legal and counts as off (``action_mask`` tells a
policy when sampling is allowed).

Modes: ``train`` (each reset draws a day uniformly, a start uniformly among the windows of
``horizon`` steps that fit in it, and a start SOC from ``start_soc``) and ``eval`` (row ``i``
plays day ``i`` from step 0 at the battery's start SOC; ``B`` equals the number of days; every
eval episode lasts ``T_max`` steps, so a shorter day's tail is no data, earns 0 and all rows end
together: ``env.rollout(env.max_steps, policy)`` covers every day exactly once).
"""

from __future__ import annotations

from collections.abc import Sequence

import numba as nb
import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Binary, Bounded, Categorical, Composite
from torchrl.envs import EnvBase

from envs.battery import Battery
from envs.make import (
    DEFAULT_OBSERVATIONS,
    MODES,
    N_QBITS,
    NO_DATA,
    ScenePool,
    check_horizon,
    check_observations,
    check_start_soc,
)


BACKENDS = ("auto", "torch", "numba")


@nb.njit(cache=True, nogil=True)
def _gather_kernel(rec64, base, t, end, loc):
    """Copy the record of each row's next step into ``loc`` ``(B, 2) int64`` (16 bytes per row).

    A tight loop of independent loads, so that the CPU keeps many cache misses in flight; the
    arithmetic then runs on ``loc`` in :func:`_step_kernel` (about 2.5x faster than one loop
    doing both once the pool outgrows the caches).
    """
    for i in range(t.shape[0]):
        ti = t[i]
        row = base[i] + ti + (1 if ti < end[i] else 0)  # record of step t + 1 (stays at t when frozen)
        loc[i, 0] = rec64[row, 0]
        loc[i, 1] = rec64[row, 1]


@nb.njit(cache=True, nogil=True)
def _step_kernel(rec, t, end, soc, term, day, act, cap, cost, recharge, min_soc, sizes,
                 t_out, soc_out, reward, done, terminated, truncated, socf, feats, qstate, mask, t_obs, soc_obs, day_obs,
                 want_soc, want_f, want_q, want_m, want_t, want_lvl, want_day):  # fmt: skip
    """One step of every row in one pass (the CPU backend; same rule as the torch ``_step``).

    ``rec`` holds each row's record ``(B, 8) int16`` (from :func:`_gather_kernel`, fields of
    :meth:`DynamicTargetingEnv._step_table`); ``t, end, soc`` ``(B,) int64`` and ``term``
    ``(B,) bool`` the row state; ``act`` ``(B,)`` integer actions (non-zero = sample). Writes the next ``t``/``soc``, the reward and done flags,
    and the wanted observations into the output arrays (``t_obs``, ``soc_obs``, ``day_obs`` are
    copies of the state for the observations). Returns the number of actions outside ``{0, 1}``.
    """
    B = t.shape[0]
    bad = 0
    for i in range(B):
        a = act[i]
        if a < 0 or a > 1:
            bad += 1
        ti = t[i]
        s = soc[i]
        active = ti < end[i]
        r = rec[i, 0]
        on = active and a != 0 and s >= min_soc and r >= 0
        if active:
            s = s + recharge - (cost if on else 0)
            if s > cap:
                s = cap
            ti += 1
        reward[i] = np.float32(r) if on else np.float32(0.0)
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
            qstate[i] = s * 64 + rec[i, 1]
        if want_m:
            mask[i, 0] = True
            mask[i, 1] = s >= min_soc
        if want_t:
            t_obs[i] = ti
        if want_lvl:
            soc_obs[i] = s
        if want_day:
            day_obs[i] = day[i]
    return bad


def _batch_int(batch_size, default: int) -> int:
    """``B`` from an int, ``[B]``, ``(B,)``, ``torch.Size([B])`` or ``None`` (-> ``default``)."""
    if batch_size is None:
        return default
    if isinstance(batch_size, (int, np.integer)) and not isinstance(batch_size, bool):
        b = int(batch_size)
    elif isinstance(batch_size, (Sequence, torch.Size)) and len(batch_size) == 1:
        b = int(batch_size[0])
    else:
        raise ValueError(f"batch_size must be an int B or [B] (one batch dimension), got {batch_size!r}")
    if b < 1:
        raise ValueError(f"batch_size must be >= 1, got {b}")
    return b


class DynamicTargetingEnv(EnvBase):
    """Batched dynamic-targeting env (torchrl ``EnvBase``, ``batch_size=[B]``; see module docstring).

    Observations (all optional, chosen with ``observations``; shapes per env, batch dim first):

    ============  ==========================  ==================================================
    key           spec                        meaning
    ============  ==========================  ==================================================
    soc           Bounded float32 (B, 1)      SOC / capacity, in [0, 1]
    soc_level     Bounded int64 (B,)          integer SOC in 0..capacity
    features      Bounded float32 (B, 13)     [SOC/capacity, presence primary (3), presence
                                              lookahead (3), fraction primary (3), fraction
                                              lookahead (3)] (DESIGN 2.4)
    qstate        Categorical int64 (B,)      SOC * 64 + qbits[t], in 0..(capacity+1)*64-1
    lookahead     Bounded uint8 (B, R+1, 2R+1)  class image of the lookahead view (R = R_L);
                                              row dt, column R + dj; 255 outside the view disk
                                              or outside the scene
    action_mask   Binary bool (B, 2)          [True, SOC >= min_soc]
    day           Categorical int64 (B,)      index of the row's day in the pool
    t             Bounded int64 (B,)          current step within the day, 0..T_max
    ============  ==========================  ==================================================

    Action: ``Categorical(2)`` ``(B,)`` int64 (0 off, 1 sample). Reward: ``(B, 1)`` float32.
    ``done`` / ``terminated`` / ``truncated``: ``(B, 1)`` bool.

    Args:
        pool: the days (:func:`envs.make.build_pool`).
        batch_size: ``B`` (int or ``[B]``); train default 1, eval must equal (default) ``D``.
        device: torch device of tables, state and outputs.
        mode: ``"train"`` | ``"eval"``.
        horizon: train-mode window length in steps; ``"auto"`` = min(1000, shortest day); ``None`` = whole days.
        start_soc: train-mode start SOC: ``None`` (battery start), int, ``"random"`` or ``(lo, hi)``.
        observations: keys to produce (see table).
        battery: battery rule (default :class:`Battery()`).
        seed: generator seed (default drawn from torch's global RNG).
        check_actions: raise ``ValueError`` on actions outside {0, 1} (one reduction per step);
            with ``False`` any non-zero action samples.
        backend: how a step is computed: ``"torch"`` (tensor ops, any device), ``"numba"`` (one
            compiled gather and one pass over the rows, CPU only, 1.5-2.5x faster there) or ``"auto"``
            (numba on CPU, torch elsewhere). Both give identical results.
        scenario: label only (``cloud`` | ``storm``), kept as ``env.scenario``.
    """

    batch_locked = True

    def __init__(
        self,
        pool: ScenePool,
        *,
        batch_size=None,
        device="cpu",
        mode: str = "train",
        horizon: int | str | None = "auto",
        start_soc=None,
        observations: Sequence[str] = DEFAULT_OBSERVATIONS,
        battery: Battery | None = None,
        seed: int | None = None,
        check_actions: bool = True,
        scenario: str | None = None,
        backend: str = "auto",
    ):
        if mode not in MODES:
            raise ValueError(f"unknown mode {mode!r}; expected one of {MODES}")
        battery = battery or Battery()
        obs = check_observations(observations)
        D = pool.n_days
        B = _batch_int(batch_size, D if mode == "eval" else 1)
        if mode == "eval" and B != D:
            raise ValueError(f"eval mode plays each of the {D} days once: batch_size must be {D} (or None), got {B}")
        if backend not in BACKENDS:
            raise ValueError(f"unknown backend {backend!r}; expected one of {BACKENDS}")
        if backend == "numba" and torch.device(device).type != "cpu":
            raise ValueError(f"the numba backend runs on the CPU only, not on {device}; use backend='torch' or 'auto'")
        horizon = check_horizon(pool, mode, horizon)
        soc_range = check_start_soc(battery, mode, start_soc)
        if "lookahead" in obs:
            pool.image_rows()  # fail now (tables-only days) rather than at the first reset
        super().__init__(device=torch.device(device), batch_size=torch.Size([B]))
        self.horizon = horizon
        self._soc_lo, self._soc_hi = soc_range
        dev = self.device
        self.pool, self.mode, self.battery, self.scenario = pool, mode, battery, scenario
        self.observation_keys_produced = obs
        self.check_actions = bool(check_actions)
        self._want = {k: (k in obs) for k in ("soc", "soc_level", "features", "qstate", "lookahead", "action_mask", "day", "t")}
        C = battery.capacity
        self._cap, self._cost, self._recharge, self._min_soc = C, battery.sample_cost, battery.recharge, battery.min_soc
        # longest episode in steps (eval: T_max; train: horizon, or T_max for whole days)
        self.max_steps = pool.max_len if (mode == "eval" or self.horizon is None) else self.horizon

        # ---- per-step tables on the device (flat, day d step t at d * stride + t) ----
        self._stride = pool.stride
        self._lengths = torch.as_tensor(pool.lengths, device=dev)
        self._table = self._step_table(pool)
        self._backend_request = backend
        self._set_backend()
        self._sizes_np = np.array([pool.region_sizes[0]] * 3 + [pool.region_sizes[1]] * 3, dtype=np.float32)
        self._sizes = torch.tensor([pool.region_sizes[0]] * 3 + [pool.region_sizes[1]] * 3, dtype=torch.float32, device=dev)
        if self._want["lookahead"]:
            self._img_rows = torch.as_tensor(pool.image_rows(), device=dev)
            self._img_off = torch.arange(pool.image_shape[0], device=dev)
            self._img_outside = torch.as_tensor(~pool.image_disk(), device=dev)
        self._rng = torch.Generator(device=dev)
        self._set_seed(seed)

        # ---- specs, declared once ----
        shape = self.batch_size
        R1, W1 = pool.image_shape
        all_specs = {
            "soc": lambda: Bounded(0.0, 1.0, shape=(B, 1), dtype=torch.float32, device=dev),
            "soc_level": lambda: Bounded(0, C, shape=(B,), dtype=torch.int64, device=dev),
            "features": lambda: Bounded(0.0, 1.0, shape=(B, 13), dtype=torch.float32, device=dev),
            "qstate": lambda: Categorical((C + 1) * N_QBITS, shape=(B,), dtype=torch.int64, device=dev),
            "lookahead": lambda: Bounded(0, NO_DATA, shape=(B, R1, W1), dtype=torch.uint8, device=dev),
            "action_mask": lambda: Binary(2, shape=(B, 2), dtype=torch.bool, device=dev),
            "day": lambda: Categorical(D, shape=(B,), dtype=torch.int64, device=dev),
            "t": lambda: Bounded(0, pool.max_len, shape=(B,), dtype=torch.int64, device=dev),
        }
        self.observation_spec = Composite({k: all_specs[k]() for k in obs}, shape=shape, device=dev)
        self.action_spec = Categorical(2, shape=(B,), dtype=torch.int64, device=dev)
        self.reward_spec = Bounded(0.0, max(pool.max_reward, 1.0), shape=(B, 1), dtype=torch.float32, device=dev)
        self.done_spec = Composite(
            done=Categorical(2, shape=(B, 1), dtype=torch.bool, device=dev),
            terminated=Categorical(2, shape=(B, 1), dtype=torch.bool, device=dev),
            truncated=Categorical(2, shape=(B, 1), dtype=torch.bool, device=dev),
            shape=shape,
            device=dev,
        )

        # ---- row state (replaced, never modified in place; outputs are copies of it) ----
        zeros = torch.zeros(B, dtype=torch.int64, device=dev)
        self._day, self._base, self._t, self._end = zeros, zeros, zeros, zeros.clone()
        self._soc = torch.full((B,), battery.start_soc, dtype=torch.int64, device=dev)
        self._term = torch.ones(B, dtype=torch.bool, device=dev)
        self._term_col, self._trunc_col = self._term.unsqueeze(-1), ~self._term.unsqueeze(-1)
        self._can = self._soc >= battery.min_soc
        self._ones = torch.ones(B, dtype=torch.bool, device=dev)
        self._soc_frac = torch.arange(C + 1, dtype=torch.float32, device=dev) / C  # SOC / capacity lookup
        self._arange = torch.arange(B, device=dev)

    # ------------------------------------------------------------------ torchrl API
    def _set_seed(self, seed: int | None) -> None:
        """Seed the env's generator (resets draw days, starts and start SOCs from it)."""
        if seed is None:
            seed = int(torch.randint(0, 2**62, (), dtype=torch.int64).item())
        self._rng.manual_seed(int(seed))

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        """Start new passes on the rows flagged by ``tensordict["_reset"]`` (all rows without one)."""
        B, dev = self.batch_size[0], self.device
        mask = None
        if tensordict is not None:
            m = tensordict.get("_reset", None)
            if m is not None:
                mask = m.reshape(B).to(torch.bool)
        if self.mode == "eval":
            day = self._arange
            start = torch.zeros(B, dtype=torch.int64, device=dev)
            end = torch.full((B,), self.pool.max_len, dtype=torch.int64, device=dev)
            soc = torch.full((B,), self.battery.start_soc, dtype=torch.int64, device=dev)
        else:
            g = self._rng
            day = torch.randint(0, self.pool.n_days, (B,), generator=g, device=dev)
            L = self._lengths[day]
            if self.horizon is None:
                start, end = torch.zeros_like(L), L
            else:
                u = torch.rand(B, generator=g, device=dev, dtype=torch.float64)
                start = (u * (L - self.horizon + 1).to(torch.float64)).to(torch.int64)
                end = start + self.horizon
            if self._soc_lo == self._soc_hi:
                soc = torch.full((B,), self._soc_lo, dtype=torch.int64, device=dev)
            else:
                soc = torch.randint(self._soc_lo, self._soc_hi + 1, (B,), generator=g, device=dev)
        term = end >= self._lengths[day]
        if mask is not None:
            day = torch.where(mask, day, self._day)
            start = torch.where(mask, start, self._t)
            end = torch.where(mask, end, self._end)
            soc = torch.where(mask, soc, self._soc)
            term = torch.where(mask, term, self._term)
        self._day, self._t, self._end, self._soc, self._term = day, start, end, soc, term
        self._term_col, self._trunc_col = term.unsqueeze(-1), ~term.unsqueeze(-1)
        self._base = day * self._stride
        self._can = soc >= self._min_soc
        out = self._observe(self._gather(self._base + start), soc, start)
        done = (start >= end).unsqueeze(-1)
        out["done"] = done
        out["terminated"] = done & self._term_col
        out["truncated"] = done & self._trunc_col
        return TensorDict._new_unsafe(out, batch_size=self.batch_size, device=dev)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        """One step of every row (module docstring), with the env's backend."""
        if self.backend == "numba" and "_step" not in tensordict.keys():
            return self._step_numba(tensordict)
        return self._step_torch(tensordict)

    def _step_numba(self, tensordict: TensorDictBase) -> TensorDictBase:
        """The CPU backend: :func:`_step_kernel` writes every output in one pass over the rows."""
        B = self.batch_size[0]
        a = tensordict.get("action", None)
        if a is None:
            raise ValueError("the step tensordict has no 'action' entry")
        if a.numel() != B:
            raise ValueError(f"action must have one entry per row: shape ({B},), got {tuple(a.shape)}")
        if a.is_floating_point() or a.is_complex():
            raise ValueError(f"action must be an integer (0 off, 1 sample) or bool tensor, got dtype {a.dtype}")
        a = a.reshape(B)
        a = (a.view(torch.uint8) if a.dtype == torch.bool else a).contiguous()
        w = self._want
        empty_f = torch.empty(0, dtype=torch.float32)
        t_out = torch.empty(B, dtype=torch.int64)
        soc_out = torch.empty(B, dtype=torch.int64)
        reward = torch.empty(B, 1, dtype=torch.float32)
        done = torch.empty(B, 1, dtype=torch.bool)
        terminated = torch.empty(B, 1, dtype=torch.bool)
        truncated = torch.empty(B, 1, dtype=torch.bool)
        socf = torch.empty(B, 1, dtype=torch.float32) if w["soc"] else empty_f.view(0, 1)
        feats = torch.empty(B, 13, dtype=torch.float32) if w["features"] else empty_f.view(0, 13)
        qstate = torch.empty(B, dtype=torch.int64) if w["qstate"] else torch.empty(0, dtype=torch.int64)
        mask = torch.empty(B, 2, dtype=torch.bool) if w["action_mask"] else torch.empty(0, 2, dtype=torch.bool)
        t_obs, soc_obs, day_obs = (torch.empty(B if w[k] else 0, dtype=torch.int64) for k in ("t", "soc_level", "day"))
        t_np, end_np = self._t.numpy(), self._end.numpy()
        _gather_kernel(self._rec_np, self._base.numpy(), t_np, end_np, self._loc)
        bad = _step_kernel(
            self._loc_i16, t_np, end_np, self._soc.numpy(), self._term.numpy(), self._day.numpy(), a.numpy(), self._cap, self._cost, self._recharge, self._min_soc, self._sizes_np,
            t_out.numpy(), soc_out.numpy(), reward.numpy()[:, 0], done.numpy()[:, 0], terminated.numpy()[:, 0],
            truncated.numpy()[:, 0], socf.numpy()[:, 0], feats.numpy(), qstate.numpy(), mask.numpy(),
            t_obs.numpy(), soc_obs.numpy(), day_obs.numpy(),
            w["soc"], w["features"], w["qstate"], w["action_mask"], w["t"], w["soc_level"], w["day"],
        )  # fmt: skip
        if bad and self.check_actions:  # nothing was committed yet: the state is unchanged
            vals = a[(a < 0) | (a > 1)][:3].tolist()
            raise ValueError(f"action out of range: expected 0 (off) or 1 (sample), got {vals}")
        self._t, self._soc = t_out, soc_out
        out = {"reward": reward, "done": done, "terminated": terminated, "truncated": truncated}
        if w["soc"]:
            out["soc"] = socf
        if w["soc_level"]:
            out["soc_level"] = soc_obs
        if w["features"]:
            out["features"] = feats
        if w["qstate"]:
            out["qstate"] = qstate
        if w["lookahead"]:
            out["lookahead"] = self._lookahead(t_out)
        if w["action_mask"]:
            out["action_mask"] = mask
        if w["day"]:
            out["day"] = day_obs
        if w["t"]:
            out["t"] = t_obs
        return TensorDict._new_unsafe(out, batch_size=self.batch_size, device=self.device)

    def _step_torch(self, tensordict: TensorDictBase) -> TensorDictBase:
        """The torch backend (any device): gathers plus the battery rule, all rows at once.

        Written for few kernels (about 20 elementwise ops over ``B``): ``index_select`` gathers,
        no ``where`` (a frozen, done row has ``active = 0``: no sample, no recharge, no move).
        """
        on = self._action(tensordict.get("action"))
        t, soc, end = self._t, self._soc, self._end
        idx = self._base + t
        active = t < end
        partial = tensordict.get("_step", None)
        if partial is not None:
            active = active & partial.reshape(-1).to(torch.bool)
        on = on & active
        on &= self._can
        g = self._gather(idx.add_(active))  # one 16-byte record per row: step t and observation t + 1
        r = g[:, 0]
        on &= r >= 0
        reward = (r * on).to(torch.float32).unsqueeze(-1)
        soc = soc + active if self._recharge == 1 else soc + active * self._recharge
        soc = soc.sub_(on * self._cost).clamp_max_(self._cap)
        t = t + active
        self._t, self._soc = t, soc
        self._can = soc >= self._min_soc
        out = self._observe(g, soc, t)
        done = (t >= end).unsqueeze(-1)
        out["reward"] = reward
        out["done"] = done
        out["terminated"] = done & self._term_col
        out["truncated"] = done & self._trunc_col
        return TensorDict._new_unsafe(out, batch_size=self.batch_size, device=self.device)

    # ------------------------------------------------------------------ helpers
    def _action(self, a: torch.Tensor | None) -> torch.Tensor:
        """Validate the action tensor and return it as ``(B,) bool``."""
        B = self.batch_size[0]
        if a is None:
            raise ValueError("the step tensordict has no 'action' entry")
        if a.numel() != B:
            raise ValueError(f"action must have one entry per row: shape ({B},), got {tuple(a.shape)}")
        if a.dtype == torch.bool:
            return a.reshape(B)
        if a.is_floating_point() or a.is_complex():
            raise ValueError(f"action must be an integer (0 off, 1 sample) or bool tensor, got dtype {a.dtype}")
        a = a.reshape(B)
        if self.check_actions:
            lo, hi = torch.aminmax(a)
            if lo.item() < 0 or hi.item() > 1:
                bad = a[(a < 0) | (a > 1)][:3].tolist()
                raise ValueError(f"action out of range: expected 0 (off) or 1 (sample), got {bad}")
        return a.to(torch.bool)

    def _step_table(self, pool: ScenePool) -> torch.Tensor:
        """The packed per-step records the env gathers from: ``(D * S,) complex128`` on the device.

        Each record is 16 bytes, eight ``int16`` fields viewed as one ``complex128`` so that one
        1-D ``index_select`` fetches it (a quarter of a cache line: rows stepping through time
        reuse lines, which matters once the pool outgrows the caches). Record ``d * S + j`` holds
        what a step *into* step ``j`` needs: field 0 the reward of step ``j - 1`` (``-1`` where
        nothing was reachable, 0 for ``j = 0``), field 1 the Q-bits of step ``j``, fields 2..7 the
        class counts of step ``j`` (primary disk 0, 1, 2, lookahead 0, 1, 2). A step of a row at
        ``t`` gathers record ``t + 1``; a reset gathers record ``start`` (reward field unused).
        """
        D, S = pool.n_days, pool.stride
        if pool.max_reward > np.iinfo(np.int16).max:
            raise ValueError(f"class rewards up to {np.iinfo(np.int16).max} are supported, got {pool.max_reward:g}")
        rec = np.zeros((D, S, 8), dtype=np.int16)
        prev = np.where(pool.reachable, pool.reward, -1).reshape(D, S)
        rec[:, 1:, 0] = prev[:, :-1]
        rec[:, :, 1] = pool.qbits.reshape(D, S)
        rec[:, :, 2:] = pool.counts.reshape(D, S, 6)
        return torch.from_numpy(rec.reshape(D * S, 8)).view(torch.complex128).reshape(D * S).to(self.device)

    def _gather(self, rows: torch.Tensor) -> torch.Tensor:
        """Records at flat rows ``rows`` ``(B,)`` as ``(B, 8) int16`` (see :meth:`_step_table`)."""
        return self._table.index_select(0, rows).view(torch.int16).view(-1, 8)

    def _observe(self, g: torch.Tensor, soc: torch.Tensor, t: torch.Tensor) -> dict:
        """Observation dict from gathered records ``g`` ``(B, 8) int16``, SOC ``soc`` and step ``t``.

        Needs ``self._can`` (``soc >= min_soc``) and ``self._day`` to be current.
        """
        w = self._want
        out = {}
        socf = None
        if w["soc"] or w["features"]:
            socf = self._soc_frac.index_select(0, soc)
        if w["soc"]:
            out["soc"] = socf.unsqueeze(-1)
        if w["soc_level"]:
            out["soc_level"] = soc.clone()  # copies: the env state never escapes
        if w["features"]:
            counts = g[:, 2:]
            f = torch.empty(g.shape[0], 13, dtype=torch.float32, device=g.device)
            f[:, 0] = socf
            f[:, 1:7] = counts > 0  # presence: primary disk 0..2, lookahead 0..2
            torch.div(counts, self._sizes, out=f[:, 7:])  # fractions, float32 like SceneTables
            out["features"] = f
        if w["qstate"]:
            out["qstate"] = torch.add(g[:, 1], soc, alpha=N_QBITS)
        if w["lookahead"]:
            out["lookahead"] = self._lookahead(t)
        if w["action_mask"]:
            out["action_mask"] = torch.stack([self._ones, self._can], dim=-1)
        if w["day"]:
            out["day"] = self._day.clone()
        if w["t"]:
            out["t"] = t.clone()
        return out

    def _set_backend(self) -> None:
        """Resolve ``backend`` for the current device and expose the record table to numba on CPU."""
        req, cpu = self._backend_request, self.device.type == "cpu"
        self.backend = ("numba" if cpu else "torch") if req == "auto" else req
        self._rec_np = self._table.view(torch.int64).view(-1, 2).numpy() if self.backend == "numba" else None
        if self.backend == "numba":  # scratch for the gathered records (never returned)
            self._loc = np.empty((self.batch_size[0], 2), dtype=np.int64)
            self._loc_i16 = self._loc.view(np.int16)

    def _lookahead(self, t: torch.Tensor) -> torch.Tensor:
        """Lookahead images ``(B, R_L + 1, 2 R_L + 1) uint8`` of every row at step ``t``."""
        rows = (self._day * self.pool.image_stride + t).unsqueeze(-1) + self._img_off
        img = self._img_rows.index_select(0, rows.reshape(-1)).view(-1, *self.pool.image_shape)
        return img.masked_fill_(self._img_outside, NO_DATA)

    def to(self, device) -> "DynamicTargetingEnv":
        """Move tables, state and specs to ``device`` (the generator is re-seeded from the old one)."""
        device = torch.device(device)
        if device == self.device:
            return self
        seed = int(torch.randint(0, 2**62, (), generator=self._rng, device=self._rng.device).item())
        for name, value in list(vars(self).items()):
            if isinstance(value, torch.Tensor):
                setattr(self, name, value.to(device))
        self._rng = torch.Generator(device=device)
        self._rng.manual_seed(seed)
        out = super().to(device)
        if self._backend_request == "numba" and device.type != "cpu":
            self._backend_request = "auto"
        self._set_backend()
        return out

    # ------------------------------------------------------------------ conveniences
    @property
    def day_names(self) -> list[str]:
        """Report labels of the pool's days (index = the ``day`` observation)."""
        return list(self.pool.names)

    def pad_days(self, arrays: Sequence[np.ndarray], fill) -> torch.Tensor:
        """Per-day arrays ``(L_d, ...)`` as one padded tensor ``(D, T_max + 1, ...)`` on the env's device.

        Table-lookup policies index it with the ``day`` and ``t`` observations, e.g. a DP action
        table: ``A = env.pad_days([sol.action for sol in sols], 0)``, then
        ``action = A[td["day"], td["t"], td["soc_level"]]``.
        """
        return torch.as_tensor(self.pool.pad(arrays, fill), device=self.device)
