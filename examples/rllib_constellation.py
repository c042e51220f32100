"""Train RLlib's PPO on the PettingZoo constellation env, as RLlib's PettingZoo examples write it.

``ParallelPettingZooEnv(constellation_v0.parallel_env(observation="box", ...))`` registered with
``register_env``; ``PPOConfig`` with one policy ``"p0"`` shared by every satellite
(``policy_mapping_fn=lambda aid, *a, **k: "p0"``, RLlib's parameter-sharing example) on RLlib's
default encoder for a flat ``Box``. Nothing from dtlab's ``algos`` is used for training. Then the
greedy policy of the trained ``RLModule`` flies every evaluation day, whole, all days at once
through the batched constellation world, against an upper bound (the sum of the single optima).
The last line printed is ``percent_of_upper_bound: XX.XX``.

Needs ``ray[rllib]``, which pins its own Gymnasium: install it in a separate environment
(``make test-rllib`` builds ``.venv-rllib``; docs/constellation.md).

    python examples/rllib_constellation.py                         # the recipe: quick cloud pair
    python examples/rllib_constellation.py --frames 8000           # smoke run

As in the other recipes, each satellite trains on its own reward from an initial policy that
samples with probability 0.1 (``--init-sample-prob``; set on the learner's module, then synced to
the env runners).

RLlib's ``episode_return_mean`` sums every agent's reward: with ``shared_reward=True`` it counts
the team reward once per satellite. The recipe trains on each satellite's own reward
(``shared_reward=False``; with the crosslink it is the satellite's share of the team's), so the
metric is the team's return.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

os.environ.setdefault("RAY_DEDUP_LOGS", "0")

from common import (add_constellation_recipe_args, constellation_percent, rarely_sampling_,  # noqa: E402
                    recipe_formation)  # examples/common.py


def env_creator(config: dict):
    """The env RLlib builds in each env runner: the box observation of the PettingZoo env."""
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv

    from dtlab.envs import constellation_v0

    return ParallelPettingZooEnv(constellation_v0.parallel_env(observation="box", **config))


def evaluate(module, formation: dict, scenario: str, quick: bool, split: str) -> list[tuple[str, float]]:
    """``(day, percent of the upper bound)`` of the greedy shared policy on every day of ``split``."""
    import torch

    def act(obs):
        with torch.no_grad():
            return module.forward_inference({"obs": torch.as_tensor(obs)})["action_dist_inputs"].argmax(-1).numpy()

    return constellation_percent(act, formation, scenario, quick, split)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=400_000, help="env steps of training (each with every satellite)")
    ap.add_argument("--scenario", default="cloud", choices=["cloud", "storm"])
    ap.add_argument("--full", action="store_true", help="the full benchmark (default: the quick one)")
    add_constellation_recipe_args(ap)
    args = ap.parse_args()
    formation = recipe_formation(ap, args)
    import ray
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
    from ray.rllib.core.rl_module.rl_module import RLModuleSpec
    from ray.tune.registry import register_env

    env_config = dict(scenario=args.scenario, quick=not args.full, shared_reward=args.shared_reward, reward_scale=0.01,
                      start_soc="random", horizon=1000, **formation)
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, logging_level="ERROR")
    register_env("constellation", env_creator)
    batch = 4000
    config = (
        PPOConfig()
        .environment("constellation", env_config=env_config)
        .multi_agent(policies={"p0"}, policy_mapping_fn=lambda aid, *a, **k: "p0")
        .rl_module(rl_module_spec=MultiRLModuleSpec(rl_module_specs={"p0": RLModuleSpec(model_config={
            "fcnet_hiddens": [64, 64], "vf_share_layers": False})}))
        .env_runners(num_env_runners=1, num_envs_per_env_runner=4, rollout_fragment_length="auto")
        .training(train_batch_size_per_learner=batch, minibatch_size=1000, num_epochs=5, gamma=0.995, lambda_=0.95,
                  lr=3e-4, entropy_coeff=0.001, vf_clip_param=100.0)
        .debugging(seed=args.seed)
    )
    algo = config.build_algo()
    # start from a policy that rarely samples (the policy head's last layer, on the learner), then
    # give the env runners those weights
    p = args.init_sample_prob

    def rare_samples(learner):
        last = learner.module["p0"].pi.net.mlp[-1]
        rarely_sampling_(last.weight, last.bias, p)

    algo.learner_group.foreach_learner(rare_samples)
    algo.env_runner_group.sync_weights(from_worker_or_learner_group=algo.learner_group, inference_only=True)
    t0, done = time.perf_counter(), 0
    while done < args.frames:
        result = algo.train()
        done = int(result["num_env_steps_sampled_lifetime"])
    train_s = time.perf_counter() - t0
    results = evaluate(algo.get_module("p0"), formation, args.scenario, not args.full, args.eval_split)
    algo.stop()
    ray.shutdown()
    for name, pct in results:
        print(f"{name}: {pct:.2f} % of the upper bound")
    print(f"trained {done} env steps in {train_s:.1f}s; evaluated {len(results)} {args.eval_split} days")
    print(f"percent_of_upper_bound: {np.mean([p for _, p in results]):.2f}")


if __name__ == "__main__":
    main()
