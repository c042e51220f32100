"""Tables (Markdown) and plots (PNG) of a reproduction, beside the paper's numbers."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from dtlab.paper import DISPLAY, TABLE2, TABLE3
from dtlab.envs.files import atomic_write
from dtlab.envs.scenarios import get_scenario


#: Methods beyond the paper (marked with a dagger in the tables).
EXTRA_DISPLAY = {
    "qlearning_egreedy": "Q-Learning (ε-greedy, Alg. 2)",
    "dqn_features": "DQN (features) †",
    "dqn_image": "DQN (image) †",
    "ppo_features": "PPO (features) †",
    "ppo_image": "PPO (image) †",
    "bc_image": "BC (image) †",
    "mpc": "MPC (73-step window DP) †",
    "ippo": "IPPO †",
    "mappo": "MAPPO †",
    "bc_joint": "BC (oracle's joint plan) †",
}


def display(name: str) -> str:
    """Human name of a method (falls back to the method id)."""
    if name in DISPLAY:
        return DISPLAY[name]
    if name in EXTRA_DISPLAY:
        return EXTRA_DISPLAY[name]
    if name.endswith("_tuned") and name[: -len("_tuned")] in DISPLAY:
        return DISPLAY[name[: -len("_tuned")]] + " (tuned)"
    if name.endswith("_coord") and name[: -len("_coord")] in DISPLAY:
        return DISPLAY[name[: -len("_coord")]] + " (coordinated)"
    return name


def _fmt_delta(ours: float, paper: float | None) -> str:
    return "" if paper is None else f"{ours - paper:+.2f}"


def variant_table_markdown(summary: dict[str, dict[str, dict]], methods: list[str], optimum: str,
                           tuned_note: str = "thresholds fitted on training days to maximise reward") -> str:
    """Percent of a variant's DP optimum on test days (mean ± sd over days), no paper columns; plus
    the cells moved per day where any method moves the footprint (``tuned_note``: how the ``(tuned)``
    rows were fitted)."""
    scens = list(summary)
    moves = any(r.get("cells_moved_mean", 0) for s in scens for r in summary[s].values())
    cols = [f"{s}: % of {optimum} (mean ± sd)" + (f" | {s}: cells moved / day" if moves else "") for s in scens]
    lines = ["| Method | " + " | ".join(cols) + " |", "|---|" + "---:|" * ((1 + moves) * len(scens))]
    for m in methods:
        cells = []
        for s in scens:
            r = summary[s].get(m)
            if r is None:
                cells += ["–"] * (1 + moves)
                continue
            cells.append(f"{r['pct_mean']:.2f} ± {r['pct_std']:.2f}")
            if moves:
                cells.append(f"{r['cells_moved_mean']:.0f}")
        lines.append(f"| {display(m)} | " + " | ".join(cells) + " |")
    tuned = f" (tuned): {tuned_note}." if any(m.endswith("_tuned") for m in methods) else ""
    lines += ["", f"Mean ± sample standard deviation over test days, as percent of the {optimum}.{tuned} † beyond the paper."]
    return "\n".join(lines) + "\n"


def _seed_sd(r: dict) -> str:
    return "–" if r.get("seed_std") is None else f"{r['seed_std']:.2f}"


def table3_markdown(summary: dict[str, dict[str, dict]], methods: list[str]) -> str:
    """Table 3: mean percent of the DP optimum on test days, ours vs paper.

    Per scenario: the mean over seeds of the mean over test days ± the sd over days, the sd over
    seeds (``–`` for methods trained once: no training, or a training that does not depend on its
    seed), the paper's value and the difference; the ``seeds`` column counts the training runs."""
    scens = list(summary)
    head = ("| Method | seeds | " + " | ".join(f"{s}: ours (mean ± sd days) | {s}: sd seeds | {s}: paper | {s}: Δ"
                                               for s in scens) + " |")
    sep = "|---|---:|" + "---:|" * (4 * len(scens))
    lines = [head, sep]
    for m in methods:
        cells = []
        n_seeds = max((summary[s][m].get("seeds", 1) for s in scens if m in summary[s]), default=1)
        for s in scens:
            r = summary[s].get(m)
            paper = TABLE3.get(m, {}).get(s)
            if r is None:
                cells += ["–", "–", "–" if paper is None else f"{paper:.2f}", ""]
                continue
            cells += [
                f"{r['pct_mean']:.2f} ± {r['pct_std']:.2f}",
                _seed_sd(r),
                "–" if paper is None else f"{paper:.2f}",
                _fmt_delta(r["pct_mean"], paper),
            ]
        lines.append(f"| {display(m)} | {n_seeds} | " + " | ".join(cells) + " |")
    lines += ["", "Mean over seeds of the mean over test days ± the sample standard deviation over test days; sd seeds: "
              "sample standard deviation over seeds of the per-seed means (– : one training run, the method does not "
              "depend on a seed). (tuned): thresholds fitted on training days to maximise reward. † beyond the paper "
              "(its future work)."]
    return "\n".join(lines) + "\n"


def seeds_markdown(summary: dict[str, dict[str, dict]], methods: list[str]) -> str:
    """Per-seed mean percent of the DP optimum on test days of every method trained with several seeds."""
    scens = list(summary)
    rows = [m for m in methods if any(summary[s].get(m, {}).get("seeds", 1) > 1 for s in scens)]
    if not rows:
        return "Every method was trained once.\n"
    lines = ["| Method | " + " | ".join(f"{s}: per seed" for s in scens) + " |", "|---|" + "---|" * len(scens)]
    for m in rows:
        cells = []
        for s in scens:
            r = summary[s].get(m)
            cells.append("–" if r is None else ", ".join(f"{k}: {v:.2f}" for k, v in zip(r["seed_list"], r["per_seed"])))
        lines.append(f"| {display(m)} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def table2_markdown(summary: dict[str, dict[str, dict]], methods: list[str]) -> str:
    """Table 2: percent of steps off / on each class (pooled over test days); cells are ``ours (paper, Δ)``."""
    blocks = []
    for s, rows in summary.items():
        names = get_scenario(s).class_names
        rewards = get_scenario(s).rewards
        head = "| Method | Off (0) | " + " | ".join(f"{n.title()} ({r})" for n, r in zip(names, rewards)) + " |"
        lines = [f"**{s}**", "", head, "|---|" + "---:|" * 4]
        for m in methods:
            r = rows.get(m)
            if r is None:
                continue
            paper = TABLE2.get(s, {}).get(m)
            cells = []
            for i, v in enumerate(r["mix_pooled"]):
                cells.append(f"{v:.2f}" if paper is None else f"{v:.2f} ({paper[i]:.2f}, {v - paper[i]:+.2f})")
            lines.append(f"| {display(m)} | " + " | ".join(cells) + " |")
        blocks.append("\n".join(lines))
    return "\n\n".join(blocks) + "\n"


#: Why a row can differ from the paper's (from analysis of the model and data, not from test days).
WHY = {
    "random": "not fitted (p = 0.2 gives the paper's 80 % off and its Table 2 mix); a gap here means our DP optimum is "
    "relatively higher than the paper's, i.e. our fields put the high class within the disk's reach more often "
    "(compare the DP rows of Table 2)",
    "greedy_nadir": "thresholds fitted on training days to the paper's row; where the tuned and default rows coincide, "
    "no threshold can reach it (nadir sees the high class too rarely in our fields)",
    "greedy_lateral": "thresholds fitted on training days to the paper's row",
    "greedy_radar": "thresholds fitted on training days to the paper's row",
    "greedy_window": "thresholds fitted on training days to the paper's row (the rule itself is dtlab's: the paper "
    "does not publish it)",
    "bc": "out of sample. Two choices the paper leaves open decide it: DP actions that tie (most states) are "
    "labelled 0.5 instead of 'off', and the action is p >= 0.5 instead of a ~ Bernoulli(p), chosen on validation "
    "days; the paper's stochastic acting is measured beside it in the Figure 6 ablation",
    "qlearning": "out of sample. The constant step size is searched on validation days over a grid that includes the "
    "paper's 0.4; the step-size ablation shows the paper's 0.4 alone and 1/n",
}


def comparison_markdown(summary: dict[str, dict[str, dict]], methods: list[str]) -> str:
    """Where our Table 3 differs from the paper's, by how much, and why (see :data:`WHY`)."""
    lines = []
    for m in methods:
        deltas = []
        for s in summary:
            paper = TABLE3.get(m, {}).get(s)
            if paper is not None and m in summary[s]:
                deltas.append(f"{s} {summary[s][m]['pct_mean'] - paper:+.2f}")
        if deltas and m != "dp":
            lines.append(f"- **{display(m)}** ({', '.join(deltas)} points): {WHY.get(m, 'no analysis recorded')}.")
    lines.append(
        "- Methods without a paper value (ε-greedy Q-learning, the tuned heuristics, DQN, PPO) have nothing to compare "
        "to; the tuned heuristics show how strong a simple threshold rule is on these data."
    )
    return "\n".join(lines) + "\n"


def write_csv(rows: list[dict], path: Path) -> Path:
    """Write dict rows to CSV atomically (columns: the union of the rows' keys, in first-seen order)."""
    cols: list[str] = []
    for r in rows:
        cols += [k for k in r if k not in cols]

    def write(tmp: Path) -> None:
        with open(tmp, "w", newline="") as f:
            if cols:
                w = csv.DictWriter(f, fieldnames=cols)
                w.writeheader()
                w.writerows(rows)

    return atomic_write(path, write)


def save_figure(fig, path: Path, dpi: int = 120) -> Path:
    """Write a matplotlib figure atomically (format from ``path``'s suffix) and close it."""
    import matplotlib.pyplot as plt

    try:
        atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=dpi, format=Path(path).suffix.lstrip(".") or "png"))
    finally:
        plt.close(fig)
    return Path(path)


def bar_chart(summary: dict[str, dict[str, dict]], methods: list[str], path: Path, title: str, paper: bool = True,
              ylabel: str = "percent of DP optimum (test days)") -> Path:
    """Grouped bars of percent of optimum per method (error bars: sd over days), paper values as markers."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scens = list(summary)
    ms = [m for m in methods if any(m in summary[s] for s in scens)]
    x = np.arange(len(ms))
    width = 0.8 / max(1, len(scens))
    fig, ax = plt.subplots(figsize=(max(8, 0.9 * len(ms) + 2), 4.8))
    for i, s in enumerate(scens):
        mean = [summary[s][m]["pct_mean"] if m in summary[s] else np.nan for m in ms]
        sd = [summary[s][m]["pct_std"] if m in summary[s] else 0 for m in ms]
        pos = x + (i - (len(scens) - 1) / 2) * width
        ax.bar(pos, mean, width, yerr=sd, capsize=2, label=f"{s} (ours)")
        if paper:
            ref = [TABLE3.get(m, {}).get(s, np.nan) for m in ms]
            ax.scatter(pos, ref, marker="_", s=300, color="k", zorder=3, label="paper" if i == 0 else None)
    ax.set_xticks(x, [display(m) for m in ms], rotation=30, ha="right")
    ax.set_ylabel(ylabel)
    ax.set_ylim(0, 105)
    ax.set_title(title)
    ax.legend(loc="lower right", fontsize=8)
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    return save_figure(fig, path, 120)
