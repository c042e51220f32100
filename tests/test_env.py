"""The torchrl DynamicTargetingEnv against independent truth: DP optimum, heuristic totals,
a brute-force reference of observations and battery rule, partial resets, seeding, torchrl tools."""

from __future__ import annotations

import os
import subprocess
import sys

os.environ.setdefault("RL_LOGGING_LEVEL", "WARNING")

import numpy as np
import pytest
import torch
from torchrl.envs import Compose, StepCounter, TransformedEnv
from torchrl.envs.transforms import ActionMask, RewardSum
from torchrl.envs.utils import check_env_specs

from dtlab.algos.dp import solve_dp
from dtlab.algos.base import DayInput
from dtlab.algos.evaluate import play_action_table
from dtlab.algos.heuristics import NEVER, default_rules, run_rule
from dtlab.envs import make_env
from dtlab.envs.battery import Battery
from dtlab.envs.variants.base import BASE_OBSERVATIONS as OBSERVATION_KEYS
from dtlab.envs.scene import Scene
from dtlab.envs.synthetic import generate_scene
from dtlab.envs.tables import compute_tables

R_P, R_L = 27, 100


# ---------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def days():
    """Three small cloud days of different lengths, with their tables."""
    scenes = [generate_scene("cloud", T, 201, seed) for seed, T in [(11, 1600), (12, 1300), (13, 1000)]]
    return [(s, compute_tables(s)) for s in scenes]


@pytest.fixture(scope="module")
def tiny():
    """Two tiny scenes, one narrower than the lookahead view (off-swath pixels) and with no-data:
    a hole, and a full-width gap where nothing is reachable for about 30 steps."""
    a = generate_scene("cloud", 300, 201, 21)
    b = generate_scene("cloud", 240, 120, 22).classes.copy()
    b[50:70, :40] = 255
    b[100:190] = 255
    b = Scene(b, "cloud", name="narrow")
    return [a, b]


# ---------------------------------------------------------------- brute-force reference
def _disk(radius, forward_only):
    dt, dj = np.meshgrid(np.arange(-radius, radius + 1), np.arange(-radius, radius + 1), indexing="ij")
    m = dt * dt + dj * dj <= radius * radius
    if forward_only:
        m &= dt >= 0
    return m


DISK_P, DISK_L = _disk(R_P, False), _disk(R_L, True)


def reference(scene: Scene, t: int, soc: int):
    """Features (13,), qstate, best class in the primary disk and lookahead image, straight from pixels."""
    T, W = scene.classes.shape
    c = W // 2
    P = np.full((T + 2 * R_L + 2, W + 2 * R_L), 255, dtype=np.uint8)
    P[R_L : R_L + T, R_L : R_L + W] = scene.classes
    win = P[t : t + 2 * R_L + 1, c : c + 2 * R_L + 1]  # rows t-R_L..t+R_L, cols c-R_L..c+R_L
    prim = win[R_L - R_P : R_L + R_P + 1, R_L - R_P : R_L + R_P + 1][DISK_P]
    look_img = np.where(DISK_L[R_L:], win[R_L:], 255).astype(np.uint8)
    look = look_img[DISK_L[R_L:]]
    cp = np.array([(prim == k).sum() for k in range(3)])
    cl = np.array([(look == k).sum() for k in range(3)])
    f = np.zeros(13, dtype=np.float32)
    f[0] = np.float32(soc) / np.float32(100)
    f[1:4], f[4:7] = cp > 0, cl > 0
    f[7:10] = cp.astype(np.float32) / np.float32(DISK_P.sum())
    f[10:13] = cl.astype(np.float32) / np.float32(DISK_L[R_L:].sum())
    bits = np.concatenate([cp > 0, cl > 0])
    q = soc * 64 + int((bits * (1 << np.arange(6))).sum())
    best = max([k for k in range(3) if cp[k] > 0], default=-1)
    return f, q, best, look_img


# ---------------------------------------------------------------- import hygiene
def test_world_core_and_envs_import_without_torchrl():
    code = "import sys, dtlab.envs, dtlab.envs.tables, dtlab.envs.make, dtlab.envs.gym_adapter; f = dtlab.envs.make_env; assert 'torchrl' not in sys.modules, 'torchrl imported'"
    subprocess.run([sys.executable, "-c", code], check=True, cwd=os.path.dirname(os.path.dirname(__file__)))
    # the world core itself is numpy + numba only (no torch at all)
    code = ("import sys, dtlab.envs.rules, dtlab.envs.world, dtlab.envs.variants.slew, dtlab.envs.pool, dtlab.envs.make; "
            "w = dtlab.envs.make.make_world; assert 'torch' not in sys.modules, 'torch imported'")
    subprocess.run([sys.executable, "-c", code], check=True, cwd=os.path.dirname(os.path.dirname(__file__)))


# ---------------------------------------------------------------- specs
@pytest.mark.parametrize(
    "kw",
    [
        dict(batch_size=1),
        dict(batch_size=8, observations=OBSERVATION_KEYS, start_soc="random", horizon=50),
        dict(mode="eval", observations=("soc", "lookahead", "action_mask")),
        dict(batch_size=8, horizon=None, capability="nadir", observations=("qstate",)),
    ],
)
def test_check_env_specs(tiny, kw):
    env = make_env("cloud", days=tiny, seed=0, **kw)
    check_env_specs(env)
    check_env_specs(env, break_when_any_done="both")


def test_rollout_values_lie_in_their_specs(tiny):
    env = make_env("cloud", batch_size=8, days=tiny, observations=OBSERVATION_KEYS, start_soc="random", horizon=20, seed=1)
    td = env.rollout(45, break_when_any_done=False)
    n = td.shape[1]
    for key, spec in env.observation_spec.items():
        for v in (td[key], td["next", key]):
            assert spec.expand(n, *spec.shape).is_in(v.transpose(0, 1)), key
    assert env.reward_spec.expand(n, *env.reward_spec.shape).is_in(td["next", "reward"].transpose(0, 1))
    assert td["next", "reward"].max() > 0
    assert env.observation_spec["qstate"].n == 101 * 64
    assert env.observation_spec["lookahead"].shape[-2:] == (R_L + 1, 2 * R_L + 1)


# ---------------------------------------------------------------- exact agreement with the world model
def test_observations_rewards_and_battery_match_plain_reference(tiny):
    B, H = 6, 60
    env = make_env("cloud", batch_size=B, days=tiny, observations=OBSERVATION_KEYS, start_soc=(0, 12), horizon=H, seed=3)
    g = torch.Generator().manual_seed(0)
    td = env.reset()
    cases = set()  # which branches of the battery rule the random walk exercised
    for step in range(H):
        day, t, soc = td["day"].tolist(), td["t"].tolist(), td["soc_level"].tolist()
        refs = [reference(tiny[d], tt, s) for d, tt, s in zip(day, t, soc)]
        np.testing.assert_array_equal(td["features"].numpy(), np.stack([r[0] for r in refs]))
        assert td["qstate"].tolist() == [r[1] for r in refs]
        np.testing.assert_array_equal(td["lookahead"].numpy(), np.stack([r[3] for r in refs]))
        assert td["action_mask"].tolist() == [[True, s >= 5] for s in soc]
        np.testing.assert_array_equal(td["soc"].numpy()[:, 0], np.float32(soc) / np.float32(100))
        a = torch.randint(0, 2, (B,), generator=g)
        td["action"] = a
        nxt = env.step(td)["next"]
        for i in range(B):  # the plain per-row battery rule
            sampled = a[i].item() == 1 and soc[i] >= 5 and refs[i][2] >= 0
            cases.add("sampled" if sampled else "low soc" if a[i] and soc[i] < 5 else "unreachable" if a[i] else "off")
            assert nxt["reward"][i, 0].item() == ((1, 10, 100)[refs[i][2]] if sampled else 0)
            assert nxt["soc_level"][i].item() == min(100, soc[i] - 5 * sampled + 1)
            assert nxt["t"][i].item() == t[i] + 1 and nxt["day"][i].item() == day[i]
        assert bool(nxt["done"].all()) == bool(nxt["done"].any()) == (step == H - 1)
        td = nxt.clone()
    assert cases == {"sampled", "low soc", "unreachable", "off"}
    assert td["done"].all()
    assert (td["truncated"] == (td["t"] < torch.tensor([s.T for s in tiny])[td["day"]]).unsqueeze(-1)).all()
    assert not (td["terminated"] & td["truncated"]).any()


def _table_policy(table):
    """Policy reading ``table[day, t, soc_level]`` (a padded per-day action table)."""

    def policy(td):
        td["action"] = table[td["day"], td["t"], td["soc_level"]].long()
        return td

    return policy


def test_dp_replay_equals_dp_optimum_on_every_day(days):
    env = make_env("cloud", mode="eval", days=days, observations=("day", "t", "soc_level"))
    sols = [solve_dp(tb.best_reward()) for _, tb in days]
    td = env.rollout(env.max_steps, _table_policy(env.pad_days([s.action for s in sols], 0)))
    assert td.shape == (3, max(tb.T for _, tb in days))
    totals = td["next", "reward"].double().sum((1, 2))
    assert totals.tolist() == [s.optimum() for s in sols]
    assert td["next", "terminated"][:, -1].all() and not td["next", "done"][:, :-1].any()
    # the sampling mix equals the shared replay's (a reward > 0 is a sample: rewards are 1/10/100)
    for d, ((_, tb), sol) in enumerate(zip(days, sols)):
        _, mix, _ = play_action_table(sol.action, DayInput(tb, Battery()))
        r = td["next", "reward"][d, : tb.T, 0]
        assert [(r == v).sum().item() for v in (1, 10, 100)] == mix[1:].tolist()


def _need_policy(need):
    """Heuristic as env policy: sample iff ``soc_level >= need[day, t]``."""

    def policy(td):
        td["action"] = (td["soc_level"] >= need[td["day"], td["t"]]).long()
        return td

    return policy


def test_every_heuristic_as_env_policy_equals_run_rule(days):
    battery, tables = Battery(), [tb for _, tb in days]
    rules = default_rules()
    by_cap = {}
    for name, rule in rules.items():
        by_cap.setdefault("nadir" if rule.kind == "random" else rule.capability, []).append(name)
    checked = []
    for cap, names in by_cap.items():
        # one env per capability; the pool holds the days once per rule (row = rule-major, day-minor)
        env = make_env("cloud", mode="eval", days=tables * len(names), capability=cap, observations=("day", "t", "soc_level"))
        need = env.pad_days([rules[n].need(tb, battery, d) for n in names for d, tb in enumerate(tables)], NEVER)
        totals = env.rollout(env.max_steps, _need_policy(need))["next", "reward"].double().sum((1, 2)).view(len(names), -1)
        for i, n in enumerate(names):
            expected, _ = run_rule(rules[n], tables, battery)
            assert totals[i].tolist() == expected.tolist(), n
            checked.append(n)
    assert sorted(checked) == sorted(rules)


def test_eval_mode_covers_every_day_once_from_full_charge(days):
    env = make_env("cloud", mode="eval", days=days)
    td = env.reset()
    assert td["day"].tolist() == [0, 1, 2] and (td["t"] == 0).all() and (td["soc"] == 1).all()
    assert env.max_steps == 1600 and env.day_names == [s.name for s, _ in days]
    with pytest.raises(ValueError, match="batch_size must be 3"):
        make_env("cloud", mode="eval", days=days, batch_size=4)


def test_torchrl_env_is_the_world(tiny):
    """The env adds nothing to the world: the same seed and actions give the same numbers."""
    from dtlab.envs.make import make_world

    kw = dict(batch_size=16, days=tiny, horizon=100, start_soc="random", seed=3, observations=OBSERVATION_KEYS)
    env = make_env("cloud", **kw)
    world = make_world("cloud", **kw)
    td, obs = env.reset(), world.reset()
    g = torch.Generator().manual_seed(0)
    for _ in range(250):  # crosses two auto-resets per row
        a = torch.randint(0, 2, (16,), generator=g)
        td["action"] = a
        out, td = env.step_and_maybe_reset(td)
        step = world.step(a.numpy())
        for k, v in step.items():
            assert np.array_equal(out["next", k].numpy(), v), k
        done = step["done"][:, 0]
        obs = world.reset(done) if done.any() else step
        for k in OBSERVATION_KEYS:
            assert np.array_equal(td[k].numpy(), obs[k]), k


# ---------------------------------------------------------------- resets and seeding
def test_partial_reset_only_resets_flagged_rows(tiny):
    env = make_env("cloud", batch_size=8, days=tiny, horizon=20, observations=("day", "t", "soc_level"), seed=5)
    td = env.reset()
    for _ in range(5):
        td["action"] = torch.ones(8, dtype=torch.long)
        td = env.step(td)["next"].clone()
    before = td.clone()
    mask = torch.tensor([True, False, True, False, False, True, False, False])
    td["_reset"] = mask.unsqueeze(-1)
    after = env.reset(td)
    for k in ("day", "t", "soc_level"):
        assert (after[k][~mask] == before[k][~mask]).all(), k
    assert (after["soc_level"][mask] == 100).all()
    # the reset rows run 20 more steps, the others finish their window 15 steps from now and then
    # stay frozen (stepping a done row without a reset changes nothing and earns 0)
    for step in range(20):
        after["action"] = torch.ones(8, dtype=torch.long)
        prev = after
        after = env.step(after)["next"].clone()
        done = after["done"][:, 0]
        if step == 14:
            assert done.tolist() == (~mask).tolist()
        if step > 14:
            assert (after["t"][~mask] == prev["t"][~mask]).all()
            assert (after["soc_level"][~mask] == prev["soc_level"][~mask]).all()
            assert (after["reward"][~mask] == 0).all()
    assert done.all()


def test_rollout_auto_resets_only_done_rows_with_torchrl_transforms(tiny):
    base = make_env("cloud", batch_size=4, days=tiny, horizon=None, start_soc=(0, 12), seed=2,
                    observations=("day", "t", "soc_level", "action_mask"))
    env = TransformedEnv(base, Compose(StepCounter(), RewardSum(), ActionMask()))
    td = env.rollout(700, break_when_any_done=False)  # whole days of 300 and 240 steps: rows finish at different times
    done = td["next", "done"][..., 0]
    assert done.sum().item() >= 8
    # the action mask is honoured by the random policy
    assert not (td["action"].bool() & ~td["action_mask"][..., 1]).any()
    for i in range(4):
        for k in range(td.shape[1] - 1):
            if done[i, k]:  # reset: new whole-day pass from step 0, counters restart
                assert td["t"][i, k + 1] == 0 and td["step_count"][i, k + 1, 0] == 0
                assert td["episode_reward"][i, k + 1, 0] == 0
            else:  # not done: the same pass continues
                assert td["t"][i, k + 1] == td["t"][i, k] + 1
                assert td["step_count"][i, k + 1, 0] == td["step_count"][i, k, 0] + 1
                assert td["episode_reward"][i, k + 1, 0] == td["next", "episode_reward"][i, k, 0]
        # episode reward is the running sum of rewards within each pass
        acc = 0.0
        for k in range(td.shape[1]):
            acc += td["next", "reward"][i, k, 0].item()
            assert td["next", "episode_reward"][i, k, 0].item() == acc
            acc = 0.0 if done[i, k] else acc


def test_same_seed_same_trajectories(tiny):
    def run(seed, reseed=None):
        env = make_env("cloud", batch_size=16, days=tiny, horizon=30, start_soc="random", seed=seed,
                       observations=("features", "day", "t", "soc_level"))
        if reseed is not None:
            env.set_seed(reseed)

        def policy(td):
            td["action"] = (td["features"][:, 3] > 0).long()  # sample when the high class is in reach
            return td

        return env.rollout(100, policy, break_when_any_done=False)

    a, b, c = run(7), run(7), run(8)
    assert (a == b).all()
    assert not (a["day"] == c["day"]).all() or not (a["t"] == c["t"]).all()
    assert (run(123, reseed=7) == a).all()


# ---------------------------------------------------------------- collectors, devices, defaults
def test_collector_drives_the_env(tiny):
    from torchrl.collectors import Collector

    env = make_env("cloud", batch_size=4, days=tiny, horizon=10, observations=("day", "t", "soc_level"), seed=0)
    col = Collector(env, policy=None, frames_per_batch=80, total_frames=160)
    n = 0
    for batch in col:
        n += batch.numel()
        assert batch.shape == (4, 20)
        nxt, cur = batch["next"], batch
        sampled = nxt["reward"][..., 0] > 0
        expected = torch.clamp(cur["soc_level"] - 5 * sampled.long() + 1, max=100)
        assert (nxt["soc_level"] == expected).all()
        assert (nxt["t"] == cur["t"] + 1).all() and (nxt["day"] == cur["day"]).all()
    col.shutdown()
    assert n == 160


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device")
def test_cuda_env_specs_and_dp_replay(tiny):
    gpu = make_env("cloud", device="cuda", batch_size=8, days=tiny, horizon=20, seed=4, observations=OBSERVATION_KEYS)
    check_env_specs(gpu)
    assert gpu.rollout(10).device.type == "cuda"
    env = make_env("cloud", mode="eval", device="cuda", days=tiny, observations=("day", "t", "soc_level"))
    sols = [solve_dp(compute_tables(s).best_reward()) for s in tiny]
    td = env.rollout(env.max_steps, _table_policy(env.pad_days([s.action for s in sols], 0)))
    assert td["next", "reward"].double().sum((1, 2)).tolist() == [s.optimum() for s in sols]


def test_defaults_on_the_quick_benchmark():
    from dtlab.envs.benchmark import load_benchmark

    bench = load_benchmark("storm", quick=True)
    env = make_env("storm", batch_size=4, quick=True, seed=0)
    assert env.day_names == [d.name for d in bench.split("train")] and env.horizon == 1000
    check_env_specs(env)
    ev = make_env("storm", mode="eval", quick=True, split="val")
    assert ev.batch_size == torch.Size([len(bench.split("val"))])
    assert ev.day_names == [d.name for d in bench.split("val")]


# ---------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    "kw, msg",
    [
        (dict(observations=("soc", "pixels")), "unknown observation key"),
        (dict(horizon=301), "longer than day"),
        (dict(horizon=0), "positive integer"),
        (dict(days=[]), "scene pool is empty"),
        (dict(mode="test"), "unknown mode"),
        (dict(capability="radar"), "unknown capability"),
        (dict(start_soc=(50, 200)), "start_soc range"),
        (dict(batch_size=0), "batch_size must be >= 1"),
        (dict(batch_size=(2, 3)), "one batch dimension"),
        (dict(scenario="storm"), "is a 'cloud' scene"),
    ],
)
def test_bad_construction_gives_one_line_value_error(tiny, kw, msg):
    kw = {"days": tiny[:1], **kw}
    with pytest.raises(ValueError, match=msg) as err:
        make_env(**kw)
    assert "\n" not in str(err.value)


def test_bad_input_other_cases(tiny):
    tables = [compute_tables(s) for s in tiny]
    with pytest.raises(ValueError, match="needs scenes"):
        make_env("cloud", days=tables, observations=("lookahead",))
    with pytest.raises(ValueError, match="unknown split"):
        make_env("cloud", split="holdout", quick=True)
    with pytest.raises(ValueError, match="unexpected keyword argument 'backend'"):
        make_env("cloud", days=tables, backend="jax")
    env = make_env("cloud", batch_size=3, days=tables)
    td = env.reset()
    for bad, msg in [(torch.tensor([0, 2, 1]), "out of range"), (torch.tensor([0, -1, 1]), "out of range"),
                     (torch.tensor([0.0, 1.0, 1.0]), "integer"), (torch.zeros(3, 2, dtype=torch.long), r"must have shape \[3\]")]:
        td["action"] = bad
        with pytest.raises(ValueError, match=msg) as err:
            env.step(td)
        assert "\n" not in str(err.value)
    td["action"] = torch.tensor([1, 1, 1])  # a refused step changed nothing
    nxt = env.step(td)["next"]
    assert (nxt["t"] == td["t"] + 1).all()
    nxt["t"] += 7  # writing into an observation does not touch the env's state
    nxt["qstate"].zero_()
    nxt["action"] = torch.zeros(3, dtype=torch.long)
    after = env.step(nxt.exclude("t", "qstate"))["next"]
    assert (after["t"] == td["t"] + 2).all() and (after["qstate"] // 64 >= 90).all()
