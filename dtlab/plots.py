"""Plots of training runs (the curves of a run folder's ``metrics.csv``)."""

from __future__ import annotations

from pathlib import Path

from dtlab.report import save_figure


def plot_curves(run_dir: str | Path, out: str | Path | None = None) -> Path:
    """Training curves of a run folder (its ``metrics.csv``) as a PNG; returns the PNG path.

    Panels: validation percent of the DP optimum vs frames; training loss vs frames; reward per
    step of the collected data (the team's for multi-agent learners; and ε for DQN), or the
    minibatch accuracy of a learner without collected data (BC). Default output: ``run_dir/curves.png``.
    """
    import csv

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    run_dir = Path(run_dir)
    with (run_dir / "metrics.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))

    def series(kind: str, key: str):
        xs, ys = [], []
        for r in rows:
            if r.get("kind") == kind and r.get(key) not in (None, ""):
                xs.append(float(r["frames"]))
                ys.append(float(r[key]))
        return xs, ys

    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
    x, y = series("val", "val_percent")
    axes[0].plot(x, y, "o-")
    axes[0].set(title="validation", xlabel="frames", ylabel="% of DP optimum")
    x, y = series("train", "loss")
    axes[1].plot(x, y)
    axes[1].set(title="training loss", xlabel="frames", yscale="log" if y and min(y) > 0 else "linear")
    x, y = series("train", "reward_per_step")
    label = "reward / step"
    if not y:  # multi-agent learners log the team's reward
        x, y = series("train", "team_reward_per_step")
        label = "team reward / step"
    if y:
        axes[2].plot(x, y, label=label)
        axes[2].set_ylabel(label)
        xe, ye = series("train", "epsilon")
        if ye:
            ax2 = axes[2].twinx()
            ax2.plot(xe, ye, "r--", label="ε")
            ax2.set_ylabel("ε")
        axes[2].set(title="collected data", xlabel="frames")
    else:  # a learner on a fixed dataset (BC): its minibatch accuracy (slew BC: the share of optimal argmaxes)
        x, y = series("train", "accuracy")
        title = "training accuracy"
        if not y:
            x, y = series("train", "optimal_share")
            title = "training: argmax optimal (share)"
        axes[2].plot(x, y)
        axes[2].set(title=title, xlabel="frames")
    fig.suptitle(run_dir.name)
    fig.tight_layout()
    out = Path(out) if out is not None else run_dir / "curves.png"
    save_figure(fig, out, 100)
    return out
