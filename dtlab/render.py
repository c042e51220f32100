"""``dtlab render``: a picture of a scene strip with the samples the DP oracle and a method take.

::

    dtlab render --scene day.npz [--method greedy_window --model M] [--start T --steps N] --out strip.png

Along track runs left to right; the scene's classes in the scenario's colours (no data black), the
ground track, the lookahead view and the primary disk at the middle step of the window, and the
samples of the DP oracle (white dots) and of the method (black crosses) over the window, each
played from the battery's start SOC at step 0 of the day (docs/data.md).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np


def add_arguments(p: argparse.ArgumentParser) -> None:
    """``dtlab render``'s options."""
    from dtlab.config import DEFAULT_REPRODUCE
    from dtlab.options import nonneg_int, positive_int

    p.add_argument("--scene", required=True, help="scene file (.npz)")
    p.add_argument("--method", default=None, help="also mark the samples of this method (as for solve)")
    p.add_argument("--model", default=None, help="saved model of a learned --method")
    p.add_argument("--start", type=nonneg_int, default=None, help="first step of the window (default: the middle of the day)")
    p.add_argument("--steps", type=positive_int, default=600, help="steps in the window (default 600)")
    p.add_argument("--config", default=str(DEFAULT_REPRODUCE), help="reproduce config (battery, geometry, thresholds)")
    p.add_argument("--out", required=True, help="PNG to write")


def samples_of(action: np.ndarray, tables, battery) -> np.ndarray:
    """Steps at which following ``action[t, soc]`` from the start SOC takes a sample ``(n,) int64``."""
    from dtlab.envs.variants.base import play_rewards_trace

    best = tables.best_reward("disk")
    reward = np.where(best > 0, best, -1)
    recharge = np.full(tables.T, battery.recharge, dtype=np.int64)  # render draws the base problem
    _, sampled, _ = play_rewards_trace(np.ascontiguousarray(action, dtype=np.int8), reward, recharge, battery.start_soc,
                                       battery.rule)
    return np.flatnonzero(sampled)


def sample_pixels(steps: np.ndarray, tables, geometry) -> tuple[np.ndarray, np.ndarray]:
    """Scene ``(row, column)`` of the pixel each sample at ``steps`` takes."""
    off = geometry.offsets("disk")[tables.best_pixel["disk"][steps].astype(np.int64)]
    return steps + off[:, 0], tables.track_col + off[:, 1]


def run(args: argparse.Namespace) -> int:
    """Run ``dtlab render``; prints the PNG path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from dtlab.algos.base import DayInput
    from dtlab.algos.dp import solve_dp
    from dtlab.algos.schema import ConfigError
    from dtlab.config import load_reproduce
    from dtlab.report import save_figure
    from dtlab.runner import make_planner
    from dtlab.envs.render import PALETTES
    from dtlab.envs.scene import load_scene
    from dtlab.envs.tables import compute_tables

    cfg = load_reproduce(args.config, args.overrides)
    scene = load_scene(args.scene)
    out = Path(args.out)
    if out.suffix.lower() != ".png":
        raise ConfigError(f"--out {out}: expected a .png file name")
    tables = compute_tables(scene, cfg.geometry)
    T, b, g = scene.T, cfg.battery, cfg.geometry
    start = T // 2 - args.steps // 2 if args.start is None else args.start
    start = max(0, min(start, T - 1))
    stop = min(T, start + args.steps)
    series = [("DP oracle", samples_of(solve_dp(tables.best_reward("disk"), b).action, tables, b), "o", "white")]
    if args.method:
        planner = make_planner(args.method, scene.scenario, args.model, cfg)
        day = DayInput(tables, b, 0, scene, scene.name)
        planner.bind([day])
        table = planner.action_table(day)
        if table is None:
            raise ConfigError(f"--method {args.method}: render needs a method with an action table (the base problem)")
        series.append((args.method, samples_of(table, tables, b), "x", "black"))

    pal = np.concatenate([PALETTES[scene.scenario], np.zeros((253, 3), np.uint8)]).astype(np.float64) / 255
    window = scene.classes[start:stop]
    img = pal[np.where(window == 255, 3, np.minimum(window, 3))].transpose(1, 0, 2)  # (W, steps, 3): along track ->
    fig, ax = plt.subplots(figsize=(min(18, 4 + (stop - start) / 60), 4.2))
    ax.imshow(img, origin="lower", aspect="equal", extent=(start - 0.5, stop - 0.5, -0.5, scene.W - 0.5),
              interpolation="nearest")
    c = tables.track_col
    ax.axhline(c, color="k", lw=0.6, ls=":", label="ground track")
    mid = (start + stop) // 2
    th = np.linspace(-np.pi / 2, np.pi / 2, 200)
    ax.plot(mid + g.lookahead_radius * np.cos(th), c + g.lookahead_radius * np.sin(th), color="orange", lw=1.2,
            label=f"lookahead view at step {mid}")
    th2 = np.linspace(0, 2 * np.pi, 200)
    ax.plot(mid + g.primary_radius * np.cos(th2), c + g.primary_radius * np.sin(th2), color="gold", lw=1.2,
            label="primary disk")
    for label, steps, marker, colour in series:
        steps = steps[(steps >= start) & (steps < stop)]
        r, j = sample_pixels(steps, tables, g)
        ax.scatter(r, j, s=14, marker=marker, c=colour, edgecolors="k" if marker == "o" else None, linewidths=0.5,
                   label=f"{label}: {len(steps)} samples", zorder=3)
    names = scene.spec.class_names
    for k in range(3):
        ax.scatter([], [], marker="s", color=pal[k], edgecolors="k", label=names[k])
    ax.set(xlim=(start - 0.5, stop - 0.5), ylim=(-0.5, scene.W - 0.5), xlabel="step (s, about 7 km along track)",
           ylabel="cross-track pixel", title=f"{scene.name} ({scene.scenario}), steps {start}-{stop}")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1), fontsize=8)
    fig.tight_layout()
    print(save_figure(fig, out, 110))
    return 0
