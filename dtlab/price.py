"""The price of a variant: its oracle's value as a percent of the base problem's, over a grid of options.

A reproduce config's ``price`` section (docs/variants.md)::

    price:
      title: Price of agility            # the figure's title
      grid: {rate: [1, 2], slew_cost: [0, 1, 2, 4]}   # one or two options of the config's variant
      days: 5                            # the first test days of each scenario (quick_days with --quick)
      quick_days: 2

becomes one ``optimum`` cell per scenario and grid point (the variant's oracle with those
options, :mod:`dtlab.cells`) and one per scenario for the base problem; the ratio per day is
written to ``price.csv``, its mean per grid point to ``price.md``, and ``price.png`` draws it (a
heat map over two options, a line over one). The slew reproduction's grid of rates and costs is
the *price of agility*; the eclipse reproduction's eclipse fractions the *price of eclipse*.
"""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np

from dtlab.cells import Cell, variant_section
from dtlab.envs.files import atomic_write_text
from dtlab.report import save_figure, write_csv


def _label(point: dict) -> str:
    return ",".join(f"{k}={v}" for k, v in point.items())


def grid_points(price: dict) -> list[dict]:
    """Every combination of the grid's option values, in order."""
    keys = list(price["grid"])
    return [dict(zip(keys, vals)) for vals in itertools.product(*(price["grid"][k] for k in keys))]


def price_cells(cfg, quick: bool = False) -> list[Cell]:
    """The ``optimum`` cells of a config's ``price`` section (module docstring)."""
    price = cfg.price
    n = price["quick_days"] if quick else price["days"]
    cells = []
    for scen in cfg.scenarios:
        cells.append(Cell(f"price-{scen}-base", scen, "dp", kind="optimum", days=n))
        for point in grid_points(price):
            opts = cfg.variant.replace(**point)
            cells.append(Cell(f"price-{scen}-{_label(point)}", scen, "dp", variant=variant_section(opts), kind="optimum",
                              days=n, tags=dict(point)))
    return cells


def price_rows(cfg, results: dict[str, dict]) -> list[dict]:
    """``price.csv``'s rows: per scenario, grid point and day, the variant's and the base optimum and their ratio."""
    rows = []
    for scen in cfg.scenarios:
        base = {r["day"]: r["optimum"] for r in results[f"price-{scen}-base"]["rows"]}
        for point in grid_points(cfg.price):
            for r in results[f"price-{scen}-{_label(point)}"]["rows"]:
                b = base[r["day"]]
                rows.append({"scenario": scen, "day": r["day"], **point, "optimum": r["optimum"], "base_optimum": b,
                             "ratio": r["optimum"] / b if b > 0 else 1.0})
    return rows


def price_markdown(rows: list[dict], keys: list[str], what: str) -> str:
    """Mean ratio (percent) per scenario: a table of the first key (rows) by the second (columns)."""
    out = []
    for scen in dict.fromkeys(r["scenario"] for r in rows):
        rs = [r for r in rows if r["scenario"] == scen]
        n_days = len({r["day"] for r in rs})
        out.append(f"**{scen}** ({what} optimum as percent of the base optimum, mean over {n_days} test days)\n")
        ys = sorted({r[keys[0]] for r in rs})
        xs = sorted({r[keys[1]] for r in rs}) if len(keys) > 1 else [None]
        head = f"{keys[0]} \\ {keys[1]}" if len(keys) > 1 else keys[0]
        out.append(f"| {head} | " + " | ".join("percent" if x is None else str(x) for x in xs) + " |")
        out.append("|---|" + "---:|" * len(xs))
        for y in ys:
            cells = [f"{100 * np.mean([r['ratio'] for r in rs if r[keys[0]] == y and (x is None or r[keys[1]] == x)]):.2f}"
                     for x in xs]
            out.append(f"| {y} | " + " | ".join(cells) + " |")
        out.append("")
    return "\n".join(out) + "\n"


def plot_price(rows: list[dict], keys: list[str], path: Path, title: str, what: str) -> Path:
    """One panel per scenario: a heat map of the mean ratio over two options, a line over one."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scens = list(dict.fromkeys(r["scenario"] for r in rows))
    fig, axes = plt.subplots(1, len(scens), figsize=(5 * len(scens), 4), squeeze=False)
    for ax, scen in zip(axes[0], scens):
        rs = [r for r in rows if r["scenario"] == scen]
        if len(keys) == 1:
            xs = sorted({r[keys[0]] for r in rs})
            ys = [100 * np.mean([r["ratio"] for r in rs if r[keys[0]] == x]) for x in xs]
            ax.plot(xs, ys, "-o")
            ax.set(xlabel=keys[0], ylabel=f"{what} optimum / base optimum (%)", title=scen)
            ax.grid(alpha=0.3)
            continue
        ys, xs = sorted({r[keys[0]] for r in rs}), sorted({r[keys[1]] for r in rs})
        M = np.array([[100 * np.mean([r["ratio"] for r in rs if r[keys[0]] == y and r[keys[1]] == x]) for x in xs]
                      for y in ys])
        im = ax.imshow(M, origin="lower", cmap="viridis", aspect="auto")
        for i in range(len(ys)):
            for j in range(len(xs)):
                ax.text(j, i, f"{M[i, j]:.1f}", ha="center", va="center", color="w" if M[i, j] < M.max() - 1 else "k",
                        fontsize=9)
        ax.set_xticks(range(len(xs)), [str(x) for x in xs])
        ax.set_yticks(range(len(ys)), [str(y) for y in ys])
        ax.set(xlabel=keys[1], ylabel=keys[0], title=scen)
        fig.colorbar(im, ax=ax, label=f"{what} optimum / base optimum (%)")
    fig.suptitle(title)
    fig.tight_layout()
    return save_figure(fig, path, 110)


def write_price(cfg, results: dict[str, dict], run_dir: Path) -> tuple[str, Path]:
    """Write ``price.csv``, ``price.md`` and ``price.png``; returns ``(price.md's text, the figure)``."""
    rows = price_rows(cfg, results)
    keys = list(cfg.price["grid"])
    what = cfg.variant.variant
    write_csv(rows, run_dir / "price.csv")
    md = price_markdown(rows, keys, what)
    atomic_write_text(run_dir / "price.md", md)
    fig = plot_price(rows, keys, run_dir / "price.png", cfg.price.get("title") or f"Price of {what}", what)
    return md, fig
