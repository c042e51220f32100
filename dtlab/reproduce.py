"""``dtlab reproduce``: every method on the benchmark of both scenarios, tables beside the paper's.

A reproduction is cells (:mod:`dtlab.cells`): for each scenario, method and training seed one
cell (a learned method is trained on the training days with model selection on the validation
days, :func:`dtlab.algos.trainer.fit`; every method then plays the test days), and the cells of
the config's ``price`` grid. They run on one pool; a report template then writes, into one run
folder, the resolved config, per-day results, the tables and figures: ``paper`` (Table 2 and
Table 3 beside the paper's numbers, the ablation figures), ``variant`` (one variant's table and
its price figure) or ``formations`` (:mod:`dtlab.formations`).
"""

from __future__ import annotations

import json
from pathlib import Path

from dtlab.algos.heuristics import HEURISTIC_NAMES
from dtlab.algos.registry import get_method, method_names
from dtlab.cells import Cell, ReproduceError, raise_failed, run_cells, safe_name, scene_days, variant_section  # noqa: F401 (re-exported)
from dtlab.config import ConfigError, ReproduceConfig
from dtlab.price import price_cells
from dtlab.report import (
    bar_chart,
    comparison_markdown,
    seeds_markdown,
    table2_markdown,
    table3_markdown,
    variant_table_markdown,
    write_csv,
)
from dtlab.provenance import provenance_line, write_provenance
from dtlab.runner import is_fixed
from dtlab.runs import STATUS_LINE, Parts, open_recorded_run, run_status, without_informational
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
    the folder of an interrupted one whose ``config.yaml`` matches ``cfg`` (else ``ConfigError``),
    or of a complete one that lacks some of ``cfg``'s cells (more ``seeds`` than it ran: the
    setting that may grow on resume)."""
    from dtlab.runs import read_status

    record = {**cfg.resolved(), "quick": quick, **(extra or {})}
    complete_ok = False
    if resume and out is not None and Path(out).is_dir() and (read_status(Path(out)) or {}).get("state") == "complete":
        parts = Parts(Path(out))
        if all(parts.get(c.key) is not None for c in reproduce_cells(cfg, quick)):
            raise ConfigError(f"--resume: {out} is complete; nothing to resume")
        complete_ok = True  # e.g. --seeds above the run's: the new seeds' cells run, the others are kept
    return open_recorded_run(out, "reproduce-quick" if quick else "reproduce", record, "config.yaml", resume,
                             complete_ok=complete_ok, can_grow=("seeds",))


def reproduce_cells(cfg: ReproduceConfig, quick: bool) -> list[Cell]:
    """Every cell of the reproduction ``cfg`` describes: the formations' (constellation) or the
    method table's (every method, the tuned heuristics, the price of the variant)."""
    if cfg.report == "formations":
        from dtlab.formations import formation_cells

        return formation_cells(cfg)
    return table_cells(cfg, table_methods(cfg)) + (price_cells(cfg, quick) if cfg.price else [])


def table_methods(cfg: ReproduceConfig) -> list[str]:
    """The rows of the method table: the config's methods, then the tuned heuristics it asks for."""
    methods = list(cfg.methods)
    if cfg.tuned:
        methods += [f"{n}_tuned" for n in HEURISTIC_NAMES if n != "random" and f"{n}_tuned" not in methods]
    return methods


RERUN_FILE = "rerun.json"
"""What ``--rerun`` recomputed in a run folder, and the provenance of the rows it kept."""


def prepare_rerun(cfg: ReproduceConfig, out: str | Path | None, quick: bool, methods: list[str], extra: dict) -> int:
    """``dtlab reproduce --rerun``: make the finished (or interrupted) reproduction in ``out`` recompute
    the rows of ``methods`` under ``cfg`` when resumed, keeping every other row.

    Every recorded setting but those methods' own ``learned`` configs must equal ``cfg``'s (else
    :class:`ConfigError` naming the first difference): the kept rows are then what ``cfg`` gives.
    Their parts and model folders are removed, ``config.yaml`` is rewritten, and ``rerun.json``
    records the methods and the run's earlier ``provenance.json`` (the report cites both). Returns
    how many kept cells have no part (a folder whose ``parts/`` was not kept): the resume computes
    them again."""
    import shutil

    import yaml

    from dtlab.algos.schema import check_resume
    from dtlab.runs import read_status

    if out is None or not Path(out).is_dir():
        raise ConfigError(f"--rerun: {out} is not a run folder (--out names the reproduction to rerun rows of)")
    run_dir = Path(out)
    if cfg.report == "formations":  # a single-satellite learner's model is shared by every formation's cells
        shared = [m for m in methods if m in cfg.learned and not get_method(m).multi_agent]
        if shared:
            raise ConfigError(f"--rerun: {', '.join(shared)}: in the formations reproduction a single-satellite "
                              "model is flown in every formation; rerun its multi-agent methods, or run it anew")
    st = read_status(run_dir)
    if st is None or st.get("kind") != "reproduce":
        raise ConfigError(f"--rerun: {run_dir} is not a reproduction's run folder (no status.json of kind reproduce)")
    if st["state"] == "running":
        raise ConfigError(f"--rerun: {run_dir} is being written by process {st.get('pid')} (status running)")
    unknown = [m for m in methods if m not in cfg.methods]
    if unknown:
        raise ConfigError(f"--rerun: {', '.join(unknown)} not among the config's methods ({', '.join(cfg.methods)})")
    path = run_dir / "config.yaml"
    try:
        old = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError):
        raise ConfigError(f"--rerun: {run_dir} has no readable config.yaml") from None
    record = json.loads(json.dumps({**cfg.resolved(), "quick": quick, **extra}, default=str))

    def others(r):  # the record without the rerun methods' own configs (nor where the config was read from)
        if not isinstance(r, dict):
            return r
        return {**without_informational(r), "learned": {k: v for k, v in (r.get("learned") or {}).items()
                                                        if k not in methods}}

    check_resume(others(old), others(record), path, "--rerun")
    try:
        earlier = json.loads((run_dir / "provenance.json").read_text())
    except (OSError, ValueError):
        earlier = None  # an interrupted run has none yet
    parts = Parts(run_dir)
    every = reproduce_cells(cfg, quick)
    cells = every if cfg.report == "formations" else table_cells(cfg, methods)
    for c in cells:
        if c.method in methods:
            parts.discard(c.key)
            shutil.rmtree(run_dir / "models" / safe_name(c.key), ignore_errors=True)
    atomic_write_text(run_dir / RERUN_FILE, json.dumps({"methods": list(methods), "earlier": earlier}, indent=2) + "\n")
    atomic_write_text(path, yaml.safe_dump(record, sort_keys=False))
    from dtlab.runs import _write_status

    _write_status(run_dir, {**st, "state": "interrupted", "rerun": list(methods)})
    return sum(1 for c in every if c.method not in methods and parts.get(c.key) is None)


def reproduce(cfg: ReproduceConfig, out: str | Path | None = None, quick: bool = False, progress: bool = True, echo=print,
              resume: bool = False, scenes: list | None = None, train_scenes: list | None = None,
              seeds: int | None = None, workers: int | None = None, rerun: list[str] | None = None) -> Path:
    """Run the reproduction described by ``cfg``; returns the run folder.

    Every finished (scenario, method, seed) result and ablation is kept under ``<run>/parts``, and
    the tables, ``summary.json`` and ``report.md`` are written only once everything has run,
    followed by ``status.json`` = ``complete``. ``resume=True`` finishes an interrupted run in ``out``.
    ``scenes`` (scene files, e.g. imported ones) replace the benchmark's test days, for the
    scenarios they hold; learned methods train on the benchmark's training days, or on
    ``train_scenes``, and are selected on its validation days. ``seeds``: training runs per learned
    method (default: the config's ``seeds``), ``workers``: training runs at once (default: the
    cores; :mod:`dtlab.parallel`). ``rerun``: methods whose rows a finished reproduction in ``out``
    recomputes under ``cfg``, keeping the others (:func:`prepare_rerun`).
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
    if rerun:
        if scenes:
            raise ConfigError("--rerun reruns rows of a benchmark reproduction; it does not take --scenes")
        missing = prepare_rerun(cfg, out, quick, list(rerun), extra)
        if missing:
            echo(f"note: {missing} kept cell(s) of {out} have no part (parts/ was not kept): they are computed "
                 "again too")
        resume = True
    run_dir = open_run(cfg, out, quick, resume, extra)
    with run_status(run_dir, "reproduce", resume=resume):
        if cfg.report == "formations":  # the constellation experiment
            from dtlab.formations import run_formations

            return run_formations(cfg, run_dir, quick, progress, echo, workers, started)
        return _reproduce(cfg, run_dir, quick, progress, echo, tests, scenes, train_scenes, workers, started)


def table_cells(cfg: ReproduceConfig, methods: list[str]) -> list[Cell]:
    """The cells of a method table: every (scenario, method, seed) on the config's variant."""
    cells = []
    section = variant_section(cfg.variant)
    for scen in cfg.scenarios:
        # the oracle's values of the test days, computed once: by the dp row when there is one
        oracle = part_key(scen, "dp", None) if "dp" in methods else f"oracle-{scen}"
        if "dp" not in methods:
            cells.append(Cell(oracle, scen, "dp", cfg.seed, section, kind="optimum"))
        for m in methods:
            seeds = method_seeds(cfg, m, cfg.seeds)
            seeded = not is_fixed(m) and method_seeds(cfg, m, 2) != [cfg.seed]  # its training uses the seed
            for k in seeds:
                key = part_key(scen, m, k if seeded else None)
                cells.append(Cell(key, scen, m, k, section, oracle=oracle if key != oracle else None))
    return cells


def _reproduce(cfg: ReproduceConfig, run_dir: Path, quick: bool, progress: bool, echo, tests=None, scenes=None,
               train_scenes=None, workers: int | None = None, started: dict | None = None) -> Path:
    methods = table_methods(cfg)
    cells = reproduce_cells(cfg, quick)
    for scen in cfg.scenarios:  # generate missing days once, before the workers read them
        Benchmark(cfg.benchmark(scen, quick), progress=progress)
    results = run_cells(cfg, cells, run_dir, quick, "local", workers, progress=progress, desc="reproduce",
                        test_scenes=scenes, train_scenes=train_scenes)
    raise_failed(results, run_dir)
    rows, summary, timings = [], {}, {}
    for scen in cfg.scenarios:
        summary[scen] = {}
        for m in methods:
            seeds = method_seeds(cfg, m, cfg.seeds)
            got = [results[c.key] for c in cells if c.scenario == scen and c.method == m and c.kind == "evaluate"]
            for g in got:
                rows += g["rows"]
            summary[scen][m] = combine_seeds(got, seeds)
            timings[f"{scen}:{m}"] = round(sum(g["seconds"] for g in got), 3)
            if "seconds" in summary[scen][m]["stopped_by"]:
                echo(f"note: {scen}:{m} stopped on its time cap (trainer.max_seconds), not its budget: "
                     "its numbers depend on the machine's speed")
    if cfg.report == "variant":
        return _variant_report(cfg, run_dir, rows, summary, timings, methods, quick, echo, results, started)
    figs = run_ablations(cfg, run_dir, quick, progress, workers)
    write_csv(rows, run_dir / "results.csv")
    t3 = table3_markdown(summary, methods)
    t2 = table2_markdown(summary, methods)
    atomic_write_text(run_dir / "table3.md", "# Table 3: percent of the DP optimum (test days)\n\n" + t3)
    atomic_write_text(run_dir / "table2.md", "# Table 2: percent of steps off / on each class (test days, pooled)\n\n" + t2)
    bar_chart(summary, methods, run_dir / "percent_of_optimum.png", "Percent of DP optimum" + (" (quick)" if quick else ""))
    atomic_write_text(run_dir / "summary.json", json.dumps({"summary": summary, "seconds": timings, "seeds": cfg.seeds},
                                                           indent=2))
    prov = write_provenance(run_dir, started)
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


def _variant_report(cfg: ReproduceConfig, run_dir: Path, rows: list[dict], summary: dict, timings: dict, methods: list[str],
                    quick: bool, echo, results: dict, started: dict | None = None) -> Path:
    """Tables and figures of a variant's reproduction (no paper columns: the paper has no variants)."""
    from dtlab.algos.variants import problem_of
    from dtlab.price import write_price

    name = cfg.variant.variant
    opts = ", ".join(f"{k} {v}" for k, v in cfg.variant.as_dict().items())
    problem = problem_of(cfg.variant)
    optimum = problem.optimum_label(cfg.variant)
    write_csv(rows, run_dir / "results.csv")
    table = variant_table_markdown(summary, methods, optimum, problem.tuned_note)
    atomic_write_text(run_dir / "table.md", f"# Percent of the {optimum} ({opts}; test days)\n\n" + table)
    bar_chart(summary, methods, run_dir / "percent_of_optimum.png",
              f"Percent of the {optimum} ({opts})" + (" (quick)" if quick else ""), paper=False,
              ylabel=f"percent of the {optimum} (test days)")
    price, figs = "", []
    if cfg.price:
        md, fig = write_price(cfg, results, run_dir)
        figs.append(fig)
        title = cfg.price.get("title") or f"Price of {name}"
        price = f"## {title}\n\n{md}\n![{title.lower()}]({fig.name})\n"
    atomic_write_text(run_dir / "summary.json", json.dumps({"variant": name, "options": cfg.variant.as_dict(),
                                                            "summary": summary, "seconds": timings, "seeds": cfg.seeds},
                                                           indent=2))
    prov = write_provenance(run_dir, started)
    atomic_write_text(
        run_dir / "report.md",
        f"# dtlab reproduce, {name} variant ({opts}){' (quick)' if quick else ''}\n\n{STATUS_LINE}\n\n"
        f"{provenance_line(prov)}\n\n"
        f"## Percent of the {optimum} on test days\n\n{table}\n"
        f"## Per seed\n\n{seeds_markdown(summary, methods)}\n"
        f"![percent of optimum](percent_of_optimum.png)\n\n{price}")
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
