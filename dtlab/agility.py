"""The price of agility: slew DP optimum / base DP optimum over a grid of slew rates and costs.

For each scenario, on the first ``days`` test days of the benchmark, the exact slew optimum
(:func:`dtlab.algos.dp.slew_dp_optimum`) at every ``(rate, cost)`` of the grid is divided by the base
DP optimum of the same day (the free-pointing primary of the paper). Writes ``agility.csv`` (one
row per scenario, day and grid point), ``agility.md`` (the mean ratio per grid point) and
``agility.png`` (one heat map per scenario). See docs/slew.md.
"""

from __future__ import annotations

import multiprocessing
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from dtlab.report import save_figure
from dtlab.envs.files import atomic_write_text


def _day_ratios(task):
    """Worker: ``[(rate, cost, slew optimum, base optimum), ...]`` of one day over the grid."""
    (index, name, scene_path, tables_path), battery, slew, rates, costs = task
    from dtlab.algos.base import DayInput
    from dtlab.algos.dp import slew_dp_optimum
    from dtlab.algos.evaluate import day_optimum
    from dtlab.algos.variants.slew.days import cell_rewards, slew_geometry
    from dtlab.envs.scene import load_scene
    from dtlab.envs.tables import SceneTables

    tables, scene = SceneTables.load(tables_path), load_scene(scene_path)
    opt = day_optimum(DayInput(tables, battery, index, None, name))
    di = DayInput(tables, battery, index, scene, name, slew)
    R = cell_rewards(di)
    out = []
    for rate in rates:
        for cost in costs:
            sg = slew_geometry(slew.replace(rate=int(rate), slew_cost=int(cost)))
            out.append((int(rate), int(cost), slew_dp_optimum(R, sg, battery).optimum(), opt))
    return name, out


def agility_rows(cfg, quick: bool = False, progress: bool = False, workers: int = 2) -> list[dict]:
    """The rows of ``agility.csv`` for a reproduce config with an ``agility`` section."""
    from dtlab.envs.benchmark import Benchmark

    grid = cfg.agility
    n = grid["quick_days"] if quick else grid["days"]
    tasks, scen_of = [], []
    for scen in cfg.scenarios:
        days = Benchmark(cfg.benchmark(scen, quick)).split("test")[:n]
        for d in days:
            d.verify()  # the workers read the files directly: check them against the cache manifest first
            tasks.append(((d.index, d.name, d.scene_path, d.tables_path), cfg.battery, cfg.variant, grid["rates"],
                          grid["costs"]))
            scen_of.append(scen)
    rows = []
    bar = tqdm(total=len(tasks), desc="price of agility", disable=not progress, leave=False)
    if workers > 1 and len(tasks) > 1:
        # spawned workers: forking a process whose numba / torch threads are running is unsafe
        with ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn")) as pool:
            results = []
            for r in pool.map(_day_ratios, tasks):
                results.append(r)
                bar.update(1)
    else:
        results = []
        for t in tasks:
            results.append(_day_ratios(t))
            bar.update(1)
    bar.close()
    for scen, (name, vals) in zip(scen_of, results):
        for rate, cost, slew_opt, base_opt in vals:
            rows.append({"scenario": scen, "day": name, "rate": rate, "cost": cost, "slew_optimum": slew_opt,
                         "base_optimum": base_opt, "ratio": slew_opt / base_opt if base_opt > 0 else 1.0})
    return rows


def agility_markdown(rows: list[dict]) -> str:
    """Mean ratio (percent) per scenario, cost (rows) and rate (columns)."""
    out = []
    for scen in dict.fromkeys(r["scenario"] for r in rows):
        rs = [r for r in rows if r["scenario"] == scen]
        rates = sorted({r["rate"] for r in rs})
        costs = sorted({r["cost"] for r in rs})
        n_days = len({r["day"] for r in rs})
        out.append(f"**{scen}** (slew optimum as percent of the base optimum, mean over {n_days} test days)\n")
        out.append("| cost \\ rate | " + " | ".join(str(w) for w in rates) + " |")
        out.append("|---|" + "---:|" * len(rates))
        for c in costs:
            cells = [f"{100 * np.mean([r['ratio'] for r in rs if r['rate'] == w and r['cost'] == c]):.2f}" for w in rates]
            out.append(f"| {c} | " + " | ".join(cells) + " |")
        out.append("")
    return "\n".join(out) + "\n"


def plot_agility(rows: list[dict], path: Path, title: str = "") -> Path:
    """One heat map per scenario: mean ratio over cost (y) and rate (x)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scens = list(dict.fromkeys(r["scenario"] for r in rows))
    fig, axes = plt.subplots(1, len(scens), figsize=(5 * len(scens), 4), squeeze=False)
    for ax, scen in zip(axes[0], scens):
        rs = [r for r in rows if r["scenario"] == scen]
        rates = sorted({r["rate"] for r in rs})
        costs = sorted({r["cost"] for r in rs})
        M = np.array([[100 * np.mean([r["ratio"] for r in rs if r["rate"] == w and r["cost"] == c]) for w in rates]
                      for c in costs])
        im = ax.imshow(M, origin="lower", cmap="viridis", aspect="auto")
        for i in range(len(costs)):
            for j in range(len(rates)):
                ax.text(j, i, f"{M[i, j]:.1f}", ha="center", va="center", color="w" if M[i, j] < M.max() - 1 else "k",
                        fontsize=9)
        ax.set_xticks(range(len(rates)), [str(w) for w in rates])
        ax.set_yticks(range(len(costs)), [str(c) for c in costs])
        ax.set(xlabel="slew rate (cells per step)", ylabel="slew cost (% SOC per cell)", title=scen)
        fig.colorbar(im, ax=ax, label="slew optimum / base optimum (%)")
    fig.suptitle(title or "Price of agility")
    fig.tight_layout()
    return save_figure(fig, path, 110)


def run_agility(cfg, run_dir: Path, quick: bool = False, progress: bool = False) -> list[Path]:
    """Write ``agility.csv``, ``agility.md`` and ``agility.png`` into ``run_dir``; returns the figure path."""
    from dtlab.report import write_csv

    rows = agility_rows(cfg, quick, progress)
    write_csv(rows, run_dir / "agility.csv")
    atomic_write_text(run_dir / "agility.md", agility_markdown(rows))
    return [plot_agility(rows, run_dir / "agility.png", f"Price of agility (cell {cfg.variant.cell} px)")]
