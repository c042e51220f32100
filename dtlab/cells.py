"""The one experiment runner: every table, ablation, formation and price-of-X figure is cells.

A :class:`Cell` is one unit of work: a method, a scenario, a seed and a variant (its options), on a
reproduce config with ``--set`` overrides. :func:`run_cell` does what a cell asks (``evaluate``:
train a learned method on the training days with selection on the validation days, then play the
test days; ``train``: only train, for a model other cells fly; ``optimum``: the oracle's value of
the first test days, for price-of-X figures) and :func:`run_cells` runs a list of them on one
pool (:mod:`dtlab.parallel`: local processes or Ray), the slowest first, cells that fly another
cell's model after it, each result kept under ``<run>/parts`` so an interrupted run resumes.
``dtlab reproduce`` (:mod:`dtlab.reproduce`) builds its cells from the config and hands the
results to a report template; ``dtlab sweep`` (:mod:`dtlab.sweep`) builds its cells from a grid.
See docs/sweeps.md.
"""

from __future__ import annotations

import gc
import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tqdm.auto import tqdm

from dtlab.envs import variants
from dtlab.envs.files import atomic_write_text, safe_file_name
from dtlab.runs import Parts

KINDS = ("evaluate", "train", "optimum")


@dataclass(frozen=True)
class Cell:
    """One unit of an experiment (module docstring).

    Attributes:
        key: its name (the key of its result under ``parts/`` and its model folder ``models/<key>``).
        scenario: ``cloud`` | ``storm``.
        method: a method name (``greedy_window_tuned`` for the tuned thresholds).
        seed: the training seed.
        variant: the variant's options as a config section (``{"name": "slew", "rate": 2}``).
        kind: ``evaluate`` | ``train`` | ``optimum`` (module docstring).
        method_config: the learned method's config (``None``: the reproduce config's ``learned`` entry).
        days: ``optimum`` cells: the first ``days`` test days (``None``: all).
        model_of: fly the model trained by the cell of this key (a single-satellite method in a formation).
        oracle: read the test days' oracle values from the ``optimum`` cell of this key instead of
            computing them (one process computes a variant's oracle once for every cell).
        measure: extra measures (sweeps: ``candidates``, ``bc_acting``).
        tags: labels the reports group by (``formation``, ``crosslink`` ...), copied into every row.
    """

    key: str
    scenario: str
    method: str
    seed: int = 0
    variant: dict = field(default_factory=lambda: {"name": "base"})
    kind: str = "evaluate"
    method_config: dict | None = None
    days: int | None = None
    model_of: str | None = None
    oracle: str | None = None
    measure: tuple = ()
    tags: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"cell {self.key}: unknown kind {self.kind!r}; expected one of {KINDS}")

    @property
    def after(self) -> tuple[str, ...]:
        """The keys of the cells that must finish before this one starts (a learned method trains
        while the oracle cell runs, and reads its values, if they are there, before it evaluates)."""
        from dtlab.algos.registry import get_method

        wait_oracle = self.oracle is not None and (self.model_of is not None or not get_method(self.method).learned)
        return tuple(k for k in (self.model_of, self.oracle if wait_oracle else None) if k is not None)

    @property
    def options(self) -> variants.VariantOptions:
        """The cell's variant options."""
        return variants.from_section(self.variant, f"cell {self.key}: variant")

    @property
    def cost(self) -> int:
        """Rough relative cost (:attr:`dtlab.algos.registry.Method.cost`; the runner starts the slowest first)."""
        if self.kind == "optimum":
            return 10
        from dtlab.algos.registry import get_method

        m = get_method(self.method)
        return m.cost if (m.learned and self.model_of is None) else 0


def variant_section(options) -> dict:
    """A variant's options as a config section (what a :class:`Cell` holds)."""
    opts = variants.coerce(options)
    return {"name": opts.variant, **opts.as_dict()}


def safe_name(key: str) -> str:
    """A cell key as a file name (its model folder under ``models/``)."""
    return safe_file_name(key, "cell")


def model_file(model_dir: Path) -> Path:
    """The model file a training run wrote into ``model_dir`` (``model.pt``, ``model.npz`` ...)."""
    found = sorted(p for p in Path(model_dir).glob("model.*") if p.suffix in (".pt", ".npz", ".json"))
    if not found:
        raise FileNotFoundError(f"no model file in {model_dir}")
    return found[0]


_BENCHMARKS: dict = {}
#: what a worker's days may cache before a cell starts (bytes of the process's resident memory):
#: ``DTLAB_WORKER_CACHE_GB``, else half the machine's memory over its cores
CACHE_ENV = "DTLAB_WORKER_CACHE_GB"


def _resident_bytes() -> int | None:
    """This process's resident memory (Linux ``/proc``; ``None`` elsewhere)."""
    try:
        return int(Path("/proc/self/statm").read_text().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError, AttributeError):
        return None


def cache_budget() -> int | None:
    """The bytes of :data:`CACHE_ENV` (a positive number of GiB), else half the machine's memory
    over its cores (a pool holds one worker per core, and a cell adds its own working memory on
    top: a few GB for a formation's bounds over the test days); ``None`` where neither is known."""
    raw = os.environ.get(CACHE_ENV)
    if raw:
        try:
            gb = float(raw)
        except ValueError:
            gb = -1.0
        if not gb > 0:
            raise ValueError(f"{CACHE_ENV}={raw!r}: expected a positive number of GiB")
        return int(gb * 2**30)
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") // (2 * (os.cpu_count() or 1))
    except (OSError, ValueError, AttributeError):
        return None


def trim_caches(budget: int | None = None) -> bool:
    """Drop what the worker's benchmarks cache on their days' tables (formations, their bounds and
    plans, per-track tables; recomputed when a cell needs them again) when this process holds more
    than ``budget`` bytes (default :func:`cache_budget`). A worker running the cells of six
    formations over a benchmark's days would otherwise keep each one's records (tens of MB a day)
    until the machine runs out of memory. Returns whether it dropped them."""
    budget = cache_budget() if budget is None else budget
    held = _resident_bytes()
    if budget is None or held is None or held <= budget:
        return False
    for bench in _BENCHMARKS.values():
        for d in bench.days:
            tables = d.__dict__.get("tables")  # loaded ones only (a cached property)
            if tables is not None:
                tables._cache.clear()
    gc.collect()
    return True


def benchmark(spec):
    """The :class:`~dtlab.envs.benchmark.Benchmark` of ``spec``, one per worker process: the cells a
    worker runs one after another share its days and what is cached on their tables (the oracle's
    values, a formation's records and bounds), as one process running them all would."""
    from dtlab.envs.benchmark import Benchmark

    key = repr(spec)
    if key not in _BENCHMARKS:
        if len(_BENCHMARKS) >= 2:  # the two scenarios of a run; an older one goes
            _BENCHMARKS.pop(next(iter(_BENCHMARKS)))
        _BENCHMARKS[key] = Benchmark(spec, progress=False)
    return _BENCHMARKS[key]


def _relative(path: str | Path, run_dir: Path) -> str:
    """``path`` relative to the run folder when it lies inside it (a part stays true when the folder moves)."""
    try:
        return Path(path).resolve().relative_to(Path(run_dir).resolve()).as_posix()
    except ValueError:
        return str(path)


def run_cell(cfg, cell: Cell, run_dir: str, quick: bool = False, test_scenes: list | None = None,
             train_scenes: list | None = None, on_eval=None, model_dir: str | None = None) -> dict:
    """Do what ``cell`` asks (module docstring) with the reproduce config ``cfg``; runs in a worker.

    Returns ``{"rows", "summary", "seconds", ...}``: one row per test day (``optimum`` cells: the
    oracle's value per day), the summary over days (:func:`dtlab.runner.summarise`), the training
    facts of a learned method (``stopped_by``, ``frames``, ``val_percent``, ``model``).
    ``model_dir``: where a learned method's run goes (default ``<run_dir>/models/<key>``);
    ``on_eval``: called after every validation evaluation of its training (:func:`dtlab.algos.trainer.fit`).
    """
    return run_cell_with_planner(cfg, cell, run_dir, quick, test_scenes, train_scenes, on_eval, model_dir)[0]


def run_cell_with_planner(cfg, cell: Cell, run_dir: str, quick: bool = False, test_scenes: list | None = None,
                          train_scenes: list | None = None, on_eval=None, model_dir: str | None = None):
    """:func:`run_cell`, returning ``(result, planner)`` (the planner is ``None`` for ``optimum`` cells)."""
    from dtlab.algos.evaluate import day_input
    from dtlab.algos.registry import get_method, get_planner
    from dtlab.algos.variants import problem_of
    from dtlab.runner import evaluate_planner, make_planner, summarise

    t0 = time.perf_counter()
    opts = cell.options
    trim_caches()
    bench = benchmark(cfg.benchmark(cell.scenario, quick))
    if test_scenes:
        tests = scene_days(test_scenes, cfg.geometry)[cell.scenario]
    else:
        tests = bench.split("test")
    if cell.days is not None:
        tests = tests[: cell.days]
    out: dict[str, Any] = {}
    problem = problem_of(opts)
    if cell.kind == "optimum":
        rows = []
        for i, d in enumerate(tests):
            di = day_input(d, cfg.battery, i, variant=opts)
            rows.append({"scenario": cell.scenario, "day": di.name, **problem.oracle_values(di), **cell.tags})
        return {"rows": rows, "seconds": round(time.perf_counter() - t0, 3)}, None
    run_dir = Path(run_dir)
    method = get_method(cell.method)
    if cell.model_of is not None:
        planner = get_planner(cell.method, model_file(run_dir / "models" / safe_name(cell.model_of)), variant=opts)
    elif not method.learned:
        planner = make_planner(cell.method, cell.scenario, cfg=cfg, variant=opts)
    else:
        from dtlab.algos.trainer import fit

        model_dir = Path(model_dir) if model_dir is not None else run_dir / "models" / safe_name(cell.key)
        mcfg = dict(cell.method_config if cell.method_config is not None else cfg.learned[cell.method])
        trains = None
        if train_scenes:
            trains = scene_days(train_scenes, cfg.geometry).get(cell.scenario)
        planner, path = fit(cell.method, mcfg, bench.split("train") if trains is None else trains, bench.split("val"),
                            model_dir, cfg.battery, seed=cell.seed, quick=quick, scenario=cell.scenario, variant=opts,
                            on_eval=on_eval,
                            resume=(model_dir / "checkpoint.pt").exists())  # an interrupted run continues its training
        try:
            trained = json.loads((model_dir / "summary.json").read_text())
        except (OSError, ValueError):
            trained = {}
        out.update(stopped_by=trained.get("stopped_by", ""), frames=trained.get("frames"),
                   val_percent=trained.get("best_val_percent"), model=_relative(path, run_dir))
        if method.curves:  # training curves of the collector-driven methods
            from dtlab.plots import plot_curves

            plot_curves(model_dir)
        if cell.kind == "train":
            return {"rows": [], **out, "seconds": round(time.perf_counter() - t0, 3)}, planner
    if cell.oracle is not None:  # the oracle's values of these days, computed once by the oracle cell
        values = {r["day"]: oracle_row(r) for r in (Parts(run_dir).get(cell.oracle) or {}).get("rows", [])}
        for i, d in enumerate(tests):
            di = day_input(d, cfg.battery, i, variant=opts)
            if di.name in values:
                problem.seed_oracle(di, values[di.name])
    results = evaluate_planner(planner, tests, cfg.battery, opts)
    rows = []
    for r in results:
        r.method = cell.method
        rows.append({"scenario": cell.scenario, "seed": cell.seed, **cell.tags, **r.as_row()})
    out["planner_meta"] = dict(getattr(planner, "meta", None) or {})
    return {"rows": rows, "summary": summarise(results), **out, "seconds": round(time.perf_counter() - t0, 3)}, planner


def oracle_row(row: dict) -> dict:
    """A day's oracle values from a row of an ``optimum`` cell, or of the ``dp`` method's ``evaluate``
    cell (its ``dp_optimum`` and ``lower_bound`` columns: the oracle it played is the one it reports)."""
    if "optimum" in row:
        return {"optimum": row["optimum"], "lower_bound": row.get("lower_bound")}
    return {"optimum": row["dp_optimum"], "lower_bound": row.get("lower_bound")}


def run_cells(cfg, cells: list[Cell], run_dir: Path, quick: bool = False, backend: str = "local", workers: int | None = None,
              address: str | None = None, progress: bool = True, desc: str = "cells", test_scenes=None,
              train_scenes=None) -> dict[str, dict]:
    """Run every cell not yet finished in ``run_dir/parts`` (module docstring); returns ``{key: result}``
    of every cell. A failed cell's result is ``{"ok": False, "error", "traceback"}``."""
    from dtlab.parallel import run_jobs

    parts = Parts(run_dir)
    keys = [c.key for c in cells]
    if len(set(keys)) != len(keys):
        raise ValueError(f"two cells share a key: {sorted(k for k in keys if keys.count(k) > 1)[0]!r}")
    done: dict[str, dict] = {}
    for c in cells:
        got = parts.get(c.key)
        if got is not None and got.get("ok", True):
            done[c.key] = got
    oracles = {c.oracle for c in cells if c.oracle is not None}
    cache_budget()  # a bad DTLAB_WORKER_CACHE_GB fails here, in one line, before any cell runs
    bar = tqdm(total=len(cells), initial=len(done), desc=desc, disable=not progress, dynamic_ncols=True, leave=False)
    while len(done) < len(cells):
        ready = [c for c in cells if c.key not in done and all(k in done for k in c.after)]
        if not ready:
            missing = next(c for c in cells if c.key not in done)
            raise ValueError(f"cell {missing.key} waits for cells {list(missing.after)}, not all of which are in the run")
        blocked = [c for c in ready if any(not done[k].get("ok", True) for k in c.after)]
        for c in blocked:  # a cell it needs failed: so does it
            done[c.key] = {"ok": False, "error": f"a cell it needs ({', '.join(c.after)}) failed", "traceback": ""}
            bar.update(1)
        ready = [c for c in ready if c not in blocked]
        # the cells whose values others read first (a learned cell trains without waiting for its
        # oracle cell, and computes the oracle itself if that is not done when it evaluates), then
        # the slowest first, so that the workers finish together
        ready.sort(key=lambda c: (c.key not in oracles, -c.cost))
        jobs = [(cfg, c, str(run_dir), quick, test_scenes, train_scenes) for c in ready]
        for i, outcome in run_jobs(run_cell, jobs, backend, workers, address):
            c = ready[i]
            bar.set_postfix_str(c.key)
            if outcome.ok:
                done[c.key] = parts.put(c.key, {"ok": True, **outcome.value})
            else:
                done[c.key] = {"ok": False, "error": outcome.error, "traceback": outcome.traceback}
            bar.update(1)
    bar.close()
    return {k: done[k] for k in keys}


def scene_days(paths, geometry) -> dict[str, list]:
    """Scene files as ``(Scene, SceneTables)`` days grouped by scenario (``ConfigError`` for none)."""
    from dtlab.envs.scene import load_scene
    from dtlab.envs.tables import compute_tables

    out: dict[str, list] = {}
    for p in paths:
        sc = load_scene(p)
        out.setdefault(sc.scenario, []).append((sc, compute_tables(sc, geometry)))
    return out


class ReproduceError(ValueError):
    """An experiment that could not finish (one line; the details are in the run folder)."""


def raise_failed(results: dict, run_dir: Path) -> None:
    """``ReproduceError`` naming the first failed cell (tracebacks in ``errors.log``) when any failed."""
    failed = failed_cells(results)
    log = run_dir / "errors.log"
    if not failed:
        log.unlink(missing_ok=True)  # an earlier session's failures, rerun now
    else:
        atomic_write_text(log, "".join(f"== {key}\n{r.get('traceback') or r.get('error')}\n" for key, r in failed))
        raise ReproduceError(f"{len(failed)} cell(s) failed, first {failed[0][0]}: {failed[0][1]['error']} "
                             f"(tracebacks in {log}; --resume --out {run_dir} reruns only those)")


def failed_cells(results: dict[str, dict]) -> list[tuple[str, dict]]:
    """``[(key, result)]`` of the cells that failed."""
    return [(k, r) for k, r in results.items() if not r.get("ok", True)]
