"""Train sb3-contrib's MaskablePPO on the slew variant of dtlab's Gymnasium env, as its docs write it.

``make_vec_env("dtlab/DynamicTargeting-v0", env_kwargs={"variant": "slew", ...})`` and
``MaskablePPO("MlpPolicy", ...)``: the env's ``action_masks()`` gives the moves the battery and
the grid allow. Nothing from dtlab's ``algos`` is used for training. Then the deterministic masked
policy flies every evaluation day, whole, all days at once through the batched slew world, against
the slew DP (the variant's exact oracle). The last line printed is ``percent_of_dp_optimum: XX.XX``.

    python examples/maskable_ppo_slew.py                    # the recipe: quick cloud days
    python examples/maskable_ppo_slew.py --frames 20000     # smoke run

``--init rare-samples`` starts from a policy that samples with probability 0.1 (a near-zero last
layer), as dtlab's own PPO does.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch
from sb3_contrib import MaskablePPO
from stable_baselines3.common.env_util import make_vec_env

import dtlab  # registers dtlab/DynamicTargeting-v0
from common import rarely_sampling_  # examples/common.py


def evaluate(model, scenario: str, quick: bool, split: str) -> list[tuple[str, float, float, int]]:
    """``(day, total reward, slew DP optimum, cells moved)`` of the deterministic masked policy on
    every day of ``split`` (all days at once through the batched world)."""
    from dtlab.envs.benchmark import load_benchmark
    from dtlab.envs.make import make_world
    from dtlab.envs.variants.slew import SlewOptions
    from dtlab.runner import evaluate_planner, make_planner

    world = make_world(scenario, variant="slew", mode="eval", split=split, quick=quick,
                       observations=("features", "action_mask", "cell", "day", "t"))
    obs = world.reset()
    totals, moved = np.zeros(world.B), np.zeros(world.B, dtype=np.int64)
    for _ in range(world.max_steps):
        live = ~world.done_rows()
        action, _ = model.predict(obs["features"], action_masks=obs["action_mask"], deterministic=True)
        cell = obs["cell"].copy()
        obs = world.step(np.asarray(action, dtype=np.int64))
        totals += obs["reward"][:, 0]
        moved += (obs["cell"] != cell) & live
    days = load_benchmark(scenario, quick=quick).split(split)
    oracle = evaluate_planner(make_planner("dp", scenario, variant=SlewOptions()), days, world.battery,
                              variant=SlewOptions())
    return [(d.name, float(t), float(o.dp_optimum), int(m)) for d, t, o, m in zip(days, totals, oracle, moved)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=500_000, help="env steps of training")
    ap.add_argument("--scenario", default="cloud", choices=["cloud", "storm"])
    ap.add_argument("--full", action="store_true", help="the full benchmark (default: the quick one)")
    ap.add_argument("--n-envs", type=int, default=8)
    ap.add_argument("--gamma", type=float, default=0.99)
    ap.add_argument("--init", choices=("default", "rare-samples"), default="default",
                    help="the policy's initial last layer: SB3's, or one that rarely samples")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--eval-split", default="test", choices=["val", "test"])
    args = ap.parse_args()
    if args.frames < 1 or args.n_envs < 1:
        ap.error("--frames and --n-envs must be >= 1")
    torch.set_num_threads(1)
    venv = make_vec_env(dtlab.GYM_ID, n_envs=args.n_envs, seed=args.seed,
                        env_kwargs={"scenario": args.scenario, "quick": not args.full, "variant": "slew",
                                    "horizon": 1000, "start_soc": "random", "reward_scale": 0.01})
    model = MaskablePPO("MlpPolicy", venv, n_steps=256, batch_size=1024, n_epochs=5, gamma=args.gamma, gae_lambda=0.95,
                        learning_rate=3e-4, ent_coef=0.001, policy_kwargs={"net_arch": [64, 64]}, seed=args.seed,
                        device="cpu", verbose=0)
    if args.init == "rare-samples":
        rarely_sampling_(model.policy.action_net.weight, model.policy.action_net.bias, 0.1)  # every move alike
    t0 = time.perf_counter()
    model.learn(args.frames)
    train_s = time.perf_counter() - t0
    results = evaluate(model, args.scenario, not args.full, args.eval_split)
    for name, total, best, moved in results:
        print(f"{name}: reward {total:.0f} / slew DP {best:.0f} = {100 * total / max(best, 1):.2f} %, {moved} cells moved")
    print(f"trained {args.frames} frames in {train_s:.1f}s; evaluated {len(results)} {args.eval_split} days")
    print(f"percent_of_dp_optimum: {np.mean([100 * t / max(b, 1) for _, t, b, _ in results]):.2f}")


if __name__ == "__main__":
    main()
