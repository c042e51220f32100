"""Plot learning curves written by the examples' ``--curve`` option beside baselines.

    python examples/plot_curves.py ppo.csv dqn.csv sb3.csv --baseline "threshold rule=94.2" --out curves.png

Each CSV has ``frames,seconds,val_percent`` rows; the label is the file's stem. Two panels: the
validation percent of the DP optimum against training seconds and against frames.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("curves", nargs="+", help="CSV files written by --curve")
    ap.add_argument("--baseline", action="append", default=[], metavar="NAME=PERCENT", help="a horizontal reference line")
    ap.add_argument("--title", default="Learning curves (validation days)")
    ap.add_argument("--out", required=True, help="PNG to write")
    args = ap.parse_args()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    for path in args.curves:
        with open(path) as f:
            rows = list(csv.DictReader(f))
        if not rows:
            continue
        x_s = [float(r["seconds"]) for r in rows]
        x_f = [int(r["frames"]) for r in rows]
        y = [float(r["val_percent"]) for r in rows]
        axes[0].plot(x_s, y, "-o", ms=3, label=Path(path).stem)
        axes[1].plot(x_f, y, "-o", ms=3, label=Path(path).stem)
    for i, b in enumerate(args.baseline):
        name, _, value = b.partition("=")
        for ax in axes:
            ax.axhline(float(value), color=f"C{len(args.curves) + i}", ls="--", lw=1, label=name if ax is axes[0] else None)
    axes[0].set(xlabel="training seconds (this 2-core CPU)", ylabel="percent of the DP optimum")
    axes[1].set(xlabel="env frames", xscale="log")
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8, loc="lower right")
    fig.suptitle(args.title)
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)
    print(args.out)


if __name__ == "__main__":
    main()
