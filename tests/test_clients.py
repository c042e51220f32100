"""Outside clients, driven the way their own docs write them: torchrl's tutorial transforms,
Gymnasium's checker and vector envs, Stable-Baselines3's ``make_vec_env``, a non-editable install."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import torch

import dtlab  # noqa: F401 - registers the Gymnasium id, as a user's script would

ROOT = Path(__file__).resolve().parent.parent
GYM_ID = "dtlab/DynamicTargeting-v0"


def _run(code: str, cwd: Path, timeout: int = 240, env: dict | None = None) -> subprocess.CompletedProcess:
    script = cwd / "client.py"
    script.write_text(textwrap.dedent(code))
    return subprocess.run([sys.executable, str(script)], cwd=cwd, capture_output=True, text=True, timeout=timeout,
                          env={**os.environ, **(env or {})})


# ---------------------------------------------------------------- torchrl
def test_torchrl_tutorial_transforms_pass_check_env_specs():
    """The PPO tutorial's order on an unbatched env (ObservationNorm statistics, DoubleToFloat,
    StepCounter, then RewardSum / RewardScaling) and the batched env with the same transforms."""
    from torchrl.envs import Compose, DoubleToFloat, ObservationNorm, RewardScaling, RewardSum, StepCounter, TransformedEnv
    from torchrl.envs.utils import check_env_specs

    from dtlab.envs.make import make_env

    env = TransformedEnv(make_env("cloud", batch_size=(), quick=True, seed=0),
                         Compose(ObservationNorm(in_keys=["features"]), DoubleToFloat(), StepCounter(), RewardSum()))
    env.transform[0].init_stats(num_iter=200, reduce_dim=0, cat_dim=0)
    check_env_specs(env)
    assert env.batch_size == () and env.reset()["features"].shape == (13,)
    roll = env.rollout(50, break_when_any_done=False)
    assert roll["next", "step_count"][-1].item() == 50
    np.testing.assert_allclose(roll["next", "episode_reward"][-1].item(), roll["next", "reward"].sum().item(), rtol=1e-6)
    batched = TransformedEnv(make_env("storm", batch_size=4, quick=True, seed=0),
                             Compose(StepCounter(), RewardSum(), RewardScaling(loc=0.0, scale=0.01)))
    check_env_specs(batched)


@pytest.mark.parametrize("variant", ["base", "slew", "eclipse"])
def test_torchrl_gym_env_builds_the_registered_env(variant):
    """torchrl's ``GymEnv`` on the registered id, as its docs write it: it passes ``frameskip``,
    which the env refuses with the ``TypeError`` GymEnv expects; then the specs check out."""
    import dtlab
    from torchrl.envs import GymEnv
    from torchrl.envs.utils import check_env_specs

    env = GymEnv(dtlab.GYM_ID, scenario="storm", quick=True, horizon=100, variant=variant)
    check_env_specs(env)
    td = env.rollout(20)
    assert td["next", "reward"].shape == (20, 1)
    with pytest.raises(TypeError, match="unexpected keyword argument 'rate'"):
        dtlab.gym_make(quick=True, rate=2)  # a slew option in the base variant


@pytest.mark.slow
def test_torchrl_parallel_env_of_gym_envs():
    """``ParallelEnv(2, partial(GymEnv, ...))`` (torchrl's advice over a lambda): workers in their own
    processes, which have not imported dtlab, build the env from the ``module:id`` form of its id."""
    from functools import partial

    import dtlab
    from torchrl.envs import GymEnv, ParallelEnv
    from torchrl.envs.utils import check_env_specs

    env = ParallelEnv(2, partial(GymEnv, f"dtlab:{dtlab.GYM_ID}", scenario="cloud", quick=True, horizon=100, variant="slew"))
    try:
        check_env_specs(env)
        td = env.rollout(10)
        assert td["next", "reward"].shape == (2, 10, 1)
    finally:
        env.close()


@pytest.mark.heavy
@pytest.mark.slow
def test_observation_norm_recipe_of_the_docs_keeps_observations_bounded():
    """docs/env.md's ObservationNorm recipe: a feature constant over the statistics' window gets
    scale 1e-6 (observations up to 1e6 in the next window); the floor on the scale bounds them."""
    from torchrl.envs import Compose, DoubleToFloat, ObservationNorm, StepCounter, TransformedEnv

    from dtlab.envs.make import make_env

    env = TransformedEnv(make_env("cloud", batch_size=(), quick=True, seed=0, start_soc="random"),
                         Compose(ObservationNorm(in_keys=["features"], standard_normal=True), DoubleToFloat(), StepCounter()))
    norm = env.transform[0]
    norm.init_stats(num_iter=1000, reduce_dim=0, cat_dim=0)
    assert norm.scale.min().item() < 1e-5  # this seed's window holds a constant feature
    worst = max(env.rollout(1000)["features"].abs().max().item() for _ in range(6))
    assert worst > 1e3  # the failure the recipe prevents
    norm.scale.clamp_(min=0.05)  # the recipe: features lie in [0, 1], so |obs| <= 1 / 0.05
    for _ in range(6):
        feats = env.rollout(1000)["features"]
        assert torch.isfinite(feats).all() and feats.abs().max().item() <= 20.0 + 1e-4


def test_reward_scale_scales_every_reward():
    from dtlab.envs.make import make_env

    def total(scale):
        env = make_env("cloud", batch_size=8, quick=True, seed=3, reward_scale=scale)
        torch.manual_seed(0)
        return env.rollout(300, lambda td: td.set("action", torch.ones(8, dtype=torch.int64)))["next", "reward"].sum().item()

    assert total(0.01) == pytest.approx(total(1.0) * 0.01, rel=1e-5)
    with pytest.raises(ValueError, match="reward_scale"):
        make_env("cloud", batch_size=2, quick=True, reward_scale=0)


# ---------------------------------------------------------------- Gymnasium
@pytest.mark.parametrize("observation", ["features", "image", "pixels"])
def test_gymnasium_checker(observation):
    import gymnasium as gym
    from gymnasium.utils.env_checker import check_env

    env = gym.make(GYM_ID, quick=True, observation=observation, render_mode="rgb_array", horizon=300)
    check_env(env.unwrapped, skip_render_check=False)
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    if observation == "image":
        assert obs["image"].shape == (1, 101, 201) and obs["image"].dtype == np.uint8
    if observation == "pixels":
        assert obs.shape == (2, 101, 201) and set(np.unique(obs[0])) <= {0, 85, 170, 255} and obs[1, 0, 0] == 255


def test_render_draws_the_view():
    import gymnasium as gym

    from dtlab.envs.render import POINTING, TRACK

    env = gym.make(GYM_ID, quick=True, render_mode="rgb_array", horizon=400)
    env.reset(seed=1)
    for k in range(200):
        env.step(k % 5 == 0)  # Python bools are actions too
    img = env.render()
    assert img.shape == (2 * 128, 2 * 201, 3) and img.dtype == np.uint8
    colours = {tuple(c) for c in img.reshape(-1, 3)}
    assert tuple(TRACK) in colours and tuple(POINTING) in colours
    assert len(colours) > 6  # classes, dimmed classes, the disk, marks
    from dtlab.envs.gym_adapter import DynamicTargetingGym

    with pytest.raises(ValueError, match="render_mode"):
        DynamicTargetingGym(quick=True, render_mode="ansi")
    plain = gym.make(GYM_ID, quick=True)
    plain.reset(seed=0)
    assert plain.render() is None


def test_gym_actions_of_every_integer_kind():
    import gymnasium as gym

    env = gym.make(GYM_ID, quick=True, horizon=100)
    env.reset(seed=0)
    for a in (1, np.int64(0), np.bool_(True), True, np.array(1, dtype=np.int8), np.array([0], dtype=np.uint8)):
        env.step(a)
    for bad in (0.5, np.array([0, 1]), 2, -1):
        with pytest.raises(ValueError, match="action must be"):
            env.step(bad)


@pytest.mark.slow
def test_import_dtlab_registers_and_spawned_workers_find_the_id(tmp_path):
    proc = _run(f"""
        import gymnasium as gym
        import numpy as np
        import dtlab

        def make():
            return gym.make("{GYM_ID}", quick=True, horizon=50)

        if __name__ == "__main__":
            env = gym.vector.AsyncVectorEnv([make, make], context="spawn")
            env.reset(seed=0)
            _, r, *_ = env.step(np.ones(2, dtype=np.int64))
            env.close()
            venv = gym.make_vec("{GYM_ID}", num_envs=2, vectorization_mode="async", vector_kwargs={{"context": "spawn"}},
                                quick=True, horizon=50)
            venv.reset(seed=0)
            venv.close()
            fresh = gym.make("dtlab:{GYM_ID}", quick=True)  # the module:id form imports dtlab itself
            print("ok", r.shape)
    """, tmp_path, env={"DTLAB_CACHE": os.environ.get("DTLAB_CACHE", str(Path.home() / ".cache" / "dtlab"))})
    assert proc.returncode == 0 and "ok (2,)" in proc.stdout, proc.stderr[-2000:]


# ---------------------------------------------------------------- Stable-Baselines3
def test_sb3_make_vec_env_ppo_dqn_and_vecnormalize():
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import DQN, PPO
    from stable_baselines3.common.env_checker import check_env
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    import gymnasium as gym

    check_env(gym.make(GYM_ID, quick=True, horizon=200).unwrapped)
    venv = make_vec_env(GYM_ID, n_envs=4, seed=0, env_kwargs={"quick": True, "horizon": 200, "reward_scale": 0.01})
    venv = VecNormalize(venv, norm_reward=False)
    PPO("MlpPolicy", venv, n_steps=64, batch_size=64, n_epochs=1, seed=0, device="cpu").learn(512)
    DQN("MlpPolicy", make_vec_env(GYM_ID, n_envs=1, env_kwargs={"quick": True, "horizon": 200}), learning_starts=50,
        buffer_size=1000, seed=0, device="cpu").learn(256)


def test_sb3_cnn_policy_on_pixels_and_multi_input_on_image():
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    for obs, policy in (("pixels", "CnnPolicy"), ("image", "MultiInputPolicy")):
        venv = make_vec_env(GYM_ID, n_envs=2, env_kwargs={"quick": True, "horizon": 100, "observation": obs})
        PPO(policy, venv, n_steps=32, batch_size=32, n_epochs=1, seed=0, device="cpu").learn(64)


@pytest.mark.heavy
@pytest.mark.slow  # make test's budget (CI runs it in make test-slow)
def test_sb3_subproc_vec_env(tmp_path):
    """SubprocVecEnv starts its workers by forkserver (spawn elsewhere): they import the user's
    script, which imports dtlab, so the id resolves there too."""
    pytest.importorskip("stable_baselines3")
    proc = _run(f"""
        import dtlab
        from stable_baselines3.common.env_util import make_vec_env
        from stable_baselines3.common.vec_env import SubprocVecEnv

        if __name__ == "__main__":
            venv = make_vec_env("{GYM_ID}", n_envs=2, vec_env_cls=SubprocVecEnv, env_kwargs={{"quick": True, "horizon": 50}})
            venv.reset()
            obs, r, done, info = venv.step([1, 0])
            venv.close()
            print("ok", obs.shape)
    """, tmp_path, env={"DTLAB_CACHE": os.environ.get("DTLAB_CACHE", str(Path.home() / ".cache" / "dtlab"))})
    assert proc.returncode == 0 and "ok (2, 13)" in proc.stdout, proc.stderr[-2000:]


# ---------------------------------------------------------------- a non-editable install
@pytest.mark.slow
def test_wheel_install_works_from_any_directory(tmp_path):
    """Build the wheel, install it (no dependencies: they are this interpreter's) into a folder
    that shadows the editable checkout, and run the CLI from an empty directory."""
    wheels = tmp_path / "wheels"
    build = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(wheels),
                            str(ROOT)], capture_output=True, text=True, timeout=300)
    assert build.returncode == 0, build.stderr[-2000:]
    wheel = next(wheels.glob("dtlab-*.whl"))
    site = tmp_path / "site"
    inst = subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(site), str(wheel)],
                          capture_output=True, text=True, timeout=300)
    assert inst.returncode == 0, inst.stderr[-2000:]
    work = tmp_path / "elsewhere"
    work.mkdir()
    env = {**os.environ, "PYTHONPATH": str(site)}
    scene = work / "s.npz"

    def dtlab_cli(*args):
        return subprocess.run([sys.executable, "-c", "import sys, dtlab.cli; sys.exit(dtlab.cli.main())", *args], cwd=work,
                              env=env, capture_output=True, text=True, timeout=600)

    # only dtlab is installed: no top-level envs / algos / configs beside it
    top = sorted(p.name for p in site.iterdir() if p.is_dir() and not p.name.endswith(("-info", "__pycache__")))
    assert top in (["dtlab"], ["bin", "dtlab"]), top  # bin: the console script
    # every package of the source tree is in the wheel (pyproject's list of packages is complete)
    for pkg in (ROOT / "envs", ROOT / "algos"):
        for init in pkg.rglob("__init__.py"):
            rel = init.parent.relative_to(ROOT)
            assert (site / "dtlab" / rel / "__init__.py").is_file(), f"{rel} is not in the wheel (pyproject.toml packages)"
    # the folder it runs from has its own envs and algos packages (a common RL project layout)
    for own in ("envs", "algos"):
        (work / own).mkdir()
        (work / own / "__init__.py").write_text("raise ImportError('the user\'s own package was imported')\n")
    where = subprocess.run([sys.executable, "-c", "import dtlab.envs.world, dtlab.algos.dp, dtlab.configs; "
                            "print(dtlab.__file__, dtlab.envs.world.__file__, dtlab.algos.dp.__file__, dtlab.configs.__file__)"],
                           cwd=work, env=env, capture_output=True, text=True)
    assert where.returncode == 0 and len(where.stdout.split()) == 4, where.stdout + where.stderr
    assert all(p.startswith(str(site)) for p in where.stdout.split()), where.stdout + where.stderr
    r = dtlab_cli("scenes", "make", "--scenario", "cloud", "--steps", "2000", "--out", str(work))
    assert r.returncode == 0, r.stderr
    next(work.glob("cloud-*.npz")).rename(scene)
    r = dtlab_cli("solve", "--scene", str(scene), "--method", "greedy_window", "--json")
    assert r.returncode == 0 and '"percent_of_optimum"' in r.stdout, r.stderr
    r = dtlab_cli("train", "--config", "qlearning", "--quick", "--no-progress", "--out", str(work / "t"))
    assert r.returncode == 0 and "model:" in r.stdout, r.stderr[-2000:]
    r = dtlab_cli("reproduce", "--quick", "--methods", "dp,greedy_window", "--no-tuned", "--no-ablations", "--no-progress",
                  "--out", str(work / "r"))
    assert r.returncode == 0 and (work / "r" / "report.md").exists(), r.stderr[-2000:]
    assert (ROOT / "LICENSE").read_text().startswith("MIT License")


# ---------------------------------------------------------------- the examples, as a user runs them
@pytest.mark.slow
@pytest.mark.parametrize("script,frames", [("train_ppo.py", 4096), ("train_dqn.py", 8192), ("sb3_ppo.py", 2048)])
def test_examples_run_and_report_percent_of_optimum(tmp_path, script, frames):
    if script.startswith("sb3"):
        pytest.importorskip("stable_baselines3")
    curve = tmp_path / "curve.csv"
    proc = subprocess.run([sys.executable, str(ROOT / "examples" / script), "--quick", "--frames", str(frames), "--curve",
                           str(curve), "--curve-every", str(frames)], cwd=tmp_path, capture_output=True, text=True,
                          timeout=300)  # one validation point (each evaluates whole quick days, step by step)
    assert proc.returncode == 0, proc.stderr[-2000:]
    last = proc.stdout.strip().splitlines()[-1]
    assert last.startswith("percent_of_dp_optimum: ")
    assert 0 < float(last.split()[-1]) <= 100
    rows = curve.read_text().splitlines()
    assert rows[0] == "frames,seconds,val_percent" and len(rows) >= 2


# ---------------------------------------------------------------- PettingZoo, SuperSuit, sb3-contrib
def test_pettingzoo_own_tests_with_no_options():
    """PettingZoo's max_cycles, render and state tests call the env with no options (quick by default)."""
    from pettingzoo.test import api_test, max_cycles_test, parallel_api_test, render_test, state_test

    from dtlab.envs import constellation_v0

    max_cycles_test(constellation_v0)
    render_test(constellation_v0.env)
    state_test(constellation_v0.env(), constellation_v0.parallel_env())
    parallel_api_test(constellation_v0.parallel_env(observation="box"), num_cycles=100)
    api_test(constellation_v0.env(observation="box"), num_cycles=100)
    env = constellation_v0.parallel_env(n_satellites=3, lags=[0, 20, 40])
    obs, _ = env.reset(seed=0)
    assert env.state_space.shape == (48,) and env.state_space.contains(env.state())
    np.testing.assert_array_equal(env.state(), np.concatenate([obs[a]["observation"] for a in env.agents]))


def test_pettingzoo_box_observation_carries_the_mask_in_infos_and_reward_scale():
    from dtlab.envs import constellation_v0

    def run(**kw):
        env = constellation_v0.parallel_env(start_soc="random", horizon=300, **kw)
        obs, infos = env.reset(seed=4)
        seen, total = [], 0.0
        while env.agents:
            if kw.get("observation") == "box":
                masks = {a: infos[a]["action_mask"] for a in env.agents}
                assert all(np.array_equal(masks[a], env.action_mask(a)) for a in env.agents)
                vec = {a: obs[a] for a in env.agents}
            else:
                masks = {a: obs[a]["action_mask"] for a in env.agents}
                vec = {a: obs[a]["observation"] for a in env.agents}
            seen.append((vec["sat_1"].copy(), masks["sat_1"].copy()))
            obs, rew, _, _, infos = env.step({a: int(masks[a][1]) for a in env.agents})
            total += rew["sat_0"]
        return seen, total

    d_seen, d_total = run()
    b_seen, b_total = run(observation="box", reward_scale=0.01)
    assert len(d_seen) == len(b_seen) == 300 and d_total > 0
    for (dv, dm), (bv, bm) in zip(d_seen, b_seen):
        np.testing.assert_array_equal(dv, bv)
        np.testing.assert_array_equal(dm, bm)
    assert any(m[1] == 0 for _, m in d_seen)  # the random start SOC leaves some steps masked
    assert b_total == pytest.approx(0.01 * d_total)
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper
    from torchrl.envs.utils import check_env_specs

    wrapped = PettingZooWrapper(constellation_v0.parallel_env(observation="box"), use_mask=True)
    check_env_specs(wrapped)
    td = wrapped.reset()
    assert td["sat", "observation"].shape == (2, 16) and td["sat", "action_mask"].shape == (2, 2)
    with pytest.raises(ValueError, match="observation"):
        constellation_v0.parallel_env(observation="flat")
    with pytest.raises(ValueError, match="reward_scale"):
        constellation_v0.parallel_env(reward_scale=-1)


def test_pettingzoo_render_marks_the_samples_each_satellite_took():
    """One satellite alone takes the base best pixel of its disk (the scene tables' choice): the
    samples render() decodes from the world's bitmaps are exactly those pixels."""
    from dtlab.envs import constellation_v0
    from dtlab.envs.render import SATELLITE_COLOURS, TRACK

    env = constellation_v0.parallel_env(n_satellites=1, render_mode="rgb_array", horizon=200)
    obs, infos = env.reset(seed=2)
    pool, want = env.pool, []
    for _ in range(30):
        t, day = infos["sat_0"]["t"], infos["sat_0"]["day"]
        obs, rew, _, _, infos = env.step({"sat_0": int(obs["sat_0"]["action_mask"][1])})
        if rew["sat_0"] > 0:
            dt, dj = pool.geometry.offsets("disk")[pool.tables[day].best_pixel["disk"][t]]
            want.append((t + int(dt), int(pool.track_cols[day]) + int(dj)))
    assert want and list(env._samples[0]) == want
    trio = constellation_v0.parallel_env(n_satellites=3, lags=[0, 30, 60], offsets=[0, 0, 40], render_mode="rgb_array")
    obs, _ = trio.reset(seed=0)
    for _ in range(100):
        obs, *_ = trio.step({a: int(obs[a]["action_mask"][1]) for a in trio.agents})
    img = trio.render()
    colours = {tuple(c) for c in img.reshape(-1, 3)}
    assert img.dtype == np.uint8 and img.shape[2] == 3 and tuple(TRACK) in colours
    assert all(tuple(SATELLITE_COLOURS[i]) in colours for i in range(3))
    assert all(len(q) > 0 for q in trio._samples)


def test_supersuit_sb3_tutorial_wrappers_and_copies_play_different_episodes():
    """The PettingZoo + SuperSuit + SB3 tutorial as its docs write it, SuperSuit's wrappers on the
    box observation, and the vector copies (deep copies of one env) each drawing their own episodes."""
    ss = pytest.importorskip("supersuit")
    from pettingzoo.test import parallel_api_test
    from stable_baselines3 import PPO

    from dtlab.envs import constellation_v0

    wrappers = [lambda e: ss.black_death_v3(e), lambda e: ss.pad_observations_v0(e), lambda e: ss.dtype_v0(e, np.float32),
                lambda e: ss.normalize_obs_v0(e, env_min=-1, env_max=1), lambda e: ss.flatten_v0(e),
                lambda e: ss.frame_stack_v2(e, 3), lambda e: ss.agent_indicator_v0(e)]
    for wrap in wrappers:
        parallel_api_test(wrap(constellation_v0.parallel_env(observation="box")), num_cycles=30)
    env = constellation_v0.parallel_env(observation="box", reward_scale=0.01)
    env = ss.pettingzoo_env_to_vec_env_v1(env)
    env = ss.concat_vec_envs_v1(env, 4, num_cpus=0, base_class="stable_baselines3")
    model = PPO("MlpPolicy", env, n_steps=32, batch_size=64, n_epochs=1, device="cpu")
    model.learn(256)
    env.reset()
    starts = {(i["day"], i["t"]) for i in env.reset_infos}
    assert len(starts) == 4  # four copies, two agents each: four different passes
    # SuperSuit's ConcatVecEnv has no seed() (so neither SB3's env.seed nor PPO(seed=...) reach it);
    # its own reset(seed) gives copy i the seed + i
    first = [(i["day"], i["t"]) for i in env.venv.reset(seed=7)[1]]
    assert len(set(first)) == 4 and [(i["day"], i["t"]) for i in env.venv.reset(seed=7)[1]] == first


def test_maskable_ppo_on_slew_and_the_mask_in_the_observation():
    pytest.importorskip("sb3_contrib")
    import gymnasium as gym
    from gymnasium.utils.env_checker import check_env
    from sb3_contrib import MaskablePPO
    from stable_baselines3.common.env_util import make_vec_env

    from dtlab.envs.render import POINTING

    kw = dict(quick=True, variant="slew", horizon=200, start_soc="random")
    env = gym.make(GYM_ID, observation="features+mask", render_mode="rgb_array", **kw)
    check_env(env.unwrapped, skip_render_check=False)
    obs, info = env.reset(seed=0)
    rng = np.random.default_rng(0)
    masked = 0
    for _ in range(120):
        m = env.unwrapped.action_masks()
        assert m.dtype == np.bool_ and np.array_equal(m, info["action_mask"].astype(bool))
        np.testing.assert_array_equal(obs[-m.size:], m.astype(np.float32))
        masked += int(not m.all())
        obs, _, _, _, info = env.step(int(rng.choice(np.flatnonzero(m))))
    assert masked > 0
    img = env.render()
    tint = ((img.astype(np.int64) - POINTING // 2) >= 0).all(axis=2)  # the footprint is tinted towards magenta
    assert tint.any() and len(env.unwrapped._samples) > 0
    venv = make_vec_env(GYM_ID, n_envs=2, seed=0, env_kwargs=kw)
    MaskablePPO("MlpPolicy", venv, n_steps=64, batch_size=64, n_epochs=1, seed=0, device="cpu").learn(256)


@pytest.mark.slow
@pytest.mark.parametrize("script,key", [("supersuit_sb3_constellation.py", "percent_of_upper_bound"),
                                        ("maskable_ppo_slew.py", "percent_of_dp_optimum")])
def test_client_recipes_run_and_print_the_percent_last(tmp_path, script, key):
    """The SuperSuit + SB3 and MaskablePPO recipes at a smoke budget (their full budgets are
    measured in docs/constellation.md and docs/slew.md)."""
    pytest.importorskip("supersuit")
    pytest.importorskip("sb3_contrib")
    proc = subprocess.run([sys.executable, str(ROOT / "examples" / script), "--frames", "4096"], cwd=tmp_path,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    name, val = proc.stdout.strip().splitlines()[-1].split(": ")
    assert name == key and 0.0 <= float(val) <= 100.0
