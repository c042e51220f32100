"""RLlib on the PettingZoo constellation env, as RLlib's PettingZoo examples write it.

RLlib pins its own Gymnasium, so this module runs in a venv of its own (``make test-rllib``);
in the main test venv it is skipped.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("ray.rllib", exc_type=ImportError)
pytest.importorskip("ray.rllib.algorithms.ppo", exc_type=ImportError)

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def ray_session():
    import ray

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, logging_level="ERROR")
    yield ray
    ray.shutdown()


@pytest.mark.parametrize("shared", [True, False], ids=["one-shared-policy", "a-policy-per-agent"])
def test_default_ppo_on_parallel_pettingzoo_env(ray_session, shared):
    """RLlib's default PPO and default encoder on the box observation: a policy shared by every
    satellite, or one per satellite; one training iteration samples and learns."""
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv
    from ray.tune.registry import register_env

    from dtlab.envs import constellation_v0

    register_env("dtlab_constellation", lambda cfg: ParallelPettingZooEnv(constellation_v0.parallel_env(**cfg)))
    agents = ["sat_0", "sat_1"]
    policies = {"p0"} if shared else set(agents)
    config = (PPOConfig()
              .environment("dtlab_constellation", env_config={"observation": "box", "horizon": 200})
              .multi_agent(policies=policies, policy_mapping_fn=(lambda aid, *a, **k: "p0") if shared else
                           (lambda aid, *a, **k: aid))
              .env_runners(num_env_runners=0)
              .training(train_batch_size_per_learner=400, minibatch_size=200, num_epochs=1))
    algo = config.build_algo()
    try:
        result = algo.train()
        assert result["num_env_steps_sampled_lifetime"] >= 400
        for pid in policies:
            module = algo.get_module(pid)
            import torch

            out = module.forward_inference({"obs": torch.zeros(3, 16)})
            assert out["action_dist_inputs"].shape == (3, 2)
    finally:
        algo.stop()


def test_rllib_recipe_script_runs(tmp_path):
    """examples/rllib_constellation.py at a smoke budget: trains, evaluates, prints the percent last."""
    env = {**os.environ, "RL_LOGGING_LEVEL": "WARNING"}
    r = subprocess.run([sys.executable, str(ROOT / "examples" / "rllib_constellation.py"), "--frames", "4000"],
                       capture_output=True, text=True, timeout=900, env=env, cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-3000:]
    key, val = r.stdout.strip().splitlines()[-1].split(":")
    # at a smoke budget the greedy policy may still be the initial one, which never samples: 0 %
    assert key == "percent_of_upper_bound" and 0.0 <= float(val) <= 100.0
