"""``dtlab reproduce``: every method on the benchmark of both scenarios, tables beside the paper's.

For each scenario: generate (or read from the cache) the benchmark days; fit the ``*_tuned``
heuristics' thresholds on the training days; train each learned method on the training days with
model selection on the validation days (:func:`algos.trainer.fit`); evaluate every method on the
test days; write into one run folder the resolved config, per-day results, Table 2 and Table 3 in
Markdown beside the paper's numbers, a bar chart, and the ablation figures.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import yaml
from tqdm.auto import tqdm

from algos.heuristics import HEURISTIC_NAMES
from algos.registry import COORDINATED, method_names
from dtlab.config import ConfigError, ReproduceConfig
from dtlab.report import (
    bar_chart,
    comparison_markdown,
    table2_markdown,
    table3_markdown,
    variant_table_markdown,
    write_csv,
)
from dtlab.runner import evaluate_planner, make_planner, summarise
from envs.benchmark import Benchmark


def new_run_dir(out: str | Path | None, tag: str) -> Path:
    """A fresh run folder: ``out`` if given (must be empty or absent) else ``runs/<tag>-<time>``."""
    if out is None:
        out = Path("runs") / f"{tag}-{time.strftime('%Y%m%d-%H%M%S')}"
    out = Path(out)
    if out.exists() and any(out.iterdir()):
        raise ConfigError(f"output folder {out} is not empty; pass a new --out")
    out.mkdir(parents=True, exist_ok=True)
    return out


def check_methods(cfg: ReproduceConfig) -> None:
    """Refuse unknown methods and learned methods without a config, before any work starts."""
    known = method_names()
    for m in cfg.methods:
        base = m[: -len("_tuned")] if m.endswith("_tuned") else m
        if base not in known:
            raise ConfigError(f"{cfg.path}: unknown method {m!r}; known: {known}")
        if base in COORDINATED and not cfg.formations:
            raise ConfigError(f"{cfg.path}: method {m!r} belongs to the constellation variant (a config with formations)")
        if base not in ("dp", *HEURISTIC_NAMES, *COORDINATED) and base not in cfg.learned:
            raise ConfigError(f"{cfg.path}: learned method {m!r} has no entry under 'learned'")


def _train_learned(name: str, cfg: ReproduceConfig, bench: Benchmark, run_dir: Path, quick: bool, progress: bool):
    from algos.trainer import fit

    mcfg = dict(cfg.learned[name])
    model_dir = run_dir / "models" / f"{bench.spec.scenario}-{name}"
    out = fit(
        name,
        mcfg,
        bench.split("train"),
        bench.split("val"),
        model_dir,
        cfg.battery,
        seed=cfg.seed,
        progress=progress,
        quick=quick,
        variant=cfg.variant,
    )
    if name.startswith(("dqn", "ppo")):  # training curves of the collector-driven methods
        from dtlab.plots import plot_curves

        plot_curves(model_dir)
    return out


def reproduce(cfg: ReproduceConfig, out: str | Path | None = None, quick: bool = False, progress: bool = True, echo=print) -> Path:
    """Run the reproduction described by ``cfg``; returns the run folder."""
    check_methods(cfg)
    run_dir = new_run_dir(out, "reproduce-quick" if quick else "reproduce")
    (run_dir / "config.yaml").write_text(yaml.safe_dump({**cfg.resolved(), "quick": quick}, sort_keys=False))
    if cfg.formations:  # the constellation experiment
        from dtlab.formations import run_formations

        return run_formations(cfg, run_dir, quick, progress, echo)
    methods = list(cfg.methods)
    if cfg.tuned:
        methods += [f"{n}_tuned" for n in HEURISTIC_NAMES if n != "random" and f"{n}_tuned" not in methods]
    rows, summary, timings = [], {}, {}
    tasks = [(s, m) for s in cfg.scenarios for m in methods]
    bar = tqdm(total=len(tasks), desc="reproduce", disable=not progress)
    for scen in cfg.scenarios:
        bench = Benchmark(cfg.benchmark(scen, quick), progress=progress)
        test = bench.split("test")
        summary[scen] = {}
        for m in methods:
            bar.set_postfix_str(f"{scen}:{m}")
            t0 = time.perf_counter()
            if m == "dp" or m in HEURISTIC_NAMES or m.endswith("_tuned"):
                planner = make_planner(m, scen, cfg=cfg, variant=cfg.variant)
            else:
                planner, _model_path = _train_learned(m, cfg, bench, run_dir, quick, progress)
            results = evaluate_planner(planner, test, cfg.battery, cfg.variant)
            for r in results:
                r.method = m
                rows.append({"scenario": scen, **r.as_row()})
            summary[scen][m] = summarise(results)
            timings[f"{scen}:{m}"] = round(time.perf_counter() - t0, 3)
            bar.update(1)
    bar.close()
    write_csv(rows, run_dir / "results.csv")
    if cfg.variant is not None:
        return _variant_report(cfg, run_dir, summary, timings, methods, quick, progress, echo)
    t3 = table3_markdown(summary, methods)
    t2 = table2_markdown(summary, methods)
    (run_dir / "table3.md").write_text("# Table 3: percent of the DP optimum (test days)\n\n" + t3)
    (run_dir / "table2.md").write_text("# Table 2: percent of steps off / on each class (test days, pooled)\n\n" + t2)
    bar_chart(summary, methods, run_dir / "percent_of_optimum.png", "Percent of DP optimum" + (" (quick)" if quick else ""))
    (run_dir / "report.md").write_text(
        f"# dtlab reproduce{' (quick)' if quick else ''}\n\n## Table 3: percent of the DP optimum on test days\n\n{t3}\n"
        f"## Where and why we differ from the paper\n\n{comparison_markdown(summary, methods)}\n"
        f"## Table 2: percent of steps off / on each class (test days, pooled): ours (paper, difference)\n\n{t2}\n"
        "![percent of optimum](percent_of_optimum.png)\n"
    )
    (run_dir / "summary.json").write_text(json.dumps({"summary": summary, "seconds": timings}, indent=2))
    figs = run_ablations(cfg, run_dir, quick, progress)
    echo("\nTable 3 - percent of the DP optimum on test days (ours vs paper)\n")
    echo(t3)
    echo("Table 2 - percent of steps off / on each class on test days: ours (paper, difference)\n")
    echo(t2)
    for f in figs:
        echo(f"figure: {f}")
    echo(f"run folder: {run_dir}")
    return run_dir


def _variant_report(cfg: ReproduceConfig, run_dir: Path, summary: dict, timings: dict, methods: list[str], quick: bool,
                    progress: bool, echo) -> Path:
    """Tables and figures of a variant's reproduction (no paper columns: the paper has no variants)."""
    from algos.base import variant_name
    from dtlab.agility import run_agility

    name = variant_name(cfg.variant)
    opts = ", ".join(f"{k} {v}" for k, v in cfg.variant.__dict__.items())
    optimum = f"{name} DP optimum"
    table = variant_table_markdown(summary, methods, optimum)
    (run_dir / "table.md").write_text(f"# Percent of the {optimum} ({opts}; test days)\n\n" + table)
    bar_chart(summary, methods, run_dir / "percent_of_optimum.png",
              f"Percent of the {optimum} ({opts})" + (" (quick)" if quick else ""), paper=False,
              ylabel=f"percent of the {optimum} (test days)")
    figs = run_agility(cfg, run_dir, quick, progress) if cfg.agility else []
    agility = ""
    if figs:
        agility = (f"## Price of agility\n\n{(run_dir / 'agility.md').read_text()}\n"
                   "![price of agility](agility.png)\n")
    (run_dir / "report.md").write_text(
        f"# dtlab reproduce, {name} variant ({opts}){' (quick)' if quick else ''}\n\n"
        f"## Percent of the {optimum} on test days\n\n{table}\n![percent of optimum](percent_of_optimum.png)\n\n{agility}")
    (run_dir / "summary.json").write_text(json.dumps({"variant": name, "options": dict(cfg.variant.__dict__),
                                                      "summary": summary, "seconds": timings}, indent=2))
    echo(f"\nPercent of the {optimum} on test days ({opts})\n")
    echo(table)
    for f in figs:
        echo(f"figure: {f}")
    echo(f"run folder: {run_dir}")
    return run_dir


def run_ablations(cfg: ReproduceConfig, run_dir: Path, quick: bool, progress: bool) -> list[Path]:
    """Run the ablations named in ``cfg.ablations`` (Figures 5 and 6 ...); returns the figure paths."""
    if not cfg.ablations:
        return []
    from dtlab import ablations

    figs = []
    for name, acfg in cfg.ablations.items():
        fn = getattr(ablations, f"run_{name}", None)
        if fn is None:
            raise ConfigError(f"{cfg.path}: unknown ablation {name!r}")
        figs += fn(acfg, cfg, run_dir, quick=quick, progress=progress)
    return figs
