"""``dtlab bench``: speed of the hot paths, as ratios against baselines measured in the same run.

* DP oracle on one full day (86,400 x 101): numba tables and value-only kernels vs a plain
  vectorised-numpy DP (Python loop over t, numpy over SOC).
* Slew DP on one full day (86,400 x 101 x 45 cells, g = 9, rate 1, cost 1): the action-table
  kernel and the value-only (dilation) kernel vs a plain numpy slew DP (Python loop over t and
  moves, numpy over cells and SOC) on the same day.
* Per-step tables of one full day (numba) vs a vectorised-numpy region count of the primary disk.
* Synthetic generator for one full day.
* All five heuristics on all days of a benchmark split at once (numba, vectorised over days).

Timings are the best of several repeats after a warm-up (numba compiles outside timed regions).
This machine is shared and noisy: read the ratios, not the absolute numbers.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np


def best_of(fn, repeat: int = 3) -> float:
    """Minimum wall time of ``fn()`` over ``repeat`` runs, seconds."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def numpy_primary_counts(classes: np.ndarray, radius: int, track_col: int) -> np.ndarray:
    """Class counts in the primary disk per step with numpy only (baseline for the numba kernel)."""
    T, W = classes.shape
    out = np.zeros((T, 3), dtype=np.int64)
    onehot = np.stack([(classes == k) for k in range(3)], axis=-1).astype(np.int32)
    cum = np.concatenate([np.zeros((T, 1, 3), np.int32), np.cumsum(onehot, axis=1)], axis=1)
    for dt in range(-radius, radius + 1):
        h = int(np.floor(np.sqrt(radius * radius - dt * dt)))
        lo, hi = max(track_col - h, 0), min(track_col + h, W - 1)
        rows = np.arange(T) + dt
        ok = (rows >= 0) & (rows < T)
        out[ok] += cum[rows[ok], hi + 1] - cum[rows[ok], lo]
    return out


def run_bench(quick: bool = False, out: str | Path | None = None) -> str:
    """Run the benchmarks, print and return a Markdown report."""
    from dtlab.algos.dp import dp_numpy, dp_optimum, solve_dp
    from dtlab.algos.heuristics import default_rules, run_rule
    from dtlab.envs.battery import Battery
    from dtlab.envs.synthetic import DAY_STEPS, generate_scene
    from dtlab.envs.tables import compute_tables

    T = 20_000 if quick else DAY_STEPS
    rep = 2 if quick else 3
    battery = Battery()
    lines = [f"# dtlab bench ({'quick, ' if quick else ''}T = {T} steps, W = 201; the DP kernels run on one core)", "",
             "| what | time | baseline | ratio |", "|---|---:|---:|---:|"]

    generate_scene("cloud", T=500, seed=0)
    t_gen = best_of(lambda: generate_scene("cloud", T=T, seed=1), rep)
    scene = generate_scene("cloud", T=T, seed=1)
    compute_tables(scene.window(0, 300))  # compile
    t_tab = best_of(lambda: compute_tables(scene), rep)
    t_np_counts = best_of(lambda: numpy_primary_counts(scene.classes, 27, 100), 1)
    lines.append(f"| synthetic day (generator) | {t_gen * 1e3:.0f} ms | | |")
    lines.append(f"| per-step tables (all capabilities, both regions) | {t_tab * 1e3:.0f} ms | numpy primary-disk counts only: {t_np_counts * 1e3:.0f} ms | {t_np_counts / t_tab:.1f}x |")

    tables = compute_tables(scene)
    best = tables.best_reward("disk")
    solve_dp(best[:100], battery)
    dp_optimum(best[:100], battery)
    t_dp = best_of(lambda: solve_dp(best, battery), 10)
    t_dpv = best_of(lambda: dp_optimum(best, battery), 10)
    t_np = best_of(lambda: dp_numpy(best, battery), 1 if not quick else 2)
    lines.append(f"| DP oracle, value + action tables (T x 101) | {t_dp * 1e3:.1f} ms | numpy DP: {t_np * 1e3:.0f} ms | {t_np / t_dp:.0f}x |")
    lines.append(f"| DP oracle, optimum only | {t_dpv * 1e3:.1f} ms | numpy DP: {t_np * 1e3:.0f} ms | {t_np / t_dpv:.0f}x |")

    from dtlab.algos.base import DayInput
    from dtlab.algos.dp import slew_dp_numpy, slew_dp_optimum, solve_slew_dp
    from dtlab.algos.variants.slew.days import cell_rewards
    from dtlab.envs.variants.slew import SlewGeometry, SlewOptions

    sg = SlewGeometry(SlewOptions(9, 1, 1))
    R = cell_rewards(DayInput(tables, battery, 0, scene, "bench", sg.slew))
    solve_slew_dp(R[:200], sg, battery)
    slew_dp_optimum(R[:200], sg, battery)
    t_sdp = best_of(lambda: solve_slew_dp(R, sg, battery), 1 if not quick else 2)
    t_sdv = best_of(lambda: slew_dp_optimum(R, sg, battery), 2)
    t_snp = best_of(lambda: slew_dp_numpy(R, sg, battery), 1)
    lines.append(f"| slew DP (g 9, rate 1, cost 1), action table (T x 101 x 45) | {t_sdp:.2f} s | numpy slew DP: {t_snp:.1f} s | {t_snp / t_sdp:.0f}x |")
    lines.append(f"| slew DP, optimum only | {t_sdv:.2f} s | numpy slew DP: {t_snp:.1f} s | {t_snp / t_sdv:.0f}x |")

    from dtlab.algos.mpc import MPCPlanner, window_action_numpy

    g = np.linspace(0.0, 330.0, battery.n_soc)  # a value of charge of the fitted size (about 0.2 x the mean DP's)
    mpc = MPCPlanner(g, 73, battery)
    day_in = DayInput(tables, battery, 0, None, "bench")
    mpc.play(DayInput(compute_tables(scene.window(0, 300)), battery, 0, None, "w"))
    t_mpc = best_of(lambda: mpc.play(day_in), 2)
    rew = np.where(best > 0, best, -1).astype(np.float64)
    n_np = 300
    t_mnp = best_of(lambda: [window_action_numpy(rew, t, 73, 60, g, battery) for t in range(n_np)], 1) / n_np
    lines.append(f"| MPC (73-step window DP every step), one decision | {t_mpc / T * 1e6:.1f} µs | numpy window DP: "
                 f"{t_mnp * 1e6:.0f} µs | {t_mnp / (t_mpc / T):.0f}x |")

    from dtlab.algos.variants.slew import mpc as slew_mpc

    sgv = np.cumsum(np.full((sg.n_cells, battery.n_soc), 0.5), axis=1)  # a value of cell and charge of the fitted size
    n_s = min(T, 3000)
    sday_n = DayInput(compute_tables(scene.window(0, n_s)), battery, 0, scene.window(0, n_s), "bench", sg.slew)
    cells = []
    for block in (1, 16):
        p = slew_mpc.SlewMPCPlanner(sgv, 73, battery, sg.slew, block=block)
        p.play(DayInput(compute_tables(scene.window(0, 300)), battery, 0, scene.window(0, 300), "w", sg.slew))
        cells.append(best_of(lambda: p.play(sday_n), 1) / n_s)
    Rq, gq = p.fixed_point(R)
    n_np = 20
    t_snp1 = best_of(lambda: [slew_mpc.window_action_numpy(Rq, t, 73, 60, sg.center, gq, sg, battery)
                              for t in range(n_np)], 1) / n_np
    lines.append(f"| slew MPC (73-step slew DP every step), one decision | {cells[0] * 1e3:.2f} ms | numpy window slew DP: "
                 f"{t_snp1 * 1e3:.0f} ms | {t_snp1 / cells[0]:.0f}x |")
    lines.append(f"| slew MPC, window end in blocks of 16 (one pass per 16 decisions), mean decision | "
                 f"{cells[1] * 1e3:.2f} ms | numpy window slew DP: {t_snp1 * 1e3:.0f} ms | {t_snp1 / cells[1]:.0f}x |")

    days = [tables] + [compute_tables(generate_scene("cloud", T=T, seed=s)) for s in range(2, 2 + (2 if quick else 9))]
    rules = list(default_rules().values())
    for r in rules:
        run_rule(r, days[:1], battery)
    t_h = best_of(lambda: [run_rule(r, days, battery) for r in rules], rep)
    lines.append(f"| 5 heuristics x {len(days)} days | {t_h * 1e3:.0f} ms | | {len(rules) * len(days) * T / t_h / 1e6:.0f} M steps/s |")
    report = "\n".join(lines) + "\n"
    print(report)
    if out:
        from dtlab.envs.files import atomic_write_text

        atomic_write_text(out, report)
    return report


def bench_export_command(folder: str, steps: int, out: str | Path | None = None) -> int:
    """``dtlab bench --export DIR``: per-decision latency of an export (docs/export.md) on the first
    quick cloud test day, beside the Python planner's ``act`` on one row measured in the same run."""
    from dtlab.algos.export import bench_export
    from dtlab.config import load_reproduce
    from dtlab.envs.benchmark import Benchmark

    if steps < 10:
        raise ValueError(f"--steps must be >= 10, got {steps}")
    cfg = load_reproduce()
    day = Benchmark(cfg.benchmark("cloud", True), progress=False).split("test")[0]
    r = bench_export(folder, day, cfg.battery, steps=steps)
    lines = [f"# dtlab bench --export {folder} ({r['method']}, {r['runtime']}; one core, batch 1, {r['steps']} decisions)", "",
             "| part | median (µs) | p99 (µs) |", "|---|---:|---:|",
             f"| decision: features + policy | {r['decision_median_us']:.1f} | {r['decision_p99_us']:.1f} |",
             f"| extractor step (the lookahead image in) | {r['step_median_us']:.1f} | |",
             f"| inputs + policy (features, mask, network or table, action) | {r['policy_median_us']:.1f} | |"]
    if "compiled_decision_median_us" in r:
        lines += [f"| decision, compiled extractor (numba): features + policy | {r['compiled_decision_median_us']:.1f} "
                  f"| {r['compiled_decision_p99_us']:.1f} |",
                  f"| extractor step, compiled | {r['compiled_step_median_us']:.1f} | |",
                  f"| inputs + policy, compiled extractor | {r['compiled_policy_median_us']:.1f} | |"]
    lines += [f"| baseline: the Python planner's act, one row | {r['planner_act_median_us']:.1f} | |",
              "", f"decision / baseline = {r['decision_median_us'] / max(r['planner_act_median_us'], 1e-9):.2f}"]
    text = "\n".join(lines)
    print(text)
    if out is not None:
        from dtlab.envs.files import atomic_write_text

        atomic_write_text(Path(out), text + "\n")
    return 0
