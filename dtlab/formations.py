"""The constellation experiment: formations x crosslink x scenario, every method against the oracle bounds.

Cells (:mod:`dtlab.cells`): for each formation of the config, each crosslink setting and each
scenario, every method plays the test days (a multi-agent method is trained on the training
days and selected on the validation days of that setting; a single-satellite model is trained
once per scenario in the base problem and flown by every satellite). Writes into the run folder ``results.csv`` (one row per setting,
method and day), ``table.md`` (percent of the upper bound, mean ± sd over days, the lower bound
beside it; then percent of the lower bound), ``value.png`` and ``value.md`` (the value of coordination: coordinated minus
independent; and of crosslink: on minus off), ``summary.json`` and ``report.md``. See
docs/constellation.md.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from dtlab.algos.registry import get_method
from dtlab.algos.variants.constellation import COORDINATED
from dtlab.cells import Cell, run_cells, variant_section
from dtlab.report import display, save_figure, write_csv
from dtlab.runs import STATUS_LINE
from dtlab.envs.benchmark import Benchmark
from dtlab.envs.files import atomic_write_text

def _needs_crosslink(method: str) -> bool:
    return method in COORDINATED


def setting_key(scen: str, formation: str, crosslink: bool) -> str:
    """``cloud/pair_lag40/crosslink``: one column of the formations table."""
    return f"{scen}/{formation}/{'crosslink' if crosslink else 'no-crosslink'}"


def formation_cells(cfg) -> list[Cell]:
    """The experiment's cells: per scenario, each single-satellite learned method trained once in the
    base problem (a ``train`` cell every satellite's planner comes from), then every method in every
    formation and crosslink setting (a multi-agent method trained in that formation).

    A learned method whose training depends on its seed gets one cell per seed (``cfg.seeds`` of
    them, from ``cfg.seed``); the first seed's keys carry no suffix, the others ``-seed<k>``."""
    from dtlab.reproduce import method_seeds

    def seeds_of(m: str) -> list[int]:
        return method_seeds(cfg, m, cfg.seeds) if m in cfg.learned else [cfg.seed]

    def tag(k: int) -> str:
        return "" if k == cfg.seed else f"-seed{k}"

    cells = []
    for scen in cfg.scenarios:
        for m in cfg.methods:
            if m in cfg.learned and not get_method(m).multi_agent:
                cells += [Cell(f"{scen}-{m}{tag(k)}", scen, m, k, kind="train") for k in seeds_of(m)]
        for f in cfg.formations:
            for xl in cfg.crosslinks:
                c = cfg.formations[f].replace(crosslink=xl)
                key = setting_key(scen, f, xl)
                # the bounds of the test days, computed once per setting: by the dp row when there is one
                oracle = f"{key}:dp" if "dp" in cfg.methods else f"oracle-{key}"
                if "dp" not in cfg.methods:
                    cells.append(Cell(oracle, scen, "dp", cfg.seed, variant_section(c), kind="optimum"))
                for m in cfg.methods:
                    if _needs_crosslink(m) and not xl:
                        continue
                    single = m in cfg.learned and not get_method(m).multi_agent
                    for k in seeds_of(m):
                        cells.append(Cell(f"{key}:{m}{tag(k)}", scen, m, k, variant_section(c),
                                          model_of=f"{scen}-{m}{tag(k)}" if single else None,
                                          oracle=oracle if m != "dp" else None, tags={"formation": f, "crosslink": xl}))
    return cells


def run_formations(cfg, run_dir: Path, quick: bool = False, progress: bool = True, echo=print, workers: int | None = None,
                   started: dict | None = None) -> Path:
    """Run the experiment of a reproduce config with ``formations`` (module docstring)."""
    from dtlab.cells import raise_failed
    from dtlab.provenance import provenance_line, write_provenance

    for scen in cfg.scenarios:  # generate missing days once, before the workers read them
        Benchmark(cfg.benchmark(scen, quick), progress=progress)
    cells = formation_cells(cfg)
    results = run_cells(cfg, cells, run_dir, quick, "local", workers, progress=progress, desc="constellation")
    raise_failed(results, run_dir)
    rows, seconds = [], {}
    for c in cells:
        if c.kind != "evaluate":
            continue
        res = results[c.key]
        rows += res["rows"]
        seconds[c.key] = res["seconds"]
    write_csv(rows, run_dir / "results.csv")
    prov = write_provenance(run_dir, started)
    return write_formation_tables(cfg, run_dir, rows, seconds, provenance_line(prov), quick, echo)


def _setting_of(row: dict) -> str:
    xl = row["crosslink"]
    return setting_key(row["scenario"], row["formation"], xl if isinstance(xl, bool) else str(xl) == "True")


def formation_summary(rows: list[dict]) -> dict:
    """Per setting and method: percent of the upper bound (``pct_mean``, ``pct_std``: sd over days),
    of the lower bound (``low_mean``, ``low_std``), the lower bound as percent of the upper
    (``lower_pct_mean``) and the days, from ``results.csv``'s rows (in their order).

    A method trained with several seeds: the means are over seeds of the means over days, the sds
    over days are averaged over seeds, and ``seeds``, ``per_seed`` / ``per_seed_low`` (each seed's
    mean percent of the upper / lower bound) and ``seed_std`` / ``seed_std_low`` (their sd) are added."""
    groups: dict = {}
    for r in rows:
        seed = int(float(r["seed"])) if r.get("seed") not in (None, "") else 0
        groups.setdefault(_setting_of(r), {}).setdefault(r["method"], {}).setdefault(seed, []).append(r)
    summary: dict = {}
    for key, by_method in groups.items():
        for m, by_seed in by_method.items():
            per = [_day_stats(by_seed[k]) for k in sorted(by_seed)]
            out = {k: float(np.mean([p[k] for p in per])) for k in ("pct_mean", "pct_std", "low_mean", "low_std",
                                                                       "lower_pct_mean")}
            out["days"] = per[0]["days"]
            if len(per) > 1:
                out.update(seeds=len(per), seed_list=sorted(by_seed),
                           per_seed=[p["pct_mean"] for p in per], per_seed_low=[p["low_mean"] for p in per],
                           seed_std=_sd([p["pct_mean"] for p in per]), seed_std_low=_sd([p["low_mean"] for p in per]))
            summary.setdefault(key, {})[m] = out
    return summary


def _sd(a) -> float:
    """The sample standard deviation (0 for a single value)."""
    return float(np.std(a, ddof=1)) if len(a) > 1 else 0.0


def _day_stats(rs: list[dict]) -> dict:
    """One run's rows (one setting, method and seed): its means and sds over the days."""
    pct = np.array([float(r["percent_of_optimum"]) for r in rs])
    up, lo = (np.array([float(r[k]) for r in rs]) for k in ("dp_optimum", "lower_bound"))
    low_pct = np.array([float(r["percent_of_lower"]) if r.get("percent_of_lower") not in (None, "") else
                        100.0 * float(r["total_reward"]) / b if b > 0 else 100.0 for r, b in zip(rs, lo)])
    low = np.where(up > 0, 100.0 * lo / np.where(up > 0, up, 1.0), 100.0)
    return {"pct_mean": float(pct.mean()), "pct_std": _sd(pct), "low_mean": float(low_pct.mean()),
            "low_std": _sd(low_pct), "lower_pct_mean": float(low.mean()), "days": len(pct)}


def write_formation_tables(cfg, run_dir: Path, rows: list[dict], seconds: dict, provenance: str, quick: bool = False,
                           echo=print) -> Path:
    """``table.md``, ``value.md`` / ``value.png``, ``summary.json`` and ``report.md`` of a formations run
    from its rows (``results.csv``), ``seconds`` per cell and the provenance line."""
    summary = formation_summary(rows)
    table = formations_table(summary, cfg)
    lower = lower_bound_table(summary, cfg)
    per_seed = seeds_table(summary, cfg)
    seeds_md = f"## Per seed\n\n{per_seed}\n" if per_seed else ""  # (only when a method ran with several seeds)
    atomic_write_text(run_dir / "table.md", "# Constellation: percent of the upper bound (test days)\n\n" + table
                      + "\n## Percent of the lower bound\n\n" + lower + (f"\n{seeds_md}" if seeds_md else ""))
    value_md, fig = value_figure(summary, cfg, run_dir / "value.png")
    atomic_write_text(run_dir / "value.md", value_md)
    atomic_write_text(run_dir / "summary.json", json.dumps({"summary": summary, "seconds": seconds, "formations": {
        k: v.as_dict() for k, v in cfg.formations.items()}}, indent=2, default=list))
    atomic_write_text(run_dir / "report.md", f"# dtlab reproduce, constellation{' (quick)' if quick else ''}\n\n"
                                             f"{STATUS_LINE}\n\n{provenance}\n\n{table}\n"
                                             f"## Percent of the lower bound\n\n{lower}\n"
                                             f"{seeds_md}"
                                             f"## The value of coordination and of crosslink\n\n{value_md}\n![value](value.png)\n")
    echo(table)
    echo(lower)
    echo(value_md)
    echo(f"figure: {fig}")
    echo(f"run folder: {run_dir}")
    return run_dir


def formations_table(summary: dict, cfg) -> str:
    """One table per scenario: methods (rows) x settings (columns), % of the upper bound ± sd over days."""
    out = []
    for scen in cfg.scenarios:
        keys = [k for k in summary if k.startswith(scen + "/")]
        head = "| Method | " + " | ".join(k.split("/", 1)[1] for k in keys) + " |"
        lines = [f"**{scen}**", "", head, "|---|" + "---:|" * len(keys)]
        for m in cfg.methods:
            cells = []
            for k in keys:
                r = summary[k].get(m)
                cells.append("–" if r is None else f"{r['pct_mean']:.2f} ± {r['pct_std']:.2f}")
            lines.append(f"| {display(m)} | " + " | ".join(cells) + " |")
        lows, gaps = [], []
        for k in keys:
            any_r = next(iter(summary[k].values()), None)
            lows.append("–" if any_r is None else f"{any_r['lower_pct_mean']:.2f}")
            gaps.append("–" if any_r is None else f"{100.0 - any_r['lower_pct_mean']:.2f}")
        lines.append("| *lower bound (oracle)* | " + " | ".join(lows) + " |")
        lines.append("| *gap (upper − lower)* | " + " | ".join(gaps) + " |")
        out.append("\n".join(lines))
    seeded = any(r.get("seeds", 1) > 1 for by_method in summary.values() for r in by_method.values())
    over_seeds = (" A method trained with several seeds: the mean over its seeds, the sd over days averaged over "
                  "them (each seed below, \"Per seed\")." if seeded else "")
    return ("\n\n".join(out) + "\n\nPercent of the upper bound (the least of the sum of each satellite's single-satellite DP "
            "optimum, the pair bound over satellites on one track, with the crosslink the owner bound over three or "
            "more on one track and, without it, the per-pixel dual), "
            "mean ± sd over test days; the oracle's lower bound (its best replayed joint plan) beside it, and the gap "
            "between the bounds (points of the upper bound: the true optimum lies in it). Coordinated heuristics need "
            "the crosslink (–)." + over_seeds + "\n")


def lower_bound_table(summary: dict, cfg) -> str:
    """One table per scenario: methods x settings, % of the lower bound (the best replayed joint
    plan, which the oracle row plays) ± sd over days."""
    out = []
    for scen in cfg.scenarios:
        keys = [k for k in summary if k.startswith(scen + "/")]
        lines = [f"**{scen}**", "", "| Method | " + " | ".join(k.split("/", 1)[1] for k in keys) + " |",
                 "|---|" + "---:|" * len(keys)]
        for m in cfg.methods:
            cells = ["–" if summary[k].get(m) is None else f"{summary[k][m]['low_mean']:.2f} ± {summary[k][m]['low_std']:.2f}"
                     for k in keys]
            lines.append(f"| {display(m)} | " + " | ".join(cells) + " |")
        out.append("\n".join(lines))
    return ("\n\n".join(out) + "\n\nPercent of the lower bound (the oracle's best replayed joint plan, what the "
            "Oracle row plays), mean ± sd over test days: a planner above 100 beat every joint plan the oracle found. "
            "The true optimum lies between the two bounds, so a planner's share of it is at least its percent of the "
            "upper bound and at most its percent of the lower.\n")


def seeds_table(summary: dict, cfg) -> str:
    """Per scenario, each method trained with several seeds: each seed's mean percent of the lower
    bound over the test days and their sd, per setting (``""`` when every method ran once)."""
    out = []
    for scen in cfg.scenarios:
        keys = [k for k in summary if k.startswith(scen + "/")]
        methods = [m for m in cfg.methods if any(summary[k].get(m, {}).get("seeds", 1) > 1 for k in keys)]
        if not methods:
            continue
        lines = [f"**{scen}**", "", "| Method | " + " | ".join(k.split("/", 1)[1] for k in keys) + " |",
                 "|---|" + "---:|" * len(keys)]
        for m in methods:
            cells = []
            for k in keys:
                r = summary[k].get(m)
                cells.append("–" if r is None else " / ".join(f"{v:.2f}" for v in r.get("per_seed_low", [r["low_mean"]]))
                             + (f" (sd {r['seed_std_low']:.2f})" if r.get("seeds", 1) > 1 else ""))
            lines.append(f"| {display(m)} | " + " | ".join(cells) + " |")
        out.append("\n".join(lines))
    if not out:
        return ""
    return ("\n\n".join(out) + "\n\nPercent of the lower bound per training seed (mean over test days; seeds "
            f"{cfg.seed}, {cfg.seed + 1}, ...) and the sd over seeds. The tables above average over the seeds.\n")


def value_figure(summary: dict, cfg, path: Path) -> tuple[str, Path]:
    """The value of coordination (``*_coord`` - independent, MAPPO - IPPO) and of crosslink (on - off)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    coord_pairs = [(f"{m}_coord", m) for m in ("greedy_radar", "greedy_window") if f"{m}_coord" in cfg.methods and m in cfg.methods]
    if "mappo" in cfg.methods and "ippo" in cfg.methods:
        coord_pairs.append(("mappo", "ippo"))
    xl_methods = [m for m in cfg.methods if not _needs_crosslink(m)]
    lines = ["| scenario / formation | " + " | ".join(f"{display(a)} − {display(b)}" for a, b in coord_pairs)
             + " | " + " | ".join(f"crosslink: {display(m)}" for m in xl_methods) + " |",
             "|---|" + "---:|" * (len(coord_pairs) + len(xl_methods))]
    labels, coord_vals, xl_vals = [], [], []
    for scen in cfg.scenarios:
        for f in cfg.formations:
            on = summary.get(f"{scen}/{f}/crosslink", {})
            off = summary.get(f"{scen}/{f}/no-crosslink", {})
            cv = [on[a]["pct_mean"] - on[b]["pct_mean"] if a in on and b in on else np.nan for a, b in coord_pairs]
            xv = [on[m]["pct_mean"] - off[m]["pct_mean"] if m in on and m in off else np.nan for m in xl_methods]
            labels.append(f"{scen}\n{f}")
            coord_vals.append(cv)
            xl_vals.append(xv)
            lines.append(f"| {scen} / {f} | " + " | ".join("–" if np.isnan(v) else f"{v:+.2f}" for v in cv) + " | "
                         + " | ".join("–" if np.isnan(v) else f"{v:+.2f}" for v in xv) + " |")
    fig, axes = plt.subplots(1, 2, figsize=(13, 4.2))
    x = np.arange(len(labels))
    for ax, vals, names, title in ((axes[0], coord_vals, [f"{display(a)} − {display(b)}" for a, b in coord_pairs],
                                    "value of coordination (crosslink on)"),
                                   (axes[1], xl_vals, [display(m) for m in xl_methods], "value of crosslink (on − off)")):
        V = np.array(vals, dtype=float).reshape(len(labels), -1)
        w = 0.8 / max(1, V.shape[1])
        for j in range(V.shape[1]):
            ax.bar(x + (j - (V.shape[1] - 1) / 2) * w, np.nan_to_num(V[:, j]), w, label=names[j])
        ax.axhline(0, color="k", lw=0.8)
        ax.set_xticks(x, labels, fontsize=8)
        ax.set_ylabel("points of the upper bound")
        ax.set_title(title)
        ax.legend(fontsize=7)
        ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    save_figure(fig, path, 110)
    md = "\n".join(lines) + "\n\nDifferences in points of the upper bound (mean over test days).\n"
    return md, path
