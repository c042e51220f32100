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
import time
from pathlib import Path
from typing import Any

import yaml
from tqdm.auto import tqdm

from algos.schema import METHOD_CONFIG_KEYS, ConfigError, apply_overrides, check_resume
from dtlab.config import CONFIG_DIR, load_reproduce, load_yaml, resolve_config
from dtlab.runs import Parts, claim_run_dir, run_status
from envs.files import atomic_write_text

BASE_KEYS = {"config", "method", "scenario", "quick", "seed", "method_config"}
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


def load_sweep(path: str | Path) -> dict:
    """Read and check a sweep file: ``{path, description, base, cells: [cell dict, ...]}``."""
    path = resolve_sweep(path).resolve()
    doc = load_yaml(path)
    unknown = sorted(set(doc) - {"description", "base", "fixed", "grid", "cells"})
    if unknown:
        raise ConfigError(f"{path}: unknown key {unknown[0]!r}; a sweep file has description, base, fixed, grid, cells")
    fixed = doc.get("fixed") or {}
    if not isinstance(fixed, dict):
        raise ConfigError(f"{path}: fixed must be a mapping of dotted key -> value (set in every cell)")
    base = doc.get("base")
    if not isinstance(base, dict) or "method" not in base and not _names_method(doc):
        raise ConfigError(f"{path}: base must be a mapping with at least 'method' (or sweep 'method' in the grid)")
    bad = sorted(set(base) - BASE_KEYS)
    if bad:
        raise ConfigError(f"{path}: base: unknown key {bad[0]!r}; expected some of {sorted(BASE_KEYS)}")
    base = {"config": "reproduce", "scenario": "cloud", "quick": False, "seed": None, **base}
    ref = Path(str(base["config"]))
    base["config"] = str(resolve_config(path.parent / ref if (path.parent / ref).exists() else base["config"]).resolve())
    if not isinstance(base["quick"], bool):
        raise ConfigError(f"{path}: base.quick must be true or false, got {base['quick']!r}")
    grid = doc.get("grid") or {}
    if not isinstance(grid, dict):
        raise ConfigError(f"{path}: grid must be a mapping of dotted key -> list of values")
    for k, v in grid.items():
        if not isinstance(v, list) or not v:
            raise ConfigError(f"{path}: grid.{k} must be a non-empty list of values, got {v!r}")
    extra = doc.get("cells") or [{}]
    if not isinstance(extra, list) or not all(isinstance(c, dict) for c in extra):
        raise ConfigError(f"{path}: cells must be a list of mappings (dotted key -> value)")
    keys = list(grid)
    cells = []
    for c in extra:
        for values in itertools.product(*(grid[k] for k in keys)):
            cell = {**fixed, **dict(zip(keys, values)), **c}
            if cell not in cells:
                cells.append(cell)
    if not cells:
        raise ConfigError(f"{path}: the sweep has no cells")
    out = {"path": str(path), "description": str(doc.get("description", "")), "base": base, "cells": cells,
           "swept": [k for k in dict.fromkeys(keys + [k for c in extra for k in c]) if k != "label"]}
    for cell in cells:  # every cell's config must load before any work starts
        cell_setup(out["base"], cell)
    return out


def _names_method(doc: dict) -> bool:
    return "method" in (doc.get("grid") or {}) or all("method" in c for c in (doc.get("cells") or [{}]))


def _yaml_value(v: Any) -> str:
    return json.dumps(v)  # JSON is YAML: numbers, strings, lists, null, true/false survive the round trip


def cell_setup(base: dict, cell: dict):
    """``(reproduce config, method, scenario, seed, method config or None)`` of one cell (``ConfigError``)."""
    from algos.trainer import apply_quick
    from dtlab.reproduce import is_fixed

    method = cell.get("method", base.get("method"))
    scen = cell.get("scenario", base["scenario"])
    rc, mc = [], []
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
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"sweep cell {cell}: seed must be an integer >= 0, got {seed!r}")
    if not isinstance(method, str):
        raise ConfigError(f"sweep cell {cell}: no method")
    if is_fixed(method):
        if mc:
            raise ConfigError(f"sweep cell {cell}: {method} has no params or trainer to set")
        return cfg, method, scen, seed, None
    from algos.registry import learner_names
    from algos.trainer import split_config

    if method not in learner_names():
        raise ConfigError(f"sweep cell {cell}: unknown method {method!r}")
    ref = base.get("method_config")
    mcfg = load_yaml(resolve_config(ref, "method")) if ref else cfg.learned.get(method)
    if mcfg is None:
        mcfg = load_yaml(resolve_config(method, "method", None))
    if base["quick"]:
        mcfg = apply_quick(method, mcfg)
    mcfg = apply_overrides(mcfg, mc, f"{method} config")
    split_config(method, mcfg)
    return cfg, method, scen, seed, mcfg


def cell_key(cell: dict) -> str:
    """A stable name of a cell (the folder and part of its results)."""
    text = json.dumps(cell, sort_keys=True)
    short = ",".join(f"{k.split('.')[-1]}={v}" for k, v in cell.items() if not isinstance(v, (list, dict)))[:60]
    return f"{short}-{hashlib.sha1(text.encode()).hexdigest()[:8]}".strip("-")


def run_cell(base: dict, cell: dict, out_dir: str) -> dict:
    """Train + evaluate one cell; ``{"rows", "val_percent", "seconds", "stopped_by"}`` (runs in a worker)."""
    from algos.trainer import fit
    from dtlab.runner import evaluate_planner, make_planner
    from envs.benchmark import Benchmark

    t0 = time.perf_counter()
    cfg, method, scen, seed, mcfg = cell_setup(base, cell)
    bench = Benchmark(cfg.benchmark(scen, base["quick"]), progress=False)
    val = None
    summ = {}
    if mcfg is None:
        planner = make_planner(method, scen, cfg=cfg, variant=cfg.variant)
    else:
        model_dir = Path(out_dir)
        planner, _ = fit(method, mcfg, bench.split("train"), bench.split("val"), model_dir, cfg.battery, seed=seed,
                         variant=cfg.variant, resume=(model_dir / "checkpoint.pt").exists())
        summ = json.loads((model_dir / "summary.json").read_text())
        val = summ.get("best_val_percent")
    results = evaluate_planner(planner, bench.split("test"), cfg.battery, cfg.variant)
    cols = {k: (json.dumps(v) if isinstance(v, (list, dict)) else v) for k, v in cell.items()}
    rows = [{**cols, "method": method, "scenario": scen, "seed": seed, "day": r.day, "reward": int(r.total_reward),
             "optimum": int(r.dp_optimum), "percent_of_optimum": round(r.percent_of_optimum, 4), "val_percent": val}
            for r in results]
    return {"rows": rows, "val_percent": val, "seconds": round(time.perf_counter() - t0, 3),
            "stopped_by": summ.get("stopped_by", "")}


def sweep(path: str | Path, out: str | Path | None = None, backend: str = "local", workers: int | None = None,
          address: str | None = None, resume: bool = False, progress: bool = True, echo=print) -> tuple[Path, int]:
    """Run every cell of the sweep file ``path``; returns ``(run folder, number of failed cells)``."""
    from dtlab.parallel import run_jobs
    from dtlab.provenance import provenance

    started = time.time()
    sw = load_sweep(path)
    run_dir = claim_run_dir(out, f"sweep-{Path(sw['path']).stem}", resume=resume)
    record = {"sweep": {k: sw[k] for k in ("description", "base", "cells")}}
    rec_path = run_dir / "sweep.yaml"
    if resume:
        try:
            old = yaml.safe_load(rec_path.read_text())
        except (OSError, yaml.YAMLError):
            raise ConfigError(f"--resume: {run_dir} has no readable sweep.yaml (not a sweep folder)") from None
        check_resume(old, record, rec_path)
    else:
        atomic_write_text(rec_path, yaml.safe_dump(record, sort_keys=False))
    with run_status(run_dir, "sweep", resume=resume):
        parts = Parts(run_dir)
        keys = [cell_key(c) for c in sw["cells"]]
        done = {k: parts.get(k) for k in keys}
        todo = [i for i, k in enumerate(keys) if done[k] is None or not done[k].get("ok")]
        bar = tqdm(total=len(keys), initial=len(keys) - len(todo), desc=f"sweep {Path(sw['path']).stem}", unit="cell",
                   disable=not progress, dynamic_ncols=True)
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
        failed = [(keys[i], done[keys[i]]) for i in range(len(keys)) if not done[keys[i]].get("ok")]
        write_sweep_report(sw, run_dir, [done[k] for k in keys], keys, provenance(started))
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
        if key in ("method", "scenario"):
            continue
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
