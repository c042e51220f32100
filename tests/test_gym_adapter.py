"""The Gymnasium adapter: env checker, registration, exact DP replay, agreement with the torchrl env."""

from __future__ import annotations

import os

os.environ.setdefault("RL_LOGGING_LEVEL", "WARNING")

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from dtlab.algos.dp import solve_dp
from dtlab.algos.heuristics import default_rules, run_rule
from dtlab.envs.battery import Battery
from dtlab.envs.gym_adapter import ENV_ID, DynamicTargetingGym
from dtlab.envs.synthetic import generate_scene
from dtlab.envs.tables import compute_tables


@pytest.fixture(scope="module")
def scenes():
    """Two small storm days of different lengths."""
    return [generate_scene("storm", T, 201, seed) for seed, T in [(31, 900), (32, 700)]]


@pytest.mark.parametrize("observation", ["features", "image", "pixels"])
@pytest.mark.parametrize("mode", ["train", "eval"])
def test_gymnasium_env_checker(scenes, observation, mode):
    env = gym.make(ENV_ID, scenario="storm", days=scenes, observation=observation, mode=mode, horizon=50, start_soc="random" if mode == "train" else None)
    check_env(env.unwrapped)
    assert isinstance(env.unwrapped, DynamicTargetingGym)
    assert env.action_space == gym.spaces.Discrete(2)


def _play(env, day, decide):
    """Run one eval pass of ``day``; ``decide(info) -> 0/1``. Returns (total reward, steps, last flags)."""
    obs, info = env.reset(options={"day": day})
    total, steps = 0.0, 0
    while True:
        obs, r, term, trunc, info = env.step(decide(info))
        total, steps = total + r, steps + 1
        assert env.observation_space.contains(obs)
        if term or trunc:
            return total, steps, (term, trunc)


def test_dp_and_heuristic_replay_are_exact(scenes):
    env = DynamicTargetingGym("storm", days=scenes, mode="eval")
    tables = [compute_tables(s) for s in scenes]
    for d, tb in enumerate(tables):
        sol = solve_dp(tb.best_reward())
        total, steps, flags = _play(env, d, lambda info: int(sol.action[info["t"], info["soc_level"]]))
        assert (total, steps, flags) == (sol.optimum(), tb.T, (True, False))
    rule, battery = default_rules()["greedy_window"], Battery()
    expected, _ = run_rule(rule, tables, battery)
    for d, tb in enumerate(tables):
        need = rule.need(tb, battery, d)
        total, _, _ = _play(env, d, lambda info: int(info["soc_level"] >= need[info["t"]]))
        assert total == expected[d]


def test_eval_resets_cycle_through_days_and_train_windows_truncate(scenes):
    env = DynamicTargetingGym("storm", days=scenes, mode="eval")
    assert [env.reset()[1]["day"] for _ in range(3)] == [0, 1, 0]
    assert env.reset(seed=1)[1]["day"] == 0
    tr = DynamicTargetingGym("storm", days=scenes, horizon=40, start_soc=(0, 10))
    obs, info = tr.reset(seed=3)
    assert 0 <= info["soc_level"] <= 10 and obs[0] == np.float32(info["soc_level"]) / np.float32(100)
    assert info["action_mask"].tolist() == [1, int(info["soc_level"] >= 5)]
    for k in range(40):
        obs, r, term, trunc, info2 = tr.step(1)
    assert info2["t"] == info["t"] + 40 and (term or trunc) and term == (info2["t"] == scenes[info["day"]].T)
    with pytest.raises(ValueError, match="reset"):
        tr.step(0)


def test_gym_observations_equal_torchrl_env(scenes):
    import torch

    from dtlab.envs import make_env

    genv = DynamicTargetingGym("storm", days=scenes, mode="eval", observation="image")
    fenv = DynamicTargetingGym("storm", days=scenes, mode="eval")
    tenv = make_env("storm", mode="eval", days=scenes, observations=("features", "lookahead", "soc_level"))
    td = tenv.reset()
    obs_i, _ = genv.reset(options={"day": 1})
    obs_f, _ = fenv.reset(options={"day": 1})
    rng = np.random.default_rng(0)
    for _ in range(30):
        np.testing.assert_array_equal(obs_f, td["features"][1].numpy())
        np.testing.assert_array_equal(obs_i["image"][0], td["lookahead"][1].numpy())  # channel first
        a = int(rng.integers(2))
        obs_i, *_ = genv.step(a)
        obs_f, *_ = fenv.step(a)
        td["action"] = torch.tensor([0, a])
        td = tenv.step(td)["next"].clone()


def test_gym_bad_input(scenes):
    with pytest.raises(ValueError, match="unknown observation"):
        DynamicTargetingGym("storm", days=scenes, observation="rgb")
    with pytest.raises(ValueError, match="longer than day"):
        DynamicTargetingGym("storm", days=scenes, horizon=800)
    with pytest.raises(ValueError, match="scene pool is empty"):
        DynamicTargetingGym("storm", days=[])
    env = DynamicTargetingGym("storm", days=scenes)
    env.reset(seed=0)
    for bad in (2, -1, 0.5, "1", np.array([0, 1])):
        with pytest.raises(ValueError, match="action must be an integer in 0..1"):
            env.step(bad)
