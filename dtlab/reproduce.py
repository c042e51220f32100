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
from dtlab.runs import STATUS_LINE, Parts, check_resume, claim_run_dir, run_status
from envs.benchmark import Benchmark
from envs.files import atomic_write_text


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


def _train_learned(name: str, cfg: ReproduceConfig, bench: Benchmark, run_dir: Path, quick: bool, progress: bool,
                   train_days=None):
    from algos.trainer import fit

    mcfg = dict(cfg.learned[name])
    model_dir = run_dir / "models" / f"{bench.spec.scenario}-{name}"
    out = fit(
        name,
        mcfg,
        bench.split("train") if train_days is None else train_days,
        bench.split("val"),
        model_dir,
        cfg.battery,
        seed=cfg.seed,
        progress=progress,
        quick=quick,
        variant=cfg.variant,
        resume=(model_dir / "checkpoint.pt").exists(),  # an interrupted reproduction continues its training
    )
    if name.startswith(("dqn", "ppo")):  # training curves of the collector-driven methods
        from dtlab.plots import plot_curves

        plot_curves(model_dir)
    return out


def open_run(cfg: ReproduceConfig, out: str | Path | None, quick: bool, resume: bool, extra: dict | None = None) -> Path:
    """The run folder of a reproduction: a new one (its ``config.yaml`` written), or with ``resume``
    the folder of an interrupted one whose ``config.yaml`` matches ``cfg`` (else ``ConfigError``)."""
    run_dir = claim_run_dir(out, "reproduce-quick" if quick else "reproduce", resume=resume)
    record = json.loads(json.dumps({**cfg.resolved(), "quick": quick, **(extra or {})}, default=str))
    cfg_path = run_dir / "config.yaml"
    if resume:
        try:
            old = yaml.safe_load(cfg_path.read_text())
        except (OSError, yaml.YAMLError):
            raise ConfigError(f"--resume: {run_dir} has no readable config.yaml (not a reproduce run folder)") from None
        check_resume(old, record, cfg_path)
    else:
        atomic_write_text(cfg_path, yaml.safe_dump(record, sort_keys=False))
    return run_dir


def scene_days(paths, geometry) -> dict[str, list]:
    """Scene files as ``(Scene, SceneTables)`` days grouped by scenario (``ConfigError`` for none)."""
    from envs.scene import load_scene
    from envs.tables import compute_tables

    out: dict[str, list] = {}
    for p in paths:
        sc = load_scene(p)
        out.setdefault(sc.scenario, []).append((sc, compute_tables(sc, geometry)))
    return out


def reproduce(cfg: ReproduceConfig, out: str | Path | None = None, quick: bool = False, progress: bool = True, echo=print,
              resume: bool = False, scenes: list | None = None, train_scenes: list | None = None) -> Path:
    """Run the reproduction described by ``cfg``; returns the run folder.

    Every finished (scenario, method) result and ablation is kept under ``<run>/parts``, and the
    tables, ``summary.json`` and ``report.md`` are written only once everything has run, followed
    by ``status.json`` = ``complete``. ``resume=True`` finishes an interrupted run in ``out``.
    ``scenes`` (scene files, e.g. imported ones) replace the benchmark's test days, for the
    scenarios they hold; learned methods train on the benchmark's training days, or on
    ``train_scenes``, and are selected on its validation days.
    """
    check_methods(cfg)
    tests = trains = None
    extra = {}
    if scenes:
        if cfg.formations or cfg.variant is not None:
            raise ConfigError("--scenes runs the base problem's methods (configs/reproduce.yaml)")
        tests = scene_days(scenes, cfg.geometry)
        trains = scene_days(train_scenes, cfg.geometry) if train_scenes else None
        cfg.scenarios = [s for s in cfg.scenarios if s in tests]
        cfg.ablations = {}
        extra = {"scenes": [str(Path(p).resolve()) for p in scenes],
                 "train_scenes": [str(Path(p).resolve()) for p in train_scenes or []]}
    elif train_scenes:
        raise ConfigError("--train-scenes needs --scenes")
    run_dir = open_run(cfg, out, quick, resume, extra)
    with run_status(run_dir, "reproduce", resume=resume):
        if cfg.formations:  # the constellation experiment
            from dtlab.formations import run_formations

            return run_formations(cfg, run_dir, quick, progress, echo)
        return _reproduce(cfg, run_dir, quick, progress, echo, tests, trains)


def _reproduce(cfg: ReproduceConfig, run_dir: Path, quick: bool, progress: bool, echo, tests=None, trains=None) -> Path:
    parts = Parts(run_dir)
    methods = list(cfg.methods)
    if cfg.tuned:
        methods += [f"{n}_tuned" for n in HEURISTIC_NAMES if n != "random" and f"{n}_tuned" not in methods]
    rows, summary, timings = [], {}, {}
    tasks = [(s, m) for s in cfg.scenarios for m in methods]
    bar = tqdm(total=len(tasks), desc="reproduce", disable=not progress)
    for scen in cfg.scenarios:
        bench = None
        summary[scen] = {}
        for m in methods:
            bar.set_postfix_str(f"{scen}:{m}")
            done = parts.get(f"{scen}-{m}")
            if done is None:
                bench = bench or Benchmark(cfg.benchmark(scen, quick), progress=progress)
                t0 = time.perf_counter()
                if m == "dp" or m in HEURISTIC_NAMES or m.endswith("_tuned"):
                    planner = make_planner(m, scen, cfg=cfg, variant=cfg.variant)
                else:
                    own = None if trains is None else trains.get(scen)
                    planner, _model_path = _train_learned(m, cfg, bench, run_dir, quick, progress, own)
                test_days = bench.split("test") if tests is None else tests[scen]
                results = evaluate_planner(planner, test_days, cfg.battery, cfg.variant)
                for r in results:
                    r.method = m
                done = parts.put(f"{scen}-{m}", {"rows": [{"scenario": scen, **r.as_row()} for r in results],
                                                 "summary": summarise(results),
                                                 "seconds": round(time.perf_counter() - t0, 3)})
            rows += done["rows"]
            summary[scen][m] = done["summary"]
            timings[f"{scen}:{m}"] = done["seconds"]
            bar.update(1)
    bar.close()
    if cfg.variant is not None:
        return _variant_report(cfg, run_dir, rows, summary, timings, methods, quick, progress, echo)
    figs = run_ablations(cfg, run_dir, quick, progress)
    write_csv(rows, run_dir / "results.csv")
    t3 = table3_markdown(summary, methods)
    t2 = table2_markdown(summary, methods)
    atomic_write_text(run_dir / "table3.md", "# Table 3: percent of the DP optimum (test days)\n\n" + t3)
    atomic_write_text(run_dir / "table2.md", "# Table 2: percent of steps off / on each class (test days, pooled)\n\n" + t2)
    bar_chart(summary, methods, run_dir / "percent_of_optimum.png", "Percent of DP optimum" + (" (quick)" if quick else ""))
    atomic_write_text(run_dir / "summary.json", json.dumps({"summary": summary, "seconds": timings}, indent=2))
    atomic_write_text(
        run_dir / "report.md",
        f"# dtlab reproduce{' (quick)' if quick else ''}\n\n{STATUS_LINE}\n\n"
        f"## Table 3: percent of the DP optimum on test days\n\n{t3}\n"
        f"## Where and why we differ from the paper\n\n{comparison_markdown(summary, methods)}\n"
        f"## Table 2: percent of steps off / on each class (test days, pooled): ours (paper, difference)\n\n{t2}\n"
        "![percent of optimum](percent_of_optimum.png)\n",
    )
    echo("\nTable 3 - percent of the DP optimum on test days (ours vs paper)\n")
    echo(t3)
    echo("Table 2 - percent of steps off / on each class on test days: ours (paper, difference)\n")
    echo(t2)
    for f in figs:
        echo(f"figure: {f}")
    echo(f"run folder: {run_dir}")
    return run_dir


def _variant_report(cfg: ReproduceConfig, run_dir: Path, rows: list[dict], summary: dict, timings: dict, methods: list[str],
                    quick: bool, progress: bool, echo) -> Path:
    """Tables and figures of a variant's reproduction (no paper columns: the paper has no variants)."""
    from algos.base import variant_name
    from dtlab.agility import run_agility

    name = variant_name(cfg.variant)
    opts = ", ".join(f"{k} {v}" for k, v in cfg.variant.__dict__.items())
    optimum = f"{name} DP optimum"
    figs = Parts(run_dir).run("agility", lambda: [str(f) for f in run_agility(cfg, run_dir, quick, progress)]) \
        if cfg.agility else []
    write_csv(rows, run_dir / "results.csv")
    table = variant_table_markdown(summary, methods, optimum)
    atomic_write_text(run_dir / "table.md", f"# Percent of the {optimum} ({opts}; test days)\n\n" + table)
    bar_chart(summary, methods, run_dir / "percent_of_optimum.png",
              f"Percent of the {optimum} ({opts})" + (" (quick)" if quick else ""), paper=False,
              ylabel=f"percent of the {optimum} (test days)")
    agility = ""
    if figs:
        agility = (f"## Price of agility\n\n{(run_dir / 'agility.md').read_text()}\n"
                   "![price of agility](agility.png)\n")
    atomic_write_text(
        run_dir / "report.md",
        f"# dtlab reproduce, {name} variant ({opts}){' (quick)' if quick else ''}\n\n{STATUS_LINE}\n\n"
        f"## Percent of the {optimum} on test days\n\n{table}\n![percent of optimum](percent_of_optimum.png)\n\n{agility}")
    atomic_write_text(run_dir / "summary.json", json.dumps({"variant": name, "options": dict(cfg.variant.__dict__),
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

    figs, parts = [], Parts(run_dir)
    for name, acfg in cfg.ablations.items():
        fn = getattr(ablations, f"run_{name}", None)
        if fn is None:
            raise ConfigError(f"{cfg.path}: unknown ablation {name!r}")
        figs += [Path(f) for f in parts.run(f"ablation-{name}", lambda: [str(f) for f in fn(acfg, cfg, run_dir, quick=quick,
                                                                                              progress=progress)])]
    return figs
