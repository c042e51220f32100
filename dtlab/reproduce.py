"""``dtlab reproduce``: every method on the benchmark of both scenarios, tables beside the paper's.

For each scenario: generate (or read from the cache) the benchmark days; fit the ``*_tuned``
heuristics' thresholds on the training days; train each learned method on the training days with
model selection on the validation days (:func:`dtlab.algos.trainer.fit`); evaluate every method on the
test days; write into one run folder the resolved config, per-day results, Table 2 and Table 3 in
Markdown beside the paper's numbers, a bar chart, and the ablation figures.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from tqdm.auto import tqdm

from dtlab.algos.heuristics import HEURISTIC_NAMES
from dtlab.algos.registry import get_method, method_names
from dtlab.config import ConfigError, ReproduceConfig
from dtlab.report import (
    bar_chart,
    comparison_markdown,
    seeds_markdown,
    table2_markdown,
    table3_markdown,
    variant_table_markdown,
    write_csv,
)
from dtlab.runner import evaluate_planner, is_fixed, make_planner, summarise
from dtlab.runs import STATUS_LINE, Parts, open_recorded_run, run_status
from dtlab.envs.benchmark import Benchmark
from dtlab.envs.files import atomic_write_text


def check_methods(cfg: ReproduceConfig) -> None:
    """Refuse unknown methods, methods that do not play the config's variant and learned methods
    without a config, before any work starts."""
    known = method_names()
    where = next(iter(cfg.formations.values())) if cfg.formations else cfg.variant
    for m in cfg.methods:
        base = m[: -len("_tuned")] if m.endswith("_tuned") else m
        if base not in known:
            raise ConfigError(f"{cfg.path}: unknown method {m!r}; known: {known}")
        info = get_method(base)
        if where.variant not in info.variants():
            raise ConfigError(f"{cfg.path}: method {m!r} does not play the {where.variant} variant (it plays "
                              f"{', '.join(info.variants())})")
        if info.learned and base not in cfg.learned:
            raise ConfigError(f"{cfg.path}: learned method {m!r} has no entry under 'learned'")


def _train_learned(name: str, cfg: ReproduceConfig, bench: Benchmark, run_dir: Path, quick: bool, progress: bool,
                   train_days=None, seed: int | None = None, model_dir: Path | None = None):
    from dtlab.algos.trainer import fit

    mcfg = dict(cfg.learned[name])
    model_dir = model_dir or run_dir / "models" / f"{bench.spec.scenario}-{name}"
    out = fit(
        name,
        mcfg,
        bench.split("train") if train_days is None else train_days,
        bench.split("val"),
        model_dir,
        cfg.battery,
        seed=cfg.seed if seed is None else seed,
        progress=progress,
        quick=quick,
        variant=cfg.variant,
        resume=(model_dir / "checkpoint.pt").exists(),  # an interrupted reproduction continues its training
    )
    if get_method(name).curves:  # training curves of the collector-driven methods
        from dtlab.plots import plot_curves

        plot_curves(model_dir)
    return out


def method_seeds(cfg: ReproduceConfig, method: str, n_seeds: int) -> list[int]:
    """The training seeds of ``method``: ``cfg.seed, cfg.seed + 1, ...`` (``n_seeds`` of them) for a
    learner whose training depends on its seed, else ``[cfg.seed]`` (one run says it all)."""
    from dtlab.algos.registry import learner_uses_seed

    if is_fixed(method) or not learner_uses_seed(method, cfg.learned[method]):
        return [cfg.seed]
    return [cfg.seed + k for k in range(n_seeds)]


def part_key(scen: str, method: str, seed: int | None) -> str:
    """Key of one (scenario, method[, seed]) result under ``<run>/parts`` (and its model folder name)."""
    return f"{scen}-{method}" if seed is None else f"{scen}-{method}-seed{seed}"


def learned_job(cfg: ReproduceConfig, scen: str, method: str, seed: int, seeded: bool, run_dir: str, quick: bool,
                test_scenes: list | None = None, train_scenes: list | None = None) -> dict:
    """Train ``method`` with ``seed`` on the training days of ``scen``, evaluate it on the test days:
    ``{"rows", "summary", "seconds", "stopped_by"}``. Runs in a worker process (:mod:`dtlab.parallel`),
    so it reads the benchmark (and scene files) itself."""
    t0 = time.perf_counter()
    bench = Benchmark(cfg.benchmark(scen, quick), progress=False)
    tests = scene_days(test_scenes, cfg.geometry)[scen] if test_scenes else bench.split("test")
    trains = scene_days(train_scenes, cfg.geometry).get(scen) if train_scenes else None
    model_dir = Path(run_dir) / "models" / part_key(scen, method, seed if seeded else None)
    planner, _ = _train_learned(method, cfg, bench, Path(run_dir), quick, False, trains, seed, model_dir)
    results = evaluate_planner(planner, tests, cfg.battery, cfg.variant)
    try:
        trained = json.loads((model_dir / "summary.json").read_text())
    except (OSError, ValueError):
        trained = {}
    rows = []
    for r in results:
        r.method = method
        rows.append({"scenario": scen, "seed": seed, **r.as_row()})
    return {"rows": rows, "summary": summarise(results), "seconds": round(time.perf_counter() - t0, 3),
            "stopped_by": trained.get("stopped_by", ""), "frames": trained.get("frames")}


def combine_seeds(parts: list[dict], seeds: list[int]) -> dict:
    """One method's summary over its seeds: ``pct_mean`` = mean over seeds of the mean over days,
    ``pct_std`` = the sd over days averaged over seeds, ``seed_std`` = sd over seeds of the per-seed
    means (``None`` for one seed), ``per_seed`` = those means."""
    import numpy as np

    summ = [p["summary"] for p in parts]
    means = [s["pct_mean"] for s in summ]
    out = dict(summ[0]) if len(summ) == 1 else {
        "days": summ[0]["days"],
        "pct_mean": float(np.mean(means)),
        "pct_std": float(np.mean([s["pct_std"] for s in summ])),
        "pct_min": float(min(s["pct_min"] for s in summ)),
        "pct_max": float(max(s["pct_max"] for s in summ)),
        "mix_mean": np.mean([s["mix_mean"] for s in summ], axis=0).tolist(),
        "mix_pooled": np.mean([s["mix_pooled"] for s in summ], axis=0).tolist(),
        "cells_moved_mean": float(np.mean([s["cells_moved_mean"] for s in summ])),
    }
    out["seeds"] = len(summ)
    out["seed_list"] = list(seeds)
    out["per_seed"] = [float(m) for m in means]
    out["seed_std"] = float(np.std(means, ddof=1)) if len(means) > 1 else None
    out["stopped_by"] = sorted({p.get("stopped_by", "") for p in parts} - {""})
    return out


def open_run(cfg: ReproduceConfig, out: str | Path | None, quick: bool, resume: bool, extra: dict | None = None) -> Path:
    """The run folder of a reproduction: a new one (its ``config.yaml`` written), or with ``resume``
    the folder of an interrupted one whose ``config.yaml`` matches ``cfg`` (else ``ConfigError``)."""
    record = {**cfg.resolved(), "quick": quick, **(extra or {})}
    run_dir = open_recorded_run(out, "reproduce-quick" if quick else "reproduce", record, "config.yaml", resume)
    return run_dir


def scene_days(paths, geometry) -> dict[str, list]:
    """Scene files as ``(Scene, SceneTables)`` days grouped by scenario (``ConfigError`` for none)."""
    from dtlab.envs.scene import load_scene
    from dtlab.envs.tables import compute_tables

    out: dict[str, list] = {}
    for p in paths:
        sc = load_scene(p)
        out.setdefault(sc.scenario, []).append((sc, compute_tables(sc, geometry)))
    return out


def reproduce(cfg: ReproduceConfig, out: str | Path | None = None, quick: bool = False, progress: bool = True, echo=print,
              resume: bool = False, scenes: list | None = None, train_scenes: list | None = None,
              seeds: int | None = None, workers: int | None = None) -> Path:
    """Run the reproduction described by ``cfg``; returns the run folder.

    Every finished (scenario, method, seed) result and ablation is kept under ``<run>/parts``, and
    the tables, ``summary.json`` and ``report.md`` are written only once everything has run,
    followed by ``status.json`` = ``complete``. ``resume=True`` finishes an interrupted run in ``out``.
    ``scenes`` (scene files, e.g. imported ones) replace the benchmark's test days, for the
    scenarios they hold; learned methods train on the benchmark's training days, or on
    ``train_scenes``, and are selected on its validation days. ``seeds``: training runs per learned
    method (default: the config's ``seeds``), ``workers``: training runs at once (default: the
    cores; :mod:`dtlab.parallel`).
    """
    from dtlab.provenance import provenance_start

    started = provenance_start()
    check_methods(cfg)
    if seeds is not None:
        if isinstance(seeds, bool) or int(seeds) != seeds or seeds < 1:
            raise ConfigError(f"--seeds must be an integer >= 1, got {seeds!r}")
        cfg.seeds = int(seeds)
    tests = None
    extra = {}
    if scenes:
        if cfg.report != "paper":
            raise ConfigError("--scenes runs the paper's tables (configs/reproduce.yaml)")
        tests = scene_days(scenes, cfg.geometry)
        cfg.scenarios = [s for s in cfg.scenarios if s in tests]
        cfg.ablations = {}
        extra = {"scenes": [str(Path(p).resolve()) for p in scenes],
                 "train_scenes": [str(Path(p).resolve()) for p in train_scenes or []]}
    elif train_scenes:
        raise ConfigError("--train-scenes needs --scenes")
    run_dir = open_run(cfg, out, quick, resume, extra)
    with run_status(run_dir, "reproduce", resume=resume):
        if cfg.report == "formations":  # the constellation experiment
            from dtlab.formations import run_formations

            return run_formations(cfg, run_dir, quick, progress, echo)
        return _reproduce(cfg, run_dir, quick, progress, echo, tests, scenes, train_scenes, workers, started)


def _reproduce(cfg: ReproduceConfig, run_dir: Path, quick: bool, progress: bool, echo, tests=None, scenes=None,
               train_scenes=None, workers: int | None = None, started: dict | None = None) -> Path:
    from dtlab.parallel import run_jobs
    from dtlab.provenance import provenance, provenance_line, provenance_start

    parts = Parts(run_dir)
    methods = list(cfg.methods)
    if cfg.tuned:
        methods += [f"{n}_tuned" for n in HEURISTIC_NAMES if n != "random" and f"{n}_tuned" not in methods]
    seeds = {m: method_seeds(cfg, m, cfg.seeds) for m in methods}
    seeded = {m: not is_fixed(m) and method_seeds(cfg, m, 2) != [cfg.seed] for m in methods}  # its training uses the seed
    keys = {(s, m, k): part_key(s, m, k if seeded[m] else None) for s in cfg.scenarios for m in methods for k in seeds[m]}
    results: dict = {key: parts.get(key) for key in keys.values()}
    bar = tqdm(total=len(keys), initial=sum(v is not None for v in results.values()), desc="reproduce",
               disable=not progress, dynamic_ncols=True)
    for scen in cfg.scenarios:  # the methods without training, here and now (seconds)
        bench = None
        for m in methods:
            key = keys[(scen, m, seeds[m][0])]
            if not is_fixed(m) or results[key] is not None:
                continue
            bar.set_postfix_str(f"{scen}:{m}")
            bench = bench or Benchmark(cfg.benchmark(scen, quick), progress=progress)
            t0 = time.perf_counter()
            planner = make_planner(m, scen, cfg=cfg, variant=cfg.variant)
            res = evaluate_planner(planner, bench.split("test") if tests is None else tests[scen], cfg.battery, cfg.variant)
            for r in res:
                r.method = m
            results[key] = parts.put(key, {"rows": [{"scenario": scen, **r.as_row()} for r in res],
                                           "summary": summarise(res), "seconds": round(time.perf_counter() - t0, 3)})
            bar.update(1)
    # the training runs (every learned method x scenario x seed), in parallel when cores allow;
    # the slowest first so that the workers finish together
    todo = [(s, m, k) for (s, m, k), key in keys.items() if results[key] is None]
    todo.sort(key=lambda t: -get_method(t[1]).cost)
    for scen in {s for s, _, _ in todo}:
        Benchmark(cfg.benchmark(scen, quick), progress=progress)  # generate missing days once, before the workers
    jobs = [(cfg, s, m, k, seeded[m], str(run_dir), quick, scenes, train_scenes) for s, m, k in todo]
    failed = []
    for i, outcome in run_jobs(learned_job, jobs, "local", workers):
        s, m, k = todo[i]
        bar.set_postfix_str(f"{s}:{m}:seed {k}")
        if outcome.ok:
            results[keys[(s, m, k)]] = parts.put(keys[(s, m, k)], outcome.value)
        else:
            failed.append((keys[(s, m, k)], outcome))
        bar.update(1)
    bar.close()
    if failed:
        log = run_dir / "errors.log"
        atomic_write_text(log, "".join(f"== {key}\n{o.traceback or o.error}\n" for key, o in failed))
        raise ReproduceError(f"{len(failed)} training run(s) failed, first {failed[0][0]}: {failed[0][1].error} "
                             f"(tracebacks in {log}; --resume --out {run_dir} reruns only those)")
    rows, summary, timings = [], {}, {}
    for scen in cfg.scenarios:
        summary[scen] = {}
        for m in methods:
            got = [results[keys[(scen, m, k)]] for k in seeds[m]]
            for g in got:
                rows += g["rows"]
            summary[scen][m] = combine_seeds(got, seeds[m])
            timings[f"{scen}:{m}"] = round(sum(g["seconds"] for g in got), 3)
            if "seconds" in summary[scen][m]["stopped_by"]:
                echo(f"note: {scen}:{m} stopped on its time cap (trainer.max_seconds), not its budget: "
                     "its numbers depend on the machine's speed")
    if cfg.report == "variant":
        return _variant_report(cfg, run_dir, rows, summary, timings, methods, quick, progress, echo)
    figs = run_ablations(cfg, run_dir, quick, progress, workers)
    write_csv(rows, run_dir / "results.csv")
    t3 = table3_markdown(summary, methods)
    t2 = table2_markdown(summary, methods)
    atomic_write_text(run_dir / "table3.md", "# Table 3: percent of the DP optimum (test days)\n\n" + t3)
    atomic_write_text(run_dir / "table2.md", "# Table 2: percent of steps off / on each class (test days, pooled)\n\n" + t2)
    bar_chart(summary, methods, run_dir / "percent_of_optimum.png", "Percent of DP optimum" + (" (quick)" if quick else ""))
    atomic_write_text(run_dir / "summary.json", json.dumps({"summary": summary, "seconds": timings, "seeds": cfg.seeds},
                                                           indent=2))
    prov = provenance(started or provenance_start())
    atomic_write_text(run_dir / "provenance.json", json.dumps(prov, indent=2) + "\n")
    atomic_write_text(
        run_dir / "report.md",
        f"# dtlab reproduce{' (quick)' if quick else ''}\n\n{STATUS_LINE}\n\n{provenance_line(prov)}\n\n"
        f"## Table 3: percent of the DP optimum on test days\n\n{t3}\n"
        f"## Per seed\n\n{seeds_markdown(summary, methods)}\n"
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


class ReproduceError(ValueError):
    """A reproduction that could not finish (one line; the details are in the run folder)."""


def _variant_report(cfg: ReproduceConfig, run_dir: Path, rows: list[dict], summary: dict, timings: dict, methods: list[str],
                    quick: bool, progress: bool, echo) -> Path:
    """Tables and figures of a variant's reproduction (no paper columns: the paper has no variants)."""
    from dtlab.agility import run_agility
    from dtlab.algos.variants import problem_of

    name = cfg.variant.variant
    opts = ", ".join(f"{k} {v}" for k, v in cfg.variant.as_dict().items())
    optimum = problem_of(cfg.variant).optimum_label(cfg.variant)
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
    atomic_write_text(run_dir / "summary.json", json.dumps({"variant": name, "options": cfg.variant.as_dict(),
                                                            "summary": summary, "seconds": timings}, indent=2))
    echo(f"\nPercent of the {optimum} on test days ({opts})\n")
    echo(table)
    for f in figs:
        echo(f"figure: {f}")
    echo(f"run folder: {run_dir}")
    return run_dir


def run_ablations(cfg: ReproduceConfig, run_dir: Path, quick: bool, progress: bool, workers: int | None = None) -> list[Path]:
    """Run the ablation sweeps named in ``cfg.ablations`` (Figures 5 and 6 ...); returns the figure paths."""
    if not cfg.ablations:
        return []
    from dtlab.sweep import run_ablation

    parts = Parts(run_dir)
    return [Path(parts.run(f"ablation-{name}", lambda path=path: str(run_ablation(path, cfg, run_dir, quick, progress, workers))))
            for name, path in cfg.ablations.items()]
