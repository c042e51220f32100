"""What the examples share: their common options, the shipped method config their hyperparameters
come from, the DP optimum of a day (the paper's Algorithm 1, written plainly), the evaluation of a
greedy torchrl policy on whole days of the env's eval mode against it, the report they print, and
the learning curve / best-on-validation selection."""

from __future__ import annotations

import math

import numpy as np
import torch
from tensordict import TensorDict

from dtlab.envs.transforms import RichFeatures

OBS_KEYS = ("features", "action_mask", "day", "t")  # what the torchrl examples' policies read


def shipped_config(method: str) -> tuple[dict, dict]:
    """``(params, trainer)`` of dtlab's shipped method config ``configs/methods/<method>.yaml``
    (package data of ``dtlab.configs``, read as YAML): the examples take their hyperparameters
    from it, so that they train what ``dtlab train --config <method>`` trains; flags override them."""
    from importlib.resources import files

    import yaml

    doc = yaml.safe_load(files("dtlab.configs").joinpath("methods", f"{method}.yaml").read_text())
    return dict(doc.get("params") or {}), dict(doc.get("trainer") or {})


def example_parser(doc: str, frames: int, curve_every: int, curve_help: str = "frames between two points of the curve"):
    """An ``argparse`` parser with the options every example has (``--frames`` … ``--curve-every``)."""
    import argparse

    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    ap.add_argument("--frames", type=int, default=frames, help="training budget in env frames")
    ap.add_argument("--scenario", choices=("cloud", "storm"), default="cloud")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--quick", action="store_true", help="use the small quick benchmark (short days)")
    ap.add_argument("--eval-split", default="test", choices=("val", "test"), help="days to evaluate on")
    ap.add_argument("--curve", default=None, help="write the learning curve (validation %% of the DP optimum) to this CSV")
    ap.add_argument("--curve-every", type=int, default=curve_every, help=curve_help)
    return ap


def report(results: list[tuple[str, float, float]], frames: int, train_s: float, split: str) -> None:
    """Print each day against its DP optimum, then (last line) ``percent_of_dp_optimum: XX.XX``."""
    for name, total, best in results:
        print(f"{name}: reward {total:.0f} / DP optimum {best:.0f} = {100 * total / max(best, 1):.2f} %")
    print(f"trained {frames} frames in {train_s:.1f}s; evaluated {len(results)} {split} days")
    print(f"percent_of_dp_optimum: {mean_percent(results):.2f}")


def dp_optimum(reward: np.ndarray, capacity: int = 100, cost: int = 5, recharge: int = 1, min_soc: int = 5,
               start: int = 100) -> float:
    """Best total reward of one day (paper Algorithm 1): ``reward`` = best reward a sample earns per step."""
    soc = np.arange(capacity + 1)
    up = np.minimum(capacity, soc + recharge)
    down = np.minimum(capacity, np.maximum(soc - cost + recharge, 0))
    can = soc >= min_soc
    V = np.zeros(capacity + 1)
    for r in reward[::-1]:
        V = np.maximum(V[up], np.where(can, r + V[down], -np.inf))
    return float(V[start])


@torch.no_grad()
def evaluate(greedy, scenario: str, quick: bool, split: str, seed: int, rich: bool = False) -> list[tuple[str, float, float]]:
    """``(day, total reward, DP optimum)`` of a greedy policy on every day of ``split``.

    All days play at once through dtlab's batched world (``dtlab.envs.make.make_world`` in eval
    mode: row ``d`` plays day ``d`` whole, from SOC 100); each step the world's observations become
    one ``(days,)`` TensorDict (``features``, ``action_mask``, ``day``, ``t``; with ``rich``, the
    ``RichFeatures`` transform appends its 5 columns, as in training) and ``greedy(td)`` returns the
    ``(days,)`` actions. The step rule and rewards are the env's; skipping torchrl's per-step env
    machinery makes a whole quick day about five times faster to evaluate.
    """
    from dtlab.envs.make import make_world

    world = make_world(scenario, mode="eval", split=split, quick=quick, seed=seed, observations=OBS_KEYS)
    extra = RichFeatures(world.pool) if rich else None
    obs = world.reset()
    totals = np.zeros(world.B)
    with torch.no_grad():
        for _ in range(world.max_steps):
            td = TensorDict({k: torch.from_numpy(obs[k]) for k in OBS_KEYS}, batch_size=[world.B])
            if extra is not None:
                td = extra(td)
            obs = world.step(greedy(td).numpy())
            totals += obs["reward"][:, 0]  # 0 once a row's day has ended
    pool = world.pool
    reward = pool.reward.reshape(pool.n_days, pool.stride)
    return [(pool.names[d], float(totals[d]), dp_optimum(reward[d, : pool.lengths[d]])) for d in range(pool.n_days)]


def masked_argmax(scores: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """The greedy action of ``scores`` ``(B, A)`` (logits or Q-values) among the allowed ones (``mask``
    ``(B, A)`` bool): the mode of torchrl's ``MaskedCategorical``, the masked argmax of ``QValueActor``."""
    return scores.masked_fill(~mask, float("-inf")).argmax(-1)


def mean_percent(results: list[tuple[str, float, float]]) -> float:
    """Mean over days of ``100 * total / DP optimum`` (100 on a day whose optimum is 0)."""
    return float(np.mean([100 * t / o if o > 0 else 100.0 for _, t, o in results]))


class Curve:
    """A learning curve and best-on-validation model selection: every ``every`` frames (``None``:
    never), ``score()`` (percent of the DP optimum on the validation days) is computed, appended
    to the CSV ``path`` (if given) as ``frames,seconds,val_percent``, and ``on_best()`` is called
    when it is the best so far. ``seconds`` is training time only (evaluations not counted)."""

    def __init__(self, path: str | None, every: int | None, score, on_best=None):
        self.path, self.score, self.on_best = path, score, on_best
        self.every = None if every is None else max(int(every), 1)
        self.next, self.eval_seconds, self.best = self.every, 0.0, float("-inf")
        if path:
            with open(path, "w") as f:
                f.write("frames,seconds,val_percent\n")

    def update(self, frames: int, seconds: float) -> None:
        """Call after each batch with the frames so far and the wall time since training began."""
        import time

        if self.every is None or frames < self.next:
            return
        self.next = (frames // self.every + 1) * self.every
        train_s = seconds - self.eval_seconds
        t0 = time.perf_counter()
        pct = self.score()
        if pct > self.best:
            self.best = pct
            if self.on_best is not None:
                self.on_best()
        self.eval_seconds += time.perf_counter() - t0
        if self.path:
            with open(self.path, "a") as f:
                f.write(f"{frames},{train_s:.1f},{pct:.2f}\n")
        print(f"frames {frames:>9d}  validation {pct:6.2f} % of the DP optimum (best {self.best:.2f})", flush=True)


def constellation_percent(act, formation: dict, scenario: str, quick: bool, split: str) -> list[tuple[str, float]]:
    """``(day, percent of an upper bound)`` of a shared greedy policy on every day of ``split``: all
    days at once through the batched constellation world, one call of ``act(observations (B N, 16)
    float32) -> actions (B N,) ints`` per step; the bound is the sum of each satellite's
    single-satellite DP optimum (the oracle's own upper bound is tighter: docs/constellation.md)."""
    from dtlab.algos.variants.constellation.bounds import DayFormation, single_optima
    from dtlab.envs.benchmark import load_benchmark
    from dtlab.envs.make import make_world

    world = make_world(scenario, variant="constellation", mode="eval", split=split, quick=quick,
                       observations=("observation", "day", "t"), **formation)
    obs = world.reset()  # eval mode: row d plays day d, whole, from the start SOC
    team = np.zeros(world.B)
    for _ in range(world.max_steps):
        flat = obs["observation"].reshape(-1, obs["observation"].shape[-1])
        obs = world.step(np.asarray(act(flat), dtype=np.int64).reshape(world.B, -1))
        team += obs["reward"][..., 0].sum(-1)  # (B, N, 1): what each satellite earned (0 once a day has ended)
    days = load_benchmark(scenario, quick=quick).split(split)
    upper = [sum(single_optima(DayFormation.of(d.scene, d.tables, world.constellation))) for d in days]
    return [(d.name, 100.0 * t / max(u, 1.0)) for d, t, u in zip(days, team, upper)]


def add_constellation_recipe_args(ap) -> None:
    """The options the constellation recipes share: ``--lags``, ``--shared-reward``,
    ``--init-sample-prob``, ``--seed``, ``--eval-split`` (:func:`recipe_formation` checks them)."""
    ap.add_argument("--lags", default="0,40", help="comma-separated lags, one per satellite (same track)")
    ap.add_argument("--shared-reward", action="store_true",
                    help="train every agent on the team reward (default: each satellite's own, its share of the team's)")
    ap.add_argument("--init-sample-prob", type=float, default=0.1,
                    help="the initial policy samples with this probability everywhere (0 < p < 1)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--eval-split", default="test", choices=["val", "test"])


def recipe_formation(ap, args) -> dict:
    """The checked recipe options: ``--frames >= 1``, ``0 < --init-sample-prob < 1``; returns the
    same-track formation of ``--lags`` (``n_satellites``, ``lags``, ``offsets``)."""
    if args.frames < 1:
        ap.error("--frames must be >= 1")
    if not 0 < args.init_sample_prob < 1:
        ap.error("--init-sample-prob must lie strictly between 0 and 1")
    try:
        lags = [int(x) for x in args.lags.split(",")]
    except ValueError:
        ap.error(f"--lags must be comma-separated integers, got {args.lags!r}")
    return dict(n_satellites=len(lags), lags=lags, offsets=[0] * len(lags))


@torch.no_grad()
def rarely_sampling_(weight: torch.Tensor, bias: torch.Tensor, p: float) -> None:
    """Make a policy's last layer (``weight`` ``(A, H)``, ``bias`` ``(A,)``, actions ``move * 2 +
    sample``) start from a policy that samples with probability ``p`` everywhere, every move alike:
    a near-zero weight and log-odds ``log(p / (1 - p))`` on the sampling actions. A 50/50 policy
    keeps the battery empty, so what charge is worth is never seen (dtlab's own PPO does the same)."""
    weight.mul_(0.01)
    bias.zero_()
    bias[1::2] = math.log(p / (1.0 - p))
