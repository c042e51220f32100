"""Env-steps per second of the batched torchrl env next to a plain per-row Python loop.

Both play the same world (the same scene pool tables, the same step rule — the loop calls the
plain-Python form of :func:`dtlab.envs.rules.base_step` — and the same observations: ``soc``,
``features``, ``qstate``, ``action_mask``, ``day``, ``t`` by default) with random actions,
resetting finished passes to new random training windows. The env is driven the way a torchrl
collector drives it (``env.step_and_maybe_reset``); a step of ``B`` rows counts ``B`` env-steps.
``--variant slew`` times the slew world's env (random valid moves and samples) against the same
loop. Prints a Markdown table.

    python benchmarks/bench_env.py                       # full cloud training days
    python benchmarks/bench_env.py --quick --steps 100   # quick benchmark, fewer steps
"""

from __future__ import annotations

import argparse
import os
import random
import sys
import time

os.environ.setdefault("RL_LOGGING_LEVEL", "WARNING")

import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from dtlab.envs.battery import Battery  # noqa: E402
from dtlab.envs.pool import N_QBITS, ScenePool, build_pool, resolve_days  # noqa: E402
from dtlab.envs.rules import base_step  # noqa: E402

_base_step = base_step.py_func  # the rule itself, run by the Python interpreter


class LoopEnv:
    """The same world stepped one row at a time in plain Python (the baseline).

    Each row-step reads the same flat tables as the torchrl env (``pool``), applies the battery
    rule with Python scalars and builds the same observations (13-feature vector, qstate,
    action mask, day, t) for that row.
    """

    n_actions = 2

    def __init__(self, pool: ScenePool, B: int, horizon: int, battery: Battery, seed: int = 0):
        self.pool, self.B, self.H, self.b = pool, B, horizon, battery
        self.rng = random.Random(seed)
        self.day = [0] * B
        self.t = [0] * B
        self.end = [0] * B
        self.soc = [battery.start_soc] * B
        for i in range(B):
            self._reset_row(i)

    def _reset_row(self, i: int) -> None:
        d = self.rng.randrange(self.pool.n_days)
        start = self.rng.randrange(int(self.pool.lengths[d]) - self.H + 1)
        self.day[i], self.t[i], self.end[i], self.soc[i] = d, start, start + self.H, self.b.start_soc

    def step(self, actions) -> list:
        """Step every row with ``actions[i]``; returns per-row ``(obs, reward, done)``."""
        p, b = self.pool, self.b
        out = []
        for i in range(self.B):
            idx = self.day[i] * p.stride + self.t[i]
            r = int(p.reward[idx]) if p.reachable[idx] else -1
            s, reward, _ = _base_step(self.soc[i], actions[i], r, b.capacity, b.sample_cost, b.recharge, b.min_soc)
            reward = float(reward)
            self.soc[i] = s
            self.t[i] += 1
            done = self.t[i] >= self.end[i]
            if done:
                self._reset_row(i)
                s = self.soc[i]
            j = self.day[i] * p.stride + self.t[i]
            feats = p.features[j].copy()
            feats[0] = s / b.capacity
            obs = {
                "soc": s / b.capacity,
                "features": feats,
                "qstate": s * N_QBITS + int(p.qbits[j]),
                "action_mask": (True, s >= b.min_soc),
                "day": self.day[i],
                "t": self.t[i],
            }
            out.append((obs, reward, done))
        return out


class SlewLoopEnv(LoopEnv):
    """The slew world stepped one row at a time in plain Python (the slew baseline).

    The same cell tables as the slew world, the plain-Python form of :func:`dtlab.envs.rules.slew_step`,
    and the same observations per row (the ``15 + 2 M`` features, the action mask, the cell,
    qstate, day, t).
    """

    n_actions = 18  # 9 moves (rate 1) x sample

    def __init__(self, pool: ScenePool, B: int, horizon: int, battery: Battery, seed: int = 0):
        from dtlab.envs.variants.slew import SlewGeometry, SlewTables

        self.sg = SlewGeometry(geometry=pool.geometry)
        tb = SlewTables.of_pool(pool, self.sg)
        self.cls, self.ahead = tb.cls, tb.ahead  # numpy tables, read a row at a time (as LoopEnv does)
        self.feat_base = pool.features
        self.qb = pool.qbits
        self.cell = [self.sg.center] * B
        self.target, self.mdist = self.sg.move_target.tolist(), self.sg.move_dist.tolist()
        self.cells, self.scale = self.sg.cells.tolist(), self.sg.cell_scale.tolist()
        super().__init__(pool, B, horizon, battery, seed)

    def _reset_row(self, i: int) -> None:
        super()._reset_row(i)
        self.cell[i] = self.sg.center

    def step(self, actions) -> list:
        from dtlab.envs.rules import slew_feasible, slew_step

        feasible, step = slew_feasible.py_func, slew_step.py_func
        p, b, M, P = self.pool, self.b, self.sg.n_moves, self.sg.n_cells
        rewards = (1, 10, 100)
        out = []
        for i in range(self.B):
            idx = self.day[i] * p.stride + self.t[i]
            c = self.cell[i]
            m, a = divmod(int(actions[i]), 2)
            q, d = self.target[c][m], self.mdist[m]
            if q < 0:
                q, d = c, 0
            k = int(self.cls[idx, q])
            s, reward, _, dd = step(self.soc[i], d, a, rewards[k] if k >= 0 else -1, b.capacity, b.sample_cost,
                                    b.recharge, b.min_soc, 1)
            self.soc[i], self.cell[i] = s, (q if dd == d else c)
            self.t[i] += 1
            done = self.t[i] >= self.end[i]
            if done:
                self._reset_row(i)
                s = self.soc[i]
            j, c = self.day[i] * p.stride + self.t[i], self.cell[i]
            feats = [s / b.capacity, self.cells[c][0] / self.scale[0], self.cells[c][1] / self.scale[1],
                     *self.feat_base[j, 1:].tolist()]
            tg = self.target[c]
            now, ahead = self.cls[j].tolist(), self.ahead[j].tolist()
            feats += [(now[tg[m]] + 1) / 3 if tg[m] >= 0 else 0.0 for m in range(M)]
            feats += [(ahead[tg[m]] + 1) / 3 if tg[m] >= 0 else 0.0 for m in range(M)]
            mask = []
            for m in range(M):
                ok = tg[m] >= 0
                mask += [ok and feasible(s, self.mdist[m], 0, 1, b.sample_cost, b.min_soc),
                         ok and feasible(s, self.mdist[m], 1, 1, b.sample_cost, b.min_soc)]
            obs = {"soc": s / b.capacity, "cell": c, "features": feats, "action_mask": mask,
                   "qstate": (int(self.qb[j]) * b.n_soc + s) * P + c, "day": self.day[i], "t": self.t[i]}
            out.append((obs, float(reward), done))
        return out


class ConstellationLoopEnv:
    """The constellation world stepped one row at a time in plain Python (the multi-agent baseline).

    The same per-satellite records as the world, the plain-Python rule (``base_step.py_func`` for
    the battery, a Python dict of who sampled which pixel for the shared targets, with crosslink),
    and the per-agent 13 base features and action mask as observations.
    """

    def __init__(self, world, B: int, horizon: int, seed: int = 0):
        self.w, self.B, self.H = world, B, horizon
        self.rng = random.Random(seed)
        self.N = world.n_agents
        self.tb = world.tables
        self.day, self.g, self.end = [0] * B, [0] * B, [0] * B
        self.soc = [[world.battery.start_soc] * self.N for _ in range(B)]
        self.taken = [dict() for _ in range(B)]
        self.offsets = world._offsets.tolist()
        for i in range(B):
            self._reset_row(i)

    def _reset_row(self, i: int) -> None:
        L = int(self.w.pool.lengths[self.rng.randrange(self.w.pool.n_days)])
        d = self.rng.randrange(self.w.pool.n_days)
        start = self.rng.randrange(int(self.w.pool.lengths[d]) - self.H + 1)
        self.day[i], self.g[i], self.end[i] = d, start, start + self.H
        self.soc[i] = [self.w.battery.start_soc] * self.N
        self.taken[i] = {}
        _ = L

    def step(self, actions) -> list:
        b, tb, out = self.w.battery, self.tb, []
        rewards = (1, 10, 100)
        T, W = tb.classes.shape[1:]
        for i in range(self.B):
            d, g = self.day[i], self.g[i]
            rec = tb.rec[d * tb.stride + g]
            cd = tb.classes[d]
            rs = []
            for k in range(self.N):
                r_best = int(rec[k, 0])
                s, _, on = _base_step(self.soc[i][k], actions[i][k], r_best, b.capacity, b.sample_cost, b.recharge,
                                      b.min_soc)
                self.soc[i][k] = s
                v = 0.0
                if on:  # crosslink: the best remaining pixel in tie order
                    trow, col = g - int(tb.lags[k]), int(tb.cols[k])
                    best, bp = -1.0, None
                    for dt, dj in self.offsets:
                        r, c = trow + dt, col + dj
                        if 0 <= r < T and 0 <= c < W and cd[r, c] < 3:
                            who = self.taken[i].get((r, c), ())
                            val = rewards[cd[r, c]] * (0.0 if any(x != k for x in who) else 1.0)
                            if val > best:
                                best, bp = val, (r, c)
                                if val >= rewards[2]:
                                    break
                    self.taken[i].setdefault(bp, set()).add(k)
                    v = best
                rs.append(v)
            self.g[i] += 1
            done = self.g[i] >= self.end[i]
            if done:
                self._reset_row(i)
            nrec = tb.rec[self.day[i] * tb.stride + self.g[i]]
            obs = []
            for k in range(self.N):
                s = self.soc[i][k]
                cnt = nrec[k, 2:8].tolist()
                obs.append(([s / b.capacity] + [1.0 if x > 0 else 0.0 for x in cnt] + [x / 2289.0 for x in cnt],
                            (True, s >= b.min_soc)))
            out.append((obs, rs, done))
        return out


def bench_constellation(pool_days, B: int, steps: int, horizon: int, budget: int, N: int = 2):
    """Agent-steps/s of the multi-agent torchrl env, of its world alone and of :class:`ConstellationLoopEnv` at ``B`` rows."""
    from dtlab.envs.make import make_world
    from dtlab.envs.multiagent_env import ConstellationEnv

    opts = dict(n_satellites=N, lags=[40 * k for k in range(N)], offsets=[0] * N)
    world = make_world("cloud", B, variant="constellation", days=pool_days, horizon=horizon, seed=0,
                       observations=("observation", "action_mask", "day", "t"), **opts)
    env = ConstellationEnv(world, seed=0)
    g = torch.Generator().manual_seed(0)
    bank = [torch.randint(0, 2, (B, N), generator=g) for _ in range(8)]
    td = env.reset()
    for k in range(10):
        td["agents", "action"] = bank[k % 8]
        _, td = env.step_and_maybe_reset(td)
    t0 = time.perf_counter()
    for k in range(steps):
        td["agents", "action"] = bank[k % 8]
        _, td = env.step_and_maybe_reset(td)
    fast = B * N * steps / (time.perf_counter() - t0)
    bare = make_world("cloud", B, variant="constellation", days=pool_days, horizon=horizon, seed=0,
                      observations=("observation", "action_mask", "day", "t"), **opts)
    acts = [a.numpy() for a in bank]
    bare.reset()
    for k in range(10):
        bare.step(acts[k % 8])
    t0 = time.perf_counter()
    for k in range(steps):  # the world alone: its kernels and resets, without torchrl's TensorDicts
        bare.step(acts[k % 8])
        done = bare.done_rows()
        if done.any():
            bare.reset(done)
    world_rate = B * N * steps / (time.perf_counter() - t0)
    small = make_world("cloud", 1, variant="constellation", days=pool_days, horizon=horizon, **opts)
    loop = ConstellationLoopEnv(small, max(1, min(B, budget // max(1, steps))), horizon)
    n = max(1, min(steps, budget // loop.B))
    acts = np.random.default_rng(0).integers(0, 2, size=(n, loop.B, N)).tolist()
    t0 = time.perf_counter()
    for k in range(n):
        loop.step(acts[k])
    slow = loop.B * N * n / (time.perf_counter() - t0)
    return fast, world_rate, slow


def bench_env(pool: ScenePool, B: int, steps: int, horizon: int, observations, variant: str = "base") -> float:
    """Env-steps/s of the torchrl env at batch ``B`` (``steps`` timed steps after a warm-up)."""
    from dtlab.envs import variants
    from dtlab.envs.targeting_env import DynamicTargetingEnv

    world = variants.get(variant).make_world(pool, B, variants.options(variant), horizon=horizon,
                                             observations=observations or None, seed=0)
    env = DynamicTargetingEnv(world, seed=0)
    g = torch.Generator().manual_seed(0)
    n = world.action_spec().n  # random actions (slew: random moves, with and without a sample)
    bank = [torch.randint(0, n, (B,), generator=g) for _ in range(8)]
    td = env.reset()
    for k in range(10):
        td["action"] = bank[k % 8]
        _, td = env.step_and_maybe_reset(td)
    t0 = time.perf_counter()
    for k in range(steps):
        td["action"] = bank[k % 8]
        _, td = env.step_and_maybe_reset(td)
    return B * steps / (time.perf_counter() - t0)


def bench_loop(pool: ScenePool, B: int, steps: int, horizon: int, budget: int, variant: str = "base") -> float:
    """Row-steps/s of the variant's plain-Python loop (:data:`LOOPS`; at most ``budget`` row-steps, at least one full step)."""
    cls = LOOPS[variant]
    env = cls(pool, B, horizon, Battery())
    n = max(1, min(steps, budget // B))
    rng = np.random.default_rng(0)
    acts = rng.integers(0, cls.n_actions, size=(n, B)).tolist()
    t0 = time.perf_counter()
    for k in range(n):
        env.step(acts[k])
    return B * n / (time.perf_counter() - t0)


#: the plain-Python loop of each single-satellite variant: the same rule, interpreted
LOOPS = {"base": LoopEnv, "slew": SlewLoopEnv}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--batch-sizes", default="1,64,4096,65536", help="comma-separated B values (default 1,64,4096,65536)")
    ap.add_argument("--steps", type=int, default=300, help="timed env steps per batch size (default 300)")
    ap.add_argument("--loop-budget", type=int, default=60_000, help="row-steps the Python loop runs per B (default 60000)")
    ap.add_argument("--scenario", default="cloud", choices=("cloud", "storm"))
    ap.add_argument("--quick", action="store_true", help="use the quick benchmark days instead of the full ones")
    ap.add_argument("--horizon", type=int, default=1000, help="train window length in steps (default 1000)")
    ap.add_argument("--observations", default=None, help="comma-separated observation keys (default: the variant's defaults)")
    ap.add_argument("--variant", default="base", choices=(*LOOPS, "constellation"),
                    help="which world (default base; constellation: B rows of N satellites, agent-steps/s)")
    ap.add_argument("--satellites", type=int, default=2, help="constellation: satellites per row (lags 0, 40, ...)")
    ap.add_argument("--threads", type=int, default=None, help="torch intra-op threads (default: torch's choice); "
                    "on a shared 2-core machine 1 thread is faster and steadier than 2")
    args = ap.parse_args(argv)
    if args.threads is not None:
        if args.threads < 1:
            print("bench_env: --threads must be >= 1", file=sys.stderr)
            return 2
        from dtlab.algos.threads import set_torch_threads

        set_torch_threads(args.threads)
    try:
        sizes = [int(x) for x in args.batch_sizes.split(",") if x]
        if not sizes or min(sizes) < 1 or args.steps < 1:
            raise ValueError("batch sizes and --steps must be positive")
        if args.observations is None:
            observations = None  # the variant's defaults (base: BASE_DEFAULT_OBSERVATIONS)
        else:
            observations = tuple(k for k in args.observations.split(",") if k)
        days, geometry = resolve_days(args.scenario, split="train", mode="train", quick=args.quick)
        pool = build_pool(days, "disk", geometry)
    except ValueError as exc:
        print(f"bench_env: {exc}", file=sys.stderr)
        return 2
    print(
        f"# env-steps/s, {args.scenario} training days ({pool.n_days} x {pool.max_len} steps{', quick' if args.quick else ''}), "
        f"horizon {args.horizon}, variant {args.variant}, observations {','.join(observations or ('default',))}, torch {torch.__version__}, "
        f"{torch.get_num_threads()} threads\n"
    )
    from dtlab.envs import variants

    if variants.get(args.variant).multi_agent:
        print(f"{args.satellites} satellites per row, same track, lags 0, 40, ...; crosslink; agent-steps/s\n")
        print("| B x N | torchrl multi-agent env (agent-steps/s) | its world alone | Python loop (agent-steps/s) | ratio (env) |")
        print("|---:|---:|---:|---:|---:|")
        for B in sizes:
            e, w, lp = bench_constellation(days, max(1, B // args.satellites), args.steps, args.horizon, args.loop_budget,
                                           args.satellites)
            print(f"| {B:,} | {e:,.0f} | {w:,.0f} | {lp:,.0f} | {e / lp:,.1f}x |", flush=True)
        return 0
    print("| B | torchrl env (steps/s) | Python loop (steps/s) | ratio |")
    print("|---:|---:|---:|---:|")
    for B in sizes:
        e = bench_env(pool, B, args.steps, args.horizon, observations, args.variant)
        lp = bench_loop(pool, B, args.steps, args.horizon, args.loop_budget, args.variant)
        ratio = e / lp
        print(f"| {B:,} | {e:,.0f} | {lp:,.0f} | {ratio:,.{1 if ratio >= 1 else 3}f}x |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
