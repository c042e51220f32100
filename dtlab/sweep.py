"""``dtlab sweep FILE.yaml``: a grid of train + evaluate cells over dotted config keys, on a backend.

A sweep file (docs/sweeps.md; shipped ones in ``configs/sweeps/``)::

    description: Q-learning step size x seed on the quick cloud days
    base: {config: reproduce, method: qlearning, scenario: cloud, quick: true}
    fixed: {params.alpha_grid: null}        # set in every cell
    grid:                                  # every combination (a product)
      params.alpha: [0.4, 0.1]
      seed: [0, 1]
    cells:                                 # optional: explicit cells (each is crossed with the grid)
      - {label: paper, params.alpha_grid: null}

Keys of a cell: ``method``, ``scenario``, ``seed``, ``label``; ``params.*`` and ``trainer.*`` set
the method config (on top of its ``quick`` overrides with ``quick: true``); ``field.*`` is short
for ``benchmark.<scenario>.field.*``; any other dotted key overrides the reproduce config
(``geometry.lookahead_radius``, ``battery.sample_cost`` ...). Each cell trains its method on the
training days (selection on validation), evaluates on the test days, and gives one row per test
day. Cells run in parallel (:mod:`dtlab.parallel`); a failed cell is recorded with its error.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from tqdm.auto import tqdm

from dtlab.algos.schema import METHOD_CONFIG_KEYS, ConfigError, apply_overrides
from dtlab.config import CONFIG_DIR, load_reproduce, load_yaml, resolve_config
from dtlab.runs import Parts, open_recorded_run, run_status
from dtlab.envs.files import atomic_write_text

BASE_KEYS = {"config", "method", "scenario", "quick", "seed", "method_config", "measure"}
CELL_SPECIAL = ("method", "scenario", "seed", "label")
SWEEP_DIR = CONFIG_DIR / "sweeps"


def shipped_sweeps() -> list[str]:
    return sorted(p.stem for p in SWEEP_DIR.glob("*.yaml"))


def resolve_sweep(arg: str | Path) -> Path:
    """A sweep file path, or the shipped sweep of that name (``smoke`` -> ``configs/sweeps/smoke.yaml``)."""
    p = Path(arg)
    if p.exists() or p.suffix in (".yaml", ".yml"):
        return p
    cand = SWEEP_DIR / f"{arg}.yaml"
    if cand.is_file():
        return cand
    raise ConfigError(f"{arg}: no such sweep file, and no shipped sweep of that name (shipped: {', '.join(shipped_sweeps())})")


SWEEP_KEYS = {"description", "base", "fixed", "grid", "cells", "quick_fixed", "quick_grid", "ablation"}
MEASURES = ("candidates", "bc_acting")


#: default cap on the cells of one sweep (``--max-cells``): a grid is counted before it is expanded
MAX_CELLS = 10_000


def load_sweep(path: str | Path, quick: bool | None = None, overrides: list[str] | tuple = (),
               config: str | Path | None = None, max_cells: int = MAX_CELLS) -> dict:
    """Read and check a sweep file: ``{path, description, base, cells: [cell dict, ...], swept, ablation}``.

    ``quick`` (default: the file's ``base.quick``) runs on the quick benchmark days, with the
    method's quick overrides and the file's ``quick_fixed`` / ``quick_grid`` entries; ``overrides``
    (``KEY=VALUE``) apply to the reproduce config of every cell, before the cell's own keys;
    ``config`` replaces the file's ``base.config``; a grid of more than ``max_cells`` cells is refused
    before it is expanded. Every cell's config is loaded here, so a bad key fails before any work starts."""
    path = resolve_sweep(path).resolve()
    doc = load_yaml(path)
    unknown = sorted(set(doc) - SWEEP_KEYS)
    if unknown:
        raise ConfigError(f"{path}: unknown key {unknown[0]!r}; a sweep file has {', '.join(sorted(SWEEP_KEYS))}")
    base = doc.get("base")
    if not isinstance(base, dict):
        raise ConfigError(f"{path}: base must be a mapping (config, method, scenario, quick, ...)")
    bad = sorted(set(base) - BASE_KEYS)
    if bad:
        raise ConfigError(f"{path}: base: unknown key {bad[0]!r}; expected some of {sorted(BASE_KEYS)}")
    base = {"config": "reproduce", "scenario": "cloud", "quick": False, "seed": None, "method_config": None,
            "measure": [], **base}
    ref = Path(str(base["config"]))
    if config is not None:
        base["config"] = str(Path(config).resolve())
    else:
        base["config"] = str(resolve_config(path.parent / ref if (path.parent / ref).exists() else base["config"]).resolve())
    if quick is not None:
        base["quick"] = bool(quick)
    if not isinstance(base["quick"], bool):
        raise ConfigError(f"{path}: base.quick must be true or false, got {base['quick']!r}")
    if not isinstance(base["measure"], list) or set(base["measure"]) - set(MEASURES):
        raise ConfigError(f"{path}: base.measure must be a list of {list(MEASURES)}, got {base['measure']!r}")
    base["overrides"] = [str(o) for o in overrides]
    sections = {}
    for key in ("fixed", "grid", "quick_fixed", "quick_grid"):
        v = doc.get(key) or {}
        if not isinstance(v, dict):
            raise ConfigError(f"{path}: {key} must be a mapping of dotted key -> {'value' if 'fixed' in key else 'list of values'}")
        if "grid" in key:
            for k, vals in v.items():
                if not isinstance(vals, list) or not vals:
                    raise ConfigError(f"{path}: {key}.{k} must be a non-empty list of values, got {vals!r}")
        sections[key] = v
    fixed, grid = dict(sections["fixed"]), dict(sections["grid"])
    if base["quick"]:
        fixed.update(sections["quick_fixed"])
        grid.update(sections["quick_grid"])
    scen = base.pop("scenario")
    if isinstance(scen, list) and "scenario" not in grid:
        grid = {"scenario": scen, **grid}
    else:
        base["scenario"] = scen
    extra = doc.get("cells") or [{}]
    if not isinstance(extra, list) or not all(isinstance(c, dict) for c in extra):
        raise ConfigError(f"{path}: cells must be a list of mappings (dotted key -> value)")
    keys = list(grid)
    n_cells = math.prod(len(grid[k]) for k in keys) * len(extra)
    if n_cells > max_cells:
        raise ConfigError(f"{path}: the grid has {n_cells:,} cells, over the cap of {max_cells:,} (--max-cells)")
    cells, seen = [], set()
    for values in itertools.product(*(grid[k] for k in keys)):
        for c in extra:
            cell = {**fixed, **dict(zip(keys, values)), **c}
            key = json.dumps(cell, sort_keys=True, default=repr)
            if key not in seen:
                seen.add(key)
                cells.append(cell)
    out = {"path": str(path), "description": str(doc.get("description", "")), "base": base, "cells": cells,
           "ablation": doc.get("ablation"),
           "swept": list(dict.fromkeys((["label"] if any("label" in c for c in extra) else []) + keys
                                       + [k for c in extra for k in c if k != "label"]))}
    for cell in cells:
        cell_setup(base, cell)
    return out


def _yaml_value(v: Any) -> str:
    """``v`` as YAML text that reads back as ``v`` (``1e-09`` would read as a string; ``1.0e-09`` does not)."""
    text = yaml.safe_dump(v, default_flow_style=True, width=10**6).strip()
    return text[: -len("...")].strip() if text.endswith("...") else text


def cell_setup(base: dict, cell: dict):
    """``(reproduce config, method, scenario, seed, method config or None)`` of one cell (``ConfigError``)."""
    from dtlab.algos.trainer import apply_sections
    from dtlab.runner import is_fixed

    method = cell.get("method", base.get("method"))
    scen = cell.get("scenario", base.get("scenario"))
    rc, mc = list(base.get("overrides", [])), []
    for k, v in cell.items():
        if k in CELL_SPECIAL:
            continue
        head = k.split(".", 1)[0]
        if head in METHOD_CONFIG_KEYS:
            mc.append(f"{k}={_yaml_value(v)}")
        elif head == "field":
            rc.append(f"benchmark.{scen}.{k}={_yaml_value(v)}")
        else:
            rc.append(f"{k}={_yaml_value(v)}")
    cfg = load_reproduce(base["config"], rc)
    if scen not in cfg.scenarios:
        raise ConfigError(f"{base['config']}: scenario {scen!r} is not in it ({cfg.scenarios})")
    seed = cell.get("seed", cfg.seed if base.get("seed") is None else base["seed"])
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**32:
        raise ConfigError(f"sweep cell {cell}: seed must be an integer in [0, 2**32), got {seed!r}")
    if not isinstance(method, str):
        raise ConfigError(f"sweep cell {cell}: no method")
    if is_fixed(method):
        if mc:
            raise ConfigError(f"sweep cell {cell}: {method} has no params or trainer to set")
        return cfg, method, scen, seed, None
    from dtlab.algos.registry import learner_names
    from dtlab.algos.trainer import split_config

    if method not in learner_names():
        raise ConfigError(f"sweep cell {cell}: unknown method {method!r}")
    ref = base.get("method_config")
    if isinstance(ref, dict):  # inline (``{}``: the method's code defaults)
        mcfg = dict(ref)
    elif ref:
        mcfg = load_yaml(resolve_config(ref, "method"))
    else:
        mcfg = cfg.learned.get(method) or load_yaml(resolve_config(method, "method", None))
    mcfg = apply_sections(method, mcfg, scen, base["quick"])
    mcfg = apply_overrides(mcfg, mc, f"{method} config")
    split_config(method, mcfg)
    return cfg, method, scen, seed, mcfg


def cell_key(cell: dict) -> str:
    """A stable name of a cell (the folder and part of its results)."""
    text = json.dumps(cell, sort_keys=True)
    short = ",".join(f"{k.split('.')[-1]}={v}" for k, v in cell.items() if not isinstance(v, (list, dict)))[:60]
    return f"{short}-{hashlib.sha1(text.encode()).hexdigest()[:8]}".strip("-")


def run_cell(base: dict, cell: dict, out_dir: str) -> dict:
    """Train + evaluate one sweep cell through the one runner (:func:`dtlab.cells.run_cell`):
    ``{"rows", "val_percent", "seconds", "stopped_by", ...}`` (runs in a worker)."""
    from dtlab.algos.evaluate import evaluate_days
    from dtlab.cells import Cell, run_cell_with_planner, variant_section
    from dtlab.envs.benchmark import Benchmark

    cfg, method, scen, seed, mcfg = cell_setup(base, cell)
    test = Benchmark(cfg.benchmark(scen, base["quick"]), progress=False).split("test")
    extra: dict = {}
    on_eval = None
    if "candidates" in base["measure"] and mcfg is not None:  # test % of every candidate the validation days chose among
        extra["candidates"] = []

        def on_eval(trainer, cand, score, _acc=extra["candidates"]):
            _acc.append(float(np.mean([r.percent_of_optimum for r in
                                       evaluate_days(cand, test, cfg.battery, split="test", variant=cfg.variant)])))

    # bc_acting: train only; the test rows come from the one pass per day that scores both acting modes
    acting = "bc_acting" in base["measure"] and mcfg is not None
    c = Cell(cell_key(cell), scen, method, seed, variant_section(cfg.variant), method_config=mcfg,
             kind="train" if acting else "evaluate")
    res, planner = run_cell_with_planner(cfg, c, out_dir, base["quick"], on_eval=on_eval, model_dir=out_dir)
    if acting:
        t0 = time.perf_counter()
        extra["acting"], res["rows"] = bc_acting(planner, test, cfg.battery, with_rows=True)
        res["seconds"] = round(res["seconds"] + time.perf_counter() - t0, 3)
    val = res.get("val_percent")
    if mcfg is not None:
        summ = json.loads((Path(out_dir) / "summary.json").read_text())
        extra["trained"] = {k: v for k, v in summ.items() if k.startswith("learner_") or k in ("iterations", "frames")}
        extra["train_steps"] = int(min(getattr(d, "tables", d).T
                                       for d in Benchmark(cfg.benchmark(scen, base["quick"]), progress=False).split("train")))
        extra["planner_meta"] = res.get("planner_meta", {}) or dict(getattr(planner, "meta", None) or {})
    cols = {k: (json.dumps(v) if isinstance(v, (list, dict)) else v) for k, v in cell.items()}
    rows = [{**cols, "method": method, "scenario": scen, "seed": seed, "day": r["day"], "reward": int(r["total_reward"]),
             "optimum": int(r["dp_optimum"]), "val_percent": val,
             "percent_of_optimum": 100.0 * r["total_reward"] / r["dp_optimum"] if r["dp_optimum"] > 0 else 100.0}
            for r in res["rows"]]
    return {"rows": rows, "val_percent": val, "seconds": res["seconds"], "stopped_by": res.get("stopped_by", ""), **extra}


def bc_acting(planner, days, battery, with_rows: bool = False):
    """Test % per day of a BC planner with deterministic (p >= 0.5) and with the paper's stochastic
    acting (a ~ Bernoulli(p)), from one pass of the network per day. ``with_rows``: also the
    evaluation rows of the planner's own acting mode (what :func:`dtlab.algos.evaluate.evaluate_days`
    gives), as ``(measure, rows)``."""
    from dtlab.algos.evaluate import DayResult, day_input, day_optimum, play_action_table

    selected = "stochastic" if planner.stochastic else "deterministic"
    out = {"deterministic": [], "stochastic": [], "selected": selected}
    rows = []
    for i, d in enumerate(days):
        di = day_input(d, battery, i)
        z = planner.logits(di, battery.n_soc)
        opt = day_optimum(di)
        for mode in ("deterministic", "stochastic"):
            total, mix, moved = play_action_table(planner.table_from_logits(z, di.day_seed, mode == "stochastic"), di)
            out[mode].append(100.0 * total / opt if opt > 0 else 100.0)
            if mode == selected:
                rows.append(DayResult(planner.name, di.name, getattr(d, "split", "test"), total, opt, np.asarray(mix),
                                      int(moved)).as_row())
    return (out, rows) if with_rows else out


def run_cells(sw: dict, run_dir: Path, backend: str = "local", workers: int | None = None, address: str | None = None,
              progress: bool = True, echo=print) -> tuple[list[str], list[dict]]:
    """Run the cells of a loaded sweep not yet finished in ``run_dir/parts``: ``(keys, results)``
    in cell order (a result is ``{"ok": False, "error", "traceback", "cell"}`` for a failed cell)."""
    from dtlab.cells import cache_budget
    from dtlab.parallel import run_jobs

    cache_budget()  # a bad DTLAB_WORKER_CACHE_GB fails here, in one line, before any cell runs
    parts = Parts(run_dir)
    keys = [cell_key(c) for c in sw["cells"]]
    done = {k: parts.get(k) for k in keys}
    todo = [i for i, k in enumerate(keys) if done[k] is None or not done[k].get("ok")]
    bar = tqdm(total=len(keys), initial=len(keys) - len(todo), desc=f"sweep {Path(sw['path']).stem}", unit="cell",
               disable=not progress, dynamic_ncols=True, leave=False)
    jobs = [(sw["base"], sw["cells"][i], str(run_dir / "cells" / keys[i])) for i in todo]
    for j, outcome in run_jobs(run_cell, jobs, backend, workers, address):
        i = todo[j]
        value = {"ok": True, **outcome.value} if outcome.ok else {"ok": False, "error": outcome.error,
                                                                   "traceback": outcome.traceback}
        done[keys[i]] = parts.put(keys[i], {"cell": sw["cells"][i], **value})
        if not outcome.ok:
            echo(f"cell {keys[i]} failed: {outcome.error}")
        bar.update(1)
    bar.close()
    return keys, [done[k] for k in keys]


class CellsFailed(Exception):
    """Some cells of a sweep raised (recorded in the run folder; the others finished)."""


def sweep(path: str | Path, out: str | Path | None = None, backend: str = "local", workers: int | None = None,
          address: str | None = None, resume: bool = False, progress: bool = True, echo=print,
          quick: bool | None = None, overrides: list[str] | tuple = (), max_cells: int = MAX_CELLS) -> tuple[Path, int]:
    """Run every cell of the sweep file ``path``; returns ``(run folder, number of failed cells)``."""
    from dtlab.provenance import provenance, provenance_start

    started = provenance_start()
    sw = load_sweep(path, quick, overrides, max_cells=max_cells)
    echo(f"{len(sw['cells'])} cells")
    record = {"sweep": {k: sw[k] for k in ("description", "base", "cells")}}
    run_dir = open_recorded_run(out, f"sweep-{Path(sw['path']).stem}", record, "sweep.yaml", resume)
    try:
        with run_status(run_dir, "sweep", resume=resume):
            keys, results = run_cells(sw, run_dir, backend, workers, address, progress, echo)
            failed = [k for k, r in zip(keys, results) if not r.get("ok")]
            write_sweep_report(sw, run_dir, results, keys, provenance(started))
            if sw["ablation"] and not failed:
                from dtlab.ablations import ablation_figure

                echo(f"figure: {ablation_figure(sw, results, run_dir)}")
            if failed:  # the run is not complete: status.json says failed, and --resume reruns those cells
                raise CellsFailed(f"{len(failed)} of {len(keys)} cells failed, first {failed[0]}")
    except CellsFailed:
        pass
    echo(f"{len(keys) - len(failed)} of {len(keys)} cells done" + (f", {len(failed)} failed (see summary.md)" if failed else ""))
    echo(f"run folder: {run_dir}")
    return run_dir, len(failed)


def write_sweep_report(sw: dict, run_dir: Path, results: list[dict], keys: list[str], prov: dict) -> None:
    """``results.csv``, ``summary.md`` (mean ± sd over seeds and days per cell group), one plot per swept key."""
    import numpy as np

    from dtlab.provenance import provenance_line
    from dtlab.report import write_csv

    rows = [r for res in results if res.get("ok") for r in res["rows"]]
    write_csv(rows, run_dir / "results.csv")
    swept = [k for k in sw["swept"] if k != "seed"]
    groups: dict = {}
    for res in results:
        if not res.get("ok"):
            continue
        cell = res["cell"]
        g = tuple((k, json.dumps(cell.get(k))) for k in swept)
        pct = [r["percent_of_optimum"] for r in res["rows"]]
        groups.setdefault(g, []).append((float(np.mean(pct)), float(np.std(pct, ddof=1)) if len(pct) > 1 else 0.0,
                                         res.get("seconds", 0.0)))
    lines = [f"# Sweep {Path(sw['path']).stem}", "", sw["description"], "", provenance_line(prov), "",
             f"Base: {json.dumps(sw['base'])}", "",
             "| " + " | ".join(swept) + " | cells | % of DP optimum (mean over seeds) | sd over seeds | sd over days |"
             " seconds per cell |", "|" + "---|" * len(swept) + "---:|---:|---:|---:|---:|"]
    summary = []
    for g, vals in groups.items():
        m = np.array(vals)
        sd_seeds = float(m[:, 0].std(ddof=1)) if len(m) > 1 else None
        summary.append({**{k: json.loads(v) for k, v in g}, "cells": len(m), "mean": float(m[:, 0].mean()),
                        "sd_seeds": sd_seeds, "sd_days": float(m[:, 1].mean()), "seconds": float(m[:, 2].mean())})
        lines.append("| " + " | ".join(str(json.loads(v)) for _, v in g) + f" | {len(m)} | {m[:, 0].mean():.2f} | "
                     f"{'–' if sd_seeds is None else f'{sd_seeds:.2f}'} | {m[:, 1].mean():.2f} | {m[:, 2].mean():.1f} |")
    failed = [(k, r) for k, r in zip(keys, results) if not r.get("ok")]
    if failed:
        lines += ["", "## Failed cells", ""] + [f"- `{k}` {json.dumps(r['cell'])}: {r['error']}" for k, r in failed]
    figs = []
    for key in swept:
        if key in ("method", "scenario") or not all(key in r["cell"] for r in results if r.get("ok")):
            continue  # one plot per key that every cell sets
        figs.append(plot_key(summary, key, swept, run_dir / f"{key.replace('.', '_')}.png", Path(sw["path"]).stem))
    lines += [""] + [f"![{f.stem}]({f.name})" for f in figs if f is not None]
    atomic_write_text(run_dir / "summary.md", "\n".join(lines) + "\n")
    atomic_write_text(run_dir / "summary.json", json.dumps({"groups": summary, "failed": [k for k, _ in failed]}, indent=2))
    atomic_write_text(run_dir / "provenance.json", json.dumps(prov, indent=2) + "\n")


def plot_key(summary: list[dict], key: str, swept: list[str], path: Path, title: str) -> Path | None:
    """Percent of the DP optimum against ``key``: one line per combination of the other swept keys
    (error bars: sd over seeds, else over days)."""
    from dtlab.report import save_figure

    pts = [s for s in summary if isinstance(s.get(key), (int, float)) and not isinstance(s.get(key), bool)]
    if not pts:
        pts = summary
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    others = [k for k in swept if k != key]
    lines: dict = {}
    for s in pts:
        lines.setdefault(tuple(str(s.get(k)) for k in others), []).append(s)
    fig, ax = plt.subplots(figsize=(6, 4))
    numeric = all(isinstance(s.get(key), (int, float)) and not isinstance(s.get(key), bool) for s in pts)
    for i, (lab, ss) in enumerate(sorted(lines.items())):
        ss = sorted(ss, key=lambda s: s[key] if numeric else str(s[key]))
        x = [s[key] if numeric else str(s[key]) for s in ss]
        err = [s["sd_seeds"] if s["sd_seeds"] is not None else s["sd_days"] for s in ss]
        label = ", ".join(f"{k.split('.')[-1]}={v}" for k, v in zip(others, lab)) or None
        ax.errorbar(x, [s["mean"] for s in ss], yerr=err, fmt="-o", capsize=3, color=f"C{i % 10}", label=label)
    ax.set_xlabel(key)
    ax.set_ylabel("percent of DP optimum (test days)")
    ax.set_title(f"sweep {title}: {key}")
    ax.grid(alpha=0.3)
    if any(lines):
        ax.legend(fontsize=7)
    fig.tight_layout()
    return save_figure(fig, path)


def run_ablation(path: str | Path, cfg, run_dir: str | Path, quick: bool = False, progress: bool = False,
                 workers: int | None = None) -> Path:
    """Run the ablation sweep file ``path`` with the reproduce config ``cfg`` (its file and its
    ``--set`` overrides) into ``run_dir/ablations`` (cells under ``ablations/<name>/``, resumable);
    returns the figure. ``ConfigError`` when a cell failed (its error in the message)."""
    sw = load_sweep(path, quick, cfg.overrides, config=cfg.path)
    if not sw["ablation"]:
        raise ConfigError(f"{path}: not an ablation sweep (no 'ablation:' key)")
    out = Path(run_dir) / "ablations"
    keys, results = run_cells(sw, out / sw["ablation"], "local", workers, progress=progress)
    failed = [(k, r) for k, r in zip(keys, results) if not r.get("ok")]
    if failed:
        raise ConfigError(f"ablation {sw['ablation']}: cell {failed[0][0]} failed: {failed[0][1]['error']}")
    from dtlab.ablations import ablation_figure

    return ablation_figure(sw, results, out)
