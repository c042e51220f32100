"""Tabular Q-learning (paper Section 3.3): the DP-inspired backward sweep (Algorithm 3) and the
ε-greedy forward variant (Algorithm 2).

State and actions
-----------------
The state is ``i = SOC * 64 + qbits[t]`` (``SOC in 0..capacity``, ``qbits`` = presence of each class
in the primary disk, bits 0-2, and in the lookahead view, bits 3-5): ``101 * 64 = 6464`` states.
Actions are ``0`` off and ``1`` sample. The Q-table is ``(n_soc * 64, 2) float64``. Over a day's
:class:`~dtlab.envs.timeline.Timeline` (variants that extend the base problem, docs/variants.md)
the state gains the timeline's context ``c[t]`` (``n_context`` values):
``i = (SOC * n_context + c[t]) * 64 + qbits[t]``, the table ``(n_soc * n_context * 64, 2)``, and
the battery recharges by the timeline's ``recharge[t]``; the base problem has one context.

Environment response (the same as :func:`dtlab.algos.evaluate.replay`): a sample at step ``t`` is possible
only when ``SOC >= min_soc``; it earns ``best_reward[t]`` (the best class in the primary disk) and
``SOC' = min(C, SOC - cost + recharge)``. Where nothing is reachable (``best_class[t] = -1``) the
sample action acts as *off* (reward 0, ``SOC' = min(C, SOC + recharge)``), as in the replay. After a
day's last step (or step ``first_n - 1`` when training on the first ``N`` states) the episode ends:
the target is the reward alone.

Update rule (2): ``Q(s,a) <- Q(s,a) + α_n (r + γ max_a' Q(s',a') - Q(s,a))`` where the max runs over
the actions allowed at ``s'``. Step size: ``constant`` (``α_n = α``, the paper's 0.4) or ``1/n``
(``α_n = 1/n`` for the n-th update of ``(s,a)``: Q becomes the running mean of its targets; a
constant step makes the table a snapshot of the last steps swept, docs/learners.md).

Algorithm 3 (:func:`sweep_day`): for ``t = T-1 .. 0``, for ``SOC = 0 .. C`` (ascending), for
``a = off, sample`` (sample skipped where ``SOC < min_soc``): one update. Training days are swept one
after the other (``pooled``), or one Q-table is trained per day and the best on validation kept
(``per_day``: the paper trained one model per dataset and used the best).

Algorithm 2 (:func:`egreedy_episode` on the tables, or through the batched torchrl env): forward in
time from the start SOC, ``a`` random with probability ε else greedy, one update per step.

States never visited in training
--------------------------------
A state counts as visited when every allowed action was updated at least once. The greedy policy
at an unvisited state follows ``unvisited``:

* ``nearest`` (default): the decision of the visited state with the same 6 bits at the nearest SOC
  (ties to the lower SOC; only SOCs where sampling is allowed are used for SOCs where it is); when
  the bit pattern was never visited at any SOC, sample iff the high class (bit 2) is in the primary
  disk.
* ``off``: never sample there (the paper's zero-initialised table: ties go to *off*).

The backward sweep visits every SOC of every bit pattern it meets, so there only unseen bit
patterns are unvisited; :meth:`QTablePlanner.coverage` counts them on any day (reported in
``summary.json`` for the validation days).
"""

from __future__ import annotations

import io
import json
import time
from pathlib import Path

import numba as nb
import numpy as np

from dtlab.algos.base import DayInput, Learner, Planner, TrainContext, as_day
from dtlab.algos.evaluate import day_input
from dtlab.algos.registry import register_learned, register_learner
from dtlab.algos.schema import ConfigError, Field
from dtlab.algos.threads import torch_threads
from dtlab.envs import variants
from dtlab.envs.battery import Battery
from dtlab.envs.files import FileProblem, atomic_write_bytes, read_npz
from dtlab.envs.rules import base_step

N_BITS = 64
STEP_SIZES = ("constant", "1/n")
UNVISITED = ("nearest", "off")


# ----------------------------------------------------------------------------------------------
# kernels
# ----------------------------------------------------------------------------------------------
@nb.njit(cache=True, inline="always")
def _td_update(Q, N, i, a, r, j, s2, last, min_soc, alpha, gamma, harmonic):
    """Update rule (2) on ``Q[i, a]`` towards ``r + gamma * max_a' Q[j, a']`` (``r`` alone when ``last``).

    ``a' = 1`` counts only where sampling is allowed at the next SOC ``s2``. The step size is
    ``alpha``, or ``1 / n`` with ``n`` the visit count when ``harmonic``. Returns the TD error.
    """
    if last:
        target = float(r)
    else:
        q = Q[j, 0]
        if s2 >= min_soc and Q[j, 1] > q:
            q = Q[j, 1]
        target = r + gamma * q
    n = N[i, a] + 1
    N[i, a] = n
    step = 1.0 / n if harmonic else alpha
    d = target - Q[i, a]
    Q[i, a] += step * d
    return d


@nb.njit(cache=True)
def sweep_day(Q, N, day, rewards, T, bat, n_ctx, alpha, gamma, harmonic):
    """Algorithm 3 over steps ``T-1 .. 0`` of one day, in place on ``Q`` and ``N``.

    Args:
        Q: ``(n_soc * n_ctx * 64, 2) float64`` Q-table.
        N: ``(n_soc * n_ctx * 64, 2) int64`` update counts.
        day: ``(qbits, cls, recharge, context)``, each ``(>= T,)``: the state bits, the class a
            sample takes (``-1``: nothing reachable), the recharge and the context of every step.
        rewards: ``(3,) int64`` class rewards.
        T: steps swept (the episode ends after step ``T - 1``).
        bat: ``(capacity, sample cost, min_soc)``.
        n_ctx: contexts of the timeline (1 in the base problem).
        alpha, gamma: step size (when not ``harmonic``) and discount.
        harmonic: use ``1/n`` step sizes.
    Returns:
        ``(updates, mean |TD error|)``.
    """
    qbits, cls, recharge, context = day
    capacity, cost, min_soc = bat
    S = capacity + 1
    updates = 0
    td_sum = 0.0
    for t in range(T - 1, -1, -1):
        b = context[t] * N_BITS + qbits[t]
        last = t == T - 1
        bn = 0 if last else context[t + 1] * N_BITS + qbits[t + 1]
        k = cls[t]
        rt = rewards[k] if k >= 0 else -1
        r_t = recharge[t]
        for s in range(S):
            i = s * n_ctx * N_BITS + b
            for a in range(2):
                if a == 1 and s < min_soc:
                    continue
                s2, r, _on = base_step(s, a, rt, capacity, cost, r_t, min_soc)
                d = _td_update(Q, N, i, a, r, s2 * n_ctx * N_BITS + bn, s2, last, min_soc, alpha, gamma, harmonic)
                td_sum += abs(d)
                updates += 1
    return updates, td_sum / max(updates, 1)


@nb.njit(cache=True)
def egreedy_episode(Q, N, day, rewards, T, start_soc, bat, n_ctx, learn, u):
    """Algorithm 2 over one day, forward from ``start_soc``, in place on ``Q`` and ``N``.

    ``day`` as :func:`sweep_day`; ``learn`` = ``(alpha, gamma, harmonic, epsilon)``; ``u`` =
    ``(u_explore, u_action)``, ``(T,)`` uniforms: explore at ``t`` iff ``u_explore[t] < ε``, then
    sample iff ``u_action[t] < 0.5`` (where sampling is allowed). Greedy ties go to *off*.
    Returns ``(total reward collected, mean |TD error|)``.
    """
    qbits, cls, recharge, context = day
    capacity, cost, min_soc = bat
    alpha, gamma, harmonic, epsilon = learn
    u_explore, u_action = u
    P = n_ctx * N_BITS
    soc = start_soc
    total = 0
    td_sum = 0.0
    for t in range(T):
        i = soc * P + context[t] * N_BITS + qbits[t]
        allowed = soc >= min_soc
        if u_explore[t] < epsilon:
            a = 1 if (allowed and u_action[t] < 0.5) else 0
        else:
            a = 1 if (allowed and Q[i, 1] > Q[i, 0]) else 0
        k = cls[t]
        s2, r, _on = base_step(soc, a, rewards[k] if k >= 0 else -1, capacity, cost, recharge[t], min_soc)
        last = t == T - 1
        j = s2 * P + (0 if last else context[t + 1] * N_BITS + qbits[t + 1])
        d = _td_update(Q, N, i, a, r, j, s2, last, min_soc, alpha, gamma, harmonic)
        td_sum += abs(d)
        total += r
        soc = s2
    return total, td_sum / max(T, 1)


@nb.njit(cache=True)
def apply_transitions(Q, N, state, action, reward, next_state, next_allowed, done, alpha, gamma, harmonic):
    """Update rule (2) for a list of transitions, in the given order (ε-greedy through the env).

    ``state``/``next_state`` ``(M,) int64`` state indices, ``action`` ``(M,) int64``, ``reward``
    ``(M,) float64``, ``next_allowed``/``done`` ``(M,) bool``. Returns mean |TD error|.
    """
    M = state.shape[0]
    td_sum = 0.0
    for m in range(M):
        i = state[m]
        a = action[m]
        if done[m]:
            target = reward[m]
        else:
            j = next_state[m]
            q = Q[j, 0]
            if next_allowed[m] and Q[j, 1] > q:
                q = Q[j, 1]
            target = reward[m] + gamma * q
        n = N[i, a] + 1
        N[i, a] = n
        step = 1.0 / n if harmonic else alpha
        d = target - Q[i, a]
        Q[i, a] += step * d
        td_sum += abs(d)
    return td_sum / max(M, 1)


@nb.njit(cache=True)
def greedy_policy(Q, N, n_soc, min_soc, nearest):
    """Per-state decision ``(n_states,) int8`` and visited mask ``(n_states,) bool``.

    A state is ``SOC * P + pattern`` with ``P = n_states / n_soc`` patterns (``64`` bit patterns
    times the contexts). Visited: every allowed action updated at least once. Unvisited states
    follow the ``nearest`` rule of the module docstring (or *off* when ``nearest`` is false).
    """
    n_states = Q.shape[0]
    P = n_states // n_soc
    pol = np.zeros(n_states, dtype=np.int8)
    vis = np.zeros(n_states, dtype=np.bool_)
    for s in range(n_soc):
        for b in range(P):
            i = s * P + b
            v = N[i, 0] > 0 and (s < min_soc or N[i, 1] > 0)
            vis[i] = v
            if v and s >= min_soc and Q[i, 1] > Q[i, 0]:
                pol[i] = 1
    if nearest:
        for b in range(P):
            for s in range(min_soc, n_soc):
                i = s * P + b
                if vis[i]:
                    continue
                best = -1
                for d in range(1, n_soc):
                    lo = s - d
                    hi = s + d
                    if lo >= min_soc and vis[lo * P + b]:
                        best = lo
                        break
                    if hi < n_soc and vis[hi * P + b]:
                        best = hi
                        break
                if best >= 0:
                    pol[i] = pol[best * P + b]
                else:
                    pol[i] = 1 if (b & 4) else 0  # the high class in the primary disk (bit 2 of the pattern's qbits)
    return pol, vis


def day_arrays(day: DayInput, T: int | None = None) -> tuple:
    """``(qbits, cls, recharge, context)`` of a day (the ``day`` argument of the kernels)."""
    tb, tl = day.tables, day.timeline()
    return (tb.qbits(), np.ascontiguousarray(tb.best_class["disk"]), tl.recharge, tl.context)


# ----------------------------------------------------------------------------------------------
# planner
# ----------------------------------------------------------------------------------------------
class QTablePlanner(Planner):
    """Greedy policy of a Q-table: ``act = policy[qstate]``; ``action_table[t, s] = policy[s * P + pattern[t]]``
    with ``pattern[t] = context[t] * 64 + qbits[t]`` and ``P = n_context * 64`` (module docstring).

    Args:
        Q, N: the table and its visit counts ``(n_soc * n_context * 64, 2)``.
        battery: the battery it was trained for.
        unvisited: the rule at states never visited.
        name: method name.
        meta: training facts stored in the model file.
        variant: the name of the variant it was trained in (one extending the base problem).
    """

    capability = "disk"
    observations = ("qstate",)

    def __init__(self, Q: np.ndarray, N: np.ndarray, battery: Battery, unvisited: str = "nearest",
                 name: str = "qlearning", meta: dict | None = None, variant: str = "base"):
        if unvisited not in UNVISITED:
            raise ValueError(f"unvisited must be one of {UNVISITED}, got {unvisited!r}")
        rows = battery.n_soc * N_BITS
        if Q.ndim != 2 or Q.shape[1] != 2 or Q.shape[0] % rows or not Q.shape[0] or N.shape != Q.shape:
            raise ValueError(f"Q-table must have shape ({rows} * n_context, 2), got {Q.shape} / {N.shape}")
        self.Q = np.array(Q, dtype=np.float64)
        self.N = np.array(N, dtype=np.int64)
        self.battery = battery
        self.unvisited = unvisited
        self.name = name
        self.meta = dict(meta or {})
        self.variant = variant
        self.n_context = Q.shape[0] // rows
        self.policy, self.visited = greedy_policy(self.Q, self.N, battery.n_soc, battery.min_soc, unvisited == "nearest")

    def _check_battery(self, battery: Battery) -> None:
        if battery.n_soc != self.battery.n_soc or battery.min_soc != self.battery.min_soc:
            raise ValueError(f"this Q-table was trained for {self.battery.n_soc} SOC levels and min_soc "
                             f"{self.battery.min_soc}; the day's battery has {battery.n_soc} / {battery.min_soc}")

    def _patterns(self, day: DayInput) -> np.ndarray:
        tl = day.timeline()
        if tl.n_context != self.n_context:
            raise ValueError(f"this Q-table has {self.n_context} timeline contexts; the {day.variant.variant} day has "
                             f"{tl.n_context}")
        return tl.context * N_BITS + day.tables.qbits()

    def action_table(self, day: DayInput) -> np.ndarray:
        self._check_battery(day.battery)
        by_pattern = np.ascontiguousarray(self.policy.reshape(self.battery.n_soc, -1).T)  # (P, n_soc)
        return by_pattern[self._patterns(day)]  # row gather: (T, n_soc) int8

    def bind(self, days) -> None:
        self._check_battery(days[0].battery)

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        return self.policy[obs["qstate"]].astype(np.int64)

    def coverage(self, day) -> dict:
        """Visited states of the table, and the share of a day's ``(t, SOC)`` grid that is unvisited
        (``day``: a ``DayInput``, or bare tables of the base problem)."""
        day = as_day(day, self.battery)
        vis = self.visited.reshape(self.battery.n_soc, -1)
        pat = self._patterns(day)
        seen = vis.any(axis=0)
        return {
            "visited_states": int(self.visited.sum()),
            "states": int(self.visited.size),
            "visited_patterns": int(seen.sum()),
            "steps_unseen_pattern": float((~seen[pat]).mean()),
            "grid_unvisited_share": float(1.0 - vis[:, pat].mean()),
        }

    def save(self, path: str | Path) -> None:
        """Write ``.npz``: Q, N, battery, unvisited rule, variant, training metadata."""
        b = self.battery
        buf = io.BytesIO()
        np.savez(buf, method=np.asarray(self.name), Q=self.Q, N=self.N, unvisited=np.asarray(self.unvisited),
                 battery=np.asarray([b.capacity, b.sample_cost, b.recharge, b.min_soc, b.start_soc]),
                 meta=np.asarray(json.dumps(self.meta)), variant=np.asarray(self.variant))
        atomic_write_bytes(path, buf.getvalue())

    @classmethod
    def load(cls, path: str | Path, expect: tuple[str, ...] = ("qlearning", "qlearning_egreedy")) -> "QTablePlanner":
        """Read a file written by :meth:`save`; ``ValueError`` (one line) for anything else."""
        path = Path(path)
        try:
            z = read_npz(path, "Q-learning model", required=("method", "Q", "N", "battery", "meta"))
            name = str(z["method"])
            if name not in expect:
                raise ValueError(f"model file is for method {name!r}, expected one of {list(expect)}")
            if not np.isfinite(z["Q"]).all():
                raise ValueError("the Q-table holds non-finite values")
            if z["battery"].shape != (5,) or (z["N"] < 0).any():
                raise ValueError("battery must have 5 entries and visit counts must be >= 0")
            variant = str(z["variant"]) if "variant" in z else "base"
            if "base" not in variants.get(variant).lineage():
                raise ValueError(f"this model plays the {variant!r} variant (a table of another state)")
            Q, N, unv, bat, meta = z["Q"], z["N"], str(z["unvisited"]), z["battery"], json.loads(str(z["meta"]))
            battery = Battery(*(int(x) for x in bat))
            return cls(Q, N, battery, unv, name, meta, variant)
        except FileProblem:
            raise
        except Exception as exc:  # noqa: BLE001 - any unreadable file gets one clear line
            raise ValueError(f"{path}: not a usable Q-learning model file ({type(exc).__name__}: {exc})") from None


@register_learned("qlearning")
def _load_qlearning(path: Path) -> Planner:
    return QTablePlanner.load(path)


@register_learned("qlearning_egreedy")
def _load_qlearning_egreedy(path: Path) -> Planner:
    return QTablePlanner.load(path)


# ----------------------------------------------------------------------------------------------
# learners
# ----------------------------------------------------------------------------------------------
SWEEP_PARAMS: dict[str, Field] = {
    "alpha": Field(float, 0.4, min=0.0, max=1.0, doc="constant step size (paper 0.4)"),
    "gamma": Field(float, 0.99, min=0.0, max=1.0, doc="discount (paper 0.99)"),
    "step_size": Field(str, "constant", choices=STEP_SIZES, doc="constant (paper) or 1/n (running mean)"),
    "sweeps": Field(int, 1, min=1, doc="backward sweeps over the training days"),
    "first_n": Field(int, None, nullable=True, min=1, doc="train on the first N steps of each day (Figure 5)"),
    "mode": Field(str, "pooled", choices=("pooled", "per_day"), doc="one table over all days, or one per day (best on val)"),
    "day_order": Field(str, "given", choices=("given", "shuffled"), doc="order of the days within a sweep"),
    "unvisited": Field(str, "nearest", choices=UNVISITED, doc="policy at states never visited"),
    "alpha_grid": Field(list, None, nullable=True, item=float, above=0.0, max=1.0, doc="constant step sizes to search (best on validation)"),
    "state": Field(str, "presence", choices=("presence", "direction"),
                   doc="the table's state: the paper's (6 presence bits, SOC; the slew variant adds the cell), or "
                       "'direction' (slew variant only: SOC, the direction and class of the best cell in reach and "
                       "of the best cell ahead; docs/slew.md)"),
}


class _QBase(Learner):
    """Shared state of both Q-learners: table, counts, days and position."""

    model_suffix = ".npz"

    def __init__(self, params: dict, ctx: TrainContext):
        self.p = dict(params)
        self.ctx = ctx
        self.battery = ctx.battery
        self.days = [day_input(d, ctx.battery, i, variant=ctx.variant) for i, d in enumerate(ctx.train_days)]
        if not self.days:
            raise ValueError(f"{self.name}: no training days")
        if self.p.get("state", "presence") != "presence":
            raise ConfigError(f"{self.name}.params.state: {self.p['state']!r} is a state of the slew variant's table; "
                              f"the {variants.of(ctx.variant).name} variant's is 'presence'")
        self.harmonic = self.p["step_size"] == "1/n"
        self.n_ctx = self.days[0].timeline().n_context
        self.Q = np.zeros((self.battery.n_soc * self.n_ctx * N_BITS, 2))
        self.N = np.zeros(self.Q.shape, dtype=np.int64)
        self.pos = 0  # batches consumed

    def planner(self) -> QTablePlanner:
        return QTablePlanner(self.Q, self.N, self.battery, self.p["unvisited"], self.name,
                             meta={k: v for k, v in self.p.items()}, variant=self.ctx.variant.variant)

    def state_dict(self) -> dict:
        return {"Q": self.Q.copy(), "N": self.N.copy(), "pos": self.pos, "params": dict(self.p)}

    def load_state_dict(self, state: dict) -> None:
        self.Q = np.array(state["Q"], dtype=np.float64)
        self.N = np.array(state["N"], dtype=np.int64)
        self.pos = int(state["pos"])

    def summary(self) -> dict:
        pl = self.planner()
        out = {"visited_states": int(pl.visited.sum()), "states": int(pl.visited.size)}
        if self.ctx.val_days:
            cov = [pl.coverage(day_input(d, self.battery, i, variant=self.ctx.variant))
                   for i, d in enumerate(self.ctx.val_days)]
            out["val_steps_unseen_pattern"] = float(np.mean([c["steps_unseen_pattern"] for c in cov]))
            out["val_grid_unvisited_share"] = float(np.mean([c["grid_unvisited_share"] for c in cov]))
        return out

    def _day_arrays(self, d: int):
        """``(day tuple, class rewards, T)`` of training day ``d`` (the kernels' arguments)."""
        di = self.days[d]
        return day_arrays(di), np.asarray(di.tables.rewards, dtype=np.int64), di.T


class SweepQLearner(_QBase):
    """Algorithm 3.

    One batch is one day swept once (``pooled``) or one day's whole model (``per_day``: the table is
    reset and that day swept ``sweeps`` times). With ``alpha_grid`` the whole schedule runs once per
    step size of the grid (the table reset between them), so the trainer's best-on-validation rule
    performs the paper's parameter search on the validation days.
    """

    name = "qlearning"

    def __init__(self, params: dict, ctx: TrainContext):
        super().__init__(params, ctx)
        grid = self.p["alpha_grid"]
        if grid is not None:
            if self.harmonic:
                raise ValueError("qlearning.params.alpha_grid applies to step_size 'constant', not '1/n'")
        self.alphas = [float(a) for a in grid] if grid is not None else [self.p["alpha"]]
        n = len(self.days)
        self.per_candidate = n * self.p["sweeps"] if self.p["mode"] == "pooled" else n
        self.total_batches = self.per_candidate * len(self.alphas)
        self.alpha = self.alphas[0]

    def _order(self, sweep: int) -> np.ndarray:
        n = len(self.days)
        if self.p["day_order"] == "shuffled":
            return np.random.default_rng([self.ctx.seed, sweep]).permutation(n)
        return np.arange(n)

    def batches(self):
        n = len(self.days)
        for k in range(self.pos, self.total_batches):
            c, j = divmod(k, self.per_candidate)
            if self.p["mode"] == "pooled":
                yield {"unit": k, "candidate": c, "sweep": j // n, "day": int(self._order(j // n)[j % n]), "reset": j == 0}
            else:
                yield {"unit": k, "candidate": c, "sweep": 0, "day": j, "reset": True}

    def _sweep(self, d: int) -> tuple[int, float]:
        day, rewards, T = self._day_arrays(d)
        if self.p["first_n"] is not None:
            T = min(T, self.p["first_n"])
        return sweep_day(self.Q, self.N, day, rewards, T, self.battery.rule, self.n_ctx, self.alpha, self.p["gamma"],
                         self.harmonic)

    def update(self, batch) -> dict:
        t0 = time.perf_counter()
        d = batch["day"]
        self.alpha = self.alphas[batch["candidate"]]
        if batch["reset"]:
            self.Q[:] = 0.0
            self.N[:] = 0
        repeats = self.p["sweeps"] if self.p["mode"] == "per_day" else 1
        upd, td = 0, 0.0
        for _ in range(repeats):
            u, td = self._sweep(d)
            upd += u
        batch["frames"] = int(upd)
        self.pos = batch["unit"] + 1
        return {"day": d, "sweep": batch["sweep"], "alpha": self.alpha, "updates": upd, "mean_abs_td": td,
                "visited_states": int((self.N[:, 0] > 0).sum()), "update_s": time.perf_counter() - t0}

    def planner(self) -> QTablePlanner:
        meta = {**self.p, "alpha": self.alpha, "pos": self.pos}
        return QTablePlanner(self.Q, self.N, self.battery, self.p["unvisited"], self.name, meta=meta,
                             variant=self.ctx.variant.variant)

    def state_dict(self) -> dict:
        return {**super().state_dict(), "alpha": self.alpha}

    def load_state_dict(self, state: dict) -> None:
        super().load_state_dict(state)
        self.alpha = float(state.get("alpha", self.alphas[0]))

    def frames(self, batch) -> int:
        return int(batch.get("frames", 0))


@register_learner("qlearning", params=SWEEP_PARAMS, seeded=lambda p: p["day_order"] == "shuffled", cost=2,
                  display="Q-Learning (sweep)")
def _make_sweep(params: dict, ctx: TrainContext) -> Learner:
    return SweepQLearner(params, ctx)


EGREEDY_PARAMS: dict[str, Field] = {
    "alpha": Field(float, 0.4, min=0.0, max=1.0, doc="constant step size (paper 0.4)"),
    "gamma": Field(float, 0.99, min=0.0, max=1.0),
    "step_size": Field(str, "constant", choices=STEP_SIZES),
    "epsilon": Field(float, 0.1, min=0.0, max=1.0, doc="exploration probability"),
    "episodes": Field(int, 4, min=1, doc="passes over the training days (each day is one episode)"),
    "driver": Field(str, "env", choices=("env", "tables"),
                    doc="env: the batched torchrl env (falls back to tables when it is unavailable); tables: numba"),
    "num_envs": Field(int, 128, min=1, doc="env driver: batch size B of the torchrl env"),
    "steps_per_batch": Field(int, 250, min=1, doc="env driver: env steps per collected batch (B * this frames)"),
    "horizon": Field(int, 5000, nullable=True, min=1, doc="env driver: window length of an env episode (null: whole days)"),
    "start_soc": Field(str, "full", choices=("random", "full"), doc="env driver: start SOC of an env episode (full = S0)"),
    "unvisited": Field(str, "nearest", choices=UNVISITED),
}


class EGreedyQLearner(_QBase):
    """Algorithm 2 (ε-greedy, forward). ``tables`` driver: one batch = one whole day as an episode,
    run by :func:`egreedy_episode`. ``env`` driver: see :class:`EnvEGreedyQLearner`."""

    name = "qlearning_egreedy"

    def __init__(self, params: dict, ctx: TrainContext):
        super().__init__(params, ctx)
        self.total_batches = len(self.days) * self.p["episodes"]

    def batches(self):
        n = len(self.days)
        for k in range(self.pos, self.total_batches):
            ep = k // n
            order = np.random.default_rng([self.ctx.seed, ep, 7]).permutation(n)
            yield {"unit": k, "episode": ep, "day": int(order[k % n])}

    def update(self, batch) -> dict:
        t0 = time.perf_counter()
        d = batch["day"]
        day, rewards, T = self._day_arrays(d)
        rng = np.random.default_rng([self.ctx.seed, batch["unit"], 11])
        u1, u2 = rng.random(T), rng.random(T)
        b = self.battery
        total, td = egreedy_episode(self.Q, self.N, day, rewards, T, b.start_soc, b.rule, self.n_ctx,
                                    (self.p["alpha"], self.p["gamma"], self.harmonic, self.p["epsilon"]), (u1, u2))
        batch["frames"] = int(T)
        self.pos = batch["unit"] + 1
        return {"day": d, "episode": batch["episode"], "episode_reward": total, "mean_abs_td": td,
                "visited_states": int((self.N[:, 0] > 0).sum()), "update_s": time.perf_counter() - t0}

    def frames(self, batch) -> int:
        return int(batch.get("frames", 0))


class EnvEGreedyQLearner(_QBase):
    """Algorithm 2 through the batched torchrl env (:func:`dtlab.envs.make.make_env`).

    A ``torchrl.collectors.Collector`` runs an ε-greedy policy over the Q-table (a torch view of
    the same memory) on ``num_envs`` rows of the env over the training days; each collected batch
    ``[num_envs, steps_per_batch]`` is one trainer batch, and :func:`apply_transitions` applies
    rule (2) to its transitions in time order (step by step, rows in order within a step). The
    table therefore lags the policy by at most one batch. ``terminated`` transitions (a day's last
    step) use the reward as target; ``truncated`` ones (a window that ends inside its day)
    bootstrap from the next state. The frame budget is ``episodes`` times the training days' steps.
    Resume restores the table, counts, position, the ε generator and the collector's env rows and
    carrier (:mod:`dtlab.algos.collector_state`), so a resumed run equals an uninterrupted one.
    """

    name = "qlearning_egreedy"

    def __init__(self, params: dict, ctx: TrainContext):
        super().__init__(params, ctx)
        p = self.p
        self.B, self.steps = p["num_envs"], p["steps_per_batch"]
        self.frames_per_batch = self.B * self.steps
        total = p["episodes"] * sum(d.tables.T for d in self.days)
        self.total_batches = max(1, -(-total // self.frames_per_batch))
        self.gen = None
        self.collector = None
        self._resume_snapshot = None

    def _policy(self):
        import torch
        from tensordict.nn import TensorDictModule

        Qt = torch.from_numpy(self.Q)  # shares memory with self.Q (updated in place by numba)
        eps = self.p["epsilon"]
        gen = self.gen

        def act(qstate, mask):
            allowed = mask[..., 1]
            greedy = Qt[qstate, 1] > Qt[qstate, 0]
            u = torch.rand(qstate.shape, generator=gen, dtype=torch.float64)
            coin = torch.rand(qstate.shape, generator=gen, dtype=torch.float64) < 0.5
            a = torch.where(u < eps, coin, greedy) & allowed
            return a.to(torch.int64)

        return TensorDictModule(act, in_keys=["qstate", "action_mask"], out_keys=["action"])

    def batches(self):
        import torch
        from torchrl.collectors import Collector

        from dtlab.envs.make import make_env

        if self.gen is None:
            self.gen = torch.Generator().manual_seed(int(self.ctx.seed) * 7919 + 17)
        p = self.p
        env = make_env(
            self.ctx.scenario or "cloud", batch_size=self.B, device="cpu", mode="train", days=[d.tables for d in self.days],
            horizon=p["horizon"], start_soc="random" if p["start_soc"] == "random" else None,
            observations=("qstate", "action_mask"), battery=self.battery,
            seed=int(self.ctx.seed) * 1_000_003 + self.pos, check_actions=False, variant=self.ctx.variant,
        )
        remaining = (self.total_batches - self.pos) * self.frames_per_batch
        if remaining <= 0:
            return
        self.collector = Collector(env, self._policy(), frames_per_batch=self.frames_per_batch, total_frames=remaining,
                                   auto_register_policy_transforms=False)
        if self._resume_snapshot is not None:  # the interrupted run's env rows and carrier
            from dtlab.algos.collector_state import restore_collector

            snap, self._resume_snapshot = self._resume_snapshot, None
            restore_collector(self.collector, snap)
            self.gen.set_state(snap["gen"])  # building the collector ran the policy once (its output specs)
        k = self.pos
        with torch_threads(1):  # small batched gathers: one thread avoids oversubscribing a shared CPU
            for td in self.collector:
                yield {"unit": k, "td": td}
                k += 1
                if k >= self.total_batches:
                    break

    def update(self, batch) -> dict:
        t0 = time.perf_counter()
        td = batch["td"]
        if td.ndim == 2:  # [B, steps] -> time-major [steps, B]
            td = td.transpose(0, 1)
        td = td.reshape(-1)
        nxt = td["next"]
        state = td["qstate"].numpy().astype(np.int64)
        action = td["action"].numpy().astype(np.int64)
        reward = nxt["reward"].reshape(-1).numpy().astype(np.float64)
        next_state = nxt["qstate"].numpy().astype(np.int64)
        next_allowed = nxt["action_mask"][..., 1].numpy().astype(np.bool_)
        done = nxt["terminated"].reshape(-1).numpy().astype(np.bool_)
        # a row stepped after its pass ended (not before the collector resets it) is no transition
        valid = ~td["done"].reshape(-1).numpy().astype(np.bool_) if "done" in td.keys() else np.ones_like(done)
        td_err = apply_transitions(self.Q, self.N, state[valid], action[valid], reward[valid], next_state[valid],
                                   next_allowed[valid], done[valid], self.alpha, self.p["gamma"], self.harmonic)
        batch["frames"] = int(state.shape[0])
        self.pos = batch["unit"] + 1
        return {"mean_reward": float(reward.mean()), "share_sample_action": float(action.mean()),
                "mean_abs_td": td_err, "visited_states": int((self.N[:, 0] > 0).sum()), "update_s": time.perf_counter() - t0}

    @property
    def alpha(self) -> float:
        return self.p["alpha"]

    def frames(self, batch) -> int:
        return int(batch.get("frames", 0))

    def state_dict(self) -> dict:
        st = super().state_dict()
        if self.gen is not None:
            st["gen"] = self.gen.get_state()
        if self.collector is not None:
            from dtlab.algos.collector_state import collector_snapshot

            st["source"] = {**collector_snapshot(self.collector), "gen": self.gen.get_state()}
        return st

    def load_state_dict(self, state: dict) -> None:
        import torch

        super().load_state_dict(state)
        if "gen" in state:
            self.gen = torch.Generator()
            self.gen.set_state(state["gen"])
        self._resume_snapshot = state.get("source")

    def close(self) -> None:
        if self.collector is not None:
            self.collector.shutdown()
            self.collector = None


@register_learner("qlearning_egreedy", params=EGREEDY_PARAMS, cost=3, display="Q-Learning (ε-greedy, Alg. 2)")
def _make_egreedy(params: dict, ctx: TrainContext) -> Learner:
    if params["driver"] == "env":
        try:
            import dtlab.envs.targeting_env  # noqa: F401  (the batched torchrl env)
        except ModuleNotFoundError:
            params = {**params, "driver": "tables"}
        else:
            return EnvEGreedyQLearner(params, ctx)
    return EGreedyQLearner(params, ctx)
