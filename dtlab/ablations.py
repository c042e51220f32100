"""The paper's training ablations: Figure 5 (Q-learning vs number of training states N), Figure 6
(BC vs fraction of demonstrations), and the Q-learning step-size ablation (docs/learners.md).

Every model is trained through :func:`algos.trainer.fit` on the training days, with the trainer's
selection on the validation days. The figure values are test-day performance (the paper's figures
show test performance): test days are only *measured* here, never used to choose anything.

Each ``run_*(acfg, cfg, run_dir, quick=False, progress=False)`` takes its ablation config (a parsed
``configs/ablations/*.yaml``, validated here), the reproduce config (``dtlab.config.ReproduceConfig``
for battery, seed and benchmark days; a :class:`~envs.benchmark.Benchmark` or a
``{scenario: Benchmark}`` mapping also works), and a run folder. It writes
``<run_dir>/ablations/<name>.csv`` / ``.json`` (one row per point) and ``<name>.png``, and returns
the list of figure paths. ``*_rows`` give the rows alone.
"""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from tqdm.auto import tqdm

from algos.evaluate import day_input, day_optimum, evaluate_days, play_action_table
from algos.schema import ConfigError, Field, check_section
from algos.trainer import fit
from dtlab.report import save_figure, write_csv
from envs.battery import Battery
from envs.files import atomic_write_text

SETTING_KEYS = {"label", "params", "trainer"}

FIG5_FIELDS = {
    "ablation": Field(str, "fig5_qlearning_n"),
    "description": Field(str, ""),
    "scenarios": Field(list, None, nullable=True, doc="subset of the reproduce config's scenarios"),
    "n_values": Field(list, [1000, 3000, 5000, 10000, 20000, 40000, 86400]),
    "quick_n_values": Field(list, [500, 1000, 3000, 6000, 12000]),
    "settings": Field(list, [{"label": "alpha 0.4 (paper)", "params": {"alpha": 0.4}}]),
    "pooled": Field(bool, True, doc="also train one table on the first N steps of every training day"),
}
FIG6_FIELDS = {
    "ablation": Field(str, "fig6_bc_fraction"),
    "description": Field(str, ""),
    "scenarios": Field(list, None, nullable=True),
    "fractions": Field(list, [0.0034, 0.01, 0.0175, 0.0241]),
    "quick_fractions": Field(list, None, nullable=True),
    "params": Field(dict, {}, doc="BC params (on top of the code defaults)"),
    "trainer": Field(dict, {}, doc="trainer section of each BC fit"),
    "quick_trainer": Field(dict, None, nullable=True),
}
STEPSIZE_FIELDS = {
    "ablation": Field(str, "qlearning_stepsize"),
    "description": Field(str, ""),
    "scenarios": Field(list, None, nullable=True),
    "settings": Field(list, [{"label": "paper", "params": {"alpha": 0.4}}]),
}


# ----------------------------------------------------------------------------------------------
# helpers
# ----------------------------------------------------------------------------------------------
def _check(acfg: dict | None, fields: dict, name: str) -> dict:
    c = check_section(acfg, fields, f"ablation {name}")
    if c["ablation"] != name:
        raise ConfigError(f"ablation {name}: config is for ablation {c['ablation']!r}")
    return c


def _settings(settings: list, where: str) -> list[dict]:
    out = []
    for i, s in enumerate(settings):
        if not isinstance(s, dict) or "label" not in s or set(s) - SETTING_KEYS:
            raise ConfigError(f"{where}.settings[{i}]: expected a mapping with 'label' and optional 'params', 'trainer'")
        out.append({"label": str(s["label"]), "params": dict(s.get("params") or {}), "trainer": dict(s.get("trainer") or {})})
    if not out:
        raise ConfigError(f"{where}.settings: empty")
    return out


def _numbers(values, kind, where: str, lo=None, hi=None) -> list:
    if not isinstance(values, list) or not values:
        raise ConfigError(f"{where}: expected a non-empty list")
    for v in values:
        if isinstance(v, bool) or not isinstance(v, (int, float) if kind is float else int):
            raise ConfigError(f"{where}: expected {kind.__name__} values, got {v!r}")
        if (lo is not None and v <= lo) or (hi is not None and v > hi):
            raise ConfigError(f"{where}: values must be in ({lo}, {hi}], got {v!r}")
    return [kind(v) for v in values]


def _context(cfg: Any, quick: bool, scenarios: list | None) -> tuple[dict, Battery, int]:
    """``({scenario: Benchmark}, battery, seed)`` from a ReproduceConfig, a Benchmark or a mapping."""
    from envs.benchmark import Benchmark

    if hasattr(cfg, "benchmark") and hasattr(cfg, "scenarios"):  # dtlab.config.ReproduceConfig
        scen = list(cfg.scenarios)
        if scenarios:
            unknown = [s for s in scenarios if s not in scen]
            if unknown:
                raise ConfigError(f"ablation scenarios {unknown} are not in the reproduce config {scen}")
            scen = list(scenarios)
        return {s: Benchmark(cfg.benchmark(s, quick)) for s in scen}, cfg.battery, int(cfg.seed)
    benches = {cfg.spec.scenario: cfg} if isinstance(cfg, Benchmark) else dict(cfg)
    if scenarios:
        benches = {s: b for s, b in benches.items() if s in scenarios}
    return benches, Battery(), 0


def _stats(pct) -> dict:
    pct = np.asarray(pct, dtype=float)
    return {"mean": float(pct.mean()), "std": float(pct.std(ddof=1)) if pct.size > 1 else 0.0,
            "min": float(pct.min()), "max": float(pct.max())}


def _test_pct(planner, days, battery) -> list[float]:
    return [r.percent_of_optimum for r in evaluate_days(planner, days, battery, "test")]


def _save(fig, path: Path, suptitle: str | None = None) -> Path:
    """Title, lay out, write and close ``fig``; returns ``path``."""

    if suptitle:
        fig.suptitle(suptitle)
    fig.tight_layout()
    return save_figure(fig, path, 120)


def _run(rows_fn, plot_fn, name: str, acfg, cfg, run_dir, quick: bool, progress: bool) -> list[Path]:
    """Rows of one ablation into ``run_dir/ablations/<name>.csv|json`` and its PNG; returns ``[png]``."""
    rows = rows_fn(acfg, cfg, quick, progress)
    out = Path(run_dir) / "ablations"
    _write(rows, out, name)
    return [plot_fn(rows, out / f"{name}.png", " (quick)" if quick else "")]


def _write(rows: list[dict], out: Path, name: str) -> None:
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / f"{name}.json", json.dumps(rows, indent=2) + "\n")
    write_csv(rows, out / f"{name}.csv")


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


# ----------------------------------------------------------------------------------------------
# Figure 5: Q-learning vs N
# ----------------------------------------------------------------------------------------------
def fig5_rows(acfg: dict | None, cfg: Any, quick: bool = False, progress: bool = False) -> list[dict]:
    """One row per (scenario, setting, N): test % of the per-day models (one per training day,
    trained on its first N steps: the paper's Figure 5), of the one the validation days pick, and
    of a table trained on the first N steps of every training day (``pooled``)."""
    c = _check(acfg, FIG5_FIELDS, "fig5_qlearning_n")
    settings = _settings(c["settings"], "fig5_qlearning_n")
    ns = _numbers(c["quick_n_values"] if quick else c["n_values"], int, "fig5_qlearning_n.n_values", lo=0)
    benches, battery, seed = _context(cfg, quick, c["scenarios"])
    rows = []
    tasks = [(s, st, n) for s in benches for st in settings for n in ns]
    bar = tqdm(tasks, desc="ablation fig5", disable=not progress, leave=False)
    with tempfile.TemporaryDirectory(prefix="dtlab-fig5-") as tmp:
        for k, (scen, st, n) in enumerate(bar):
            b = benches[scen]
            train, val, test = b.split("train"), b.split("val"), b.split("test")
            n_eff = min(n, min(getattr(d, "tables", d).T for d in train))
            per_day: list[float] = []

            def record(trainer, planner, score, _acc=per_day):
                _acc.append(float(np.mean(_test_pct(planner, test, battery))))

            params = {**st["params"], "first_n": n_eff, "mode": "per_day"}
            t0 = time.perf_counter()
            sel, _ = fit("qlearning", {"params": params, "trainer": {"eval_every": 1, **st["trainer"]}}, train, val,
                         Path(tmp) / f"{k}-per-day", battery, seed, on_eval=record)
            row = {"scenario": scen, "setting": st["label"], "n": n, "n_used": n_eff, "models": len(per_day),
                   **{f"per_day_{key}": v for key, v in _stats(per_day).items()},
                   "selected_test": float(np.mean(_test_pct(sel, test, battery)))}
            if c["pooled"]:
                pooled, _ = fit("qlearning", {"params": {**st["params"], "first_n": n_eff, "mode": "pooled"},
                                              "trainer": {"eval_every": 1, **st["trainer"]}},
                                train, val, Path(tmp) / f"{k}-pooled", battery, seed)
                row["pooled_test"] = float(np.mean(_test_pct(pooled, test, battery)))
            row["seconds"] = round(time.perf_counter() - t0, 3)
            rows.append(row)
    return rows


def plot_fig5(rows: list[dict], path: Path, title: str = "") -> Path:
    """Percent of the DP optimum vs N: per-day models (mean, min-max band), val-selected, pooled."""
    plt = _plt()
    scens = list(dict.fromkeys(r["scenario"] for r in rows))
    fig, axes = plt.subplots(1, len(scens), figsize=(5.5 * len(scens), 4), squeeze=False)
    for ax, scen in zip(axes[0], scens):
        for i, label in enumerate(dict.fromkeys(r["setting"] for r in rows if r["scenario"] == scen)):
            rs = sorted((r for r in rows if r["scenario"] == scen and r["setting"] == label), key=lambda r: r["n"])
            x = [r["n_used"] for r in rs]
            col = f"C{i}"
            ax.plot(x, [r["per_day_mean"] for r in rs], "-o", color=col, label=f"{label}: per-day models (mean)")
            ax.fill_between(x, [r["per_day_min"] for r in rs], [r["per_day_max"] for r in rs], color=col, alpha=0.15)
            ax.plot(x, [r["selected_test"] for r in rs], "s", color=col, mfc="none", label=f"{label}: picked on val")
            if "pooled_test" in rs[0]:
                ax.plot(x, [r["pooled_test"] for r in rs], "--^", color=col, label=f"{label}: all training days")
        ax.set_xscale("log")
        ax.set_xlabel("N: first N steps of each training day")
        ax.set_ylabel("percent of DP optimum (test days)")
        ax.set_title(f"{scen}{title}")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    return _save(fig, path, "Figure 5: Q-learning (backward sweep) vs training states")


def run_fig5(acfg: dict | None, cfg: Any, run_dir: str | Path, quick: bool = False, progress: bool = False) -> list[Path]:
    """Figure 5 into ``run_dir/ablations`` (rows as CSV/JSON, the PNG); returns ``[png]``."""
    return _run(fig5_rows, plot_fig5, "fig5_qlearning_n", acfg, cfg, run_dir, quick, progress)


# ----------------------------------------------------------------------------------------------
# Figure 6: BC vs fraction of demonstrations
# ----------------------------------------------------------------------------------------------
def fig6_rows(acfg: dict | None, cfg: Any, quick: bool = False, progress: bool = False) -> list[dict]:
    """One row per (scenario, fraction): BC trained on that share of the ``(t, SOC)`` states,
    selected on validation; test % with deterministic and with the paper's stochastic acting."""
    from algos.bc import BCPlanner
    c = _check(acfg, FIG6_FIELDS, "fig6_bc_fraction")
    fr = c["quick_fractions"] if (quick and c["quick_fractions"]) else c["fractions"]
    fractions = _numbers(fr, float, "fig6_bc_fraction.fractions", lo=0.0, hi=1.0)
    trainer = c["quick_trainer"] if (quick and c["quick_trainer"] is not None) else c["trainer"]
    benches, battery, seed = _context(cfg, quick, c["scenarios"])
    rows = []
    tasks = [(s, f) for s in benches for f in fractions]
    bar = tqdm(tasks, desc="ablation fig6", disable=not progress, leave=False)
    with tempfile.TemporaryDirectory(prefix="dtlab-fig6-") as tmp:
        for k, (scen, frac) in enumerate(bar):
            b = benches[scen]
            train, val, test = b.split("train"), b.split("val"), b.split("test")
            t0 = time.perf_counter()
            planner, path = fit("bc", {"params": {**c["params"], "fraction": frac}, "trainer": trainer}, train, val,
                                Path(tmp) / str(k), battery, seed)
            train_s = time.perf_counter() - t0
            summ = json.loads((Path(tmp) / str(k) / "summary.json").read_text())
            assert isinstance(planner, BCPlanner)
            pct = {"deterministic": [], "stochastic": []}
            for i, d in enumerate(test):  # logits once per day, both acting modes
                di = day_input(d, battery, i)
                z = planner.logits(di.tables, battery.n_soc)
                opt = day_optimum(di)
                for mode in pct:
                    total, _, _ = play_action_table(planner.table_from_logits(z, di.day_seed, mode == "stochastic"), di)
                    pct[mode].append(100.0 * total / opt if opt > 0 else 100.0)
            rows.append({
                "scenario": scen, "fraction": frac, "demonstrations": summ.get("learner_demonstrations"),
                "share_of_states": summ.get("learner_share_of_states"), "val_percent": summ.get("best_val_percent"),
                "acting_selected": "stochastic" if planner.stochastic else "deterministic",
                **{f"test_{m}_{key}": v for m in pct for key, v in _stats(pct[m]).items()},
                "train_s": round(train_s, 3), "seconds": round(time.perf_counter() - t0, 3),
            })
    return rows


def plot_fig6(rows: list[dict], path: Path, title: str = "") -> Path:
    """Percent of the DP optimum vs the share of states kept as demonstrations."""
    plt = _plt()
    scens = list(dict.fromkeys(r["scenario"] for r in rows))
    fig, axes = plt.subplots(1, len(scens), figsize=(5.5 * len(scens), 4), squeeze=False)
    for ax, scen in zip(axes[0], scens):
        rs = sorted((r for r in rows if r["scenario"] == scen), key=lambda r: r["fraction"])
        x = [100 * r["fraction"] for r in rs]
        for i, mode in enumerate(("deterministic", "stochastic")):
            m = np.array([r[f"test_{mode}_mean"] for r in rs])
            sd = np.array([r[f"test_{mode}_std"] for r in rs])
            label = "p >= 0.5" if mode == "deterministic" else "a ~ Bernoulli(p) (paper)"
            ax.errorbar(x, m, yerr=sd, fmt="-o", color=f"C{i}", capsize=3, label=label)
        ax.set_xlabel("demonstrations, percent of all (t, SOC) states")
        ax.set_ylabel("percent of DP optimum (test days)")
        ax.set_title(f"{scen}{title}")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    return _save(fig, path, "Figure 6: behavioural cloning vs amount of demonstrations")


def run_fig6(acfg: dict | None, cfg: Any, run_dir: str | Path, quick: bool = False, progress: bool = False) -> list[Path]:
    """Figure 6 into ``run_dir/ablations``; returns ``[png]``."""
    return _run(fig6_rows, plot_fig6, "fig6_bc_fraction", acfg, cfg, run_dir, quick, progress)


# ----------------------------------------------------------------------------------------------
# Q-learning step size: the paper's setting beside better ones
# ----------------------------------------------------------------------------------------------
def stepsize_rows(acfg: dict | None, cfg: Any, quick: bool = False, progress: bool = False) -> list[dict]:
    """One row per (scenario, setting): validation and test % of the Q-table the trainer selects."""
    c = _check(acfg, STEPSIZE_FIELDS, "qlearning_stepsize")
    settings = _settings(c["settings"], "qlearning_stepsize")
    benches, battery, seed = _context(cfg, quick, c["scenarios"])
    rows = []
    tasks = [(s, st) for s in benches for st in settings]
    bar = tqdm(tasks, desc="ablation step size", disable=not progress, leave=False)
    with tempfile.TemporaryDirectory(prefix="dtlab-stepsize-") as tmp:
        for k, (scen, st) in enumerate(bar):
            b = benches[scen]
            train, val, test = b.split("train"), b.split("val"), b.split("test")
            t0 = time.perf_counter()
            planner, _ = fit("qlearning", {"params": st["params"], "trainer": st["trainer"]}, train, val,
                             Path(tmp) / str(k), battery, seed)
            train_s = time.perf_counter() - t0
            summ = json.loads((Path(tmp) / str(k) / "summary.json").read_text())
            test_pct = _test_pct(planner, test, battery)
            rows.append({
                "scenario": scen, "setting": st["label"], "step_size": planner.meta.get("step_size"),
                "alpha": planner.meta.get("alpha") if planner.meta.get("step_size") == "constant" else None,
                "sweeps": planner.meta.get("sweeps"), "gamma": planner.meta.get("gamma"),
                "val_percent": summ.get("best_val_percent"),
                **{f"test_{key}": v for key, v in _stats(test_pct).items()},
                "visited_states": summ.get("learner_visited_states"), "train_s": round(train_s, 3),
            })
    return rows


def plot_stepsize(rows: list[dict], path: Path, title: str = "") -> Path:
    """Grouped bars: test percent of the DP optimum per setting and scenario (error bar = std over days)."""
    plt = _plt()
    scens = list(dict.fromkeys(r["scenario"] for r in rows))
    labels = list(dict.fromkeys(r["setting"] for r in rows))
    fig, ax = plt.subplots(figsize=(2.0 + 1.3 * len(labels), 4.2))
    w = 0.8 / max(1, len(scens))
    for j, scen in enumerate(scens):
        vals = [next((r for r in rows if r["scenario"] == scen and r["setting"] == lab), None) for lab in labels]
        x = np.arange(len(labels)) + (j - (len(scens) - 1) / 2) * w
        m = [v["test_mean"] if v else np.nan for v in vals]
        sd = [v["test_std"] if v else 0 for v in vals]
        bars = ax.bar(x, m, w, yerr=sd, capsize=3, label=scen, color=f"C{j}")
        for bx, v in zip(bars, m):
            if np.isfinite(v):
                ax.text(bx.get_x() + bx.get_width() / 2, v + 0.5, f"{v:.1f}", ha="center", va="bottom", fontsize=7)
    ax.set_xticks(np.arange(len(labels)))
    ax.set_xticklabels(labels, fontsize=8, rotation=10)
    ax.set_ylabel("percent of DP optimum (test days)")
    lo = min((r["test_min"] for r in rows), default=0)
    ax.set_ylim(max(0, lo - 10), 102)
    ax.set_title(f"Q-learning step size: paper setting vs alternatives{title}")
    ax.grid(axis="y", alpha=0.3)
    ax.legend()
    return _save(fig, path)


def run_stepsize(acfg: dict | None, cfg: Any, run_dir: str | Path, quick: bool = False, progress: bool = False) -> list[Path]:
    """Step-size ablation into ``run_dir/ablations``; returns ``[png]``."""
    return _run(stepsize_rows, plot_stepsize, "qlearning_stepsize", acfg, cfg, run_dir, quick, progress)


# names the reproduce config may use under ``ablations:`` (``run_<name>``)
run_fig5_qlearning_n = run_fig5
run_fig6_bc_fraction = run_fig6
run_qlearning_stepsize = run_stepsize
