"""Train Stable-Baselines3 PPO on the PettingZoo constellation env through SuperSuit, as their docs write it.

PettingZoo's SB3 tutorial: ``constellation_v0.parallel_env(observation="box")`` →
``supersuit.pettingzoo_env_to_vec_env_v1`` → ``supersuit.concat_vec_envs_v1(...,
base_class="stable_baselines3")`` → ``PPO("MlpPolicy", ...)``: one policy shared by every
satellite (parameter sharing; each satellite's observation carries its lag and offset). Nothing
from dtlab's ``algos`` is used for training. Then the deterministic policy flies every evaluation
day, whole, all days at once through the batched constellation world, against an upper bound (the
sum of each satellite's single-satellite DP optimum). The last line printed is
``percent_of_upper_bound: XX.XX``.

    python examples/supersuit_sb3_constellation.py                    # the recipe: quick cloud pair
    python examples/supersuit_sb3_constellation.py --frames 20000     # smoke run

What makes it work (docs/constellation.md, "Use it from SuperSuit + SB3"): each satellite's own
reward (``shared_reward=False``: with the crosslink a satellite's sample takes what the others
left, so its own reward is its share of the team's, and its advantage is not drowned by the
others' samples), rewards scaled by 0.01, a long discount (gamma 0.995: a sample now costs charge
for tens of steps), training passes from random start SOCs, and an initial policy that samples
with probability 0.1 (a 50/50 policy keeps the battery empty, so what charge is worth is never
seen). Measured on this 2-core CPU (seed 0, quick cloud pair, test days): 91.5 % of the upper
bound after 400k agent-steps (about 3 minutes); docs/constellation.md has the ablation.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import supersuit as ss
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecNormalize

from dtlab.envs import constellation_v0
from common import add_constellation_recipe_args, constellation_percent, rarely_sampling_, recipe_formation  # noqa: E402


def evaluate(model, formation: dict, scenario: str, quick: bool, split: str, normalize=None) -> list[tuple[str, float]]:
    """``(day, percent of the upper bound)`` of the deterministic shared policy on every day of
    ``split`` (``normalize``: the training ``VecNormalize``, whose frozen statistics the policy's
    inputs go through)."""

    def act(obs):
        return model.predict(normalize.normalize_obs(obs) if normalize is not None else obs, deterministic=True)[0]

    return constellation_percent(act, formation, scenario, quick, split)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=400_000, help="agent-steps of training (all copies and satellites)")
    ap.add_argument("--scenario", default="cloud", choices=["cloud", "storm"])
    ap.add_argument("--full", action="store_true", help="the full benchmark (default: the quick one)")
    ap.add_argument("--copies", type=int, default=8, help="env copies SuperSuit concatenates")
    ap.add_argument("--gamma", type=float, default=0.995, help="discount")
    ap.add_argument("--normalize", action="store_true", help="VecNormalize the observations")
    ap.add_argument("--net", default="64,64", help="hidden widths of the policy and value nets")
    add_constellation_recipe_args(ap)
    args = ap.parse_args()
    if args.copies < 1:
        ap.error("--copies must be >= 1")
    formation = recipe_formation(ap, args)
    torch.manual_seed(args.seed)
    torch.set_num_threads(1)

    env = constellation_v0.parallel_env(scenario=args.scenario, quick=not args.full, observation="box",
                                        shared_reward=args.shared_reward, reward_scale=0.01, start_soc="random",
                                        horizon=1000, **formation)
    env = ss.pettingzoo_env_to_vec_env_v1(env)
    env = ss.concat_vec_envs_v1(env, args.copies, num_cpus=0, base_class="stable_baselines3")
    env.venv.reset(seed=args.seed)  # SuperSuit's ConcatVecEnv has no seed(): seed its copies here
    if args.normalize:
        env = VecNormalize(env, norm_obs=True, norm_reward=False)
    model = PPO("MlpPolicy", env, n_steps=256, batch_size=1024, n_epochs=5, gamma=args.gamma, gae_lambda=0.95,
                learning_rate=3e-4, ent_coef=0.001, policy_kwargs={"net_arch": [int(w) for w in args.net.split(",")]}, device="cpu", verbose=0)
    rarely_sampling_(model.policy.action_net.weight, model.policy.action_net.bias, args.init_sample_prob)
    t0 = time.perf_counter()
    model.learn(args.frames, progress_bar=False)
    train_s = time.perf_counter() - t0
    results = evaluate(model, formation, args.scenario, not args.full, args.eval_split,
                       env if args.normalize else None)
    for name, pct in results:
        print(f"{name}: {pct:.2f} % of the upper bound")
    print(f"trained {args.frames} agent-steps in {train_s:.1f}s; evaluated {len(results)} {args.eval_split} days")
    print(f"percent_of_upper_bound: {np.mean([p for _, p in results]):.2f}")


if __name__ == "__main__":
    main()
