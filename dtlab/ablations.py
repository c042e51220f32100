"""The paper's training ablations as sweeps: Figure 5 (Q-learning vs number of training states N),
Figure 6 (BC vs fraction of demonstrations), and the Q-learning step-size ablation (docs/learners.md).

Each is a sweep file (``configs/sweeps/fig5_qlearning_n.yaml``, ``fig6_bc_fraction.yaml``,
``qlearning_stepsize.yaml``) run by :mod:`dtlab.sweep`, from ``dtlab sweep FILE`` or from
``dtlab reproduce``. Every model is trained through :func:`dtlab.algos.trainer.fit` on the training days
with the trainer's selection on the validation days; the figure values are test-day performance
(the paper's figures show test performance): test days are only *measured*, never used to choose.
This module turns a sweep's cell results into the figure's rows (``<name>.csv`` / ``.json``) and
draws the figure.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from dtlab.algos.schema import ConfigError
from dtlab.report import save_figure, write_csv
from dtlab.envs.files import atomic_write_text

NAMES = ("fig5_qlearning_n", "fig6_bc_fraction", "qlearning_stepsize")


def _stats(pct) -> dict:
    pct = np.asarray(pct, dtype=float)
    return {"mean": float(pct.mean()), "std": float(pct.std(ddof=1)) if pct.size > 1 else 0.0,
            "min": float(pct.min()), "max": float(pct.max())}


def _test(res: dict) -> list[float]:
    return [r["percent_of_optimum"] for r in res["rows"]]


def _scen(res: dict) -> str:
    return res["rows"][0]["scenario"]


def _save(fig, path: Path, suptitle: str | None = None) -> Path:
    """Title, lay out, write and close ``fig``; returns ``path``."""
    if suptitle:
        fig.suptitle(suptitle)
    fig.tight_layout()
    return save_figure(fig, path, 120)


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


# ----------------------------------------------------------------------------------------------
# rows of each figure from the sweep's cell results
# ----------------------------------------------------------------------------------------------
def fig5_rows(results: list[dict]) -> list[dict]:
    """One row per (scenario, setting, N): test % of the per-day models (one per training day,
    trained on its first N steps: the paper's Figure 5), of the one the validation days pick, and
    of a table trained on the first N steps of every training day (``pooled``)."""
    groups: dict = {}
    for res in results:
        c = res["cell"]
        groups.setdefault((_scen(res), c.get("label", ""), c["params.first_n"]), {})[c["params.mode"]] = res
    rows = []
    for (scen, label, n), by_mode in groups.items():
        per = by_mode.get("per_day")
        if per is None:
            continue
        row = {"scenario": scen, "setting": label, "n": n, "n_used": min(n, per["train_steps"]),
               "models": len(per["candidates"]), **{f"per_day_{k}": v for k, v in _stats(per["candidates"]).items()},
               "selected_test": float(np.mean(_test(per)))}
        if "pooled" in by_mode:
            row["pooled_test"] = float(np.mean(_test(by_mode["pooled"])))
        row["seconds"] = round(sum(r["seconds"] for r in by_mode.values()), 3)
        rows.append(row)
    return rows


def fig6_rows(results: list[dict]) -> list[dict]:
    """One row per (scenario, fraction): BC trained on that share of the ``(t, SOC)`` states,
    selected on validation; test % with deterministic and with the paper's stochastic acting."""
    rows = []
    for res in results:
        t, acting = res["trained"], res["acting"]
        rows.append({
            "scenario": _scen(res), "fraction": res["cell"]["params.fraction"],
            "demonstrations": t.get("learner_demonstrations"), "share_of_states": t.get("learner_share_of_states"),
            "val_percent": res["val_percent"], "acting_selected": acting["selected"],
            **{f"test_{m}_{k}": v for m in ("deterministic", "stochastic") for k, v in _stats(acting[m]).items()},
            "seconds": res["seconds"],
        })
    return rows


def stepsize_rows(results: list[dict]) -> list[dict]:
    """One row per (scenario, setting): validation and test % of the Q-table the trainer selects."""
    rows = []
    for res in results:
        meta, t = res.get("planner_meta", {}), res["trained"]
        rows.append({
            "scenario": _scen(res), "setting": res["cell"].get("label", ""), "step_size": meta.get("step_size"),
            "alpha": meta.get("alpha") if meta.get("step_size") == "constant" else None,
            "sweeps": meta.get("sweeps"), "gamma": meta.get("gamma"), "val_percent": res["val_percent"],
            **{f"test_{k}": v for k, v in _stats(_test(res)).items()},
            "visited_states": t.get("learner_visited_states"), "seconds": res["seconds"],
        })
    return rows


# ----------------------------------------------------------------------------------------------
# figures
# ----------------------------------------------------------------------------------------------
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



_ROWS = {"fig5_qlearning_n": fig5_rows, "fig6_bc_fraction": fig6_rows, "qlearning_stepsize": stepsize_rows}
_PLOTS = {"fig5_qlearning_n": plot_fig5, "fig6_bc_fraction": plot_fig6, "qlearning_stepsize": plot_stepsize}


def ablation_figure(sw: dict, results: list[dict], out_dir: str | Path) -> Path:
    """Rows (``<name>.csv`` / ``.json``) and figure (``<name>.png``) of an ablation sweep's results."""
    name = sw["ablation"]
    if name not in _ROWS:
        raise ConfigError(f"{sw['path']}: unknown ablation {name!r}; expected one of {list(NAMES)}")
    rows = _ROWS[name]([r for r in results if r.get("ok")])
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / f"{name}.json", json.dumps(rows, indent=2) + "\n")
    write_csv(rows, out / f"{name}.csv")
    return _PLOTS[name](rows, out / f"{name}.png", " (quick)" if sw["base"]["quick"] else "")
